"""Trained policies from run folders (``load_policy``) and the players a game accepts.

**The player protocol.** A *team player* is any object with

    act(obs_team: np.ndarray (E, n, D) float32) -> np.ndarray (E, n, 2) in [-1, 1]

mapping one team's observations (E envs, the team's n agents, the layout of
``help(pursuit.VecEnv)``) to force commands: a scripted policy, one team of a trained
:class:`Policy` (``policy.team("pursuer")``), or a user's own object. Wherever a game takes
players — :func:`pursuit.evaluate`, :func:`pursuit.policies.render.render_players`,
:func:`pursuit.policies.rollout.rollout` — each side may be a run folder, a scripted name
(``greedy``, ``flee``, ``still``, ``random``), a whole :class:`Policy` (its team for that side
is taken) or such an object::

    class Straight:
        def act(self, obs_team):
            return np.tile([1.0, 0.0], (*obs_team.shape[:2], 1))

    pursuit.evaluate(Straight(), "flee", scenario="paper", episodes=100)
"""

from __future__ import annotations

import difflib
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pursuit.algos.learner import TEAMS, Learner
from pursuit.config import ScenarioConfig
from pursuit.config.run import ALGOS, SCRIPTED, RunConfig
from pursuit.errors import CheckpointError, UsageError
from pursuit.policies.scripted import make_scripted, unknown_name
from pursuit.training import checkpoint as ckpt
from pursuit.training.runs import RunPaths, read_config

COMPAT_FIELDS = ("num_pursuers", "num_evaders", "sensor_rays", "pursuer_obs_dim", "evader_obs_dim")


class TeamActor:
    """One team's trained actors as a policy: ``act(obs_team (E, n, D)) -> (E, n, 2)``."""

    def __init__(self, learner: Learner, team: str, name: str) -> None:
        self.learner, self.team, self.name = learner, team, name
        self.actor = learner.teams[team].actor
        self.scale = learner.scale[team]
        self.shape = (learner.n[team], len(self.scale))

    @torch.no_grad()
    def act(self, obs_team: np.ndarray) -> np.ndarray:
        obs = check_team_obs(obs_team, self.team, self.shape)
        x = torch.as_tensor(obs, device=self.learner.device) * self.scale
        return self.actor(x.transpose(0, 1)).transpose(0, 1).cpu().numpy()


def check_team_obs(obs: Any, team: str, shape: tuple[int, int], what: str = "") -> np.ndarray:
    """``obs`` as a float32 (E, n, D) array, or a UsageError naming the team and the shape."""
    try:
        a = np.asarray(obs, np.float32)
    except (TypeError, ValueError):
        a = np.empty(0, np.float32)
    if a.ndim != 3 or a.shape[1:] != shape:
        raise UsageError(
            f"{what or team} observations: shape {a.shape}, expected (envs, {shape[0]}, "
            f"{shape[1]}) — (E, {team}s, observation width)"
        )
    return a


class Policy:
    """Every agent's trained policy from one run folder.

    ``act`` takes a VecEnv observation mapping ``{"pursuer": (E, P, D), "evader": (E, V, D)}``
    and returns (E, N, 2), or a PettingZoo dict of every agent ``{"pursuer_0": (D,), …}`` and
    returns ``{"pursuer_0": (2,), …}``. Scripted teams of the run act as they did in
    training. For one team only, use ``policy.team("pursuer").act(obs["pursuer"])``.
    A missing team or agent, or an observation of the wrong shape, raises UsageError.
    """

    def __init__(self, run: RunConfig, learner: Learner, source: Path) -> None:
        self.run, self.learner, self.source = run, learner, source
        self.scenario = run.scenario
        self.name = f"{run.pursuers}+{run.evaders}@{source.name}"

    def team(self, team: str) -> Any:
        """The team player (``act(obs_team) -> (E, n, 2)``) of ``team``."""
        if team not in TEAMS:
            raise UsageError(unknown_name("team", team, TEAMS))
        if team in self.learner.teams:
            return TeamActor(self.learner, team, f"{self.run.player(team)}@{self.source.name}")
        return self.learner.scripted[team]

    def _shape(self, team: str) -> tuple[int, int]:
        cfg = self.scenario
        n = cfg.num_pursuers if team == "pursuer" else cfg.num_evaders
        return n, cfg.pursuer_obs_dim if team == "pursuer" else cfg.evader_obs_dim

    def act(self, obs: Mapping[str, Any]) -> Any:
        if not isinstance(obs, Mapping) or not obs:
            raise UsageError(
                f"obs: expected a VecEnv observation mapping {{team: (E, n, D)}} or a "
                f"PettingZoo dict {{agent: (D,)}}, got {type(obs).__name__}"
            )
        keys = list(obs.keys())
        if any(k in TEAMS for k in keys):
            return self._act_teams(obs, keys)
        return self._act_agents(obs, keys)

    def _act_teams(self, obs: Mapping[str, Any], keys: list[str]) -> np.ndarray:
        missing = [t for t in TEAMS if t not in keys]
        extra = [k for k in keys if k not in TEAMS]
        if missing or extra:
            what = f"missing team {missing[0]!r}" if missing else f"unknown keys {extra}"
            (p, dp), (v, dv) = self._shape("pursuer"), self._shape("evader")
            raise UsageError(
                f"obs: {what}; a Policy acts for both teams: pass {{'pursuer': (E, {p}, {dp}), "
                f"'evader': (E, {v}, {dv})}}, or use policy.team('pursuer').act(obs['pursuer']) "
                "for one team"
            )
        parts = [check_team_obs(obs[t], t, self._shape(t), f"obs[{t!r}]") for t in TEAMS]
        if parts[0].shape[0] != parts[1].shape[0]:
            raise UsageError(
                f"obs: {parts[0].shape[0]} envs of pursuers but {parts[1].shape[0]} of evaders"
            )
        return np.concatenate([self.team(t).act(o) for t, o in zip(TEAMS, parts)], axis=1)

    def _act_agents(self, obs: Mapping[str, Any], keys: list[str]) -> dict[str, np.ndarray]:
        names = self.scenario.agent_names
        unknown = [a for a in keys if a not in names]
        if unknown:
            near = difflib.get_close_matches(str(unknown[0]), names, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise UsageError(
                f"obs: unknown agent {unknown[0]!r}{hint} (agents: {', '.join(names)})"
            )
        missing = [a for a in names if a not in keys]
        if missing:
            raise UsageError(
                f"obs: no observation for {', '.join(missing)}; a Policy acts on every agent "
                "at once: pass the whole dict that PettingZoo's reset() or step() returned"
            )
        out: dict[str, np.ndarray] = {}
        for t in TEAMS:
            agents = [a for a in names if a.startswith(t)]
            width = self._shape(t)[1]
            rows = []
            for a in agents:
                row = np.asarray(obs[a], np.float32)
                if row.shape != (width,):
                    raise UsageError(f"obs[{a!r}]: shape {row.shape}, expected ({width},)")
                rows.append(row)
            acts = self.team(t).act(np.stack(rows)[None])[0]
            out.update({a: acts[k] for k, a in enumerate(agents)})
        return out

    def __repr__(self) -> str:
        return f"Policy({self.source}: pursuers {self.run.pursuers}, evaders {self.run.evaders})"


#: What ``checkpoint=`` (``--checkpoint``) accepts: ``newest`` loads a run's newest checkpoint
#: and refuses (CheckpointError, exit 3) when it does not verify; ``auto`` loads the newest
#: one that verifies instead, with a warning naming both (as ``train --resume auto``).
CHECKPOINT_CHOICES = ("newest", "auto")


def load_policy(run_dir: str | Path, device: str = "cpu", checkpoint: str = "newest") -> Policy:
    """The policies of a run folder's newest checkpoint.

    A newest checkpoint that does not verify (corrupt, truncated, of another format) is
    refused with a CheckpointError naming the file — never an older policy in silence. With
    ``checkpoint="auto"`` the newest checkpoint that verifies is loaded instead, with a
    warning naming the damaged one and the one loaded. ``run_dir`` is a path (str or
    ``os.PathLike``) and ``device`` one this machine has, else a UsageError naming it.
    """
    from pursuit.training.train import check_device, check_run_dir

    check_run_dir(run_dir)
    check_device(device, "device")
    if checkpoint not in CHECKPOINT_CHOICES:
        raise UsageError(unknown_name("checkpoint", checkpoint, CHECKPOINT_CHOICES))
    run_dir = Path(run_dir)
    run = read_config(run_dir)
    run = RunConfig(
        scenario=run.scenario,
        pursuers=run.pursuers,
        evaders=run.evaders,
        learner=run.learner,
        train=_with_device(run, device),
    )
    path = _checkpoint_to_load(RunPaths(run_dir).checkpoints, run_dir, checkpoint == "auto")
    learner = Learner(run, seed=0)
    learner.load_state_dict(ckpt.load(path, files=("state.pt",))["state.pt"]["learner"])
    return Policy(run, learner, run_dir)


def _checkpoint_to_load(root: Path, run_dir: Path, auto: bool) -> Path:
    """The newest checkpoint under ``root``; if it does not verify, a CheckpointError saying
    how to opt in to an older one, or with ``auto`` the newest one that verifies."""
    found = ckpt.list_checkpoints(root)
    if not found:
        raise CheckpointError(f"{run_dir}: no checkpoint yet (train first)")
    try:
        ckpt.verify(found[-1])
        return found[-1]
    except CheckpointError as exc:
        damaged = exc
    intact = next((c for c in reversed(found[:-1]) if _ok(c)), None)
    if intact is None:
        raise CheckpointError(
            f"{damaged}; no older checkpoint of {run_dir} verifies either (train it again)"
        ) from None
    if not auto:
        raise CheckpointError(
            f"{damaged}. Not loading an older policy in silence: pass --checkpoint auto "
            "(evaluate, rollout, render, replay, robustness, crossplay; Python: "
            f"checkpoint='auto') to load the newest intact checkpoint, {intact.name}, or "
            f"delete {run_dir} and train it again (a reproduction retrains what it lacks)"
        ) from None
    warnings.warn(f"{damaged}; loading the older {intact} instead", stacklevel=3)
    return intact


def _ok(path: Path) -> bool:
    try:
        ckpt.verify(path)
        return True
    except CheckpointError:
        return False


def _with_device(run: RunConfig, device: str) -> Any:
    from dataclasses import replace

    return replace(run.train, device=device)


def compatibility(a: ScenarioConfig, b: ScenarioConfig) -> dict[str, tuple[Any, Any]]:
    """Fields that must agree for a policy trained in ``a`` to act in ``b``."""
    return {
        f: (getattr(a, f), getattr(b, f)) for f in COMPAT_FIELDS if getattr(a, f) != getattr(b, f)
    }


# --------------------------------------------------------------------------- players
def player_source(spec: Any, team: str) -> Any:
    """What a player spec names: a scripted name (str), a run folder (Path), a Policy, or
    an object with ``act``; anything else is a UsageError with the one message for names.

    An algorithm name (``maddpg``) where a run folder is expected says how to train one.
    """
    flag = f"--{team}s-from"
    if isinstance(spec, Policy) or (not isinstance(spec, str | Path) and hasattr(spec, "act")):
        return spec
    if not isinstance(spec, str | Path):
        raise UsageError(
            f"{flag}: {type(spec).__name__} is not a player: give a run folder, one of "
            f"{', '.join(SCRIPTED)}, a Policy, or an object with act(obs_team (E, n, D)) -> "
            "(E, n, 2)"
        )
    if str(spec) in SCRIPTED:
        return str(spec)
    path = Path(spec)
    if path.is_dir():
        return path
    if str(spec) in ALGOS:
        raise UsageError(
            f"{flag}: {str(spec)!r} is an algorithm, not a run folder; train one first "
            f"(pursuit train --{team}s {spec} --run-dir runs/{spec}) and pass "
            f"{flag} runs/{spec}"
        )
    raise UsageError(not_a_player(flag, spec))


def not_a_player(flag: str, spec: str | Path) -> str:
    """The one message for a player that is neither a folder nor a scripted name: a path
    (it has a separator) is no such folder, with a near sibling folder if there is one; a
    bare word may be a misspelt scripted name, and the message lists them."""
    text, path = str(spec), Path(spec)
    if path.exists():
        return f"{flag}: {text!r} is a file, not a run folder (the --run-dir of pursuit train)"
    if "/" in text or os.sep in text:
        parent = path.parent
        near: list[str] = []
        if parent.is_dir():
            names = [d.name for d in parent.iterdir() if d.is_dir()]
            near = difflib.get_close_matches(path.name, names, n=1)
        hint = f"; did you mean {str(parent / near[0])!r}?" if near else ""
        return (
            f"{flag}: {text!r}: no such folder{hint} (a run folder: the --run-dir of pursuit train)"
        )
    return unknown_name(
        flag, text, SCRIPTED, also="no such folder, and not one of", nearest=SCRIPTED
    )


def player_scenario(players: tuple[Any, ...]) -> ScenarioConfig | str:
    """The scenario a game of ``players`` defaults to: the first trained one's, else paper."""
    for team, spec in zip(TEAMS, players):
        src = player_source(spec, team)
        if isinstance(src, Policy):
            return src.scenario
        if isinstance(src, Path):
            return read_config(src).scenario
    return "paper"


def team_player(
    spec: Any,
    team: str,
    scenario: ScenarioConfig,
    rng: np.random.Generator,
    checkpoint: str = "newest",
) -> Any:
    """The team player of ``team`` for a spec (see :func:`player_source`); a run folder's
    policy loads as :func:`load_policy` with ``checkpoint``."""
    src = player_source(spec, team)
    if isinstance(src, str):
        return make_scripted(src, team, scenario, rng=rng)
    policy = load_policy(src, checkpoint=checkpoint) if isinstance(src, Path) else src
    if not isinstance(policy, Policy):
        return policy  # the user's own object
    diff = compatibility(policy.scenario, scenario)
    if diff:
        raise CheckpointError(
            f"{policy.source}: trained for another scenario: "
            + ", ".join(f"{k}: {x} → {y}" for k, (x, y) in diff.items())
        )
    return policy.team(team)


def player_name(spec: Any) -> str:
    """A short name of a player spec for summaries and titles."""
    if isinstance(spec, str | Path):
        return str(spec)
    return str(getattr(spec, "name", type(spec).__name__))
