"""Tables 3, 4, 6, 7 and Experiment 3's steps: pure functions of stored run folders.

Each builder returns a pandas DataFrame in long form (row, algo, mean, lo, hi, n, paper)
and a Markdown rendering with our mean [95 % bootstrap CI over seeds] beside the paper's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from pursuit.experiments import paper
from pursuit.experiments.grid import exp_pairs, run_name
from pursuit.experiments.stats import bootstrap_ci, fmt_ci
from pursuit.training.runs import read_metrics

ALGOS = paper.ALGOS


def training_stats(m: pd.DataFrame, window: float, smooth: int) -> dict[str, float]:
    """One seed's Table 3/4 entries over the last ``window`` fraction of its episodes.

    Means are over episodes (first capture: over episodes with a capture); the maxima are
    of the smoothed curve (moving average of ``smooth`` episodes), as the paper's
    non-integer maxima imply.
    """
    n = len(m)
    tail = m.iloc[int(n * (1 - window)) :] if n else m
    fc = m["first_capture_step"].rolling(smooth, min_periods=1).mean()
    ce = m["capture_events"].rolling(smooth, min_periods=1).mean()
    lo = int(n * (1 - window))
    return {
        "return_pursuers": float(tail["return_pursuers"].mean()),
        "return_evaders": float(tail["return_evaders"].mean()),
        "first_capture_mean": float(tail["first_capture_step"].mean()),
        "first_capture_max": float(fc.iloc[lo:].max()) if n else math.nan,
        "capture_events_mean": float(tail["capture_events"].mean()),
        "capture_events_max": float(ce.iloc[lo:].max()) if n else math.nan,
        "success_rate": float(tail["success"].mean()),
        "episodes": float(n),
    }


def _runs_of(out: Path, exp: str, seeds: list[int]) -> dict[str, list[Path]]:
    """Run folders of each varied algorithm of exp1 / exp2 (one per seed that exists)."""
    res: dict[str, list[Path]] = {}
    for p, e in exp_pairs(exp):
        algo = p if exp == "exp1" else e
        res[algo] = [
            out / "runs" / run_name(p, e, s)
            for s in seeds
            if (out / "runs" / run_name(p, e, s) / "metrics.csv").is_file()
        ]
    return res


def _long(rows: Sequence[tuple[str, str, list[float], float | None]]) -> pd.DataFrame:
    recs = []
    for row, algo, values, ref in rows:
        m, lo, hi = bootstrap_ci(values)
        n = sum(1 for v in values if not math.isnan(v))
        recs.append(
            {
                "row": row,
                "algo": algo,
                "mean": m,
                "lo": lo,
                "hi": hi,
                "n_seeds": n,
                "paper": ref,
                "per_seed": json.dumps([None if math.isnan(v) else v for v in values]),
            }
        )
    return pd.DataFrame.from_records(recs)


def training_table(
    out: Path, exp: str, seeds: list[int], window: float, smooth: int
) -> pd.DataFrame:
    """Table 3 (exp1) or Table 4 (exp2)."""
    ref = paper.TABLE3 if exp == "exp1" else paper.TABLE4
    per_algo = {
        a: [training_stats(read_metrics(r), window, smooth) for r in runs]
        for a, runs in _runs_of(out, exp, seeds).items()
    }
    rows = []
    for key, _label in paper.TRAINING_ROWS:
        for a in ALGOS:
            rows.append((key, a, [s[key] for s in per_algo.get(a, [])], ref[key][a]))
    return _long(rows)


def eval_table(out: Path, exp: str, seeds: list[int]) -> pd.DataFrame:
    """Table 6 (exp4: exp1 policies) or Table 7 (exp5: exp2 policies), from stored evaluations."""
    train_exp = "exp1" if exp == "exp4" else "exp2"
    ref = paper.TABLE6 if exp == "exp4" else paper.TABLE7
    rate_key = "success_rate_pct" if exp == "exp4" else "escape_rate_pct"
    rows = []
    per: dict[str, list[tuple[float, float]]] = {}
    for p, e in exp_pairs(train_exp):
        algo = p if train_exp == "exp1" else e
        vals = []
        for s in seeds:
            path = out / "eval" / exp / f"{run_name(p, e, s)}.csv"
            if path.is_file():
                ev = pd.read_csv(path)
                rate = 100.0 * float(ev["success"].mean())
                vals.append(
                    (
                        rate if exp == "exp4" else 100.0 - rate,
                        float(ev["first_capture_step"].mean()),
                    )
                )
        per[algo] = vals
    for a in ALGOS:
        rows.append((rate_key, a, [v[0] for v in per[a]], ref[rate_key][a]))
    for a in ALGOS:
        rows.append(("first_capture_mean", a, [v[1] for v in per[a]], ref["first_capture_mean"][a]))
    return _long(rows)


def exp3_table(out: Path, seeds: list[int]) -> pd.DataFrame:
    """Steps to the first capture from Table 5's start, per exp1 pursuer algorithm."""
    rows = []
    for p, e in exp_pairs("exp1"):
        vals = []
        for s in seeds:
            path = out / "eval" / "exp3" / f"{run_name(p, e, s)}.json"
            if path.is_file():
                first = json.loads(path.read_text())["metrics"]["first_capture_step"]
                vals.append(math.nan if first is None else float(first))
        rows.append(("first_capture_step", p, vals, float(paper.EXP3_STEPS[p])))
    return _long(rows)


# ------------------------------------------------------------------------ rendering
ROW_LABELS: Mapping[str, str] = {
    **dict(paper.TRAINING_ROWS),
    "success_rate_pct": "Success rate of pursuers (%)",
    "escape_rate_pct": "Escape rate of the evader (%) (paper: 'success rate')",
    "first_capture_step": "Steps to the first capture (Table 5 start)",
}
EVAL_FRAMEWORK = {
    "exp4": [
        (
            "Critic framework of pursuers",
            {
                "imddpg": "Distributed",
                "maddpg": "Centralized",
                "a2maddpg": "Centralized based on AL",
            },
        ),
        ("Critic framework of evader", dict.fromkeys(ALGOS, "Centralized")),
    ],
    "exp5": [
        ("Critic framework of pursuers", dict.fromkeys(ALGOS, "Centralized")),
        (
            "Critic framework of evader",
            {
                "imddpg": "Distributed",
                "maddpg": "Centralized",
                "a2maddpg": "Centralized based on AL",
            },
        ),
    ],
}


def to_markdown(
    df: pd.DataFrame, extra_rows: list[tuple[str, dict[str, str]]] | None = None, digits: int = 2
) -> str:
    """Rows of the paper, a column pair (ours, paper) per algorithm."""
    head = (
        "| Comparison standard | "
        + " | ".join(f"{paper.LABELS[a]} (ours) | {paper.LABELS[a]} (paper)" for a in ALGOS)
        + " |"
    )
    sep = "|---" * (1 + 2 * len(ALGOS)) + "|"
    lines = [head, sep]
    for label, cells in extra_rows or []:
        lines.append(f"| {label} | " + " | ".join(f"{cells[a]} | {cells[a]}" for a in ALGOS) + " |")
    for row in dict.fromkeys(df["row"]):
        sub = df[df["row"] == row].set_index("algo")
        out_cells: list[str] = []
        for a in ALGOS:
            r = sub.loc[a]
            ours = fmt_ci(r["mean"], r["lo"], r["hi"], digits) + f" (n={int(r['n_seeds'])})"
            ref = r["paper"]
            out_cells.append(
                f"{ours} | {ref:g}" if ref is not None and not pd.isna(ref) else f"{ours} | —"
            )
        lines.append(f"| {ROW_LABELS.get(row, row)} | " + " | ".join(out_cells) + " |")
    return "\n".join(lines) + "\n"


def ordering(
    df: pd.DataFrame, row: str, higher_is_better: bool = True
) -> tuple[list[str], list[str]]:
    """(our ranking, the paper's ranking) of the algorithms on one row, best first."""
    sub = df[df["row"] == row].set_index("algo")
    ours = [a for a in ALGOS if not math.isnan(sub.loc[a, "mean"])]
    ours.sort(key=lambda a: sub.loc[a, "mean"], reverse=higher_is_better)
    ref = sorted(ALGOS, key=lambda a: sub.loc[a, "paper"], reverse=higher_is_better)
    return ours, ref


def ordering_sentence(df: pd.DataFrame, row: str, what: str, higher_is_better: bool = True) -> str:
    ours, ref = ordering(df, row, higher_is_better)
    lab = lambda xs: " > ".join(paper.LABELS[a] for a in xs)  # noqa: E731
    if len(ours) < len(ALGOS):
        return f"- {what}: not every algorithm has results yet (ours: {lab(ours) or 'none'})."
    if ours == ref:
        return f"- {what}: our ordering agrees with the paper's (best first: {lab(ref)})."
    return (
        f"- {what}: **our ordering differs from the paper's** — best first, ours {lab(ours)}; "
        f"the paper's {lab(ref)}."
    )


def write_table(df: pd.DataFrame, md: str, out: Path, name: str, title: str) -> None:
    df.to_csv(out / f"{name}.csv", index=False)
    (out / f"{name}.md").write_text(f"# {title}\n\n{md}")
