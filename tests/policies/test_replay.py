"""Recorded sensor readings, and the HTML replay page's writer (no browser: see
test_replay_browser.py for the page itself)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from pursuit import load_scenario
from pursuit.cli import main
from pursuit.policies import replay
from pursuit.policies.evaluate import evaluate
from pursuit.policies.replay import (
    SCALE,
    decode_episode,
    read_replay,
    record_episodes,
    write_replay,
)
from pursuit.policies.rollout import Trajectory, rollout, sensor_readings
from pursuit.policies.scripted import make_scripted

pytestmark = pytest.mark.filterwarnings("error")

TOL = 0.5 / SCALE + 1e-9  # rounding to thousandths
MOVING = {"num_obstacles": 6, "obstacle_speed": 0.1}


def _traj(scenario: str = "exp3", evaders: str = "still", seed: int = 0, **ov) -> Trajectory:
    cfg = load_scenario(scenario, **ov)
    p, e = make_scripted("greedy", "pursuer", cfg), make_scripted(evaders, "evader", cfg)
    return rollout(cfg, p, e, seed=seed)


@pytest.fixture(scope="module")
def moving() -> list[Trajectory]:
    return record_episodes("greedy", "flee", "paper", MOVING, seed=1, episodes=2)


# --------------------------------------------------------------------------- readings
def test_readings_are_the_observed_ones_up_to_the_terminal_state() -> None:
    """Ended by a capture at step 3: the last readings are those of the terminal state, not
    of the auto-reset's new start."""
    traj = _traj("paper", seed=1, terminate_on_capture=True, num_obstacles=8)
    assert traj.num_steps < 50 and traj.readings is not None
    assert traj.readings.shape == (traj.num_steps + 1, 4, 5)
    assert (traj.readings[-1] < 1.5).any()  # rays that see something: a new start reads else
    assert traj.readings.dtype == np.float32
    cfg = traj.scenario()
    expect = sensor_readings(cfg, traj.positions, traj.headings, traj.obstacles)
    np.testing.assert_array_equal(traj.readings, expect)


def test_readings_hit_obstacles() -> None:
    traj = record_episodes("greedy", "flee", "paper", MOVING, seed=1)[0]
    assert traj.readings is not None
    hit = (traj.readings > 0) & (traj.readings < 1.5)
    assert hit.sum() > 10  # some rays do see obstacles in this game
    expect = sensor_readings(traj.scenario(), traj.positions, traj.headings, traj.obstacles)
    np.testing.assert_array_equal(traj.readings, expect)


def test_noisy_readings_are_what_the_agents_saw() -> None:
    traj = _traj("paper", "flee", seed=2, obs_noise_std=0.3, num_obstacles=6)
    cfg = traj.scenario()
    env_obs = _first_observation(cfg, seed=2)
    np.testing.assert_array_equal(traj.readings[0], env_obs)
    clean = sensor_readings(cfg, traj.positions, traj.headings, traj.obstacles)
    assert not np.array_equal(traj.readings, clean)
    assert traj.readings.min() >= 0 and traj.readings.max() <= 1.5


def _first_observation(cfg, seed: int) -> np.ndarray:
    from pursuit import VecEnv

    obs = VecEnv(cfg, num_envs=1, seed=seed).reset(seed=seed)
    return np.concatenate([obs["pursuer"][0, :, -5:], obs["evader"][0, :, -5:]])


def test_old_files_without_readings_get_them_recomputed(tmp_path: Path) -> None:
    traj = _traj(num_obstacles=6)
    path = traj.save(tmp_path / "new.npz")
    with np.load(path) as z:
        old = {k: z[k] for k in z.files if k != "readings"}
    np.savez_compressed(tmp_path / "old.npz", **old)
    back = Trajectory.load(tmp_path / "old.npz")
    assert back.readings is not None
    np.testing.assert_array_equal(back.readings, traj.readings)
    assert "recomputed" in back.info["readings"]
    assert "readings" not in Trajectory.load(path).info


# --------------------------------------------------------------------------- the page
def test_page_data_round_trips_within_the_quantisation(
    moving: list[Trajectory], tmp_path: Path
) -> None:
    static = _traj()
    trajs = [*moving, static]
    data = read_replay(write_replay(trajs, tmp_path / "r.html"))
    assert len(data["episodes"]) == 3
    for traj, ep in zip(trajs, data["episodes"], strict=True):
        got = decode_episode(ep)
        for name in ("positions", "velocities", "headings", "obstacles", "readings", "rewards"):
            np.testing.assert_allclose(got[name], getattr(traj, name), rtol=0, atol=TOL)
        np.testing.assert_array_equal(got["in_range"], traj.in_range)
        np.testing.assert_array_equal(got["collided"], traj.collided)
        assert ep["names"] == list(traj.agent_names) and ep["metrics"] == traj.metrics
        returns = np.asarray(ep["returns"]).reshape(traj.rewards.shape) / SCALE
        np.testing.assert_allclose(returns, traj.rewards.astype(float).cumsum(0), atol=TOL)
    assert [ep["obst_static"] for ep in data["episodes"]] == [False, False, True]
    assert data["episodes"][1]["info"]["start"] == 1


def test_events_are_the_runs_of_the_recorded_flags(
    moving: list[Trajectory], tmp_path: Path
) -> None:
    trajs = [*moving, _traj()]
    data = read_replay(write_replay(trajs, tmp_path / "r.html"))
    kinds = set()
    for traj, ep in zip(trajs, data["episodes"], strict=True):
        flags = {"capture": traj.in_range, "collision": traj.collided}
        rebuilt = {k: np.zeros_like(v) for k, v in flags.items()}
        for e in ep["events"]:
            kinds.add(e["kind"])
            rebuilt[e["kind"]][e["t0"] - 1 : e["t1"], e["agent"]] = True
            if e["kind"] == "capture":
                assert e["other"] >= traj.num_pursuers  # an evader
        for k in flags:
            np.testing.assert_array_equal(rebuilt[k], flags[k])
    assert kinds == {"capture", "collision"}


def test_page_is_self_contained_and_small(tmp_path: Path) -> None:
    traj = _traj("paper", "flee", num_obstacles=2)
    assert traj.num_steps == 50 and traj.positions.shape[1] == 4  # a 50-step 3v1 episode
    path = write_replay(traj, tmp_path / "one.html")
    text = path.read_text()
    assert path.stat().st_size < 100_000
    assert re.search(r"https?:", text) is None
    assert re.search(r"<script[^>]*\ssrc=|<link[^>]*stylesheet|@import|<iframe", text) is None
    assert "__REPLAY_DATA__" not in text and "__TITLE__" not in text


def test_strings_cannot_end_the_script_element(tmp_path: Path) -> None:
    traj = _traj()
    evil = "</script><script>alert(1)</script> & <b>"
    traj.info["pursuers"] = evil
    path = write_replay(traj, tmp_path / "e.html")
    text = path.read_text()
    assert len(re.findall("</script", text, re.I)) == 2  # the data element's and the viewer's
    assert read_replay(path)["episodes"][0]["info"]["pursuers"] == evil
    assert "<title>pursuit replay: custom, &lt;/script&gt;&lt;script&gt;" in text


def test_episodes_are_evaluates_paired_starts() -> None:
    trajs = record_episodes("greedy", "flee", "paper", seed=3, episodes=3)
    rows = evaluate("greedy", "flee", "paper", episodes=3, seed=3).rows
    for k, traj in enumerate(trajs):
        assert traj.info["start"] == k and traj.info["seed"] == 3
        assert traj.metrics["capture_events"] == rows["capture_events"][k]
        assert traj.metrics["return_pursuers"] == pytest.approx(rows["return_pursuers"][k])
        assert traj.metrics["return_evaders"] == pytest.approx(rows["return_evaders"][k])
    starts = {tuple(t.positions[0].ravel().round(6)) for t in trajs}
    assert len(starts) == 3


# --------------------------------------------------------------------------- CLI
def test_cli_records_and_reads_trajectories(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sub" / "replay.html"
    args = ["--pursuers-from", "greedy", "--evaders-from", "flee", "--scenario", "exp3"]
    assert main(["replay", *args, "--episodes", "2", "--seed", "4", "--out", str(out)]) == 0
    data = read_replay(out)
    assert [e["info"]["start"] for e in data["episodes"]] == [0, 1]
    assert str(out) in capsys.readouterr().out
    a, b = _traj().save(tmp_path / "a.npz"), _traj(seed=1).save(tmp_path / "b.npz")
    two = tmp_path / "two.html"
    assert main(["replay", "--trajectory", str(a), str(b), "--out", str(two)]) == 0
    assert len(read_replay(two)["episodes"]) == 2
    assert str(two) in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--trajectory", "missing.npz"], "no such file"),
        (["--trajectory", "a.npz", "--pursuers", "greedy"], "drop --pursuers-from"),
        (["--trajectory", "a.npz", "--seed", "3", "--episodes", "2"], "drop --seed, --episodes"),
        (["--trajectory", "a.npz", "--checkpoint", "auto"], "drop --checkpoint"),
        (["--pursuers-from", "greedy", "--evaders-from", "fle"], "did you mean 'flee'"),
        (["--pursuers-from", "greedy", "--evaders-from", "flee", "--episodes", "0"], "[1, 1000]"),
        (["--pursuers-from", "greedy", "--evaders-from", "flee", "--out", "x.png"], ".html"),
    ],
)
def test_cli_bad_input_exit_2(
    args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    full = ["replay", *args]
    if "--out" not in args:
        full += ["--out", str(tmp_path / "x.html")]
    assert main(full) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert not (tmp_path / "x.html").exists()


def test_cli_a_page_name_without_html_is_refused_before_any_episode_is_played(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def played(*args: object, **kw: object) -> None:
        raise AssertionError("an episode was played before the page's name was checked")

    monkeypatch.setattr(replay, "record_episodes", played)
    out = tmp_path / "page.png"
    assert main(["replay", "--pursuers-from", "greedy", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--out: {str(out)!r}: expected an .html file name" in err
    assert "Traceback" not in err and not out.exists()


@pytest.mark.parametrize("command", ["replay", "render"])
def test_cli_a_text_file_is_no_trajectory_and_gets_no_pickle_advice(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = tmp_path / "x.txt"
    text.write_text("hello\n")
    out = tmp_path / ("x.html" if command == "replay" else "drawn")
    assert main([command, "--trajectory", str(text), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--trajectory {text}: not a trajectory .npz written by pursuit rollout" in err
    assert "pickle" not in err and "Traceback" not in err
    assert not out.exists()


def test_cli_players_default_to_greedy_vs_flee_as_rollout_and_render(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "d.html"
    assert main(["replay", "--set", "max_steps=5", "--no-progress", "--out", str(out)]) == 0
    info = read_replay(out)["episodes"][0]["info"]
    assert (info["pursuers"], info["evaders"]) == ("greedy", "flee")
    # One spelling per flag across rollout, render and replay: --pursuers/--evaders too.
    alias = tmp_path / "a.html"
    argv = ["replay", "--pursuers", "still", "--evaders", "still", "--set", "max_steps=5"]
    assert main([*argv, "--no-progress", "--out", str(alias)]) == 0
    info = read_replay(alias)["episodes"][0]["info"]
    assert (info["pursuers"], info["evaders"]) == ("still", "still")
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["replay", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: greedy)" in text and "(default: flee)" in text


def test_cli_replays_a_trained_run(tmp_path: Path) -> None:
    from pursuit.config.run import load_run
    from pursuit.training.train import train

    small = {"episodes": 10, "num_envs": 10, "batch_size": 32, "warmup": 100, "threads": 1}
    run = load_run("smoke", overrides={"pursuers": "maddpg", "evaders": "flee", "train": small})
    train(run, tmp_path / "run", progress=False)
    out = tmp_path / "run.html"
    args = ["--pursuers-from", str(tmp_path / "run"), "--evaders-from", "flee"]
    assert main(["replay", *args, "--no-progress", "--out", str(out)]) == 0
    ep = read_replay(out)["episodes"][0]
    assert ep["info"]["pursuers"].startswith("maddpg@") and ep["T"] == ep["metrics"]["length"]
