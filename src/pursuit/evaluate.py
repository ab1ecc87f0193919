"""Using trained policies: ``load_policy`` and paired evaluation with confidence intervals.

Evaluation plays ``episodes`` episodes, one per env, each starting from the spawn of env
index k under the evaluation seed — so every pair of policies evaluated with the same
seed meets exactly the same starts (a paired comparison). Policies act deterministically
(no exploration noise, no state attack).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pursuit import checkpoint
from pursuit.algos.learner import TEAMS, Learner
from pursuit.config import ScenarioConfig, load_scenario
from pursuit.env.rng import env_keys
from pursuit.env.vector import VecEnv
from pursuit.errors import CheckpointError, UsageError
from pursuit.metrics import EPISODE_COLUMNS, episode_metrics
from pursuit.runconfig import SCRIPTED, RunConfig
from pursuit.runs import read_config
from pursuit.scripted import make_scripted

COMPAT_FIELDS = ("num_pursuers", "num_evaders", "sensor_rays", "pursuer_obs_dim", "evader_obs_dim")


class TeamActor:
    """One team's trained actors as a policy: ``act(obs_team (E, n, D)) -> (E, n, 2)``."""

    def __init__(self, learner: Learner, team: str, name: str) -> None:
        self.learner, self.team, self.name = learner, team, name
        self.actor = learner.teams[team].actor
        self.scale = learner.scale[team]

    @torch.no_grad()
    def act(self, obs_team: np.ndarray) -> np.ndarray:
        x = (
            torch.as_tensor(np.asarray(obs_team, np.float32), device=self.learner.device)
            * self.scale
        )
        return self.actor(x.transpose(0, 1)).transpose(0, 1).cpu().numpy()


class Policy:
    """Every agent's trained policy from one run folder.

    ``act`` takes a VecEnv observation dict ``{"pursuer": (E, P, D), "evader": …}`` and
    returns (E, N, 2), or a PettingZoo dict ``{"pursuer_0": (D,), …}`` and returns
    ``{"pursuer_0": (2,), …}``. Scripted teams of the run act as they did in training.
    """

    def __init__(self, run: RunConfig, learner: Learner, source: Path) -> None:
        self.run, self.learner, self.source = run, learner, source
        self.scenario = run.scenario

    def team(self, team: str) -> Any:
        if team in self.learner.teams:
            return TeamActor(self.learner, team, f"{self.run.player(team)}@{self.source.name}")
        return self.learner.scripted[team]

    def act(self, obs: Mapping[str, np.ndarray]) -> Any:
        if set(obs) <= set(TEAMS):
            return np.concatenate([self.team(t).act(obs[t]) for t in TEAMS], axis=1)
        names = self.scenario.agent_names
        missing = [a for a in obs if a not in names]
        if missing:
            raise UsageError(f"obs: unknown agents {missing}; expected {', '.join(names)}")
        out = {}
        for t in TEAMS:
            agents = [a for a in names if a.startswith(t) and a in obs]
            if agents:
                batch = np.stack([np.asarray(obs[a], np.float32) for a in agents])[None]
                acts = self.team(t).act(batch)[0]
                out.update({a: acts[k] for k, a in enumerate(agents)})
        return out


def load_policy(run_dir: str | Path, device: str = "cpu", auto: bool = True) -> Policy:
    """The policies of the newest valid checkpoint of a run folder."""
    run_dir = Path(run_dir)
    run = read_config(run_dir)
    run = RunConfig(
        scenario=run.scenario,
        pursuers=run.pursuers,
        evaders=run.evaders,
        learner=run.learner,
        train=_with_device(run, device),
    )
    path = checkpoint.latest(run_dir / "checkpoints", auto=auto)
    if path is None:
        raise CheckpointError(f"{run_dir}: no checkpoint yet (train first)")
    learner = Learner(run, seed=0)
    learner.load_state_dict(checkpoint.load(path, files=("state.pt",))["state.pt"]["learner"])
    return Policy(run, learner, run_dir)


def _with_device(run: RunConfig, device: str) -> Any:
    from dataclasses import replace

    return replace(run.train, device=device)


def compatibility(a: ScenarioConfig, b: ScenarioConfig) -> dict[str, tuple[Any, Any]]:
    """Fields that must agree for a policy trained in ``a`` to act in ``b``."""
    return {
        f: (getattr(a, f), getattr(b, f)) for f in COMPAT_FIELDS if getattr(a, f) != getattr(b, f)
    }


def team_player(
    spec: str | Path, team: str, scenario: ScenarioConfig, rng: np.random.Generator
) -> Any:
    """A scripted policy name, or a run folder whose ``team`` policy is taken."""
    if str(spec) in SCRIPTED:
        return make_scripted(str(spec), team, scenario, rng=rng)
    path = Path(spec)
    if not path.is_dir():
        import difflib

        near = difflib.get_close_matches(str(spec), SCRIPTED, n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise UsageError(
            f"--{team}s-from: {str(spec)!r} is unknown{hint} (a run folder, or one "
            f"of {', '.join(SCRIPTED)})"
        )
    policy = load_policy(path)
    diff = compatibility(policy.scenario, scenario)
    if diff:
        raise CheckpointError(
            f"{path}: trained for another scenario: "
            + ", ".join(f"{k}: {x} → {y}" for k, (x, y) in diff.items())
        )
    return policy.team(team)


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
) -> dict[str, np.ndarray]:
    """Per-episode metrics of ``episodes`` paired episodes (episode k = env index k)."""
    from tqdm.auto import tqdm

    from pursuit.scripted import joint_action

    parts: list[dict[str, np.ndarray]] = []
    bar = tqdm(total=episodes, unit="ep", disable=not progress, desc="evaluate")
    for first in range(0, episodes, chunk):
        n = min(chunk, episodes - first)
        env = VecEnv(scenario, num_envs=n, seed=seed)
        env.state = env.state._replace(rng=env_keys(seed, n, first=first))
        obs = env.reset()
        got: dict[int, dict[str, Any]] = {}
        while len(got) < n:
            out = env.step(joint_action(pursuers, evaders, obs))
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
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
    p = team_player(pursuers, "pursuer", cfg, rng)
    e = team_player(evaders, "evader", cfg, rng)
    rows = play(p, e, cfg, episodes, seed, progress=progress)
    summary = summarize(rows)
    summary.update({"pursuers": str(pursuers), "evaders": str(evaders), "seed": seed})
    return EvalResult(rows, summary)
