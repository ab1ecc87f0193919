"""The ``render`` command's job: play one episode of two players and draw it to a folder."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pursuit.config import ScenarioConfig, load_scenario
from pursuit.policies.draw import animate as write_animation
from pursuit.policies.draw import plot_trajectories, save_figure
from pursuit.policies.rollout import Trajectory, _label, rollout


# --------------------------------------------------------------------------- CLI job
def render_scripted(
    scenario: str | Path | ScenarioConfig,
    overrides: Mapping[str, Any],
    pursuers: str,
    evaders: str,
    seed: int,
    out: Path,
    animate: bool = True,
) -> dict[str, Path]:
    """One episode of scripted policies: see :func:`render_players`."""
    return render_players(pursuers, evaders, scenario, overrides, seed, out, animate)


def render_players(
    pursuers: str | Path,
    evaders: str | Path,
    scenario: str | Path | ScenarioConfig | None = None,
    overrides: Mapping[str, Any] | None = None,
    seed: int = 0,
    out: Path = Path("render-output"),
    animate: bool = True,
) -> dict[str, Path]:
    """One episode of two players — scripted names or trained run folders — drawn to ``out``.

    Writes ``trajectory.png``, ``trajectory.npz``, ``metrics.json`` and, if ``animate``,
    ``episode.gif``; prints a one-line summary and where the files went. Returns the
    paths keyed ``figure``, ``trajectory``, ``metrics``, ``animation``. The scenario
    defaults to the training scenario of a run folder, else ``paper``.
    """
    from pursuit.policies.policy import team_player
    from pursuit.training.runs import read_config

    if scenario is None:
        runs = [Path(x) for x in (pursuers, evaders) if Path(x).is_dir()]
        scenario = read_config(runs[0]).scenario if runs else "paper"
    config = load_scenario(scenario, **dict(overrides or {}))
    rng_p, rng_e = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    pol_p = team_player(pursuers, "pursuer", config, rng_p)
    pol_e = team_player(evaders, "evader", config, rng_e)
    traj = rollout(config, pol_p, pol_e, seed)
    traj.info["scenario"] = _label(scenario)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "figure": out / "trajectory.png",
        "trajectory": out / "trajectory.npz",
        "metrics": out / "metrics.json",
    }
    save_figure(plot_trajectories(traj, config), paths["figure"])
    traj.save(paths["trajectory"])
    record = {**traj.info, "metrics": traj.metrics, "config": traj.config}
    paths["metrics"].write_text(json.dumps(record, indent=2) + "\n")
    if animate:
        paths["animation"] = write_animation(traj, config, out / "episode.gif")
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
