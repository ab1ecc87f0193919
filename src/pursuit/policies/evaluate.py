"""Paired evaluation with confidence intervals.

Evaluation plays ``episodes`` episodes, one per env, each starting from the spawn of env
index k under the evaluation seed — so every pair of policies evaluated with the same
seed meets exactly the same starts (a paired comparison). Policies act deterministically
(no exploration noise, no state attack).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pursuit.config import ScenarioConfig, load_scenario
from pursuit.config.run import SCRIPTED
from pursuit.env.metrics import EPISODE_COLUMNS, episode_metrics
from pursuit.env.rng import env_keys
from pursuit.env.vector import VecEnv
from pursuit.errors import UsageError
from pursuit.policies.policy import team_player
from pursuit.training.runs import read_config

#: ``act(pursuers, evaders, obs) -> (E, N, 2)``: how a game's joint action is made from its
#: two players and the observation dict (``joint_action`` by default; a test-time
#: perturbation of :mod:`pursuit.policies.perturb` otherwise).
JointAct = Callable[[Any, Any, dict[str, np.ndarray]], np.ndarray]


@dataclass
class EvalResult:
    rows: dict[str, np.ndarray]  # one entry per episode, EPISODE_COLUMNS
    summary: dict[str, Any]


def play(
    pursuers: Any,
    evaders: Any,
    scenario: ScenarioConfig,
    episodes: int,
    seed: int,
    chunk: int = 1000,
    progress: bool = False,
    act: JointAct | None = None,
) -> dict[str, np.ndarray]:
    """Per-episode metrics of ``episodes`` paired episodes (episode k = env index k).

    ``act`` replaces :func:`pursuit.policies.scripted.joint_action` (same signature): the
    env is stepped with what it returns, so a perturbation changes actions, never the state.
    """
    from tqdm.auto import tqdm

    from pursuit.policies.scripted import joint_action

    act = joint_action if act is None else act
    parts: list[dict[str, np.ndarray]] = []
    bar = tqdm(total=episodes, unit="ep", disable=not progress, desc="evaluate")
    for first in range(0, episodes, chunk):
        n = min(chunk, episodes - first)
        env = VecEnv(scenario, num_envs=n, seed=seed)
        env.state = env.state._replace(rng=env_keys(seed, n, first=first))
        obs = env.reset()
        got: dict[int, dict[str, Any]] = {}
        while len(got) < n:
            out = env.step(act(pursuers, evaders, obs))
            if out.done.any():
                m = episode_metrics(out, scenario.num_pursuers)
                for k, e in enumerate(m["env"]):
                    if int(e) not in got:  # only each env's first episode
                        got[int(e)] = {c: m[c][k] for c in EPISODE_COLUMNS}
            obs = out.obs
        parts.append({c: np.array([got[e][c] for e in range(n)]) for c in EPISODE_COLUMNS})
        bar.update(n)
    bar.close()
    return {c: np.concatenate([p[c] for p in parts]) for c in EPISODE_COLUMNS}


def mean_ci(x: np.ndarray, z: float = 1.959963984540054) -> dict[str, float]:
    """Mean with a normal-approximation 95 % interval (NaNs dropped)."""
    x = np.asarray(x, np.float64)
    x = x[~np.isnan(x)]
    n = len(x)
    if n == 0:
        return {"mean": math.nan, "lo": math.nan, "hi": math.nan, "n": 0}
    m = float(x.mean())
    h = z * float(x.std(ddof=1)) / math.sqrt(n) if n > 1 else math.nan
    return {"mean": m, "lo": m - h, "hi": m + h, "n": n}


def wilson_ci(k: int, n: int, z: float = 1.959963984540054) -> dict[str, float]:
    """A proportion k/n with its Wilson 95 % interval."""
    if n == 0:
        return {"mean": math.nan, "lo": math.nan, "hi": math.nan, "n": 0}
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return {"mean": p, "lo": c - h, "hi": c + h, "n": n}


def summarize(rows: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """Success rate, first-capture step (over successful episodes), capture events,
    returns and collisions, each with a 95 % interval."""
    n = len(rows["success"])
    return {
        "episodes": n,
        "success_rate": wilson_ci(int(rows["success"].sum()), n),
        "first_capture_step": mean_ci(rows["first_capture_step"]),
        "capture_events": mean_ci(rows["capture_events"]),
        "return_pursuers": mean_ci(rows["return_pursuers"]),
        "return_evaders": mean_ci(rows["return_evaders"]),
        "collision_rate_pursuers": wilson_ci(int(rows["collided_pursuers"].sum()), n),
        "collision_rate_evaders": wilson_ci(int(rows["collided_evaders"].sum()), n),
        "collision_steps_pursuers": mean_ci(rows["collision_steps_pursuers"]),
        "collision_steps_evaders": mean_ci(rows["collision_steps_evaders"]),
    }


def eval_rng(seed: int) -> np.random.Generator:
    """The generator the scripted players of one evaluation share (``random`` draws from it,
    pursuers before evaders each step): a fresh one per evaluation reproduces it exactly."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])


def evaluate(
    pursuers: str | Path,
    evaders: str | Path,
    scenario: str | Path | ScenarioConfig | None = None,
    episodes: int = 1000,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    progress: bool = False,
) -> EvalResult:
    """Evaluate a pursuer player against an evader player (run folders or scripted names).

    The scenario defaults to the pursuers' (or evaders') training scenario, else ``paper``.
    """
    if not isinstance(episodes, int) or episodes < 1:
        raise UsageError(f"--episodes: {episodes!r} out of range; allowed [1, inf)")
    if scenario is None:
        src = next((Path(s) for s in (pursuers, evaders) if str(s) not in SCRIPTED), None)
        scenario = read_config(src).scenario if src is not None else "paper"
    cfg = load_scenario(scenario, **dict(overrides or {}))
    rng = eval_rng(seed)
    p = team_player(pursuers, "pursuer", cfg, rng)
    e = team_player(evaders, "evader", cfg, rng)
    rows = play(p, e, cfg, episodes, seed, progress=progress)
    summary = summarize(rows)
    summary.update({"pursuers": str(pursuers), "evaders": str(evaders), "seed": seed})
    return EvalResult(rows, summary)
