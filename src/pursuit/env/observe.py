"""Observations of Eq 19 (pursuers) and Eq 20 (evaders), in the paper's units."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def observe_env(
    pos: np.ndarray,
    vel: np.ndarray,
    reads: np.ndarray,
    n_p: int,
    out_p: np.ndarray,
    out_e: np.ndarray,
) -> None:
    """Fill one env's observations.

    pos, vel (N, 2); reads (N, R). out_p (P, 4 + 2(P-1) + 2V + R): own [vx, vy, x, y],
    other pursuers' positions relative to it (index order), every evader's relative
    position, the R readings. out_e (V, 4 + 2(V-1) + 2P + R): the same with the teams swapped.
    """
    n = pos.shape[0]
    for i in range(n):
        o = out_p[i] if i < n_p else out_e[i - n_p]
        o[0], o[1], o[2], o[3] = vel[i, 0], vel[i, 1], pos[i, 0], pos[i, 1]
        c = 4
        own_lo, own_hi = (0, n_p) if i < n_p else (n_p, n)
        for m in range(own_lo, own_hi):  # teammates first (Eq 19 s_pc, Eq 20 s_ec)
            if m != i:
                o[c], o[c + 1] = pos[m, 0] - pos[i, 0], pos[m, 1] - pos[i, 1]
                c += 2
        for m in range(n):  # then the other team (s_pe, s_ep)
            if (m < n_p) != (i < n_p):
                o[c], o[c + 1] = pos[m, 0] - pos[i, 0], pos[m, 1] - pos[i, 1]
                c += 2
        for r in range(reads.shape[1]):
            o[c + r] = reads[i, r]
