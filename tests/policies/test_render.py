"""Rollout recording, Trajectory files, figures, animations and frames."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image, ImageSequence

from pursuit import ScenarioConfig, VecEnv, load_scenario
from pursuit.errors import UsageError, exit_code
from pursuit.policies import render
from pursuit.policies.draw import animate, plot_trajectories, render_frame, save_figure
from pursuit.policies.evaluate import evaluate
from pursuit.policies.render import record_players, render_players, render_trajectory
from pursuit.policies.rollout import Trajectory, rollout
from pursuit.policies.scripted import make_scripted

pytestmark = pytest.mark.filterwarnings("error")

EXP3 = load_scenario("exp3")


def _traj(
    config: ScenarioConfig = EXP3,
    pursuers: str = "greedy",
    evaders: str = "still",
    seed: int = 0,
    max_steps: int | None = None,
) -> Trajectory:
    return rollout(
        config,
        make_scripted(pursuers, "pursuer", config),
        make_scripted(evaders, "evader", config),
        seed=seed,
        max_steps=max_steps,
    )


@pytest.fixture(scope="module")
def traj() -> Trajectory:
    return _traj()


def test_trajectory_shapes_and_metrics(traj: Trajectory) -> None:
    t, n, k = EXP3.max_steps, EXP3.num_agents, EXP3.n_obstacles
    assert traj.positions.shape == (t + 1, n, 2) and traj.velocities.shape == (t + 1, n, 2)
    assert traj.headings.shape == (t + 1, n) and traj.obstacles.shape == (t + 1, k, 3)
    assert traj.in_range.shape == (t, 3) and traj.collided.shape == (t, n)
    assert traj.rewards.shape == (t, n)
    np.testing.assert_allclose(traj.positions[0, 0], [-7.3, 7.7])  # Table 5
    np.testing.assert_allclose(traj.positions[0, 3], [2.0, 8.0])
    m = traj.metrics
    assert m["capture_events"] == traj.in_range.sum() > 0
    assert m["first_capture_step"] == int(np.argmax(traj.in_range.any(axis=1))) + 1
    assert m["length"] == t and m["success"] == 1
    assert m["return_pursuers"] == pytest.approx(traj.rewards[:, :3].sum(0).mean(), rel=1e-5)
    assert traj.first_in_range.min() >= 0 and traj.first_in_range.max() <= t


def test_final_state_is_recorded_before_the_auto_reset() -> None:
    """With noise on, the recorded last state equals a longer run's state at that step."""
    noisy = {"obs_noise_std": 0.2, "action_noise_std": 0.3}
    short = load_scenario("paper", max_steps=8, **noisy)
    traj = _traj(short, "greedy", "flee", seed=4)
    env = VecEnv(load_scenario("paper", max_steps=9, **noisy), num_envs=1, seed=4)
    pol_p = make_scripted("greedy", "pursuer", env.config)
    pol_e = make_scripted("flee", "evader", env.config)
    obs = env.reset(seed=4)
    for _ in range(8):
        out = env.step(np.concatenate([pol_p.act(obs["pursuer"]), pol_e.act(obs["evader"])], 1))
        obs = out.obs
    np.testing.assert_array_equal(traj.positions[-1], env.state.pos[0])
    np.testing.assert_array_equal(traj.headings[-1], env.state.heading[0])
    np.testing.assert_array_equal(traj.obstacles[-1], env.state.obst[0])


def test_partial_rollout() -> None:
    traj = _traj(max_steps=5)
    assert traj.num_steps == 5 and traj.positions.shape[0] == 6
    assert traj.metrics["length"] == 5
    assert traj.metrics["capture_events"] == traj.in_range.sum()
    with pytest.raises(UsageError, match="max_steps"):
        _traj(max_steps=0)


def test_npz_round_trip(traj: Trajectory, tmp_path: Path) -> None:
    path = traj.save(tmp_path / "sub" / "t.npz")
    back = Trajectory.load(path)
    for name in Trajectory._ARRAYS:
        a, b = getattr(traj, name), getattr(back, name)
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    assert back.metrics == traj.metrics and back.info == traj.info
    assert back.agent_names == traj.agent_names and back.num_pursuers == 3
    assert back.scenario() == EXP3


@pytest.mark.parametrize(
    ("content", "extra"),
    [
        (b"hello\n", ""),
        (b"", ""),
        (b"PK\x03\x04 not a zip", ""),
        (None, "(a single .npy array)"),
        ({"x": np.zeros(2)}, "meta is not a file"),
    ],
    ids=["text", "empty", "bad-zip", "npy", "other-npz"],
)
def test_a_file_that_is_no_trajectory_is_named_without_pickle_advice(
    tmp_path: Path, content, extra: str
) -> None:
    path = tmp_path / "x.txt"
    if content is None:
        np.save(tmp_path / "a.npy", np.zeros(3))
        path = tmp_path / "a.npy"
    elif isinstance(content, dict):
        np.savez(tmp_path / "o.npz", **content)
        path = tmp_path / "o.npz"
    else:
        path.write_bytes(content)
    needle = f"{path}: not a trajectory .npz written by pursuit rollout or Trajectory.save"
    for load in (Trajectory.load, lambda p: render_trajectory(p, tmp_path / "out")):
        with pytest.raises(UsageError) as info:
            load(path)
        assert needle in str(info.value) and extra in str(info.value)
        assert "pickle" not in str(info.value)
    assert str(info.value).startswith(f"--trajectory {path}")
    assert not (tmp_path / "out").exists()


def test_figure_png_and_pdf(traj: Trajectory, tmp_path: Path) -> None:
    fig = plot_trajectories(traj, EXP3, title="exp3")
    assert isinstance(fig, Figure)
    (png,) = save_figure(fig, tmp_path / "f.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(png) as im:
        assert im.size[0] > 400 and im.size[1] > 400
    written = save_figure(plot_trajectories(traj), tmp_path / "g.pdf")
    assert [p.suffix for p in written] == [".png", ".pdf"]
    assert written[1].read_bytes()[:5] == b"%PDF-"
    with pytest.raises(UsageError, match=r"\.png or \.pdf"):
        save_figure(fig, tmp_path / "f.jpg")


def test_figure_into_given_axes(traj: Trajectory) -> None:
    fig = Figure()
    ax1, ax2 = fig.subplots(1, 2)
    assert plot_trajectories(traj, EXP3, ax=ax2) is fig
    assert ax2.get_title() and not ax1.lines


def test_moving_obstacles_figure(tmp_path: Path) -> None:
    cfg = load_scenario("paper", obstacle_speed=0.2, max_steps=10)
    traj = _traj(cfg, "random", "flee", seed=2)
    assert not np.allclose(traj.obstacles[0], traj.obstacles[-1])
    save_figure(plot_trajectories(traj, cfg), tmp_path / "m.png")


def test_gif(tmp_path: Path) -> None:
    traj = _traj(max_steps=4)
    path = animate(traj, EXP3, tmp_path / "e.gif", progress=False)
    with Image.open(path) as im:
        assert im.format == "GIF" and len(list(ImageSequence.Iterator(im))) == 5


def test_animation_formats(traj: Trajectory, tmp_path: Path) -> None:
    with pytest.raises(UsageError, match=r"\.gif or \.mp4"):
        animate(traj, EXP3, tmp_path / "e.avi")
    if shutil.which("ffmpeg") is None:
        with pytest.raises(UsageError, match="ffmpeg"):
            animate(traj, EXP3, tmp_path / "e.mp4")


def test_render_frame() -> None:
    env = VecEnv(EXP3, num_envs=2, seed=0)
    env.reset()
    frame = render_frame(env.state, EXP3, env=1, size_px=300)
    assert frame.shape == (300, 300, 3) and frame.dtype == np.uint8
    assert frame.min() < 100 < frame.max()  # something is drawn on the white


def test_record_players_writes_episodes_without_drawing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    paths = record_players("greedy", "random", "exp3", {"max_steps": 6}, 3, 2, tmp_path, False)
    assert [p.name for p in paths["trajectories"]] == ["trajectory-0.npz", "trajectory-1.npz"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "metrics.json",
        "trajectory-0.npz",
        "trajectory-1.npz",
    ]  # nothing drawn
    record = json.loads(paths["metrics"].read_text())
    assert record["scenario"] == "exp3" and record["pursuers"] == "greedy"
    assert [e["metrics"] for e in record["episodes"]] == [
        Trajectory.load(p).metrics for p in paths["trajectories"]
    ]
    out = capsys.readouterr().out
    assert "exp3 seed 3: greedy pursuers vs random evaders" in out and str(tmp_path) in out


def test_recorded_episode_k_is_evaluates_episode_k(tmp_path: Path) -> None:
    """rollout's trajectory-K starts where evaluate's episode K does (same seed): paired."""
    paths = record_players("greedy", "flee", "paper", {}, 5, 3, tmp_path, False)
    rows = evaluate("greedy", "flee", "paper", episodes=3, seed=5).rows
    for k, path in enumerate(paths["trajectories"]):
        m = Trajectory.load(path).metrics
        assert m["return_pursuers"] == pytest.approx(float(rows["return_pursuers"][k]))
        assert m["capture_events"] == int(rows["capture_events"][k])
    starts = [Trajectory.load(p).positions[0] for p in paths["trajectories"]]
    assert not np.allclose(starts[0], starts[1])


def test_render_players_and_a_recorded_trajectory(tmp_path: Path) -> None:
    drawn = render_players("greedy", "still", "exp3", {"max_steps": 4}, 1, tmp_path / "a")
    assert set(drawn) == {"figure", "animation"}
    # Played episode K and a recorded trajectory-K.npz: the same names, png and gif.
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == [
        "trajectory-0.gif",
        "trajectory-0.png",
    ]
    assert [drawn["figure"].stem, drawn["animation"].stem] == ["trajectory-0", "trajectory-0"]
    third = render_players("greedy", "still", "exp3", {"max_steps": 4}, 1, tmp_path / "k", True, 2)
    assert [p.name for p in third.values()] == ["trajectory-2.png", "trajectory-2.gif"]
    rec = record_players("greedy", "still", "exp3", {"max_steps": 4}, 1, 1, tmp_path / "r", False)
    again = render_trajectory(rec["trajectories"][0], tmp_path / "b", animate=False)
    assert set(again) == {"figure"} and again["figure"].name == "trajectory-0.png"
    with pytest.raises(UsageError, match="no such file"):
        render_trajectory(tmp_path / "none.npz", tmp_path / "c")


def test_agents_have_distinct_colours_and_the_legend_shows_the_markers(traj: Trajectory) -> None:
    from matplotlib.colors import rgb_to_hsv, to_rgb

    from pursuit.policies.draw import _colors

    colors = [to_rgb(c) for c in _colors(3, 2)]
    hues = sorted(float(rgb_to_hsv(c)[0]) for c in colors)
    gaps = [b - a for a, b in zip(hues, hues[1:])]
    assert len(set(colors)) == 5 and min(gaps) > 0.04, hues  # hues, not shades of one
    labels = [t.get_text() for t in plot_trajectories(traj).axes[0].get_legend().get_texts()]
    assert {"start", "end (pursuer)", "end (evader)"} <= set(labels)


def test_the_animation_title_fits_its_frame() -> None:
    from pursuit.policies.draw import _animation_axes

    t = _traj()
    t.info.update(pursuers="a2maddpg@p-a2maddpg_e-maddpg_s0", evaders="maddpg@p-a2maddpg_e-ma")
    fig, ax = _animation_axes(t)
    fig.canvas.draw()
    box, frame = ax.title.get_window_extent(), fig.bbox
    assert box.x0 >= 0 and box.x1 <= frame.width and box.y1 <= frame.height, (box, frame)
    assert not box.overlaps(ax.get_window_extent())  # above the arena, not on it


@pytest.mark.parametrize("under", ["", "sub"])
def test_an_out_at_or_under_a_file_is_refused_before_playing(
    tmp_path: Path, monkeypatch, under: str
) -> None:
    """record_players / render_players / render_trajectory refuse an ``out`` that is (or is
    under) a file as the CLI's --out check does: a UsageError (exit 2), not pathlib's
    FileExistsError after the episodes were played."""
    afile = tmp_path / "afile"
    afile.write_text("not a folder\n")
    out = afile / under if under else afile
    played: list[int] = []
    monkeypatch.setattr("pursuit.policies.render._play", lambda *a: played.append(1))
    want = f"--out: cannot write {out}: {afile} is a file, not a folder"
    with pytest.raises(UsageError) as info:
        record_players(episodes=1, out=out, progress=False)
    assert str(info.value) == want
    with pytest.raises(UsageError) as info:
        render_players(out=out)
    assert str(info.value) == want
    npz = _traj(max_steps=3).save(tmp_path / "trajectory-0.npz")
    with pytest.raises(UsageError) as info:
        render_trajectory(npz, out=out)
    assert str(info.value) == want
    assert not played  # refused before any work
    assert afile.read_text() == "not a folder\n"


def test_an_earlier_recording_is_refused_before_playing_and_replaced_whole_by_overwrite(
    tmp_path: Path, monkeypatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """rollout into a folder holding an earlier recording: refused (exit 2, naming its files)
    before any episode is played; with overwrite the old recording goes as a whole — a
    3-episode recording replaced by a 1-episode one leaves no trajectory-1/2 (nor their
    drawings) beside a metrics.json that lists one episode."""
    game = ("greedy", "random", "exp3", {"max_steps": 4}, 0)
    record_players(*game, 3, tmp_path, False)
    render_trajectory(tmp_path / "trajectory-2.npz", tmp_path, animate=False)
    (tmp_path / "notes.txt").write_text("mine\n")  # not rollout's: kept
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    real, played = render._play, []
    monkeypatch.setattr(render, "_play", lambda *a: played.append(1) or real(*a))
    with pytest.raises(UsageError) as info:
        record_players(*game, 1, tmp_path, False)
    assert str(info.value) == (
        f"--out {tmp_path} already holds a recording (metrics.json, trajectory-0.npz, "
        "trajectory-1.npz and 1 more): pass --overwrite to replace it, or choose another --out"
    )
    assert not played and {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert exit_code(info.value) == 2
    capsys.readouterr()
    paths = record_players(*game[:-1], 7, 1, tmp_path, False, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "metrics.json",
        "notes.txt",
        "trajectory-0.npz",
    ]
    record = json.loads(paths["metrics"].read_text())
    assert record["seed"] == 7 and len(record["episodes"]) == 1
    assert "replaced the earlier recording" in capsys.readouterr().out


def test_an_earlier_drawing_is_refused_before_playing_unless_overwrite(
    tmp_path: Path, monkeypatch
) -> None:
    game = ("greedy", "still", "exp3", {"max_steps": 3})
    first = render_players(*game, 1, tmp_path)
    gif = first["animation"].read_bytes()
    npz = _traj(max_steps=3).save(tmp_path / "rec" / "trajectory-0.npz")
    monkeypatch.setattr(render, "_play", lambda *a: pytest.fail("played before the refusal"))
    for draw in (
        lambda **kw: render_players(*game, 2, tmp_path, **kw),
        lambda **kw: render_trajectory(npz, tmp_path, **kw),
    ):
        with pytest.raises(UsageError, match=r"a drawing of trajectory-0 \(trajectory-0\.png"):
            draw()
    assert first["animation"].read_bytes() == gif  # untouched
    monkeypatch.undo()
    # overwrite without animation: the new PNG, and the old GIF (another episode) gone
    again = render_players(*game, 2, tmp_path, False, overwrite=True)
    assert set(again) == {"figure"}
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == ["trajectory-0.png"]
    render_trajectory(npz, tmp_path, overwrite=True)
    assert (tmp_path / "trajectory-0.gif").is_file()
