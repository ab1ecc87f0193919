"""Scripted team policies: baselines for the learners and oracles for the tests.

Every policy acts on one team's observations exactly as :class:`pursuit.VecEnv` returns
them (Eq 19/20 layout, the paper's units), so it works unchanged on noisy observations:

* ``greedy``: seek the nearest agent of the other team (pursuers chase the nearest evader);
* ``flee``: run from the other team, steering clear of walls and sensed obstacles;
* ``still``: zero force;
* ``random``: forces uniform in [-1, 1]², from a ``numpy.random.Generator`` passed in.

All are vectorised over the (E envs, n agents) axes with NumPy; none loops in Python.

>>> pol = make_scripted("greedy", "pursuer", config)
>>> force = pol.act(obs["pursuer"])  # (E, P, Dp) -> (E, P, 2) in [-1, 1]
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from typing import Literal, Protocol, get_args

import numpy as np

from pursuit.config import TEAMS, ScenarioConfig, Team
from pursuit.env.params import ray_angles
from pursuit.errors import ActionError, UsageError

__all__ = [
    "SCRIPTED",
    "TEAMS",
    "ObsLayout",
    "ScriptedName",
    "ScriptedPolicy",
    "Team",
    "TeamPolicy",
    "flee",
    "greedy",
    "joint_action",
    "make_scripted",
    "random",
    "still",
    "unknown_name",
]

ScriptedName = Literal["greedy", "flee", "still", "random"]
#: The scripted policies' names: the one source (run configs accept these as players).
SCRIPTED: tuple[str, ...] = get_args(ScriptedName)

#: flee: candidate headings, look-ahead time (s), wall margin (km), obstacle weight (km).
#: In a probe (paper scenario, greedy pursuers, 1,024 episodes) their capture rate against
#: ``flee`` was 0.80 with a 3 s look-ahead and a 2 km margin, 0.29 with 8 s and 0.5 km:
#: a long look-ahead picks the open side of the arena, a wide margin herds the evader
#: toward the centre, where the pursuers are.
FLEE_HEADINGS = 16
FLEE_LOOKAHEAD = 8.0
FLEE_WALL_MARGIN = 0.5
FLEE_OBSTACLE_WEIGHT = 3.0
_EPS = 1e-9


class TeamPolicy(Protocol):
    """Anything that maps one team's observations (E, n, D) to forces (E, n, 2) in [-1, 1]."""

    def act(self, obs_team: np.ndarray) -> np.ndarray: ...


# --------------------------------------------------------------------------- layout
@dataclass(frozen=True)
class ObsLayout:
    """Where each part of one team's observation vector lies (Eq 19 / Eq 20).

    ``[vx, vy, x, y]`` (km/s, km), then ``2 (n_team - 1)`` teammates' relative positions,
    ``2 n_opp`` opponents' relative positions (km), then ``n_rays`` sensor readings (km).
    """

    team: str
    n_team: int
    n_opp: int
    n_rays: int
    max_speed: float  # km/s
    max_accel: float  # km/s²
    dt: float  # s
    half: float  # km, the arena is [-half, half]²
    sense: float  # km, sensor range L
    rays: tuple[float, ...]  # rad, ray directions relative to the heading
    dim: int  # the observation's size (ScenarioConfig.obs_dim)

    @classmethod
    def of(cls, config: ScenarioConfig, team: str) -> ObsLayout:
        own = config.team_size(team)
        opp = config.num_agents - own
        t = getattr(config, team)
        rays = ray_angles(config.sensor_rays, config.sensor_fov_deg)
        return cls(
            team,
            own,
            opp,
            config.sensor_rays,
            t.max_speed,
            t.max_accel,
            config.dt,
            config.half,
            t.detect_range,
            tuple(float(a) for a in rays),
            config.obs_dim(team),
        )

    def velocity(self, obs: np.ndarray) -> np.ndarray:
        """(E, n, 2) km/s."""
        return obs[..., 0:2]

    def position(self, obs: np.ndarray) -> np.ndarray:
        """(E, n, 2) km."""
        return obs[..., 2:4]

    def opponents(self, obs: np.ndarray) -> np.ndarray:
        """(E, n, n_opp, 2) km: each opponent's position relative to the agent."""
        lo = 4 + 2 * (self.n_team - 1)
        return obs[..., lo : lo + 2 * self.n_opp].reshape(*obs.shape[:-1], self.n_opp, 2)

    def readings(self, obs: np.ndarray) -> np.ndarray:
        """(E, n, R) km: distance along each ray to an obstacle, L if none."""
        return obs[..., obs.shape[-1] - self.n_rays :]

    def check(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` as float64 (E, n_team, dim), or a ValueError saying what is wrong."""
        a = np.asarray(obs, dtype=np.float64)
        if a.ndim != 3 or a.shape[1:] != (self.n_team, self.dim):
            raise ValueError(
                f"{self.team} observations: shape {a.shape}, expected "
                f"(envs, {self.n_team}, {self.dim})"
            )
        return a


# --------------------------------------------------------------------------- helpers
def _unit(v: np.ndarray) -> np.ndarray:
    """v / |v| over the last axis; zero where |v| = 0."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > _EPS)


def seek(direction: np.ndarray, vel: np.ndarray, lay: ObsLayout) -> np.ndarray:
    """(E, n, 2) force in [-1, 1]² steering the velocity toward ``v_max · unit(direction)``.

    The force is the one that would reach the desired velocity in one step,
    ``(v_des − v) / (a_max Δt)``, its norm clipped to 1 (the env clips |a| to a_max anyway).
    From rest this is a full push straight along ``direction``; in motion it also cancels
    the sideways drift that a constant push toward a moving target leaves.
    """
    steer = (lay.max_speed * _unit(direction) - vel) / (lay.max_accel * lay.dt)
    n = np.linalg.norm(steer, axis=-1, keepdims=True)
    return np.clip(steer / np.maximum(n, 1.0), -1.0, 1.0)


# --------------------------------------------------------------------------- policies
def greedy(obs: np.ndarray, lay: ObsLayout) -> np.ndarray:
    """(E, n, 2): every agent seeks the nearest agent of the other team (pure pursuit)."""
    rel = lay.opponents(obs)  # (E, n, m, 2)
    k = np.argmin(np.linalg.norm(rel, axis=-1), axis=-1)  # (E, n)
    target = np.take_along_axis(rel, k[..., None, None], axis=-2)[..., 0, :]
    return seek(target, lay.velocity(obs), lay)


def flee(obs: np.ndarray, lay: ObsLayout) -> np.ndarray:
    """(E, n, 2): run to the reachable point farthest from the nearest opponent.

    Each agent scores ``FLEE_HEADINGS`` headings u by its look-ahead point
    ``q = clamp(p + v_max τ u)`` (τ = ``FLEE_LOOKAHEAD`` s, clamped to the arena as the
    walls would): score = distance from q to the nearest opponent (opponents held still),
    minus ``max(0, FLEE_WALL_MARGIN − distance from q to the nearest wall)``, minus
    ``FLEE_OBSTACLE_WEIGHT`` times how much u runs into sensed obstacles (:func:`_blocked`).
    Clamping makes a push into a wall worthless, so a cornered agent slides along the wall
    instead of getting pinned; the margin keeps it off walls before it gets there.
    """
    pos, vel = lay.position(obs), lay.velocity(obs)
    ang = np.linspace(0.0, 2.0 * math.pi, FLEE_HEADINGS, endpoint=False)
    u = np.stack([np.cos(ang), np.sin(ang)], axis=-1)  # (H, 2)
    q = np.clip(pos[..., None, :] + lay.max_speed * FLEE_LOOKAHEAD * u, -lay.half, lay.half)
    opp = pos[..., None, :] + lay.opponents(obs)  # (E, n, m, 2) absolute positions
    d_opp = np.linalg.norm(q[..., :, None, :] - opp[..., None, :, :], axis=-1).min(axis=-1)
    d_wall = lay.half - np.abs(q).max(axis=-1)  # (E, n, H)
    score = d_opp - np.maximum(0.0, FLEE_WALL_MARGIN - d_wall)
    score -= FLEE_OBSTACLE_WEIGHT * _blocked(obs, lay, ang)
    best = u[np.argmax(score, axis=-1)]  # (E, n, 2)
    return seek(best, vel, lay)


def _blocked(obs: np.ndarray, lay: ObsLayout, ang: np.ndarray) -> np.ndarray:
    """(E, n, H): how much each heading ``ang`` (H,) rad runs into sensed obstacles.

    ``Σ_rays (1 − d_r / L) · max(0, cos(heading − ray))⁴``; 0 while the agent stands still,
    because the rays point along a heading the observation does not reveal then.
    """
    vel = lay.velocity(obs)
    heading = np.arctan2(vel[..., 1], vel[..., 0])  # (E, n)
    moving = np.linalg.norm(vel, axis=-1) > 1e-6
    near = 1.0 - np.clip(lay.readings(obs) / lay.sense, 0.0, 1.0)  # (E, n, R), 1 = touching
    ray_dir = heading[..., None] + np.asarray(lay.rays)  # (E, n, R)
    cos = np.cos(ang[:, None] - ray_dir[..., None, :])  # (E, n, H, R)
    blocked = (near[..., None, :] * np.maximum(cos, 0.0) ** 4).sum(axis=-1)
    return np.where(moving[..., None], blocked, 0.0)


def still(obs: np.ndarray, lay: ObsLayout) -> np.ndarray:
    """(E, n, 2) zeros."""
    return np.zeros((*obs.shape[:2], 2))


def random(obs: np.ndarray, lay: ObsLayout, rng: np.random.Generator) -> np.ndarray:
    """(E, n, 2) independent draws from U[-1, 1]."""
    return rng.uniform(-1.0, 1.0, size=(*obs.shape[:2], 2))


# --------------------------------------------------------------------------- API
@dataclass
class ScriptedPolicy:
    """A scripted policy for one team; ``act(obs_team (E, n, D)) -> (E, n, 2)`` float32."""

    name: str
    layout: ObsLayout
    rng: np.random.Generator = field(default_factory=np.random.default_rng, repr=False)

    @property
    def team(self) -> str:
        return self.layout.team

    def act(self, obs_team: np.ndarray) -> np.ndarray:
        """Force commands (E, n_team, 2) float32 in [-1, 1] for observations (E, n_team, D)."""
        obs = self.layout.check(obs_team)
        if self.name == "random":
            out = random(obs, self.layout, self.rng)
        else:
            out = _POLICIES[self.name](obs, self.layout)
        return out.astype(np.float32)


_POLICIES = {"greedy": greedy, "flee": flee, "still": still}


def unknown_name(
    what: str,
    value: object,
    allowed: tuple[str, ...],
    also: str = "allowed:",
    nearest: tuple[str, ...] | None = None,
) -> str:
    """The one message for an unknown name: ``what: 'fle' is unknown; did you mean 'flee'?
    (allowed: …)``; ``nearest`` are the names to suggest from (default ``allowed``)."""
    near = difflib.get_close_matches(str(value), nearest or allowed, n=1)
    hint = f"; did you mean {near[0]!r}?" if near else ""
    return f"{what}: {str(value)!r} is unknown{hint} ({also} {', '.join(allowed)})"


def _choice(what: str, value: object, allowed: tuple[str, ...]) -> str:
    if value in allowed:
        return str(value)
    raise UsageError(unknown_name(what, value, allowed))


def make_scripted(
    name: str, team: str, config: ScenarioConfig, rng: np.random.Generator | None = None
) -> ScriptedPolicy:
    """The scripted policy ``name`` (one of :data:`SCRIPTED`) for ``team`` of ``config``.

    ``rng`` feeds ``random`` (others ignore it); pass a seeded Generator for reproducible
    runs — without one, ``random`` draws from fresh OS entropy. A bad name or team raises
    :class:`pursuit.errors.UsageError` listing the allowed values.
    """
    name = _choice("scripted policy", name, SCRIPTED)
    team = _choice("team", team, TEAMS)
    gen = rng if rng is not None else np.random.default_rng()
    return ScriptedPolicy(name, ObsLayout.of(config, team), gen)


def joint_action(
    pursuers: TeamPolicy, evaders: TeamPolicy, obs: dict[str, np.ndarray]
) -> np.ndarray:
    """(E, N, 2) float32: both teams' forces, pursuers first, for a VecEnv's ``obs`` dict.

    A player whose ``act`` returns another shape is named in an ActionError.
    """
    parts = []
    for team, player in (("pursuer", pursuers), ("evader", evaders)):
        o = obs[team]
        a = np.asarray(player.act(o), dtype=np.float32)
        if a.shape != (*o.shape[:2], 2):
            name = getattr(player, "name", type(player).__name__)
            raise ActionError(
                f"{team} player {name}: act() returned shape {a.shape} for observations "
                f"{o.shape}; expected {(*o.shape[:2], 2)} (envs, {team}s, force x/y in [-1, 1])"
            )
        parts.append(a)
    return np.concatenate(parts, axis=1)
