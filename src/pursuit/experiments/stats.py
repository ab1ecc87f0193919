"""Statistics over training seeds, built on rliable: the unit of replication is the seed.

Every interval here is rliable's stratified percentile bootstrap (``get_interval_estimates``;
a table cell or a claim is one rliable "task", so resampling is over its seeds only):

- cells: mean and interquartile mean (IQM, rliable's 25 %-trimmed mean: ⌊n/4⌋ seeds dropped
  at each end, so with fewer than 4 seeds the IQM is the mean) with ``StratifiedBootstrap``;
- claims: the probability of improvement P(X > Y) = P(x > y) + ½ P(x = y) for a seed x of X
  and a seed y of Y (rliable's Mann–Whitney form), with ``StratifiedIndependentBootstrap``:
  the seeds of X and of Y are independent training runs (not paired), resampled separately;
- performance profiles: the fraction of seeds scoring ≥ τ, with bootstrap bands;
- null calibration: how often that claims interval gives a verdict, for given seed counts,
  when X and Y are equally good (the percentile bootstrap is optimistic with few seeds).

With one cell or claim per rliable task, "stratified" resampling is plain resampling of
that cell's seeds. A report holds thousands of cells, and one rliable call per cell would
cost minutes (arch loops over resamples in Python), so the cells that have the same number
of seeds share one call — and share its resamples: rliable resamples the seed *positions*
0 … n−1 (one task), and every cell of the call is read at those positions
(``_interval``). Each cell's interval is therefore a function of its own seeds alone (with
the seed count, ``reps``, ``level`` and ``seed``): the same numbers whichever other cells
share the call, and the same as the cell bootstrapped on its own. (Resampling each cell's
seeds independently inside one call, rliable's multi-task layout, would not be: NumPy
draws one stream for the whole (seeds × cells) array, so a cell's resamples would depend
on its column and on how many cells share the call.) Every cell's marginal bootstrap is
the plain one; only the joint draws of different cells are shared, and nothing here reads
those jointly.

rliable 1.2 draws its resampling indices from NumPy's *global* generator (its
``random_state`` argument is not used by the resampler), so each call runs under a fixed
global seed that is restored afterwards (``_global_seed``): reports are reproducible byte
for byte. The statistic evaluated on each resample is a vectorised form of rliable's own
(``metrics.aggregate_mean`` / ``aggregate_iqm`` / ``probability_of_improvement``, equal to
them to rounding, which the tests check): rliable's scipy calls cost ~0.3–1.5 ms a resample.
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections import defaultdict
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

# rliable is imported where it is used: it pulls in arch and statsmodels (seconds), which
# callers of fmt_ci alone (the demo, the CLI) need not pay for.

#: Per-seed scores: a sequence or a 1-D array (None / NaN where a seed has no data).
Scores = Sequence[float | None] | np.ndarray

LEVEL = 0.95
#: Bootstrap replications of every cell and claim interval (read at call time, when a
#: function's ``reps`` is None: a test may lower it to run faster).
REPS = 10_000
PROFILE_REPS = 2_000  # rliable's default for performance profiles
IQM_CUT = 0.25  # rliable's aggregate_iqm: scipy.stats.trim_mean(proportiontocut=0.25)


@contextlib.contextmanager
def _global_seed(seed: int) -> Iterator[None]:
    """Seed NumPy's global generator (rliable resamples with it) and restore it after."""
    # The legacy global generator is what rliable draws from: no Generator can stand in.
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _reps(reps: int | None) -> int:
    return REPS if reps is None else reps


def _interval(
    samples: Sequence[np.ndarray],
    stat: Callable[..., np.ndarray],
    reps: int | None,
    level: float,
    seed: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Bootstrap bounds of ``stat(*samples)`` with resamples shared across columns.

    ``samples``: (n_k, m) arrays, the k-th sample's n_k seeds (rows) of m cells (columns);
    ``stat`` maps such arrays to a 1-D array. rliable resamples each sample's seed
    positions 0 … n_k−1 (one array: ``StratifiedBootstrap``; several, independently of
    each other: ``StratifiedIndependentBootstrap``), and each resample reads every column
    at the same positions — so a column's bounds do not depend on the other columns.
    """
    from rliable import library as rly

    positions = [np.arange(len(s))[:, None] for s in samples]  # (n_k, 1): one task each

    def resampled(*pos: np.ndarray) -> np.ndarray:
        return stat(*(s[p[:, 0]] for s, p in zip(samples, pos, strict=True)))

    data: np.ndarray | list[np.ndarray] = positions[0] if len(positions) == 1 else positions
    with _global_seed(seed):
        _, ci = rly.get_interval_estimates(
            {"x": data}, resampled, reps=_reps(reps), confidence_interval_size=level
        )
    return ci["x"][0], ci["x"][1]


def finite(values: Scores) -> np.ndarray:
    """The values without None / NaN, as float64."""
    return np.asarray([v for v in values if v is not None and not math.isnan(v)], np.float64)


def _mean_iqm(s: np.ndarray) -> np.ndarray:
    """(n, m) scores → (2m,): each column's mean, then each column's IQM."""
    k = int(IQM_CUT * s.shape[0])
    mid = np.sort(s, axis=0)[k : s.shape[0] - k]
    return np.concatenate([s.mean(axis=0), mid.mean(axis=0)])


def _poi(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(n_x, m), (n_y, m) → (m,): per column P(x > y) + ½ P(x = y) over all seed pairs."""
    d = x[:, None, :] - y[None, :, :]
    return (d > 0).mean(axis=(0, 1)) + 0.5 * (d == 0).mean(axis=(0, 1))


@dataclass(frozen=True)
class Estimate:
    """One table cell: mean and IQM over ``n`` seeds, each with its bootstrap interval."""

    mean: float
    mean_lo: float
    mean_hi: float
    iqm: float
    iqm_lo: float
    iqm_hi: float
    n: int


def estimates(
    cells: Sequence[Scores], reps: int | None = None, level: float = LEVEL, seed: int = 0
) -> list[Estimate]:
    """Mean and IQM of each cell's seeds with 95 % stratified-bootstrap intervals.

    NaN / None values (e.g. a seed without any capture has no first-capture step) are
    dropped: ``n`` counts the seeds with data. One seed gives no interval (NaN bounds),
    none gives NaN throughout. Cells with equal ``n`` share one rliable call and its
    resamples (:func:`_interval`): a cell's numbers do not depend on the other cells.
    """
    from rliable import metrics as rlm

    clean = [finite(c) for c in cells]
    res: list[Estimate | None] = [None] * len(cells)
    groups: dict[int, list[int]] = defaultdict(list)
    for i, c in enumerate(clean):
        groups[len(c)].append(i)
    nan = math.nan
    for n, idx in sorted(groups.items()):
        if n == 0:
            for i in idx:
                res[i] = Estimate(nan, nan, nan, nan, nan, nan, 0)
            continue
        scores = np.stack([clean[i] for i in idx], axis=1)  # (n seeds, m cells)
        lo = hi = np.full(2 * len(idx), nan)
        if n > 1:
            lo, hi = _interval([scores], _mean_iqm, reps, level, seed)
        m = len(idx)
        for j, i in enumerate(idx):
            col = scores[:, [j]]
            res[i] = Estimate(
                float(rlm.aggregate_mean(col)),
                float(lo[j]),
                float(hi[j]),
                float(rlm.aggregate_iqm(col)),
                float(lo[m + j]),
                float(hi[m + j]),
                n,
            )
    return [r for r in res if r is not None]


def bootstrap_ci(
    values: Scores, n_boot: int = REPS, level: float = LEVEL, seed: int = 0
) -> tuple[float, float, float]:
    """(mean, lo, hi): the mean over seeds and its stratified-bootstrap interval (rliable).

    NaN values (e.g. a seed without any capture) are dropped. With one seed the interval
    is undefined (NaN, NaN); the mean is still returned.
    """
    e = estimates([values], n_boot, level, seed)[0]
    return e.mean, e.mean_lo, e.mean_hi


def mean_intervals(
    cells: Sequence[Scores], n_boot: int = REPS, level: float = LEVEL, seed: int = 0
) -> list[tuple[float, float, float]]:
    """:func:`bootstrap_ci` of many cells at once — one rliable call per seed count rather
    than one per cell (a robustness table holds hundreds)."""
    return [(e.mean, e.mean_lo, e.mean_hi) for e in estimates(cells, n_boot, level, seed)]


def iqm(values: Scores) -> float:
    """rliable's interquartile mean of the finite values (NaN without any)."""
    from rliable import metrics as rlm

    x = finite(values)
    return float(rlm.aggregate_iqm(x[:, None])) if len(x) else math.nan


# ------------------------------------------------------------ probability of improvement
@dataclass(frozen=True)
class Improvement:
    """P(X > Y) over independent seeds of X and Y, its interval and the verdict it gives."""

    p: float
    lo: float
    hi: float
    n_x: int
    n_y: int

    @property
    def verdict(self) -> str:
        return verdict(self.lo, self.hi)


def verdict(lo: float, hi: float) -> str:
    """*supported* (interval entirely above ½), *contradicted* (below) or *inconclusive*."""
    if lo > 0.5:
        return "supported"
    if hi < 0.5:
        return "contradicted"
    return "inconclusive"  # also with no interval (NaN bounds)


def nan_as_largest(x: Scores, y: Scores) -> tuple[np.ndarray, np.ndarray]:
    """NaN → a value above every finite one of ``x`` and ``y`` (ties among themselves).

    For a time until capture, a seed that never captured took longer than any that did
    (right-censored at the episode limit): ranking it last keeps it in the comparison,
    where dropping it would favour the algorithm that fails more often.
    """
    a, b = np.asarray(x, np.float64), np.asarray(y, np.float64)
    both = np.concatenate([a, b])
    top = np.nanmax(both) + 1.0 if np.isfinite(both).any() else 0.0
    return np.where(np.isnan(a), top, a), np.where(np.isnan(b), top, b)


def improvements(
    pairs: Sequence[tuple[Scores, Scores]],
    reps: int | None = None,
    level: float = LEVEL,
    seed: int = 0,
) -> list[Improvement]:
    """P(X > Y) for each (x, y) pair of per-seed scores (higher is better; NaN dropped).

    The interval resamples the seeds of X and of Y independently (unpaired runs); it needs
    at least two seeds on each side (NaN bounds otherwise). Pairs with equal seed counts
    share one rliable call and its resamples: a pair's interval depends on its seeds alone.
    """
    from rliable import metrics as rlm

    clean = [(finite(x), finite(y)) for x, y in pairs]
    res: list[Improvement | None] = [None] * len(pairs)
    groups: dict[tuple[int, int], list[int]] = defaultdict(list)
    for i, (x, y) in enumerate(clean):
        groups[(len(x), len(y))].append(i)
    for (nx, ny), idx in sorted(groups.items()):
        if nx == 0 or ny == 0:
            for i in idx:
                res[i] = Improvement(math.nan, math.nan, math.nan, nx, ny)
            continue
        xs = np.stack([clean[i][0] for i in idx], axis=1)
        ys = np.stack([clean[i][1] for i in idx], axis=1)
        lo, hi = _poi_interval(xs, ys, reps, level, seed)
        for j, i in enumerate(idx):
            p = rlm.probability_of_improvement(xs[:, [j]], ys[:, [j]])
            res[i] = Improvement(float(p), float(lo[j]), float(hi[j]), nx, ny)
    return [r for r in res if r is not None]


def _poi_interval(
    xs: np.ndarray, ys: np.ndarray, reps: int | None, level: float, seed: int, chunk: int = 250
) -> tuple[np.ndarray, np.ndarray]:
    """Bootstrap bounds of P(X > Y) per column of (n_x, m) ``xs`` and (n_y, m) ``ys``."""
    m = xs.shape[1]
    if min(xs.shape[0], ys.shape[0]) < 2:
        return np.full(m, math.nan), np.full(m, math.nan)
    los, his = [], []
    for a in range(0, m, chunk):  # bounds memory: arch keeps reps × columns results
        lo, hi = _interval([xs[:, a : a + chunk], ys[:, a : a + chunk]], _poi, reps, level, seed)
        los.append(lo)
        his.append(hi)
    return np.concatenate(los), np.concatenate(his)


@dataclass(frozen=True)
class NullCalibration:
    """What the verdict can do with ``n_x`` vs ``n_y`` seeds, if X and Y are equally good.

    ``rate``: the fraction of seed orderings that still get a verdict (either way; a
    calibrated 95 % interval gives 0.05); ``supported_from``: the smallest P(X > Y) any
    ordering is supported at; ``always_above``: every ordering with a larger P is supported
    (both NaN where no ordering is). ``exact``: all C(n_x + n_y, n_x) orderings, else ``orderings``
    random ones.
    """

    n_x: int
    n_y: int
    rate: float
    supported_from: float
    always_above: float
    exact: bool
    orderings: int


def null_calibration(
    n_x: int,
    n_y: int,
    reps: int | None = None,
    level: float = LEVEL,
    seed: int = 0,
    max_exact: int = 300,
    samples: int = 300,
) -> NullCalibration:
    """Run the claims' own bootstrap on every ordering of n_x + n_y distinct seed scores.

    With X and Y equally good (and no ties), which ranks fall to X is uniform over the
    C(n_x + n_y, n_x) orderings, and P(X > Y) and its bootstrap depend on the ranks only —
    so the fraction of orderings with a verdict is the verdict's false-positive rate.
    Above ``max_exact`` orderings, ``samples`` random ones estimate it.
    """
    total = math.comb(n_x + n_y, n_x)
    exact = total <= max_exact
    if exact:
        picks = np.array(list(itertools.combinations(range(n_x + n_y), n_x)))
    else:
        rng = np.random.default_rng(seed)
        perms = rng.permuted(np.tile(np.arange(n_x + n_y), (samples, 1)), axis=1)
        picks = perms[:, :n_x]
    mask = np.zeros((len(picks), n_x + n_y), bool)
    np.put_along_axis(mask, picks, True, axis=1)
    ranks = np.broadcast_to(np.arange(n_x + n_y, dtype=np.float64), mask.shape)
    xs = ranks[mask].reshape(len(picks), n_x).T
    ys = ranks[~mask].reshape(len(picks), n_y).T
    p = _poi(xs, ys)
    lo, hi = _poi_interval(xs, ys, reps, level, seed)
    decided = (lo > 0.5) | (hi < 0.5)
    sup = lo > 0.5
    und = ~sup & (p > 0.5)
    return NullCalibration(
        n_x,
        n_y,
        float(decided.mean()),
        float(p[sup].min()) if sup.any() else math.nan,
        (float(p[und].max()) if und.any() else 0.5) if sup.any() else math.nan,
        exact,
        len(picks),
    )


# ------------------------------------------------------------------ performance profiles
def performance_profiles(
    scores: Mapping[str, Scores],
    taus: np.ndarray,
    reps: int = PROFILE_REPS,
    level: float = LEVEL,
    seed: int = 0,
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """{name: (profile, lo, hi)}: fraction of seeds scoring ≥ τ for each τ, with bands.

    rliable's ``create_performance_profile`` (its default counts > τ; we pass ≥ τ so that
    a seed at exactly 100 % counts at τ = 100). Names without finite scores are left out;
    one seed gives no band (NaN).
    """
    from rliable import library as rly

    taus = np.asarray(taus, np.float64)
    res = {}
    for name, vals in scores.items():
        x = finite(vals)[:, None]
        if not len(x):
            continue
        with _global_seed(seed):
            prof, ci = rly.create_performance_profile(
                {name: x},
                taus,
                custom_profile_func=lambda s, t: (s[..., None] >= t).mean(axis=(0, 1)),
                reps=reps,
                confidence_interval_size=level,
            )
        lo, hi = ci[name] if len(x) > 1 else (np.full(len(taus), np.nan),) * 2
        res[name] = (np.asarray(prof[name], np.float64), lo, hi)
    return res


def fmt_ci(mean: float, lo: float, hi: float, digits: int = 2) -> str:
    """ "12.34 [11.00, 13.50]", or "12.34" without an interval, or "—" for no data."""
    if math.isnan(mean):
        return "—"
    if math.isnan(lo):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"
