"""Two reproductions side by side: does one reproduce the other?

``pursuit compare A B`` reads the tables both reproduction folders hold (``table3.csv``,
``table4.csv``, ``table6.csv``, ``table7.csv``, ``exp3.csv``, as :mod:`pursuit.experiments.report`
writes them, with each cell's per-seed values) and their ``claims.csv``, and asks of every
cell (table, row, algorithm) both hold whether its seeds in A and in B could come from the
same distribution:

- P(A > B), the probability that a seed of A reads higher than a seed of B (rliable's
  probability of improvement, ties half), with the claims' own 95 % stratified-bootstrap
  interval (each side's seeds resampled on their own: the runs are independent);
  *same* when the interval contains 0.5, else *A higher* or *B higher*. On a time until
  capture a seed that never captured counts as the slowest (as in the claims).
- How many cells would differ by chance alone if nothing had changed: the null
  calibration of that interval at each cell's seed counts (:func:`stats.null_calibration`),
  summed. The cells share seeds, so the differences are not independent events; the sum is
  an expectation, not a bound.
- Each paper claim both folders tested: its verdict in A and in B.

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

__all__ = ["TABLES", "compare", "compare_cells", "compare_claims", "read_table", "to_markdown"]

#: The tables compared, in the report's order.
TABLES = ("table3", "table4", "table6", "table7", "exp3")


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


def compare_cells(a: str | Path, b: str | Path, reps: int | None = None) -> pd.DataFrame:
    """One line per cell (table, row, algo) both folders hold: each side's mean and seed
    count, P(A > B), its interval, the verdict (*same*, *A higher*, *B higher*) and
    ``null_rate``, the chance that the verdict is not *same* at these seed counts if A and
    B were drawn alike."""
    a, b = _folder(a, "A:"), _folder(b, "B:")
    ta, tb = _tables(a), _tables(b)
    keys, pairs = [], []
    for t in TABLES:
        if t not in ta or t not in tb:
            continue
        va, vb = _values(ta[t]), _values(tb[t])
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


def compare_claims(a: str | Path, b: str | Path) -> pd.DataFrame:
    """One line per paper claim both folders' ``claims.csv`` hold: P(X > Y) and the verdict
    in each, and whether the verdicts agree."""
    a, b = _folder(a, "A:"), _folder(b, "B:")
    ca, cb = (f / "claims.csv" for f in (a, b))
    if not (ca.is_file() and cb.is_file()):
        return pd.DataFrame(columns=CLAIM_COLUMNS)
    key = ["table", "row", "better", "worse"]
    both = CLAIMS.read(ca).merge(CLAIMS.read(cb), on=key, suffixes=("_a", "_b"))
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


def to_markdown(a: Path, b: Path, cells: pd.DataFrame, claims: pd.DataFrame) -> str:
    """``compare.md``: the counts, then every cell that differs, then the claims."""
    lines = ["# Two reproductions compared", "", f"- **A**: {_label(a)}", f"- **B**: {_label(b)}"]
    lines += ["", *summary(cells, claims), ""]
    lines += [
        "A cell is *same* when the 95 % stratified-bootstrap interval of P(A > B) — the "
        "probability that a seed of A reads higher than a seed of B — contains 0.5. *Expected "
        "by chance* sums, over the cells, the chance of a verdict other than *same* at their "
        "seed counts if A and B were drawn alike; the cells share seeds, so differences come "
        "in clusters.",
        "",
        "| table | row | algorithm | A mean | B mean | seeds A / B | P(A > B) [95 % CI] "
        "| verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in cells.itertuples(index=False):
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


def summary(cells: pd.DataFrame, claims: pd.DataFrame) -> list[str]:
    """The lines the command prints: cells that differ against those expected by chance,
    and claims whose verdicts agree."""
    n = len(cells)
    differ = int((cells["verdict"] != "same").sum())
    expected = float(np.nansum(cells["null_rate"].to_numpy(np.float64)))
    out = [
        f"{n} cell{'' if n == 1 else 's'} in both: {n - differ} the same, {differ} "
        f"differ{'s' if differ == 1 else ''} (expected by chance alone: {expected:.1f})"
    ]
    if len(claims):
        agree = int(claims["agree"].sum())
        n = len(claims)
        out.append(f"{n} claim{'' if n == 1 else 's'} in both: {agree} with the same verdict")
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
            f"{a} and {b} hold no table in common (tables: {', '.join(TABLES)}): nothing to compare"
        )
    claims = compare_claims(a, b)
    folder = Path(out) if out is not None else a
    folder.mkdir(parents=True, exist_ok=True)
    md, csv = folder / "compare.md", folder / "compare.csv"
    cells.to_csv(csv, index=False)
    md.write_text(to_markdown(a, b, cells, claims))
    return {"cells": cells, "claims": claims, "paths": [md, csv]}
