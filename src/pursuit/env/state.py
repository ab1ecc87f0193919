"""The state of a batch of games: plain arrays, env axis first."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class EnvState(NamedTuple):
    """One batch of E games with N agents and K obstacles. Units km, km/s, rad."""

    pos: np.ndarray  # (E, N, 2) km
    vel: np.ndarray  # (E, N, 2) km/s
    heading: np.ndarray  # (E, N) rad, kept while the agent stands still
    obst: np.ndarray  # (E, K, 3) x, y, r km
    obst_vel: np.ndarray  # (E, K, 2) km/s
    t: np.ndarray  # (E,) int64, steps taken in the current episode
    rng: np.ndarray  # (E,) uint64, each env's SplitMix64 stream state
    ep_return: np.ndarray  # (E, N) float64, undiscounted return so far
    ep_capture_events: np.ndarray  # (E,) int64, Σ_t Σ_pursuers 1[in attack range]
    ep_first_capture: np.ndarray  # (E,) int64, 1-based step of the first capture, 0 = none yet
    ep_collision_steps: np.ndarray  # (E, N) int64, steps spent inside an obstacle

    @property
    def num_envs(self) -> int:
        return int(self.pos.shape[0])


def empty_state(num_envs: int, num_agents: int, num_obstacles: int) -> EnvState:
    """Zeroed state arrays of the right shapes (not yet a valid game: reset it)."""
    e, n, k = num_envs, num_agents, num_obstacles
    return EnvState(
        pos=np.zeros((e, n, 2)),
        vel=np.zeros((e, n, 2)),
        heading=np.zeros((e, n)),
        obst=np.zeros((e, k, 3)),
        obst_vel=np.zeros((e, k, 2)),
        t=np.zeros(e, dtype=np.int64),
        rng=np.zeros(e, dtype=np.uint64),
        ep_return=np.zeros((e, n)),
        ep_capture_events=np.zeros(e, dtype=np.int64),
        ep_first_capture=np.zeros(e, dtype=np.int64),
        ep_collision_steps=np.zeros((e, n), dtype=np.int64),
    )


def copy_state(s: EnvState) -> EnvState:
    return EnvState(*(a.copy() for a in s))


def state_bytes(num_envs: int, num_agents: int, num_obstacles: int) -> int:
    """Bytes held by one state (for memory estimates)."""
    return sum(a.nbytes for a in empty_state(1, num_agents, num_obstacles)) * num_envs
