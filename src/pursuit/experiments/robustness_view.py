"""``robustness.md`` and ``robustness.png``/``.pdf``: pure functions of ``robustness.csv``.

Every number is a mean over the training seeds of one algorithm with a 95 % interval over
seeds (:func:`pursuit.experiments.stats.mean_intervals`; none with one seed).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pursuit.experiments import paper, stored
from pursuit.experiments.figures import COLORS
from pursuit.experiments.players import METRICS
from pursuit.experiments.robustness import COLUMNS, FAMILIES, SIDES
from pursuit.experiments.stats import fmt_ci, mean_intervals
from pursuit.policies.perturb import PGD_KINDS

#: Panel order: the families, the worst attack right after the attacks.
ORDER = (*FAMILIES[:6], "attack_worst", "shift")
#: Per family: what its level is (axis label and table heading).
LEVEL = {
    "obs_noise": "σ (km, km/s)",
    "ray_noise": "σ (km)",
    "ray_dropout": "p",
    "action_noise": "σ (force)",
    "attack_sample": "ε (scaled)",
    "attack_pgd": "ε (scaled)",
    "attack_worst": "ε (scaled)",
    "shift": "value",
}
DESCRIBE = {
    "clean": "no perturbation: the reference of every family",
    "obs_noise": "Gaussian noise on own velocity, own position and relative positions",
    "ray_noise": "Gaussian noise on the range readings, clipped to [0, L]",
    "ray_dropout": "each reading independently reads L (nothing seen) with probability p",
    "action_noise": "Gaussian noise on the force command before clipping to [-1, 1]",
    "attack_sample": "Algorithm 1 at test time: of N_a noisy copies, the one minimising Q'",
    "attack_pgd": "ℓ∞ PGD on the scaled observation",
    "attack_worst": "per run and ε, the worst of the attacks above (robust-RL practice)",
    "shift": "the world changed for both sides",
}
AGGREGATED = (
    "success_rate",
    "first_capture_step",
    "collision_rate_pursuers",
    "collision_rate_evaders",
)


def _variant(v: str, row: Mapping[str, Any]) -> str | None:
    if row["family"] == "attack_pgd":
        return None if v in PGD_KINDS else f"one of {', '.join(PGD_KINDS)} (attack_pgd's objective)"
    if row["family"] == "shift":
        return None if v else "a scenario field (the one shift changed)"
    return None if v == "" else f"empty (a {row['family']} row has no variant)"


#: What ``worst_of`` names in an attack_worst row: the attack (and PGD objective) that was
#: worst (:func:`pursuit.experiments.robustness.with_worst_case`).
WORST_OF = ("attack_sample", *(f"attack_pgd:{k}" for k in PGD_KINDS))


def _worst_of(v: str, row: Mapping[str, Any]) -> str | None:
    if row["family"] == "attack_worst":
        return None if v in WORST_OF else f"one of {', '.join(WORST_OF)} (the worst attack)"
    return None if v == "" else f"empty (a {row['family']} row names no worst attack)"


#: ``robustness.csv`` as :func:`write_robustness` writes it.
TABLE = stored.Table(
    COLUMNS,
    "pursuit robustness",
    kinds={"level": "float", "seed": "int?", "episodes": "int"} | dict.fromkeys(METRICS, "float"),
    checks={
        "family": stored.one_of(("clean", *FAMILIES, "attack_worst")),
        "variant": _variant,
        "level": stored.nonneg,
        "algorithm": stored.name,
        "seed": stored.seed,
        "run": stored.name,
        "side": stored.one_of(tuple(SIDES)),
        "opponent": stored.name,
        "episodes": stored.positive,
        "success_rate": stored.rate,
        "first_capture_step": stored.nan_or_nonneg,
        "capture_events": stored.nonneg,
        "return_pursuers": stored.finite,
        "return_evaders": stored.finite,
        "collision_rate_pursuers": stored.rate,
        "collision_rate_evaders": stored.rate,
        "worst_of": _worst_of,
    },
)


def read_robustness(path: str | Path) -> pd.DataFrame:
    """``robustness.csv`` back as written (empty text cells stay empty strings), checked:
    one not as :func:`write_robustness` writes it (a column missing, a row cut short, an
    unknown family, a rate outside [0, 1], ...) is a UsageError naming the file, the line,
    the column, the value and what is allowed."""
    return TABLE.read(path)


def aggregate(df: pd.DataFrame) -> pd.DataFrame:
    """Per (family, variant, level, algorithm): ``seeds`` and, for each aggregated metric,
    its mean over seeds and the interval (``<metric>``, ``_lo``, ``_hi``)."""
    recs, cells = [], []
    for (fam, var, lvl, algo), g in df.groupby(
        ["family", "variant", "level", "algorithm"], sort=False
    ):
        rec = {"family": fam, "variant": var, "level": lvl, "algorithm": algo, "seeds": len(g)}
        cells += [g[m].tolist() for m in AGGREGATED]
        if fam == "attack_worst":
            counts = g["worst_of"].value_counts()
            rec["worst_of"] = ", ".join(f"{k} ×{v}" for k, v in counts.items())
        recs.append(rec)
    got = iter(mean_intervals(cells))
    for rec in recs:
        for m in AGGREGATED:
            rec[m], rec[f"{m}_lo"], rec[f"{m}_hi"] = next(got)
    return pd.DataFrame.from_records(recs)


def panels(df: pd.DataFrame) -> list[tuple[str, str]]:
    """(family, variant) of every panel and table section present, in :data:`ORDER`."""
    seen = list(dict.fromkeys(zip(df["family"], df["variant"])))
    return [p for f in ORDER for p in seen if p[0] == f]


def _label(algo: str) -> str:
    return paper.LABELS.get(algo, algo)


def _title(family: str, variant: str) -> str:
    return f"{family}: {variant}" if variant else family


def _cell(r: pd.Series, m: str, digits: int = 3) -> str:
    return fmt_ci(r[m], r[f"{m}_lo"], r[f"{m}_hi"], digits)


def robustness_table(df: pd.DataFrame, agg: pd.DataFrame | None = None) -> str:
    """``robustness.md``: the clean reference, a table per family (and variant), then the
    comparisons of the algorithms (P(X > Y) over seeds); ``agg``: :func:`aggregate` of
    ``df``, if already computed."""
    agg = aggregate(df) if agg is None else agg
    side = str(df["side"].iloc[0]) if len(df) else "?"
    opp = ", ".join(dict.fromkeys(df["opponent"]))
    lines = [
        f"# Robustness of the {side} under test-time perturbation",
        "",
        f"Opponent: {opp}. {int(df['episodes'].max()) if len(df) else 0} paired episodes per "
        "evaluation (the same starts for every policy and level). Mean over training seeds "
        "[95 % bootstrap interval over seeds; none with one seed]. Only the "
        f"{side} are perturbed, except in `shift`. Success rate: the share of episodes with a "
        "capture (higher is better for pursuers, lower for evaders).",
    ]
    head = (
        "| {lv} | algorithm | seeds | success rate | first capture step | "
        "collision rate, pursuers | collision rate, evaders |{extra}"
    )
    for fam, var in [("clean", "")] + [p for p in panels(df) if p[0] != "clean"]:
        rows = agg[(agg["family"] == fam) & (agg["variant"] == var)]
        if rows.empty:
            continue
        worst = fam == "attack_worst"
        lines += ["", f"## {_title(fam, var)}", "", DESCRIBE.get(fam, "") + ".", ""]
        lines.append(
            head.format(lv=LEVEL.get(fam, "level"), extra=" worst attack (runs) |" if worst else "")
        )
        lines.append("|" + "---|" * (8 if worst else 7))
        for _, r in rows.sort_values(["level"], kind="stable").iterrows():
            cells = [f"{r['level']:g}", _label(r["algorithm"]), str(r["seeds"])]
            cells += [_cell(r, m, 1 if m == "first_capture_step" else 3) for m in AGGREGATED]
            if worst:
                cells.append(str(r["worst_of"]))
            lines.append("| " + " | ".join(cells) + " |")
    lines += _notes(df)
    from pursuit.experiments.report_robust import comparisons_md  # it builds on this module

    lines += comparisons_md(df)
    return "\n".join(lines) + "\n"


def _notes(df: pd.DataFrame) -> list[str]:
    """Algorithms without rows in some family (the attacks skip scripted victims)."""
    algos = list(dict.fromkeys(df["algorithm"]))
    notes = []
    for fam, var in panels(df):
        have = set(df[(df["family"] == fam) & (df["variant"] == var)]["algorithm"])
        missing = [a for a in algos if a not in have]
        if missing:
            why = " (no networks to attack)" if fam.startswith("attack") else ""
            notes.append(f"- {_title(fam, var)}: not evaluated for {', '.join(missing)}{why}")
    return ["", "## Notes", "", *notes] if notes else []


def _color(algo: str, k: int) -> str:
    return COLORS.get(algo, f"C{(k + 3) % 10}")


def _panel(ax: Axes, agg: pd.DataFrame, clean: pd.DataFrame, fam: str, var: str) -> None:
    rows = agg[(agg["family"] == fam) & (agg["variant"] == var)]
    for k, algo in enumerate(dict.fromkeys(agg["algorithm"])):
        r = rows[rows["algorithm"] == algo].sort_values("level")
        color = _color(algo, k)
        ref = clean[clean["algorithm"] == algo]["success_rate"]
        if len(ref):
            ax.axhline(float(ref.iloc[0]), color=color, lw=0.9, ls="--", alpha=0.7)
        if r.empty:
            continue
        n = int(r["seeds"].max())
        x, y = r["level"].to_numpy(float), r["success_rate"].to_numpy(float)
        ax.plot(x, y, "o-", color=color, lw=1.4, ms=3.5, label=f"{_label(algo)} (n={n})")
        lo, hi = r["success_rate_lo"].to_numpy(float), r["success_rate_hi"].to_numpy(float)
        if not np.isnan(lo).all():
            ax.fill_between(x, lo, hi, color=color, alpha=0.2, lw=0)
    ax.set_title(_title(fam, var), fontsize=9)
    ax.set_xlabel(var if fam == "shift" else LEVEL.get(fam, "level"), fontsize=8)
    ax.set_ylabel("success rate", fontsize=8)
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=7)


def robustness_figure(df: pd.DataFrame, agg: pd.DataFrame | None = None) -> Figure:
    """Success rate against level, a panel per family (and variant), a line per algorithm
    (mean over seeds, 95 % band over seeds); dashed: each algorithm's clean success rate."""
    agg = aggregate(df) if agg is None else agg
    clean = agg[agg["family"] == "clean"]
    shown = [p for p in panels(df) if p[0] != "clean"] or [("clean", "")]
    cols = min(4, len(shown))
    rows = math.ceil(len(shown) / cols)
    fig = Figure(figsize=(3.4 * cols, 2.8 * rows + 0.6), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    for k, (fam, var) in enumerate(shown):
        _panel(fig.add_subplot(rows, cols, k + 1), agg, clean, fam, var)
    fig.axes[0].legend(fontsize=7)
    side = str(df["side"].iloc[0]) if len(df) else ""
    fig.suptitle(
        f"Robustness of the {side}: success rate under test-time perturbation "
        "(dashed: unperturbed)",
        fontsize=10,
    )
    return fig


def write_robustness(df: pd.DataFrame, out: str | Path, name: str = "robustness") -> list[Path]:
    """Write ``<name>.csv`` and build the table and figure from it; returns the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv = out / f"{name}.csv"
    df[list(COLUMNS)].to_csv(csv, index=False)
    return [csv, *rebuild_robustness(out, name)]


def rebuild_robustness(out: str | Path, name: str = "robustness") -> list[Path]:
    """``<name>.md`` and ``<name>.png``/``.pdf`` from ``out/<name>.csv`` alone."""
    out = Path(out)
    df = read_robustness(out / f"{name}.csv")
    paths = [out / f"{name}.md", out / f"{name}.png", out / f"{name}.pdf"]
    agg = aggregate(df)
    paths[0].write_text(robustness_table(df, agg))
    fig = robustness_figure(df, agg)
    for p in paths[1:]:
        fig.savefig(p)
    return paths
