"""Tables 3, 4, 6, 7 and Experiment 3's steps: pure functions of stored run folders.

Each builder returns a pandas DataFrame in long form, one line per (row, algo): mean and IQM
over seeds, each with its 95 % stratified-bootstrap interval (``mean_lo``/``mean_hi``,
``iqm_lo``/``iqm_hi``), ``n_seeds`` (seeds with data), the paper's number, and the seeds
and per-seed values as JSON lists; ``to_markdown`` renders them beside the paper's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from pursuit.errors import UsageError
from pursuit.experiments import paper, stored
from pursuit.experiments.grid import exp_pairs, run_name
from pursuit.experiments.stats import estimates, fmt_ci
from pursuit.training.runs import DONE, read_metrics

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


def runs_of(out: Path, exp: str, seeds: list[int]) -> dict[str, list[tuple[int, Path]]]:
    """(seed, run folder) of each varied algorithm of exp1 / exp2, for the seeds whose run has
    finished: a run still training (or stopped half-way) has the metrics of its first
    episodes only, which are not what a training table or curve reports."""
    res: dict[str, list[tuple[int, Path]]] = {}
    for p, e in exp_pairs(exp):
        algo = p if exp == "exp1" else e
        res[algo] = [
            (s, out / "runs" / run_name(p, e, s))
            for s in seeds
            if (out / "runs" / run_name(p, e, s) / DONE).is_file()
        ]
    return res


#: One table cell before statistics: row key, algorithm, {seed: value}, the paper's number.
Cell = tuple[str, str, dict[int, float], float | None]


def _long(cells: Sequence[Cell]) -> pd.DataFrame:
    """Long form: mean and IQM with their intervals (one rliable pass), seeds, per-seed values."""
    ests = estimates([list(vals.values()) for _, _, vals, _ in cells])
    recs = []
    for (row, algo, vals, ref), e in zip(cells, ests):
        recs.append(
            {
                "row": row,
                "algo": algo,
                "mean": e.mean,
                "mean_lo": e.mean_lo,
                "mean_hi": e.mean_hi,
                "iqm": e.iqm,
                "iqm_lo": e.iqm_lo,
                "iqm_hi": e.iqm_hi,
                "n_seeds": e.n,
                "paper": ref,
                "seeds": json.dumps(list(vals)),
                "per_seed": json.dumps([None if math.isnan(v) else v for v in vals.values()]),
            }
        )
    return pd.DataFrame.from_records(recs)


def seed_values(df: pd.DataFrame, row: str, algo: str) -> list[float]:
    """Per-seed values of one cell (NaN where a seed has no data, e.g. no capture at all)."""
    sub = df[(df["row"] == row) & (df["algo"] == algo)]
    if sub.empty:
        return []
    return [math.nan if v is None else float(v) for v in json.loads(sub["per_seed"].iloc[0])]


def training_table(
    out: Path, exp: str, seeds: list[int], window: float, smooth: int
) -> pd.DataFrame:
    """Table 3 (exp1) or Table 4 (exp2)."""
    ref = paper.TABLE3 if exp == "exp1" else paper.TABLE4
    per_algo = {
        a: {s: training_stats(read_metrics(r), window, smooth) for s, r in runs}
        for a, runs in runs_of(out, exp, seeds).items()
    }
    cells: list[Cell] = []
    for key, _label in paper.TRAINING_ROWS:
        for a in ALGOS:
            vals = {s: st[key] for s, st in per_algo.get(a, {}).items()}
            cells.append((key, a, vals, ref[key][a]))
    return _long(cells)


#: The columns of a stored per-episode evaluation (``eval/exp4``, ``eval/exp5``) a table uses.
EPISODE_COLUMNS = ("success", "first_capture_step")


def eval_table(out: Path, exp: str, seeds: list[int]) -> pd.DataFrame:
    """Table 6 (exp4: exp1 policies) or Table 7 (exp5: exp2 policies), from stored evaluations."""
    train_exp = "exp1" if exp == "exp4" else "exp2"
    ref = paper.TABLE6 if exp == "exp4" else paper.TABLE7
    rate_key = "success_rate_pct" if exp == "exp4" else "escape_rate_pct"
    per: dict[str, dict[int, tuple[float, float]]] = {}
    for p, e in exp_pairs(train_exp):
        algo = p if train_exp == "exp1" else e
        vals = {}
        for s in seeds:
            path = out / "eval" / exp / f"{run_name(p, e, s)}.csv"
            if path.is_file():
                ev = stored.numbers(path, EPISODE_COLUMNS, "pursuit reproduce")
                rate = 100.0 * float(ev["success"].mean())
                vals[s] = (
                    rate if exp == "exp4" else 100.0 - rate,
                    float(ev["first_capture_step"].mean()),  # NaN: no capture in any episode
                )
        per[algo] = vals
    cells: list[Cell] = [
        (rate_key, a, {s: v[0] for s, v in per[a].items()}, ref[rate_key][a]) for a in ALGOS
    ]
    cells += [
        (
            "first_capture_mean",
            a,
            {s: v[1] for s, v in per[a].items()},
            ref["first_capture_mean"][a],
        )
        for a in ALGOS
    ]
    return _long(cells)


def exp3_table(out: Path, seeds: list[int]) -> pd.DataFrame:
    """Steps to the first capture from Table 5's start, per exp1 pursuer algorithm."""
    cells: list[Cell] = []
    for p, e in exp_pairs("exp1"):
        vals = {}
        for s in seeds:
            path = out / "eval" / "exp3" / f"{run_name(p, e, s)}.json"
            if path.is_file():
                vals[s] = _first_capture(path)
        cells.append(("first_capture_step", p, vals, float(paper.EXP3_STEPS[p])))
    return _long(cells)


def _first_capture(path: Path) -> float:
    """``metrics.first_capture_step`` of an exp3 evaluation's JSON (NaN: no capture)."""
    data = stored.read_json(path)
    metrics = data.get("metrics") if isinstance(data, dict) else None
    if not isinstance(metrics, dict) or "first_capture_step" not in metrics:
        raise UsageError(
            f"{path}: no metrics.first_capture_step (not as pursuit reproduce writes it)"
        )
    first = metrics["first_capture_step"]
    if first is None:
        return math.nan
    if type(first) not in (int, float) or not 0 <= first < math.inf:
        raise UsageError(
            f"{path}: metrics.first_capture_step is {json.dumps(first)}; allowed: a number "
            ">= 0 or null (not as pursuit reproduce writes it)"
        )
    return float(first)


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
    """Rows of the paper, a column pair (ours, paper) per algorithm; each row's mean over
    seeds, then its IQM on a line of its own (the paper gives means only)."""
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
        means: list[str] = []
        iqms: list[str] = []
        for a in ALGOS:
            r = sub.loc[a]
            n = f" (n={int(r['n_seeds'])})"
            ref = r["paper"]
            ref_s = f"{ref:g}" if ref is not None and not pd.isna(ref) else "—"
            means.append(f"{fmt_ci(r['mean'], r['mean_lo'], r['mean_hi'], digits)}{n} | {ref_s}")
            iqms.append(f"{fmt_ci(r['iqm'], r['iqm_lo'], r['iqm_hi'], digits)}{n} | ")
        label = ROW_LABELS.get(row, row)
        lines.append(f"| {label}: mean | " + " | ".join(means) + " |")
        lines.append(f"| {label}: IQM | " + " | ".join(iqms) + " |")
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
