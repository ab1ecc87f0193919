"""The jobs of ``pursuit rollout`` (record episodes) and ``pursuit render`` (draw one).

``record_players`` plays episodes of two players and writes what happened, without
drawing: ``trajectory-K.npz`` per episode and one ``metrics.json``. ``render_players``
draws one episode — played now, or read back from a recorded ``.npz`` — as a PNG and
(optionally) a GIF. Players are run folders, scripted names, :class:`pursuit.Policy`
objects or user objects with ``act`` (see :mod:`pursuit.policies.policy`).
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pursuit.config import ScenarioConfig
from pursuit.env.metrics import json_ready
from pursuit.errors import UsageError
from pursuit.outputs import check_output
from pursuit.policies.draw import animate as write_animation
from pursuit.policies.draw import plot_trajectories, save_figure
from pursuit.policies.rollout import Trajectory, _label, rollout, team_players

__all__ = ["record_players", "render_players", "render_trajectory", "summary_line"]

Scenario = str | Path | ScenarioConfig | None
#: The most episodes one ``record_players`` call records.
MAX_RECORDED = 10_000


def game(
    pursuers: Any,
    evaders: Any,
    scenario: Scenario,
    overrides: Mapping[str, Any] | None,
    seed: int,
    checkpoint: str = "newest",
) -> tuple[ScenarioConfig, Any, Any, str]:
    """The scenario of a game of two players (:func:`pursuit.policies.evaluate.game_scenario`),
    the two team players (scripted ones seeded from ``seed``; run folders loaded as
    :func:`pursuit.load_policy` with ``checkpoint``) and the scenario's label."""
    from pursuit.policies.evaluate import game_scenario

    config = game_scenario((pursuers, evaders), scenario, overrides)
    pol_p, pol_e = team_players(pursuers, evaders, config, seed, checkpoint)
    return config, pol_p, pol_e, _game_label((pursuers, evaders), scenario, overrides)


def _play(
    pursuers: Any,
    evaders: Any,
    scenario: Scenario,
    overrides: Mapping[str, Any] | None,
    seed: int,
    episode: int,
    checkpoint: str = "newest",
) -> Trajectory:
    """Episode ``episode`` under ``seed`` (evaluate's episode k: the same start)."""
    config, pol_p, pol_e, label = game(pursuers, evaders, scenario, overrides, seed, checkpoint)
    traj = rollout(config, pol_p, pol_e, seed, episode=episode)
    traj.info["scenario"] = label
    return traj


def _game_label(players: tuple[Any, Any], scenario: Scenario, overrides: Any) -> str:
    """The scenario's name for titles: the one given, the preset in the overrides, the
    default ``paper``, or "training scenario" when a trained player's is used."""
    from pursuit.config.overrides import normalize_overrides
    from pursuit.policies.policy import player_scenario

    if scenario is not None:
        return _label(scenario)
    preset = normalize_overrides(dict(overrides or {}), run=False).get("preset")
    if preset is not None:
        return _label(preset)
    base = player_scenario(players)
    return _label(base) if isinstance(base, str) else "training scenario"


def record_players(
    pursuers: Any = "greedy",
    evaders: Any = "flee",
    scenario: Scenario = None,
    overrides: Mapping[str, Any] | None = None,
    seed: int = 0,
    episodes: int = 1,
    out: Path | str = Path("rollout-output"),
    progress: bool = True,
    checkpoint: str = "newest",
    overwrite: bool = False,
) -> dict[str, Any]:
    """Record ``episodes`` episodes of two players into ``out``; draws nothing.

    Episode k starts where :func:`pursuit.evaluate` with the same seed starts its episode k
    (paired). Writes ``trajectory-K.npz`` (:class:`Trajectory`, K = 0 … episodes − 1) and
    ``metrics.json`` (who played, the seed, the scenario and each episode's metrics);
    prints one summary line per episode and where the files went. Returns the paths
    (``trajectories``: list, ``metrics``). A run folder loads as :func:`pursuit.load_policy`
    with ``checkpoint`` ("newest" refuses a damaged newest checkpoint, "auto" falls back).

    An earlier recording in ``out`` (its ``metrics.json`` or any ``trajectory-K.npz``) is
    refused (:class:`UsageError`, exit 2) before anything is played, unless ``overwrite``:
    then, once every episode has been played, it is replaced as a whole — its trajectories
    and their drawings (``trajectory-K.png``/``.gif``) are removed, so no file of the old
    recording stays beside the new ``metrics.json``.
    """
    from tqdm.auto import tqdm

    from pursuit.policies.evaluate import check_episodes

    episodes = check_episodes(episodes, MAX_RECORDED)
    out = Path(out)
    check_output(out, "--out")  # a file at or above it: refused before playing, as the CLI does
    earlier = recording_files(out)
    _refuse_existing(out, earlier, "a recording", overwrite)
    trajs, files = [], []
    for k in tqdm(range(episodes), desc="rollout", unit="ep", disable=not progress, leave=False):
        traj = _play(pursuers, evaders, scenario, overrides, seed, k, checkpoint)
        traj.info["episode"] = k
        trajs.append(traj)
    out.mkdir(parents=True, exist_ok=True)
    if earlier:
        drawings = [p.with_suffix(ext) for p in earlier if p.suffix == ".npz" for ext in DRAWN]
        for old in (*earlier, *drawings):
            old.unlink(missing_ok=True)
        print(f"replaced the earlier recording in {out} ({_names(earlier)})")
    for k, traj in enumerate(trajs):
        files.append(traj.save(out / f"trajectory-{k}.npz"))
        print(f"episode {k}: {summary_line(traj)}")
    first = trajs[0]
    record = {
        **{k: v for k, v in first.info.items() if k != "episode"},
        "episodes": [
            {"episode": k, "file": f.name, "metrics": t.metrics}
            for k, (t, f) in enumerate(zip(trajs, files))
        ],
        "config": first.config,
    }
    metrics = out / "metrics.json"
    metrics.write_text(json.dumps(json_ready(record), indent=2, allow_nan=False) + "\n")
    shown = f"{files[0]}" if len(files) == 1 else f"{files[0]} … {files[-1].name}"
    print(f"wrote {shown} and {metrics}")
    return {"trajectories": files, "metrics": metrics}


def render_players(
    pursuers: Any = "greedy",
    evaders: Any = "flee",
    scenario: Scenario = None,
    overrides: Mapping[str, Any] | None = None,
    seed: int = 0,
    out: Path | str = Path("render-output"),
    animate: bool = True,
    episode: int = 0,
    checkpoint: str = "newest",
    overwrite: bool = False,
) -> dict[str, Path]:
    """Play episode ``episode`` (K) of two players and draw it: ``trajectory-K.png`` and, if
    ``animate``, ``trajectory-K.gif`` in ``out`` — the names :func:`render_trajectory` gives
    ``pursuit rollout``'s ``trajectory-K.npz`` of the same episode. The scenario defaults to
    the first trained player's, else ``paper``; run folders load as
    :func:`pursuit.load_policy` with ``checkpoint``. Prints a one-line summary and where the
    files went. An earlier drawing of that episode in ``out`` is refused (:class:`UsageError`,
    exit 2) before playing, unless ``overwrite`` (then its ``.png`` and ``.gif`` are
    replaced, and a ``.gif`` left from an animated drawing is removed when ``animate`` is
    off)."""
    stem = f"trajectory-{episode}"
    _check_drawing(Path(out), stem, overwrite)  # before playing, as the CLI does
    traj = _play(pursuers, evaders, scenario, overrides, seed, episode, checkpoint)
    return _draw(traj, Path(out), stem, animate)


def render_trajectory(
    path: Path | str,
    out: Path | str = Path("render-output"),
    animate: bool = True,
    overwrite: bool = False,
) -> dict[str, Path]:
    """Draw a recorded episode (a ``trajectory-K.npz`` of ``pursuit rollout``): ``<name>.png``
    and, if ``animate``, ``<name>.gif`` in ``out``; an earlier drawing of that name is
    refused unless ``overwrite``, as in :func:`render_players`."""
    path = Path(path)
    if not path.is_file():
        what = "is a folder, not a trajectory file" if path.is_dir() else "no such file"
        raise UsageError(f"--trajectory {path}: {what} (record one with pursuit rollout)")
    _check_drawing(Path(out), path.stem, overwrite)
    try:
        traj = Trajectory.load(path)
    except UsageError as exc:
        raise UsageError(f"--trajectory {exc}") from None
    return _draw(traj, Path(out), path.stem, animate)


#: What a drawing of ``trajectory-K`` is made of: the figure and the animation.
DRAWN = (".png", ".gif")
_RECORDED = re.compile(r"trajectory-\d+\.npz")


def recording_files(out: Path) -> list[Path]:
    """The files of an earlier :func:`record_players` in ``out``: its ``metrics.json`` and
    every ``trajectory-K.npz`` (episode order); empty when there is none."""
    if not out.is_dir():
        return []
    found = [p for p in out.iterdir() if _RECORDED.fullmatch(p.name)]
    found.sort(key=lambda p: int(p.stem.rpartition("-")[2]))
    meta = out / "metrics.json"
    return ([meta] if meta.exists() else []) + found


def _names(paths: Sequence[Path]) -> str:
    shown = ", ".join(p.name for p in paths[:3])
    return shown + (f" and {len(paths) - 3} more" if len(paths) > 3 else "")


def _refuse_existing(out: Path, found: Sequence[Path], what: str, overwrite: bool) -> None:
    """A :class:`UsageError` naming ``found`` (earlier outputs in ``out``) unless
    ``overwrite``: nothing a command wrote earlier is replaced without being asked."""
    if found and not overwrite:
        raise UsageError(
            f"--out {out} already holds {what} ({_names(found)}): pass --overwrite to "
            "replace it, or choose another --out"
        )


def _check_drawing(out: Path, stem: str, overwrite: bool) -> None:
    """``out`` can take the drawing ``stem``.png/.gif (:func:`check_output`, and an earlier
    drawing of that name refused unless ``overwrite``)."""
    check_output(out, "--out")
    found = [out / f"{stem}{ext}" for ext in DRAWN if (out / f"{stem}{ext}").exists()]
    _refuse_existing(out, found, f"a drawing of {stem}", overwrite)


def _draw(traj: Trajectory, out: Path, stem: str, animate: bool) -> dict[str, Path]:
    config = traj.scenario()
    out.mkdir(parents=True, exist_ok=True)
    paths = {"figure": out / f"{stem}.png"}
    save_figure(plot_trajectories(traj, config), paths["figure"])
    gif = out / f"{stem}.gif"
    if animate:
        paths["animation"] = write_animation(traj, config, gif)
    else:
        gif.unlink(missing_ok=True)  # an earlier animated drawing's, replaced by overwrite
    print(summary_line(traj))
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
    return paths


def summary_line(traj: Trajectory) -> str:
    """One line: who played, first capture, capture events, collisions, team returns."""
    m, i = traj.metrics, traj.info
    first = m["first_capture_step"]
    cap = f"first capture at step {first}" if first is not None else "no capture"
    return (
        f"{i['scenario']} seed {i['seed']}: {i['pursuers']} pursuers vs {i['evaders']} "
        f"evaders, {traj.num_steps} steps: {cap}, {m['capture_events']} capture events; "
        f"steps inside obstacles: pursuers {m['collision_steps_pursuers']}, evaders "
        f"{m['collision_steps_evaders']}; mean return: pursuers {m['return_pursuers']:.1f}, "
        f"evaders {m['return_evaders']:.1f}"
    )
