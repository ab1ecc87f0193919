"""Events (capture, collision, unsafe proximity) and the rewards of Eq 21–24 (docs/spec.md §3)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def events_env(
    pos: np.ndarray,
    obst: np.ndarray,
    n_p: int,
    attack: float,
    dis_safe: float,
    nearest: np.ndarray,
    in_range: np.ndarray,
    caught_by: np.ndarray,
    collided: np.ndarray,
    unsafe: np.ndarray,
) -> None:
    """One env's events, written into the outputs.

    pos (N, 2) km, pursuers first; obst (K, 3).
    nearest (N,) km: distance to the nearest agent of the other team;
    in_range (P,) bool: pursuer within attack range of some evader (Eq 23, r_final);
    caught_by (V,) int: pursuers within attack range of each evader (c_j);
    collided (N,) bool: inside an obstacle (dist to centre < radius);
    unsafe (N,) bool: a teammate closer than dis_safe.
    """
    n = pos.shape[0]
    nearest[:] = math.inf
    in_range[:] = False
    caught_by[:] = 0
    unsafe[:] = False
    for i in range(n_p):
        for j in range(n_p, n):
            dx, dy = pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1]
            d = math.sqrt(dx * dx + dy * dy)  # not hypot: 3x slower, same result here
            nearest[i] = min(nearest[i], d)
            nearest[j] = min(nearest[j], d)
            if d <= attack:
                in_range[i] = True
                caught_by[j - n_p] += 1
    for i in range(n):
        collided[i] = False
        for k in range(obst.shape[0]):
            dx, dy = pos[i, 0] - obst[k, 0], pos[i, 1] - obst[k, 1]
            if math.sqrt(dx * dx + dy * dy) < obst[k, 2]:
                collided[i] = True
        lo, hi = (0, n_p) if i < n_p else (n_p, n)
        for m in range(lo, hi):
            dx, dy = pos[i, 0] - pos[m, 0], pos[i, 1] - pos[m, 1]
            if m != i and math.sqrt(dx * dx + dy * dy) < dis_safe:
                unsafe[i] = True


@njit(cache=True)
def rewards_env(
    nearest: np.ndarray,
    in_range: np.ndarray,
    caught_by: np.ndarray,
    collided: np.ndarray,
    unsafe: np.ndarray,
    beta1: float,
    beta2: float,
    beta3: float,
    out: np.ndarray,
) -> None:
    """out (N,): Eq 24 for pursuers, r = β1 d + β2 r_final + β3 r_safe; for evaders the
    weights inverted, r = −β1 d − β2 c_j + β3 r_safe (the safety term keeps its sign)."""
    n_p = in_range.shape[0]
    for i in range(out.shape[0]):
        safe = 0.0 if (collided[i] or unsafe[i]) else 1.0
        if i < n_p:
            final = 1.0 if in_range[i] else 0.0
            out[i] = beta1 * nearest[i] + beta2 * final + beta3 * safe
        else:
            out[i] = -beta1 * nearest[i] - beta2 * caught_by[i - n_p] + beta3 * safe
