"""Statistics over training seeds: the unit of replication is the seed, not the episode."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def bootstrap_ci(
    values: Sequence[float], n_boot: int = 10_000, level: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """(mean, lo, hi): the mean over seeds and a percentile bootstrap interval of it.

    NaN values (e.g. a seed without any capture) are dropped. With one seed the interval
    is undefined (NaN, NaN); the mean is still returned.
    """
    x = np.asarray([v for v in values if v is not None and not math.isnan(v)], np.float64)
    if len(x) == 0:
        return math.nan, math.nan, math.nan
    m = float(x.mean())
    if len(x) == 1:
        return m, math.nan, math.nan
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), size=(n_boot, len(x)))].mean(axis=1)
    a = (1 - level) / 2
    return m, float(np.quantile(means, a)), float(np.quantile(means, 1 - a))


def fmt_ci(mean: float, lo: float, hi: float, digits: int = 2) -> str:
    """ "12.34 [11.00, 13.50]", or "12.34" without an interval, or "—" for no data."""
    if math.isnan(mean):
        return "—"
    if math.isnan(lo):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"
