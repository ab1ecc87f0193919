"""Range sensors (Eq 3): R rays over a sector centred on the heading, hitting obstacle circles."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def ray_circle(px: float, py: float, ux: float, uy: float, cx: float, cy: float, r: float) -> float:
    """Distance along the unit ray (u) from p to the circle's boundary; inf if missed.

    An origin inside the circle returns 0. A tangent ray (discriminant 0) hits.
    """
    wx, wy = cx - px, cy - py
    c2 = wx * wx + wy * wy - r * r
    if c2 < 0.0:
        return 0.0
    b = wx * ux + wy * uy
    disc = b * b - c2
    if disc < 0.0 or b < 0.0:  # outside and pointing away: both roots negative
        return math.inf
    return b - math.sqrt(disc)


# A direction component this small is a rounding error (cos(π/2) = 6e-17, cos(3π/2) =
# -1.8e-16): the ray runs along that wall. Without the cut an agent sliding along a wall
# read 0 or the distance to the corner depending on the sign of the rounding error.
PARALLEL_EPS = 1e-12


@njit(cache=True, inline="always")
def ray_wall(px: float, py: float, ux: float, uy: float, half: float) -> float:
    """Distance along the unit ray from p (inside the arena) to the arena's boundary."""
    t = math.inf
    if ux > PARALLEL_EPS:
        t = min(t, (half - px) / ux)
    elif ux < -PARALLEL_EPS:
        t = min(t, (-half - px) / ux)
    if uy > PARALLEL_EPS:
        t = min(t, (half - py) / uy)
    elif uy < -PARALLEL_EPS:
        t = min(t, (-half - py) / uy)
    return max(t, 0.0)


@njit(cache=True)
def readings_agent(
    px: float,
    py: float,
    heading: float,
    obst: np.ndarray,
    rays: np.ndarray,
    sense: float,
    see_walls: bool,
    half: float,
    out: np.ndarray,
) -> None:
    """Fill out (R,) km: per ray, distance to the first obstacle boundary, L if none within L.

    ``rays`` (R,) rad relative to the heading. Every ray reads 0 while the agent is inside
    an obstacle.
    """
    readings_dirs(px, py, heading, obst, np.cos(rays), np.sin(rays), sense, see_walls, half, out)


@njit(cache=True)
def readings_dirs(
    px: float,
    py: float,
    heading: float,
    obst: np.ndarray,
    ray_cos: np.ndarray,
    ray_sin: np.ndarray,
    sense: float,
    see_walls: bool,
    half: float,
    out: np.ndarray,
) -> None:
    """:func:`readings_agent` with the rays' cos/sin precomputed (the hot path)."""
    for k in range(obst.shape[0]):
        dx, dy = px - obst[k, 0], py - obst[k, 1]
        if dx * dx + dy * dy < obst[k, 2] * obst[k, 2]:
            out[:] = 0.0
            return
    ch, sh = math.cos(heading), math.sin(heading)
    for j in range(ray_cos.shape[0]):
        ca, sa = ray_cos[j], ray_sin[j]
        ux, uy = ch * ca - sh * sa, sh * ca + ch * sa  # direction of heading + ray j
        d = ray_wall(px, py, ux, uy, half) if see_walls else math.inf
        for k in range(obst.shape[0]):
            d = min(d, ray_circle(px, py, ux, uy, obst[k, 0], obst[k, 1], obst[k, 2]))
        out[j] = min(d, sense)


@njit(cache=True, parallel=True)
def readings(
    pos: np.ndarray,
    heading: np.ndarray,
    obst: np.ndarray,
    rays: np.ndarray,
    sense: np.ndarray,
    see_walls: bool,
    half: float,
) -> np.ndarray:
    """(E, N, R) km: distance along each ray to the nearest obstacle, L if none.

    pos (E, N, 2) km; heading (E, N) rad; obst (E, K, 3); rays (R,) rad; sense (N,) km.
    """
    e_n, n_n = pos.shape[0], pos.shape[1]
    out = np.empty((e_n, n_n, rays.shape[0]))
    for e in prange(e_n):
        for i in range(n_n):
            readings_agent(
                pos[e, i, 0],
                pos[e, i, 1],
                heading[e, i],
                obst[e],
                rays,
                sense[i],
                see_walls,
                half,
                out[e, i],
            )
    return out
