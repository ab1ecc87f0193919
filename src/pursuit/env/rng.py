"""Counter-based per-environment random streams (SplitMix64), usable inside numba kernels.

Each environment of a batch owns one 64-bit state, so env ``i`` draws the same numbers
whatever the batch size ``E`` is, and a state array of shape (E,) is the whole RNG to
checkpoint. Per-env keys derive from ``numpy.random.SeedSequence(seed)``: runs with seeds
``s`` and ``s + 1`` share no stream.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53


def _mix_np(z: np.ndarray) -> np.ndarray:
    """SplitMix64's finaliser on a uint64 array (NumPy)."""
    with np.errstate(over="ignore"):
        z = (z ^ (z >> _S30)) * _M1
        z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


def env_keys(seed: int, num_envs: int, first: int = 0) -> np.ndarray:
    """(num_envs,) uint64 initial stream states for envs ``first … first + num_envs - 1``.

    Key ``i`` depends only on ``seed`` (any non-negative integer: SeedSequence entropy) and
    ``i``, never on ``num_envs``; env ``i`` of an evaluation is its episode ``i``, so a bad
    ``first`` is named as the episode.
    """
    from pursuit.seeding import check_seed

    first = check_seed(first, "episode")
    base = np.random.SeedSequence(check_seed(seed, most=None)).generate_state(2, np.uint64)
    idx = np.arange(first, first + num_envs, dtype=np.uint64)
    with np.errstate(over="ignore"):
        return _mix_np(base[0] ^ _mix_np(idx * _GOLDEN + base[1]))


@njit(cache=True, inline="always")
def next_u64(state: np.ndarray) -> np.uint64:
    """Advance the 1-element uint64 ``state`` in place; return 64 random bits."""
    state[0] += _GOLDEN
    z = state[0]
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always")
def uniform(state: np.ndarray, lo: float, hi: float) -> float:
    """One draw from U[lo, hi)."""
    u = float(next_u64(state) >> _S11) * _INV53
    return lo + (hi - lo) * u


@njit(cache=True, inline="always")
def normal(state: np.ndarray) -> float:
    """One standard normal draw (Box–Muller, two uniforms)."""
    u1 = 1.0 - float(next_u64(state) >> _S11) * _INV53  # (0, 1]
    u2 = float(next_u64(state) >> _S11) * _INV53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)
