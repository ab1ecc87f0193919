"""The Claims table: every ordering the paper asserts (``paper.CLAIMS``), tested over seeds.

A pure function of the tables built from the stored folders (their per-seed values): for
each claim "X beats Y on this row", the probability of improvement P(X > Y) over the seeds
of X and of Y, its 95 % stratified-bootstrap interval and the verdict it gives
(``stats.improvements``), and, for the seed counts at hand, what such a verdict can carry
(``stats.null_calibration``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from pursuit.experiments import paper, stats
from pursuit.experiments.tables import ROW_LABELS, seed_values

#: Rows that are a time until capture: NaN there means "no capture at all".
TIME_ROWS = frozenset({"first_capture_mean", "first_capture_max", "first_capture_step"})


def evaluate(
    tables: Mapping[str, pd.DataFrame], reps: int | None = None, seed: int = 0
) -> pd.DataFrame:
    """One line per claim whose table is in ``tables`` (keyed "table3", …, "exp3").

    Orientation: on a lower-is-better row both sides are negated, so P(X > Y) always reads
    "a seed of X does better than a seed of Y". NaN seeds: on a time row (``TIME_ROWS``) a
    seed that never captured counts as slower than every seed that did
    (``stats.nan_as_largest``) — worst for pursuers, best for an evader; elsewhere a NaN
    seed (no data) is left out and the seed counts show it.
    """
    todo = [c for c in paper.CLAIMS if c.table in tables]
    pairs, no_capture = [], []
    for c in todo:
        x = np.asarray(seed_values(tables[c.table], c.row, c.better), np.float64)
        y = np.asarray(seed_values(tables[c.table], c.row, c.worse), np.float64)
        if c.row in TIME_ROWS:
            no_capture.append((int(np.isnan(x).sum()), int(np.isnan(y).sum())))
            x, y = stats.nan_as_largest(x, y)
        else:
            no_capture.append((0, 0))
        sign = 1.0 if c.higher_is_better else -1.0
        pairs.append((sign * x, sign * y))
    imps = stats.improvements(pairs, reps=reps, seed=seed)
    recs = []
    for c, imp, (nc_x, nc_y) in zip(todo, imps, no_capture):
        recs.append(
            {
                "table": c.table,
                "row": c.row,
                "better": c.better,
                "worse": c.worse,
                "higher_is_better": c.higher_is_better,
                "paper_better": c.paper_better,
                "paper_worse": c.paper_worse,
                "p_improvement": imp.p,
                "lo": imp.lo,
                "hi": imp.hi,
                "n_better": imp.n_x,
                "n_worse": imp.n_y,
                "no_capture_better": nc_x,
                "no_capture_worse": nc_y,
                "verdict": imp.verdict,
            }
        )
    return pd.DataFrame.from_records(recs)


def to_markdown(df: pd.DataFrame) -> str:
    """The Claims table: one line per claim, the verdict last."""
    head = (
        "| # | Table | Row | The paper's claim X > Y | Paper: X vs Y | P(X > Y) [95 % CI] | "
        "Seeds X / Y | Verdict |\n|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for k, r in enumerate(df.itertuples(index=False), start=1):
        way = "higher is better" if r.higher_is_better else "lower is better"
        claim = f"{paper.LABELS[r.better]} > {paper.LABELS[r.worse]}"
        p = stats.fmt_ci(r.p_improvement, r.lo, r.hi)
        v = r.verdict if r.verdict == "inconclusive" else f"**{r.verdict}**"
        lines.append(
            f"| {k} | {paper.TABLE_LABELS[r.table]} | {ROW_LABELS.get(r.row, r.row)} ({way}) "
            f"| {claim} | {r.paper_better:g} vs {r.paper_worse:g} | {p} "
            f"| {r.n_better} / {r.n_worse} | {v} |"
        )
    return "\n".join(lines) + "\n"


def calibrations(
    df: pd.DataFrame, reps: int | None = None, seed: int = 0
) -> list[stats.NullCalibration]:
    """The null calibration of each seed-count pair that has an interval in ``df``."""
    sizes = sorted({(int(a), int(b)) for a, b in zip(df["n_better"], df["n_worse"])})
    return [stats.null_calibration(a, b, reps, seed=seed) for a, b in sizes if min(a, b) >= 2]


def explain(df: pd.DataFrame, cals: list[stats.NullCalibration], reps: int | None = None) -> str:
    """Plain sentences under the Claims table: what the verdicts mean and rest on."""
    n = len(df)
    reps = stats.REPS if reps is None else reps
    counts = {v: int((df["verdict"] == v).sum()) for v in ("supported", "contradicted")}
    lines = [
        f"**{n} claims: {counts['supported']} supported, {counts['contradicted']} contradicted, "
        f"{n - sum(counts.values())} inconclusive.**",
        "",
        "- *P(X > Y)* is the probability that one training seed of X does better on that row "
        "than one training seed of Y (ties count half; on a lower-is-better row, better means "
        "lower). It is rliable's probability of improvement over the seeds as they are. The "
        "seeds of X and of Y are independent training runs, not paired; its 95 % interval "
        f"resamples each side's seeds separately (stratified bootstrap, percentile, {reps:,} "
        "resamples). *Supported*: the whole interval lies above 0.5; *contradicted*: entirely "
        "below; *inconclusive*: it contains 0.5, or a side has fewer than 2 seeds.",
        "- A seed without any capture has no first-capture time. In the claims it counts as "
        "slower than every seed that captured (tied with other such seeds): worse for "
        "pursuers, better for an evader — dropping it would favour the algorithm that fails "
        f"more often. Such seeds here: {_no_capture_count(df)}. In the tables' cells it is "
        "left out (`n` counts the seeds with data).",
    ]
    lines += [_calibration_sentence(c, df) for c in cals]
    lines.append(
        "- Claims are read from the paper's tables; where its text disagrees (Table 4's and "
        "Table 7's first-capture times), the table is taken."
    )
    return "\n".join(lines) + "\n"


def _no_capture_count(df: pd.DataFrame) -> str:
    """Seeds without any capture, per table row and algorithm (each counted once)."""
    seen: dict[tuple[str, str], dict[str, int]] = {}
    for r in df.itertuples(index=False):
        cell = seen.setdefault((r.table, r.row), {})
        cell[r.better], cell[r.worse] = r.no_capture_better, r.no_capture_worse
    hits = []
    for (table, row), per in seen.items():
        algos = ", ".join(f"{paper.LABELS[a]} {k}" for a, k in per.items() if k)
        if algos:
            hits.append(f"{paper.TABLE_LABELS[table]}, {ROW_LABELS.get(row, row)}: {algos}")
    return "; ".join(hits) if hits else "none"


def _calibration_sentence(c: stats.NullCalibration, df: pd.DataFrame) -> str:
    """What a verdict can carry with c.n_x vs c.n_y seeds."""
    pairs = c.n_x * c.n_y
    k = int(((df["n_better"] == c.n_x) & (df["n_worse"] == c.n_y)).sum())
    how = (
        f"exact, over all {c.orderings} orderings of their seeds' distinct scores"
        if c.exact
        else f"estimated from {c.orderings} random orderings of their seeds' distinct scores"
    )
    about = "" if c.exact else "about "
    exactly = "exactly when" if c.exact else "when"
    if math.isnan(c.supported_from):
        reach = "no ordering of the seeds gives a *supported* verdict"
    elif c.always_above < c.supported_from:
        against = round((1 - c.supported_from) * pairs)
        which = (
            "every seed of X better than every seed of Y"
            if against == 0
            else f"at most {against} of the {pairs} seed pairs the other way"
        )
        reach = (
            f"a claim is *supported* {exactly} P(X > Y) ≥ {about}{c.supported_from:.2f} ({which})"
        )
    else:
        reach = (
            f"a claim can be *supported* from P(X > Y) = {about}{c.supported_from:.2f} "
            f"(depending on how the seeds interleave) and always is above "
            f"{c.always_above:.2f}"
        )
    return (
        f"- With {c.n_x} seeds of X against {c.n_y} of Y ({k} claims here), {reach}. If X and "
        f"Y were equally good, {100 * c.rate:.1f} % of claims would still get a verdict "
        f"({how}; a calibrated 95 % interval gives 5 %): {about}{c.rate * k:.1f} of these "
        f"{k} claims by chance alone."
    )
