"""Recorded episodes: :class:`Trajectory` (what happened, step by step) and :func:`rollout`.

>>> traj = rollout("exp3", make_scripted("greedy", "pursuer", cfg),
...                make_scripted("flee", "evader", cfg), seed=0)
>>> traj.save("episode.npz")
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pursuit.config import ScenarioConfig, load_scenario, to_dict
from pursuit.config.schema import names_a_file
from pursuit.env import sensors
from pursuit.env.metrics import episode_metrics, episode_record, partial_metrics
from pursuit.env.params import make_params
from pursuit.env.rng import env_keys
from pursuit.env.terminal import terminal_state
from pursuit.env.vector import VecEnv
from pursuit.errors import UsageError
from pursuit.policies.scripted import TeamPolicy, joint_action

__all__ = ["Trajectory", "rollout", "sensor_readings", "team_players"]


@dataclass(eq=False)
class Trajectory:
    """One recorded episode (env 0) of T steps, N agents (P pursuers first), K obstacles.

    Index ``t`` of the per-state arrays is the state after step ``t`` (0 = the start).
    """

    positions: np.ndarray  # (T+1, N, 2) km
    velocities: np.ndarray  # (T+1, N, 2) km/s
    headings: np.ndarray  # (T+1, N) rad
    obstacles: np.ndarray  # (T+1, K, 3) x, y, r km
    in_range: np.ndarray  # (T, P) bool: pursuer within attack range of an evader at step t+1
    collided: np.ndarray  # (T, N) bool: inside an obstacle
    rewards: np.ndarray  # (T, N) float32
    metrics: dict[str, float | int | None]  # docs/spec.md §5: pursuit.env.metrics.EPISODE_COLUMNS
    agent_names: tuple[str, ...]
    num_pursuers: int
    config: dict[str, Any] = field(default_factory=dict)  # the scenario, as plain data
    info: dict[str, Any] = field(default_factory=dict)  # scenario label, seed, policy names
    # (T+1, N, R) km: each agent's R range readings at each state, as observed (the last R
    # components of its observation, so with obs_noise_std > 0 they carry the noise)
    readings: np.ndarray | None = None

    @property
    def num_steps(self) -> int:
        return int(self.rewards.shape[0])

    @property
    def first_in_range(self) -> np.ndarray:
        """(P,) int: 1-based step at which each pursuer first got within attack range, 0 = never."""
        hit = self.in_range.any(axis=0)
        return np.where(hit, np.argmax(self.in_range, axis=0) + 1, 0)

    def scenario(self) -> ScenarioConfig:
        """The recorded scenario as a validated config."""
        return load_scenario(self.config)

    _ARRAYS = (
        "positions",
        "velocities",
        "headings",
        "obstacles",
        "in_range",
        "collided",
        "rewards",
        "readings",
    )

    def save(self, path: str | Path) -> Path:
        """Write a compressed ``.npz`` (arrays, plus the rest as JSON); returns its path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "metrics": self.metrics,
            "agent_names": list(self.agent_names),
            "num_pursuers": self.num_pursuers,
            "config": self.config,
            "info": self.info,
        }
        arrays = {k: getattr(self, k) for k in self._ARRAYS if getattr(self, k) is not None}
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a file written by :meth:`save`. A file from before readings were recorded
        gets them recomputed from its states (noise-free: see :func:`sensor_readings`), and
        ``info["readings"]`` says so. Any other file is a UsageError naming it."""
        path = Path(path)
        not_one = f"{path}: not a trajectory .npz written by pursuit rollout or Trajectory.save"
        # Opened here, not by np.load, which leaves its file open when a "PK" file is no zip.
        with open(path, "rb") as f:
            try:
                z = np.load(f, allow_pickle=False)
            except (ValueError, EOFError, OSError, zipfile.BadZipFile):
                # NumPy takes any file that is neither .npy nor .npz for a pickle and offers
                # allow_pickle=True: wrong advice here, and unsafe.
                raise UsageError(not_one) from None
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise UsageError(f"{not_one} (a single .npy array)")
            try:
                with z:
                    meta = json.loads(str(z["meta"]))
                    arrays = {k: z[k] for k in cls._ARRAYS if k in z.files}
            except (KeyError, ValueError, zipfile.BadZipFile) as exc:
                raise UsageError(f"{not_one} ({type(exc).__name__}: {exc})") from None
        try:
            traj = cls(
                **arrays,
                metrics=meta["metrics"],
                agent_names=tuple(meta["agent_names"]),
                num_pursuers=meta["num_pursuers"],
                config=meta["config"],
                info=meta["info"],
            )
        except (KeyError, TypeError) as exc:
            raise UsageError(f"{not_one} ({type(exc).__name__}: {exc})") from None
        if traj.readings is None and traj.config:
            traj.readings = sensor_readings(
                traj.scenario(), traj.positions, traj.headings, traj.obstacles
            )
            traj.info["readings"] = "recomputed from the recorded states (file had none)"
        return traj


def sensor_readings(
    config: ScenarioConfig, positions: np.ndarray, headings: np.ndarray, obstacles: np.ndarray
) -> np.ndarray:
    """(T+1, N, R) float32 km: the env's sensor kernel on recorded states, without the
    observation noise. positions (T+1, N, 2) km, headings (T+1, N) rad, obstacles (T+1, K, 3)."""
    p = make_params(config)
    reads = sensors.readings(
        np.ascontiguousarray(positions, np.float64),
        np.ascontiguousarray(headings, np.float64),
        np.ascontiguousarray(obstacles, np.float64),
        p.ray_angles,
        p.sense,
        p.see_walls,
        p.half,
    )
    return reads.astype(np.float32)


# --------------------------------------------------------------------------- rollout
def _label(scenario: Any) -> str:
    """A short name for titles: the preset's name, the TOML file's stem, else "custom"."""
    if names_a_file(scenario):
        return Path(scenario).stem
    return scenario if isinstance(scenario, str) else "custom"


def rollout(
    env_or_scenario: VecEnv | str | Path | ScenarioConfig,
    pursuer_policy: TeamPolicy | Any,
    evader_policy: TeamPolicy | Any,
    seed: int,
    max_steps: int | None = None,
    episode: int = 0,
    checkpoint: str = "newest",
) -> Trajectory:
    """Play one episode from ``reset(seed)`` and record env 0 of the VecEnv.

    Each player is what :func:`pursuit.evaluate` takes (see :mod:`pursuit.policies.policy`):
    a run folder, a scripted name (seeded from ``seed``, as ``pursuit render`` seeds it), a
    whole :class:`pursuit.Policy` (its team for that side) or anything with
    ``act(obs_team (E, n, D)) -> (E, n, 2)``; a run folder loads as
    :func:`pursuit.load_policy` with ``checkpoint``. The recording stops at the episode's
    end, or after ``max_steps`` steps (the metrics are then those of the unfinished
    episode). Given a scenario, a VecEnv with one env is made for it, and ``episode`` k
    starts where episode k of :func:`pursuit.evaluate` with the same seed does (env k's
    stream); with a VecEnv given, ``episode`` must be 0.
    """
    env = (
        env_or_scenario
        if isinstance(env_or_scenario, VecEnv)
        else VecEnv(load_scenario(env_or_scenario), num_envs=1, seed=seed)
    )
    pursuer_policy, evader_policy = team_players(
        pursuer_policy, evader_policy, env.config, seed, checkpoint
    )
    limit = env.config.max_steps if max_steps is None else int(max_steps)
    if limit < 1:
        raise UsageError(f"max_steps: {max_steps!r} out of range; allowed [1, inf) or None")
    if episode and isinstance(env_or_scenario, VecEnv):
        raise UsageError("rollout: episode > 0 needs a scenario, not a VecEnv")
    if episode:
        env.state = env.state._replace(rng=env_keys(int(seed), 1, first=int(episode)))
        obs = env.reset()
    else:
        obs = env.reset(seed=seed)
    states = [env.state]
    reads = [_own_readings(obs, env.config.sensor_rays)]
    in_range, collided, rewards = [], [], []
    metrics: dict[str, np.ndarray] | None = None
    for _ in range(limit):
        a = joint_action(pursuer_policy, evader_policy, obs)
        prev = env.state
        out = env.step(a)
        done = bool(out.done[0])
        states.append(terminal_state(env, prev, a) if done else env.state)
        reads.append(_own_readings(out.next_obs, env.config.sensor_rays))  # before any reset
        in_range.append(out.in_range[0])
        collided.append(out.collided[0])
        rewards.append(out.reward[0])
        if done:
            metrics = episode_metrics(out, env.config.num_pursuers)
            break
        obs = out.obs
    if metrics is None:
        metrics = partial_metrics(env.state, out, env.config.num_pursuers)
    return Trajectory(
        positions=np.stack([s.pos[0] for s in states]),
        velocities=np.stack([s.vel[0] for s in states]),
        headings=np.stack([s.heading[0] for s in states]),
        obstacles=np.stack([s.obst[0] for s in states]),
        in_range=np.stack(in_range),
        collided=np.stack(collided),
        rewards=np.stack(rewards),
        readings=np.stack(reads),
        metrics=episode_record(metrics, 0),
        agent_names=env.agent_names,
        num_pursuers=env.config.num_pursuers,
        config=to_dict(env.config),
        info={
            "scenario": _label(env_or_scenario),
            "seed": int(seed),
            "pursuers": _policy_name(pursuer_policy),
            "evaders": _policy_name(evader_policy),
        },
    )


def team_players(
    pursuers: Any, evaders: Any, config: ScenarioConfig, seed: int, checkpoint: str = "newest"
) -> tuple[Any, Any]:
    """The two team players of a recorded game, as :func:`pursuit.evaluate` resolves them
    (:func:`pursuit.policies.policy.team_player`); scripted ones draw from two generators
    spawned from ``seed``, pursuers first. A team player given passes through unchanged."""
    from pursuit.policies.policy import team_player
    from pursuit.seeding import check_seed

    spawned = np.random.SeedSequence(check_seed(seed)).spawn(2)
    rng_p, rng_e = (np.random.default_rng(s) for s in spawned)
    return (
        team_player(pursuers, "pursuer", config, rng_p, checkpoint),
        team_player(evaders, "evader", config, rng_e, checkpoint),
    )


def _own_readings(obs: dict[str, np.ndarray], rays: int) -> np.ndarray:
    """(N, R) float32: env 0's readings, pursuers first — the last R observation components."""
    return np.concatenate([obs["pursuer"][0, :, -rays:], obs["evader"][0, :, -rays:]])


def _policy_name(policy: Any) -> str:
    return str(getattr(policy, "name", type(policy).__name__))
