"""Two reproductions side by side: does one reproduce the other?

``pursuit compare A B`` reads the tables both reproduction folders hold (``table3.csv``,
``table4.csv``, ``table6.csv``, ``table7.csv``, ``exp3.csv``, as :mod:`pursuit.experiments.report`
writes them, with each cell's per-seed values), their ``claims.csv``, and the per-seed rows
of their robustness suites (``eval/robust/pursuers.csv``, ``eval/robust/evaders.csv``) and
cross-play (``eval/crossplay/crossplay.csv``), and asks of every cell (table, row,
algorithm) both hold whether its seeds in A and in B could come from the same distribution:

- P(A > B), the probability that a seed of A reads higher than a seed of B (rliable's
  probability of improvement, ties half), with the claims' own 95 % stratified-bootstrap
  interval (each side's seeds resampled on their own: the runs are independent);
  *same* when the interval contains 0.5, else *A higher* or *B higher*. On a time until
  capture a seed that never captured counts as the slowest (as in the claims).
- How many cells would differ by chance alone if nothing had changed: the null
  calibration of that interval at each cell's seed counts (:func:`stats.null_calibration`),
  summed. The cells share seeds, so the differences are not independent events; the sum is
  an expectation, not a bound.
- Each paper claim both folders tested: its verdict in A and in B — the Claims table's,
  and the robustness and cross-play comparisons the report makes (the paper's orderings
  under each family's strongest level and the worst attack at each ε; on the mean over
  all cross-play opponents), recomputed from each folder's stored rows as the report
  computes them.

A robustness cell is one perturbation level of one algorithm, its per-seed success rates;
the rows that evaluate the clean policy again (every family's level 0, a shift to the
scenario's own value) are left out, so that the clean cell counts once. A cross-play cell is
one algorithm's seeds, each seed's mean over all its opponents (the pursuers' success rate,
the evaders' escape rate).

Nothing is recomputed from run folders: two committed ``docs/results`` folders compare as
well as two fresh reproductions (after an upgrade, on another machine, with another BLAS).
Everything here is a pure function of the two folders.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pursuit.errors import UsageError
from pursuit.experiments import stats
from pursuit.experiments.claims import TIME_ROWS
from pursuit.experiments.stored import Table, read_json
from pursuit.experiments.tables import seed_values

__all__ = [
    "GROUPS",
    "TABLES",
    "claims",
    "compare",
    "compare_cells",
    "compare_claims",
    "crossplay_values",
    "read_table",
    "robust_values",
    "to_markdown",
]

#: The tables compared, in the report's order.
TABLES = ("table3", "table4", "table6", "table7", "exp3")
#: The evaluations compared besides: each side's robustness suite, then cross-play.
ROBUST = ("robust/pursuers", "robust/evaders")
CROSSPLAY = "crossplay"
#: Every group of cells, in the order compare.md shows them (a "table" column value).
GROUPS = (*TABLES, *ROBUST, CROSSPLAY)


def _seeds(v: Any, row: Mapping[str, Any]) -> str | None:
    """A JSON list of seeds (integers >= 0), as the tables' ``seeds`` column holds."""
    xs = _json(v)
    ok = isinstance(xs, list) and all(type(x) is int and x >= 0 for x in xs)
    return None if ok else "a JSON list of seeds (integers >= 0)"


def _per_seed(v: Any, row: Mapping[str, Any]) -> str | None:
    """A JSON list of one number (or null: no data) per seed of the row's ``seeds``."""
    xs = _json(v)
    if not (isinstance(xs, list) and all(x is None or type(x) in (int, float) for x in xs)):
        return "a JSON list of numbers or null"
    n = len(json.loads(row["seeds"]))
    return None if len(xs) == n else f"a list of one value per seed ({n} seeds)"


def _json(text: str) -> Any:
    try:
        return json.loads(text)
    except ValueError:
        return None


TABLE = Table(
    ("row", "algo", "n_seeds", "seeds", "per_seed"),
    "pursuit reproduce",
    {"n_seeds": "int"},
    {
        "seeds": _seeds,
        "per_seed": _per_seed,
    },
)
CLAIMS = Table(
    ("table", "row", "better", "worse", "p_improvement", "lo", "hi", "verdict"),
    "pursuit reproduce",
    {"p_improvement": "float", "lo": "float", "hi": "float"},
    {
        "verdict": lambda v, row: (
            None
            if v in ("supported", "contradicted", "inconclusive")
            else "supported, contradicted or inconclusive"
        )
    },
)


def read_table(path: str | Path) -> pd.DataFrame:
    """A reproduction's ``tableN.csv`` / ``exp3.csv``, validated (:class:`stored.Table`)."""
    return TABLE.read(path)


def _folder(path: str | Path, flag: str) -> Path:
    path = Path(path)
    if not path.is_dir():
        what = "is a file, not a folder" if path.exists() else "no such folder"
        raise UsageError(f"{flag} {path}: {what} (give a pursuit reproduce --out folder)")
    if not (path / "reproduce.json").is_file():
        raise UsageError(
            f"{flag} {path}: no reproduce.json — not a reproduction folder (the --out folder "
            "of pursuit reproduce, or one of docs/results/)"
        )
    return path


def _values(df: pd.DataFrame) -> dict[tuple[str, str], np.ndarray]:
    return {
        (str(row), str(algo)): np.asarray(seed_values(df, row, algo), np.float64)
        for row, algo in zip(df["row"], df["algo"])
    }


def _tables(folder: Path) -> dict[str, pd.DataFrame]:
    return {t: read_table(folder / f"{t}.csv") for t in TABLES if (folder / f"{t}.csv").is_file()}


def _evaluations(folder: Path) -> dict[str, pd.DataFrame]:
    """The stored robustness and cross-play rows of ``folder``, validated, by group."""
    from pursuit.experiments.crossplay import read_crossplay
    from pursuit.experiments.robustness_view import read_robustness

    out = {}
    for group in ROBUST:
        path = folder / "eval" / f"{group}.csv"
        if path.is_file():
            out[group] = read_robustness(path)
    path = folder / "eval" / "crossplay" / "crossplay.csv"
    if path.is_file():
        out[CROSSPLAY] = read_crossplay(path)
    return out


def _level_name(family: str, variant: str, level: float) -> str:
    if family == "clean":
        return "clean"
    return f"{family}: {variant} {level:g}" if variant else f"{family} {level:g}"


def robust_values(df: pd.DataFrame) -> dict[tuple[str, str], np.ndarray]:
    """Per (perturbation level, algorithm) of one robustness suite, the per-seed success
    rates in seed order; a level whose every row equals the clean row of its run (every
    family's level 0, a shift to the scenario's own value) is left out."""
    from pursuit.experiments.players import METRICS

    key = ["algorithm", "seed", "run"]
    clean = df[df["family"] == "clean"].set_index(key)[list(METRICS)]
    out = {}
    for (fam, var, lvl, algo), g in df.groupby(
        ["family", "variant", "level", "algorithm"], sort=False
    ):
        g = g.sort_values("seed")
        if fam != "clean":
            ref = clean.reindex(pd.MultiIndex.from_frame(g[key]))
            same = np.isclose(
                g[list(METRICS)].to_numpy(float),
                ref.to_numpy(float),
                rtol=0,
                atol=0,
                equal_nan=True,
            )
            if same.all():
                continue
        out[(_level_name(str(fam), str(var), float(lvl)), str(algo))] = g["success_rate"].to_numpy(
            np.float64
        )
    return out


def crossplay_values(df: pd.DataFrame) -> dict[tuple[str, str], np.ndarray]:
    """Per (measure, algorithm) of cross-play, each trained seed's mean over all opponents."""
    from pursuit.experiments.report_robust import CROSSPLAY_MEASURES, crossplay_seed_means

    return {
        (what, algo): np.asarray(v, np.float64)
        for side, what in CROSSPLAY_MEASURES
        for algo, v in crossplay_seed_means(df, side).items()
    }


def _cells(folder: Path) -> dict[str, dict[tuple[str, str], np.ndarray]]:
    """Every cell of ``folder`` by group: {(row, algorithm): per-seed values}."""
    out = {t: _values(df) for t, df in _tables(folder).items()}
    for group, df in _evaluations(folder).items():
        out[group] = crossplay_values(df) if group == CROSSPLAY else robust_values(df)
    return out


def compare_cells(a: str | Path, b: str | Path, reps: int | None = None) -> pd.DataFrame:
    """One line per cell (table, row, algo) both folders hold: each side's mean and seed
    count, P(A > B), its interval, the verdict (*same*, *A higher*, *B higher*) and
    ``null_rate``, the chance that the verdict is not *same* at these seed counts if A and
    B were drawn alike."""
    a, b = _folder(a, "A:"), _folder(b, "B:")
    ca, cb = _cells(a), _cells(b)
    keys, pairs = [], []
    for t in GROUPS:
        if t not in ca or t not in cb:
            continue
        va, vb = ca[t], cb[t]
        for key in va:
            if key not in vb:
                continue
            x, y = va[key], vb[key]
            if key[0] in TIME_ROWS:
                x, y = stats.nan_as_largest(x, y)
            keys.append((t, *key, _mean(va[key]), _mean(vb[key])))
            pairs.append((x, y))
    imps = stats.improvements(pairs, reps=reps)
    nulls: dict[tuple[int, int], float] = {}
    recs = []
    for (t, row, algo, mean_a, mean_b), imp in zip(keys, imps):
        n = (imp.n_x, imp.n_y)
        if n not in nulls:
            nulls[n] = stats.null_calibration(*n, reps=reps).rate if min(n) >= 2 else math.nan
        recs.append(
            {
                "table": t,
                "row": row,
                "algo": algo,
                "mean_a": mean_a,
                "mean_b": mean_b,
                "n_a": imp.n_x,
                "n_b": imp.n_y,
                "p_a_higher": imp.p,
                "lo": imp.lo,
                "hi": imp.hi,
                "verdict": _verdict(imp.lo, imp.hi),
                "null_rate": nulls[n],
            }
        )
    return pd.DataFrame.from_records(recs, columns=CELL_COLUMNS)


CELL_COLUMNS = (
    "table",
    "row",
    "algo",
    "mean_a",
    "mean_b",
    "n_a",
    "n_b",
    "p_a_higher",
    "lo",
    "hi",
    "verdict",
    "null_rate",
)


def _mean(x: np.ndarray) -> float:
    f = x[np.isfinite(x)]
    return float(f.mean()) if len(f) else math.nan


def _verdict(lo: float, hi: float) -> str:
    v = stats.verdict(lo, hi)
    return {"supported": "A higher", "contradicted": "B higher"}.get(v, "same")


def claims(folder: Path) -> pd.DataFrame:
    """Every paper claim ``folder`` tested: its ``claims.csv``, then the robustness and
    cross-play comparisons of its report, recomputed from the stored rows."""
    from pursuit.experiments.report_robust import (
        PAPER_PAIRS,
        crossplay_claims,
        robust_change_comparisons,
        robust_comparisons,
    )

    parts = [CLAIMS.read(folder / "claims.csv")] if (folder / "claims.csv").is_file() else []
    recs = []
    for group, df in _evaluations(folder).items():
        tables = []
        if group == CROSSPLAY:
            tables.append((group, crossplay_claims(df)))
        else:
            tables.append((group, [c for _, cs in robust_comparisons(df, PAPER_PAIRS) for c in cs]))
            changes, _ = robust_change_comparisons(df, PAPER_PAIRS)
            tables.append((f"{group}, change from clean", [c for _, _, cs in changes for c in cs]))
        recs += [
            {
                "table": table,
                "row": what,
                "better": x,
                "worse": y,
                "p_improvement": imp.p,
                "lo": imp.lo,
                "hi": imp.hi,
                "verdict": imp.verdict,
            }
            for table, got in tables
            for what, x, y, imp in got
        ]
    parts.append(pd.DataFrame.from_records(recs, columns=list(CLAIMS.columns)))
    return pd.concat([p for p in parts if len(p)] or parts[-1:], ignore_index=True)


def compare_claims(a: str | Path, b: str | Path) -> pd.DataFrame:
    """One line per paper claim both folders tested (:func:`claims`): P(X > Y) and the
    verdict in each, and whether the verdicts agree."""
    a, b = _folder(a, "A:"), _folder(b, "B:")
    key = ["table", "row", "better", "worse"]
    both = claims(a).merge(claims(b), on=key, suffixes=("_a", "_b"))
    both["agree"] = both["verdict_a"] == both["verdict_b"]
    return both[list(CLAIM_COLUMNS)]


CLAIM_COLUMNS = (
    "table",
    "row",
    "better",
    "worse",
    "p_improvement_a",
    "verdict_a",
    "p_improvement_b",
    "verdict_b",
    "agree",
)


def _label(folder: Path) -> str:
    meta = read_json(folder / "reproduce.json")
    if not isinstance(meta, dict):
        return str(folder)
    scale, seeds = meta.get("scale", "?"), meta.get("seeds", [])
    n = len(seeds) if isinstance(seeds, list) else "?"
    return f"{folder} ({scale} scale, {n} seeds, pursuit {meta.get('version', '?')})"


#: Headings of the groups of cells in compare.md and the summary.
GROUP_NAMES = {
    **{t: "Tables 3, 4, 6, 7 and Experiment 3" for t in TABLES},
    "robust/pursuers": "Robustness, pursuers (success rate)",
    "robust/evaders": "Robustness, evaders (success rate against them)",
    CROSSPLAY: "Cross-play (each seed's mean over all opponents)",
}
#: The "degrades less" claims (each seed's change from its clean success) sit with their side.
GROUP_NAMES |= {f"{g}, change from clean": GROUP_NAMES[g] for g in ROBUST}


def _sections(frame: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """(heading, rows) per group of :data:`GROUP_NAMES` that ``frame`` holds, in order."""
    names = frame["table"].map(GROUP_NAMES) if len(frame) else pd.Series(dtype=str)
    order = list(dict.fromkeys(GROUP_NAMES[g] for g in GROUPS))
    return [(n, frame[names == n]) for n in order if (names == n).any()]


def to_markdown(a: Path, b: Path, cells: pd.DataFrame, claims: pd.DataFrame) -> str:
    """``compare.md``: the counts, then every cell (those that differ in bold) and every
    claim, group by group."""
    lines = ["# Two reproductions compared", "", f"- **A**: {_label(a)}", f"- **B**: {_label(b)}"]
    lines += ["", *summary(cells, claims), ""]
    lines += [
        "A cell is *same* when the 95 % stratified-bootstrap interval of P(A > B) — the "
        "probability that a seed of A reads higher than a seed of B — contains 0.5. *Expected "
        "by chance* sums, over the cells, the chance of a verdict other than *same* at their "
        "seed counts if A and B were drawn alike; the cells share seeds (and a robustness "
        "suite's levels share policies), so differences come in clusters.",
    ]
    for name, group in _sections(cells):
        lines += [
            "",
            f"## {name}",
            "",
            _count(group),
            "",
            "| table | row | algorithm | A mean | B mean | seeds A / B | P(A > B) [95 % CI] "
            "| verdict |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in group.itertuples(index=False):
            shown = f"**{r.verdict}**" if r.verdict != "same" else "same"
            lines.append(
                f"| {r.table} | {r.row} | {r.algo} | {_num(r.mean_a)} | {_num(r.mean_b)} | "
                f"{r.n_a} / {r.n_b} | {r.p_a_higher:.2f} [{r.lo:.2f}, {r.hi:.2f}] | {shown} |"
            )
    if len(claims):
        lines += [
            "",
            "## The paper's claims in each",
            "",
            "| table | row | claim | A: P(X > Y), verdict | B: P(X > Y), verdict | agree |",
            "|---|---|---|---|---|---|",
        ]
        for r in claims.itertuples(index=False):
            lines.append(
                f"| {r.table} | {r.row} | {r.better} > {r.worse} | "
                f"{r.p_improvement_a:.2f}, {r.verdict_a} | {r.p_improvement_b:.2f}, "
                f"{r.verdict_b} | {'yes' if r.agree else '**no**'} |"
            )
    return "\n".join(lines) + "\n"


def _num(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{x:.4g}"


def _count(cells: pd.DataFrame) -> str:
    n = len(cells)
    differ = int((cells["verdict"] != "same").sum())
    expected = float(np.nansum(cells["null_rate"].to_numpy(np.float64)))
    return (
        f"{n} cell{'' if n == 1 else 's'} in both: {n - differ} the same, {differ} "
        f"differ{'s' if differ == 1 else ''} (expected by chance alone: {expected:.1f})"
    )


def _agree(claims: pd.DataFrame) -> str:
    n, agree = len(claims), int(claims["agree"].sum())
    return f"{n} claim{'' if n == 1 else 's'} in both: {agree} with the same verdict"


def summary(cells: pd.DataFrame, claims: pd.DataFrame) -> list[str]:
    """The lines the command prints: cells that differ against those expected by chance,
    and claims whose verdicts agree — in all, then group by group where there are several."""
    out = [_count(cells)]
    if len(claims):
        out.append(_agree(claims))
    parts = _sections(cells)
    if len(parts) > 1:
        held = dict(_sections(claims)) if len(claims) else {}
        for name, group in parts:
            line = f"  {name}: {_count(group)}"
            if name in held:
                c = held[name]
                line += f"; claims: {int(c['agree'].sum())} of {len(c)} with the same verdict"
            out.append(line)
    return out


def compare(
    a: str | Path, b: str | Path, out: str | Path | None = None, reps: int | None = None
) -> dict[str, Any]:
    """Compare reproduction folders ``a`` and ``b``; write ``compare.md`` and ``compare.csv``
    (the cells) into ``out`` (default: ``a``). Returns the cells, the claims and the paths."""
    cells = compare_cells(a, b, reps)  # checks both folders first
    a, b = Path(a), Path(b)
    if cells.empty:
        raise UsageError(
            f"{a} and {b} hold no table in common (tables: {', '.join(TABLES)}; "
            "eval/robust/pursuers.csv, eval/robust/evaders.csv, eval/crossplay/crossplay.csv): "
            "nothing to compare"
        )
    claims = compare_claims(a, b)
    folder = Path(out) if out is not None else a
    folder.mkdir(parents=True, exist_ok=True)
    md, csv = folder / "compare.md", folder / "compare.csv"
    cells.to_csv(csv, index=False)
    md.write_text(to_markdown(a, b, cells, claims))
    return {"cells": cells, "claims": claims, "paths": [md, csv]}
