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

from pursuit.config import ScenarioConfig
from pursuit.config.schema import as_int
from pursuit.env.metrics import EPISODE_COLUMNS, episode_metrics
from pursuit.env.rng import env_keys
from pursuit.env.vector import VecEnv
from pursuit.errors import UsageError
from pursuit.policies.policy import player_name, player_scenario, team_player
from pursuit.seeding import check_seed, eval_rng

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
    shown = 0
    for first in range(0, episodes, chunk):
        n = min(chunk, episodes - first)
        env = VecEnv(scenario, num_envs=n, seed=seed)
        env.state = env.state._replace(rng=env_keys(seed, n, first=first))
        obs = env.reset()
        got: dict[int, dict[str, Any]] = {}
        shown_step = 0
        while len(got) < n:
            out = env.step(act(pursuers, evaders, obs))
            if out.done.any():
                m = episode_metrics(out, scenario.num_pursuers)
                for k, e in enumerate(m["env"]):
                    if int(e) not in got:  # only each env's first episode
                        got[int(e)] = {c: m[c][k] for c in EPISODE_COLUMNS}
            obs = out.obs
            # The bar counts whole finished episodes; the step of the batch's episodes shows
            # beside it (all of a batch often end together, at the last step), every 1 %.
            step = int(env.state.t.max()) if len(got) < n else scenario.max_steps
            if progress and (step - shown_step) * 100 >= scenario.max_steps:
                bar.set_postfix_str(f"step {step}/{scenario.max_steps}")
                shown_step = step
            bar.update(first + len(got) - shown)
            shown = first + len(got)
        parts.append({c: np.array([got[e][c] for e in range(n)]) for c in EPISODE_COLUMNS})
    bar.close()
    return {c: np.concatenate([p[c] for p in parts]) for c in EPISODE_COLUMNS}


def mean_ci(
    x: np.ndarray, z: float = 1.959963984540054, lo: float = -math.inf, hi: float = math.inf
) -> dict[str, float]:
    """Mean with a normal-approximation 95 % interval (NaNs dropped), clipped to the
    quantity's range [``lo``, ``hi``]: a count or a step is never below 0 (or 1) nor above
    what an episode allows. Clipping changes an interval only where the normal
    approximation leaves that range — few episodes, or a mean near a bound; for many
    episodes away from the bounds it is mean ± z·SE."""
    x = np.asarray(x, np.float64)
    x = x[~np.isnan(x)]
    n = len(x)
    if n == 0:
        return {"mean": math.nan, "lo": math.nan, "hi": math.nan, "n": 0}
    m = float(x.mean())
    h = z * float(x.std(ddof=1)) / math.sqrt(n) if n > 1 else math.nan
    if math.isnan(h):
        return {"mean": m, "lo": math.nan, "hi": math.nan, "n": n}
    return {"mean": m, "lo": float(max(lo, m - h)), "hi": float(min(hi, m + h)), "n": n}


def wilson_ci(k: int, n: int, z: float = 1.959963984540054) -> dict[str, float]:
    """A proportion k/n with its Wilson 95 % interval (always within [0, 1])."""
    if n == 0:
        return {"mean": math.nan, "lo": math.nan, "hi": math.nan, "n": 0}
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    # Exactly 0 (1) when no (every) episode counts: c - h is 0 then but for rounding.
    lo = 0.0 if k == 0 else max(0.0, c - h)
    hi = 1.0 if k == n else min(1.0, c + h)
    return {"mean": p, "lo": lo, "hi": hi, "n": n}


def summarize(
    rows: Mapping[str, np.ndarray], scenario: ScenarioConfig | None = None
) -> dict[str, Any]:
    """Success rate, first-capture step (over successful episodes), capture events,
    returns and collisions, each with a 95 % interval: Wilson's for the rates, the normal
    one clipped to what the quantity can be for the others (:func:`mean_ci`; the upper
    bounds, from the episode length, only with ``scenario``)."""
    n = len(rows["success"])
    steps, p, v = math.inf, math.inf, math.inf
    if scenario is not None:
        steps, p, v = scenario.max_steps, scenario.num_pursuers, scenario.num_evaders
    return {
        "episodes": n,
        "success_rate": wilson_ci(int(rows["success"].sum()), n),
        "first_capture_step": mean_ci(rows["first_capture_step"], lo=1, hi=steps),
        "capture_events": mean_ci(rows["capture_events"], lo=0, hi=steps * p),
        "return_pursuers": mean_ci(rows["return_pursuers"]),
        "return_evaders": mean_ci(rows["return_evaders"]),
        "collision_rate_pursuers": wilson_ci(int(rows["collided_pursuers"].sum()), n),
        "collision_rate_evaders": wilson_ci(int(rows["collided_evaders"].sum()), n),
        "collision_steps_pursuers": mean_ci(rows["collision_steps_pursuers"], lo=0, hi=steps * p),
        "collision_steps_evaders": mean_ci(rows["collision_steps_evaders"], lo=0, hi=steps * v),
    }


def evaluate(
    pursuers: Any,
    evaders: Any,
    scenario: str | Path | ScenarioConfig | None = None,
    episodes: int = 1000,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    progress: bool = False,
    checkpoint: str = "newest",
) -> EvalResult:
    """Evaluate a pursuer player against an evader player on ``episodes`` paired episodes.

    Each player is a run folder, a scripted name, a :class:`pursuit.Policy` or any object
    with ``act(obs_team (E, n, D)) -> (E, n, 2)`` (see :mod:`pursuit.policies.policy`).
    The scenario defaults to the first trained player's training scenario, else ``paper``;
    ``overrides`` are scenario keys, bare or under ``scenario`` (``{"scenario": "exp3"}``
    picks a preset). A run folder loads as :func:`pursuit.load_policy` with ``checkpoint``:
    "newest" refuses a damaged newest checkpoint, "auto" loads the newest intact one.
    Returns the per-episode rows and their summary with 95 % intervals (:func:`summarize`).
    """
    episodes = check_episodes(episodes)
    seed = check_seed(seed)  # the summary records it as played: an int
    cfg = game_scenario((pursuers, evaders), scenario, overrides)
    rng = eval_rng(seed)
    p = team_player(pursuers, "pursuer", cfg, rng, checkpoint)
    e = team_player(evaders, "evader", cfg, rng, checkpoint)
    rows = play(p, e, cfg, episodes, seed, progress=progress)
    summary = summarize(rows, cfg)
    summary.update(
        {"pursuers": player_name(pursuers), "evaders": player_name(evaders), "seed": seed}
    )
    return EvalResult(rows, summary)


#: The most episodes one evaluation plays (per level, per pair): 1,000 times the paper's
#: 1,000, a few minutes of play; a larger count is far more likely a typo than a plan.
MAX_EVAL_EPISODES = 1_000_000


def check_episodes(episodes: Any, most: float = MAX_EVAL_EPISODES, name: str = "episodes") -> int:
    """An episode count in [1, ``most``] as a plain int (a NumPy integer counts), or a
    UsageError naming ``name`` (the Python parameter; the CLI checks its flag,
    ``--episodes``, with the same bounds first)."""
    allowed = "[1, inf)" if most == math.inf else f"[1, {int(most)}]"
    n = as_int(episodes)
    if n is None:
        raise UsageError(f"{name}: expected an integer in {allowed}, got {episodes!r}")
    if not 1 <= n <= most:
        raise UsageError(f"{name}: {n} out of range; allowed {allowed}")
    return n


def game_scenario(
    players: tuple[Any, Any],
    scenario: str | Path | ScenarioConfig | None,
    overrides: Mapping[str, Any] | None,
) -> ScenarioConfig:
    """The scenario a game is played in: ``scenario`` (default: the players' training one,
    else paper) with scenario ``overrides`` of either spelling (a preset in them picks the
    base when ``scenario`` is None)."""
    return scenario_with(scenario, overrides, lambda: player_scenario(players))


def scenario_with(
    scenario: str | Path | ScenarioConfig | None,
    overrides: Mapping[str, Any] | None,
    default: Callable[[], str | Path | ScenarioConfig],
) -> ScenarioConfig:
    """``scenario`` (or the preset the overrides name, or ``default()``) with scenario
    ``overrides`` written either way (``num_obstacles=3``, ``scenario.num_obstacles=3``,
    ``scenario=exp3``); a preset in the overrides that contradicts ``scenario`` is refused."""
    from pursuit.config import load_scenario
    from pursuit.config.overrides import normalize_overrides

    fields = normalize_overrides(dict(overrides or {}), run=False)
    preset = fields.pop("preset", None)
    if preset is not None and scenario is not None and str(preset) != str(scenario):
        raise UsageError(
            f"--scenario {scenario} and --set scenario={preset} name two scenarios; give one"
        )
    base = scenario if scenario is not None else preset
    return load_scenario(base if base is not None else default(), **fields)
