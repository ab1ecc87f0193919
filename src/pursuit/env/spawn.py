"""Placing obstacles and agents at reset: bounded rejection sampling (docs/spec.md §1)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pursuit.env.rng import uniform


@njit(cache=True)
def spawn_obstacles_env(
    rng: np.ndarray,
    n_o: int,
    half: float,
    r_min: float,
    r_max: float,
    speed: float,
    tries: int,
    obst: np.ndarray,
    obst_vel: np.ndarray,
) -> bool:
    """Random non-overlapping circles: centres uniform in the arena, radius U[r_min, r_max].

    Fills obst (K, 3) and obst_vel (K, 2) (random direction at ``speed``). Returns False if
    some obstacle found no free place in ``tries`` draws.
    """
    for k in range(n_o):
        placed = False
        for _ in range(tries):
            x, y = uniform(rng, -half, half), uniform(rng, -half, half)
            r = uniform(rng, r_min, r_max)
            ok = True
            for m in range(k):
                if math.hypot(x - obst[m, 0], y - obst[m, 1]) < r + obst[m, 2]:
                    ok = False
                    break
            if ok:
                obst[k, 0], obst[k, 1], obst[k, 2] = x, y, r
                placed = True
                break
        if not placed:
            return False
        a = uniform(rng, 0.0, 2.0 * math.pi)
        obst_vel[k, 0], obst_vel[k, 1] = speed * math.cos(a), speed * math.sin(a)
    return True


@njit(cache=True)
def _free(
    x: float,
    y: float,
    i: int,
    n_p: int,
    pos: np.ndarray,
    placed: np.ndarray,
    obst: np.ndarray,
    margin: float,
    attack: float,
) -> bool:
    """Whether agent i may start at (x, y): outside obstacles by ``margin`` and farther than
    the attack range from every already placed agent of the other team."""
    for k in range(obst.shape[0]):
        if math.hypot(x - obst[k, 0], y - obst[k, 1]) < obst[k, 2] + margin:
            return False
    for m in range(pos.shape[0]):
        other_team = placed[m] and (m < n_p) != (i < n_p)
        if other_team and math.hypot(x - pos[m, 0], y - pos[m, 1]) <= attack:
            return False
    return True


@njit(cache=True)
def spawn_agents_env(
    rng: np.ndarray,
    n_p: int,
    half: float,
    obst: np.ndarray,
    margin: float,
    attack: float,
    tries: int,
    fixed_pos: np.ndarray,
    fixed_mask: np.ndarray,
    fixed_head: np.ndarray,
    fixed_head_mask: np.ndarray,
    pos: np.ndarray,
    heading: np.ndarray,
) -> bool:
    """Fill pos (N, 2) and heading (N,). Fixed starts are copied as given; the others are
    uniform in the arena subject to :func:`_free`. Returns False if an agent found no place."""
    n = pos.shape[0]
    placed = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if fixed_mask[i]:
            pos[i, 0], pos[i, 1] = fixed_pos[i, 0], fixed_pos[i, 1]
            placed[i] = True
    for i in range(n):
        if not placed[i]:
            for _ in range(tries):
                x, y = uniform(rng, -half, half), uniform(rng, -half, half)
                if _free(x, y, i, n_p, pos, placed, obst, margin, attack):
                    pos[i, 0], pos[i, 1] = x, y
                    placed[i] = True
                    break
            if not placed[i]:
                return False
    for i in range(n):
        heading[i] = fixed_head[i] if fixed_head_mask[i] else uniform(rng, 0.0, 2.0 * math.pi)
    return True
