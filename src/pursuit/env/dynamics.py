"""Point-mass force control (Eq 1, 17, 18) with clipping and walls, per agent and batched."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def clip_norm(x: float, y: float, limit: float) -> tuple[float, float]:
    """Scale (x, y) down to norm ``limit`` if it is longer; direction kept."""
    n = math.sqrt(x * x + y * y)
    if n > limit:
        s = limit / n
        return x * s, y * s
    return x, y


@njit(cache=True, inline="always")
def wall(p: float, v: float, half: float) -> tuple[float, float]:
    """Clamp a coordinate onto the wall and zero the velocity component into it."""
    if p > half:
        return half, min(v, 0.0)
    if p < -half:
        return -half, max(v, 0.0)
    return p, v


@njit(cache=True)
def integrate_agent(
    px: float,
    py: float,
    vx: float,
    vy: float,
    heading: float,
    fx: float,
    fy: float,
    amax: float,
    vmax: float,
    dt: float,
    half: float,
) -> tuple[float, float, float, float, float]:
    """One semi-implicit Euler step (Eq 1 order: v first, then p with the new v).

    The force command (fx, fy) ∈ [-1, 1]² is scaled by F_max = m_u a_max, so a = F / m_u
    = (fx, fy) a_max, its norm clipped to a_max; |v| is clipped to v_max. The heading is
    atan2(v_y, v_x), kept while |v| = 0. Returns (px, py, vx, vy, heading).
    """
    ax, ay = clip_norm(fx * amax, fy * amax, amax)
    vx, vy = clip_norm(vx + ax * dt, vy + ay * dt, vmax)
    px, vx = wall(px + vx * dt, vx, half)
    py, vy = wall(py + vy * dt, vy, half)
    if vx != 0.0 or vy != 0.0:
        heading = math.atan2(vy, vx) % (2.0 * math.pi)
    return px, py, vx, vy, heading


@njit(cache=True, parallel=True)
def integrate(
    pos: np.ndarray,
    vel: np.ndarray,
    heading: np.ndarray,
    force: np.ndarray,
    amax: np.ndarray,
    vmax: np.ndarray,
    dt: float,
    half: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched dynamics. pos, vel, force (E, N, 2); heading (E, N); amax, vmax (N,).

    Returns new (pos, vel, heading); the inputs are not modified.
    """
    e_n, n_n = pos.shape[0], pos.shape[1]
    pos2, vel2, head2 = np.empty_like(pos), np.empty_like(vel), np.empty_like(heading)
    for e in prange(e_n):
        for i in range(n_n):
            out = integrate_agent(
                pos[e, i, 0],
                pos[e, i, 1],
                vel[e, i, 0],
                vel[e, i, 1],
                heading[e, i],
                force[e, i, 0],
                force[e, i, 1],
                amax[i],
                vmax[i],
                dt,
                half,
            )
            pos2[e, i, 0], pos2[e, i, 1], vel2[e, i, 0], vel2[e, i, 1], head2[e, i] = out
    return pos2, vel2, head2


@njit(cache=True)
def move_obstacles_env(obst: np.ndarray, obst_vel: np.ndarray, dt: float, half: float) -> None:
    """Moving obstacles, in place for one env: constant velocity, centres reflected at walls.

    obst (K, 3) x, y, r km; obst_vel (K, 2) km/s.
    """
    for k in range(obst.shape[0]):
        for d in range(2):
            c = obst[k, d] + obst_vel[k, d] * dt
            if c > half:
                c = 2.0 * half - c
                obst_vel[k, d] = -obst_vel[k, d]
            elif c < -half:
                c = -2.0 * half - c
                obst_vel[k, d] = -obst_vel[k, d]
            obst[k, d] = c
