"""Trained policies from run folders (``load_policy``) and the players a game accepts.

A *team player* is anything with ``act(obs_team (E, n, D)) -> (E, n, 2)``: a scripted
policy, one team of a trained :class:`Policy`, or a user's own object.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pursuit.algos.learner import TEAMS, Learner
from pursuit.config import ScenarioConfig
from pursuit.config.run import SCRIPTED, RunConfig
from pursuit.errors import CheckpointError, UsageError
from pursuit.policies.scripted import make_scripted
from pursuit.training import checkpoint
from pursuit.training.runs import read_config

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
