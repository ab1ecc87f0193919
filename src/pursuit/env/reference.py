"""A slow, obvious, per-agent version of one game's step (docs/spec.md §1–§3): the tests' oracle.

Written from docs/spec.md, not from the kernels: plain Python floats and :mod:`math`, one agent,
one ray, one obstacle at a time, so that each line reads like the sentence of the spec it
implements. It advances ONE game from a given state; spawning, auto-reset and the optional
observation / actuator noise are random and not part of it (the tests compare the step
from a given state, with the noise off).

Agents are indexed pursuers first, then evaders, as everywhere in the package. Headings
are returned as ``atan2`` gives them, in (-π, π]; the kernels store the same angle in
[0, 2π), so compare headings modulo 2π.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pursuit.config import ScenarioConfig, TeamConfig
from pursuit.env.state import EnvState

__all__ = [
    "RefEvents",
    "RefState",
    "RefStep",
    "events",
    "observe",
    "readings",
    "rewards",
    "state_from_batch",
    "step",
]

Vec = tuple[float, float]


@dataclass
class RefState:
    """One game. Units km, km/s, rad; obstacles are (x, y, r)."""

    pos: list[Vec]
    vel: list[Vec]
    heading: list[float]
    obstacles: list[tuple[float, float, float]]
    obstacle_vel: list[Vec]
    t: int = 0
    ep_return: list[float] = field(default_factory=list)
    ep_capture_events: int = 0
    ep_first_capture: int = 0  # 1-based step of the first capture, 0 = none yet
    ep_collision_steps: list[int] = field(default_factory=list)


@dataclass
class RefEvents:
    """What happened at one step, on the positions after the move."""

    nearest: list[float]  # per agent: distance to the nearest agent of the other team
    in_range: list[bool]  # per pursuer: within attack range of some evader (r_final)
    caught_by: list[int]  # per evader: number of pursuers within attack range (c_j)
    collided: list[bool]  # per agent: inside an obstacle
    unsafe: list[bool]  # per agent: a teammate closer than dis_safe


@dataclass
class RefStep:
    state: RefState
    obs: list[list[float]]  # per agent, Eq 19 (pursuers) / Eq 20 (evaders)
    reward: list[float]  # per agent, Eq 21–24
    events: RefEvents
    terminated: bool
    truncated: bool


# --------------------------------------------------------------------------- helpers
def is_pursuer(cfg: ScenarioConfig, i: int) -> bool:
    return i < cfg.num_pursuers


def team_of(cfg: ScenarioConfig, i: int) -> TeamConfig:
    return cfg.pursuer if is_pursuer(cfg, i) else cfg.evader


def distance(a: Vec, b: Vec) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2)


def limit_norm(x: float, y: float, limit: float) -> Vec:
    """(x, y) shortened to length ``limit`` if it is longer, direction kept."""
    length = math.sqrt(x * x + y * y)
    if length <= limit:
        return x, y
    return x * limit / length, y * limit / length


def inside_obstacle(p: Vec, obstacles: list[tuple[float, float, float]]) -> bool:
    """docs/spec.md §1: an agent inside an obstacle (closer to its centre than r) has collided."""
    return any(distance(p, (cx, cy)) < r for cx, cy, r in obstacles)


# --------------------------------------------------------------------------- §1 world
def move_agent(
    cfg: ScenarioConfig, i: int, p: Vec, v: Vec, heading: float, force: Vec
) -> tuple[Vec, Vec, float]:
    """docs/spec.md §1 dynamics of agent i for one step: returns the new (p, v, heading)."""
    team = team_of(cfg, i)
    mass = 1.0
    f_max = mass * team.max_accel
    # The action is a force in [-1, 1]² scaled by F_max; a = F / m, |a| clipped to a_max.
    ax, ay = force[0] * f_max / mass, force[1] * f_max / mass
    ax, ay = limit_norm(ax, ay, team.max_accel)
    # v <- v + a dt, |v| clipped to v_max; then p <- p + v dt with the new v (Eq 1 order).
    vx, vy = limit_norm(v[0] + ax * cfg.dt, v[1] + ay * cfg.dt, team.max_speed)
    x, y = p[0] + vx * cfg.dt, p[1] + vy * cfg.dt
    # A step that would cross a wall clamps the position onto the wall and zeroes the
    # velocity component into that wall (the tangential component is kept).
    h = cfg.half
    if x > h:
        x, vx = h, 0.0
    if x < -h:
        x, vx = -h, 0.0
    if y > h:
        y, vy = h, 0.0
    if y < -h:
        y, vy = -h, 0.0
    # Heading = atan2(v_y, v_x); while |v| = 0 the heading keeps its last value.
    new_heading = heading if vx == 0.0 and vy == 0.0 else math.atan2(vy, vx)
    return (x, y), (vx, vy), new_heading


def move_obstacle(c: Vec, v: Vec, dt: float, half: float) -> tuple[Vec, Vec]:
    """A moving obstacle: constant velocity; its centre is reflected at the walls."""
    centre, vel = [c[0], c[1]], [v[0], v[1]]
    for d in range(2):
        centre[d] += vel[d] * dt
        if centre[d] > half:  # mirror the overshoot back inside, reverse that component
            centre[d] = half - (centre[d] - half)
            vel[d] = -vel[d]
        elif centre[d] < -half:
            centre[d] = -half + (-half - centre[d])
            vel[d] = -vel[d]
    return (centre[0], centre[1]), (vel[0], vel[1])


def obstacles_move(cfg: ScenarioConfig) -> bool:
    """Random obstacles move when obstacle_speed > 0; fixed ones (a scenario's list) stay."""
    return cfg.obstacle_speed > 0.0 and cfg.obstacles is None


# --------------------------------------------------------------------------- §2 sensors
def ray_angles(cfg: ScenarioConfig) -> list[float]:
    """Relative ray angles, rad: evenly spread over the sector, centred on the heading."""
    n = cfg.sensor_rays
    if n == 1:
        return [0.0]
    fov = math.radians(cfg.sensor_fov_deg)
    return [-fov / 2.0 + k * fov / (n - 1) for k in range(n)]


def ray_to_circle(p: Vec, u: Vec, c: Vec, r: float) -> float | None:
    """Smallest t >= 0 with |p + t u - c| = r (u a unit vector), None if the ray misses.

    Expanding the square: t² + 2 t u·(p - c) + |p - c|² - r² = 0.
    """
    wx, wy = p[0] - c[0], p[1] - c[1]
    b = 2.0 * (u[0] * wx + u[1] * wy)
    cc = wx * wx + wy * wy - r * r
    disc = b * b - 4.0 * cc
    if disc < 0.0:
        return None
    roots = sorted([(-b - math.sqrt(disc)) / 2.0, (-b + math.sqrt(disc)) / 2.0])
    ahead = [t for t in roots if t >= 0.0]
    return ahead[0] if ahead else None


def ray_to_walls(p: Vec, u: Vec, half: float) -> float:
    """Distance along the ray until it leaves the arena [-half, half]² (p inside).

    On each axis the ray moves towards one wall; a ray parallel to a wall (its component
    towards it below 1e-12, i.e. cos(±π/2) rounding) runs along it and never reaches it.
    """
    crossings = []
    for d in range(2):
        if u[d] > 1e-12:
            crossings.append((half - p[d]) / u[d])
        elif u[d] < -1e-12:
            crossings.append((-half - p[d]) / u[d])
    return max(0.0, min(crossings))


def readings(cfg: ScenarioConfig, i: int, p: Vec, heading: float, obstacles: list) -> list[float]:
    """docs/spec.md §2: per ray, the distance to the first obstacle boundary it hits, L if none
    within L; every ray reads 0 while the agent is inside an obstacle."""
    sense = team_of(cfg, i).detect_range
    if inside_obstacle(p, obstacles):
        return [0.0] * cfg.sensor_rays
    out = []
    for rel in ray_angles(cfg):
        u = (math.cos(heading + rel), math.sin(heading + rel))
        hits = []
        for cx, cy, r in obstacles:
            t = ray_to_circle(p, u, (cx, cy), r)
            if t is not None:
                hits.append(t)
        if cfg.sensors_see_walls:
            hits.append(ray_to_walls(p, u, cfg.half))
        nearest = min(hits, default=math.inf)
        out.append(nearest if nearest < sense else sense)
    return out


def observation(
    cfg: ScenarioConfig, i: int, pos: list[Vec], vel: list[Vec], reads: list[float]
) -> list[float]:
    """Eq 19 / Eq 20: own [v_x, v_y, x, y]; teammates' relative positions in index order;
    every opponent's relative position; the readings."""
    n_p = cfg.num_pursuers
    mates = range(n_p) if is_pursuer(cfg, i) else range(n_p, cfg.num_agents)
    opponents = range(n_p, cfg.num_agents) if is_pursuer(cfg, i) else range(n_p)
    obs = [vel[i][0], vel[i][1], pos[i][0], pos[i][1]]
    for m in mates:
        if m != i:
            obs += [pos[m][0] - pos[i][0], pos[m][1] - pos[i][1]]
    for m in opponents:
        obs += [pos[m][0] - pos[i][0], pos[m][1] - pos[i][1]]
    return obs + list(reads)


def observe(cfg: ScenarioConfig, s: RefState) -> list[list[float]]:
    """Every agent's observation of the game ``s`` (pursuers first)."""
    return [
        observation(cfg, i, s.pos, s.vel, readings(cfg, i, s.pos[i], s.heading[i], s.obstacles))
        for i in range(cfg.num_agents)
    ]


# --------------------------------------------------------------------------- §3 rewards
def events(cfg: ScenarioConfig, pos: list[Vec], obstacles: list) -> RefEvents:
    """Captures (dist <= attack range), collisions, unsafe teammates, nearest opponents."""
    n_p, n = cfg.num_pursuers, cfg.num_agents
    pursuers, evaders = range(n_p), range(n_p, n)
    attack = cfg.pursuer.attack_range
    nearest = []
    for i in range(n):
        opponents = evaders if is_pursuer(cfg, i) else pursuers
        nearest.append(min(distance(pos[i], pos[m]) for m in opponents))
    in_range = [any(distance(pos[i], pos[j]) <= attack for j in evaders) for i in pursuers]
    caught_by = [sum(distance(pos[i], pos[j]) <= attack for i in pursuers) for j in evaders]
    collided = [inside_obstacle(pos[i], obstacles) for i in range(n)]
    unsafe = []
    for i in range(n):
        mates = pursuers if is_pursuer(cfg, i) else evaders
        unsafe.append(any(m != i and distance(pos[i], pos[m]) < cfg.dis_safe for m in mates))
    return RefEvents(nearest, in_range, caught_by, collided, unsafe)


def rewards(cfg: ScenarioConfig, ev: RefEvents) -> list[float]:
    """Eq 21–24 with docs/spec.md §3's team credit and the evader's inverted weights."""
    b1, b2, b3 = cfg.reward.beta1, cfg.reward.beta2, cfg.reward.beta3
    out = []
    for i in range(cfg.num_agents):
        r_safe = 0.0 if (ev.collided[i] or ev.unsafe[i]) else 1.0
        if is_pursuer(cfg, i):
            r_final = 1.0 if ev.in_range[i] else 0.0  # only the pursuers in range
            out.append(b1 * ev.nearest[i] + b2 * r_final + b3 * r_safe)
        else:
            c_j = ev.caught_by[i - cfg.num_pursuers]
            out.append(-b1 * ev.nearest[i] - b2 * c_j + b3 * r_safe)
    return out


# --------------------------------------------------------------------------- the step
def step(cfg: ScenarioConfig, s: RefState, actions: Sequence[Sequence[float]]) -> RefStep:
    """One step of one game from state ``s`` with force commands ``actions`` (N, 2)."""
    n = cfg.num_agents
    pos, vel, heading = [], [], []
    for i in range(n):
        force = (float(actions[i][0]), float(actions[i][1]))
        p, v, h = move_agent(cfg, i, s.pos[i], s.vel[i], s.heading[i], force)
        pos.append(p)
        vel.append(v)
        heading.append(h)
    obstacles, obstacle_vel = list(s.obstacles), list(s.obstacle_vel)
    if obstacles_move(cfg):
        obstacles, obstacle_vel = [], []
        for (cx, cy, r), v in zip(s.obstacles, s.obstacle_vel, strict=True):
            c, v2 = move_obstacle((cx, cy), v, cfg.dt, cfg.half)
            obstacles.append((c[0], c[1], r))
            obstacle_vel.append(v2)

    ev = events(cfg, pos, obstacles)
    rew = rewards(cfg, ev)
    t = s.t + 1
    captures = sum(ev.in_range)
    first = s.ep_first_capture if s.ep_first_capture > 0 or captures == 0 else t
    new = RefState(
        pos=pos,
        vel=vel,
        heading=heading,
        obstacles=obstacles,
        obstacle_vel=obstacle_vel,
        t=t,
        ep_return=[a + r for a, r in zip(s.ep_return, rew, strict=True)],
        ep_capture_events=s.ep_capture_events + captures,
        ep_first_capture=first,
        ep_collision_steps=[
            c + int(k) for c, k in zip(s.ep_collision_steps, ev.collided, strict=True)
        ],
    )
    terminated = (cfg.terminate_on_capture and captures > 0) or (
        cfg.terminate_on_collision and any(ev.collided)
    )
    # A termination at step T is reported as a termination (it stops bootstrapping).
    truncated = not terminated and t >= cfg.max_steps
    return RefStep(new, observe(cfg, new), rew, ev, terminated, truncated)


# --------------------------------------------------------------------------- bridge
def state_from_batch(s: EnvState, e: int) -> RefState:
    """Env ``e`` of a batched :class:`EnvState` as a :class:`RefState` of Python floats."""

    def pairs(a: np.ndarray) -> list[Vec]:
        return [(float(x), float(y)) for x, y in a]

    return RefState(
        pos=pairs(s.pos[e]),
        vel=pairs(s.vel[e]),
        heading=[float(h) for h in s.heading[e]],
        obstacles=[(float(x), float(y), float(r)) for x, y, r in s.obst[e]],
        obstacle_vel=pairs(s.obst_vel[e]),
        t=int(s.t[e]),
        ep_return=[float(r) for r in s.ep_return[e]],
        ep_capture_events=int(s.ep_capture_events[e]),
        ep_first_capture=int(s.ep_first_capture[e]),
        ep_collision_steps=[int(c) for c in s.ep_collision_steps[e]],
    )
