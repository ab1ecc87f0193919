"""The report's sections on the paper's robustness claim: robustness, cross-play, the ablation
and the readings — pure functions of the files under ``OUT/eval`` (never evaluates).

Every number is a mean over training seeds with a 95 % stratified-bootstrap interval over
seeds, and every comparison of two algorithms is P(X > Y) over their seeds with its interval
and verdict (:mod:`pursuit.experiments.stats`), as in the Claims table. Collision rates stand
beside every success rate: the UAVs this game models should not fly into threat zones.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from pursuit.experiments import paper, stats, stored
from pursuit.experiments.grid import SENSITIVITY_EPS, SENSITIVITY_SIGMA, Cell, cells
from pursuit.experiments.stats import fmt_ci

LABEL = paper.LABELS
#: (eval CSV column, heading, per-episode share → %) of a paired-evaluation table.
EVAL_COLS = (
    ("success", "Success rate of pursuers (%)", 100.0),
    ("first_capture_step", "First capture (steps)", 1.0),
    ("collided_pursuers", "Pursuer collision rate (%)", 100.0),
    ("collided_evaders", "Evader collision rate (%)", 100.0),
)
PAPER_PAIRS = (("a2maddpg", "maddpg"), ("maddpg", "imddpg"), ("a2maddpg", "imddpg"))


# ------------------------------------------------------------------ shared pieces
def per_seed(
    folder: Path, cell: Cell, seeds: Sequence[int], column: str, scale: float
) -> list[float]:
    """One value per seed with an evaluation: the mean of ``column`` over its episodes."""
    vals = []
    for s in seeds:
        path = folder / f"{cell.name(s)}.csv"
        if path.is_file():
            x = stored.numbers(path, [column], "pursuit reproduce")[column].to_numpy(np.float64)
            vals.append(scale * float(np.nanmean(x)) if np.isfinite(x).any() else math.nan)
    return vals


def _texts(cells: Sequence[Sequence[float]], digits: int = 1) -> list[str]:
    """ "mean [lo, hi] (n=…)" of each cell's seeds, all in one bootstrap call."""
    return [
        fmt_ci(e.mean, e.mean_lo, e.mean_hi, digits) + f" (n={e.n})" if e.n else "—"
        for e in stats.estimates(list(cells))
    ]


#: (what, X, Y, per-algorithm seed values) of one comparison to make, and its result.
Todo = tuple[str, str, str, dict[str, list[float]]]
Comparison = tuple[str, str, str, stats.Improvement]


def _compare_all(todo: Sequence[Todo], higher: bool = True) -> list[Comparison]:
    """(what, X, Y, P(X > Y)) for each (what, X, Y, values) whose two sides have seeds, in
    one :func:`stats.improvements` call (an interval depends on its own seeds alone, so the
    result is the same as one call per measure, in a fraction of the time)."""
    return _compare_groups([todo], higher)[0]


def _compare_groups(
    groups: Sequence[Sequence[Todo]], higher: bool = True
) -> list[list[Comparison]]:
    """:func:`_compare_all` of each group (a table's comparisons), all in one bootstrap
    call, handed back group by group."""
    sign = 1.0 if higher else -1.0
    have = [
        (g, *t) for g, todo in enumerate(groups) for t in todo if t[3].get(t[1]) and t[3].get(t[2])
    ]
    imps = stats.improvements(
        [(sign * np.asarray(v[x]), sign * np.asarray(v[y])) for _, _, x, y, v in have]
    )
    out: list[list[Comparison]] = [[] for _ in groups]
    for (g, w, x, y, _), imp in zip(have, imps):
        out[g].append((w, x, y, imp))
    return out


def _p(imp: stats.Improvement) -> str:
    text = f"{fmt_ci(imp.p, imp.lo, imp.hi, 2)} {imp.n_x}/{imp.n_y}"
    return f"{text} **{imp.verdict}**" if imp.verdict != "inconclusive" else text


def _rows(comparisons: Sequence[tuple[str, str, str, stats.Improvement]]) -> list[str]:
    """Table rows "what | X > Y | P(X > Y) [CI] | seeds | verdict"."""
    rows = []
    for what, x, y, imp in comparisons:
        v = f"**{imp.verdict}**" if imp.verdict != "inconclusive" else imp.verdict
        rows.append(
            f"| {what} | {LABEL.get(x, x)} > {LABEL.get(y, y)} | "
            f"{fmt_ci(imp.p, imp.lo, imp.hi, 2)} | {imp.n_x} / {imp.n_y} | {v} |"
        )
    return rows


CLAIM_HEAD = (
    "| Measure | Comparison | P(X > Y) [95 % CI] | Seeds X / Y | Verdict |\n|---|---|---|---|---|"
)


@functools.lru_cache(maxsize=64)
def _null_rate(n_x: int, n_y: int) -> float:
    return stats.null_calibration(n_x, n_y).rate


def calibration_note(comparisons: Sequence[tuple[str, str, str, stats.Improvement]]) -> str:
    """What the verdicts can carry at these seed counts (see the Claims section)."""
    counts = sorted({(c[3].n_x, c[3].n_y) for c in comparisons if min(c[3].n_x, c[3].n_y) > 1})
    if not counts:
        return ""
    parts = [f"{nx} vs {ny} seeds: {100 * _null_rate(nx, ny):.1f} %" for nx, ny in counts]
    return (
        "Were the two algorithms of a comparison equally good, this share of such comparisons "
        "would still get a verdict (a calibrated 95 % interval: 5 %) — "
        + "; ".join(parts)
        + ". Read a verdict at few seeds with that in mind.\n"
    )


def _verdicts(comparisons: Sequence[tuple[str, str, str, stats.Improvement]]) -> dict[str, int]:
    out = {"supported": 0, "contradicted": 0, "inconclusive": 0}
    for c in comparisons:
        out[c[3].verdict] += 1
    return out


# ------------------------------------------------------------------ robustness
def robust_values(
    df: pd.DataFrame, family: str, variant: str, level: float
) -> dict[str, list[float]]:
    """Per algorithm, the per-seed success rates of one perturbation level."""
    sub = _level_rows(df, family, variant, level)
    return {a: g["success_rate"].astype(float).tolist() for a, g in sub.groupby("algorithm")}


def _level_rows(df: pd.DataFrame, family: str, variant: str, level: float) -> pd.DataFrame:
    """The rows of one perturbation level (one per run and opponent)."""
    return df[
        (df["family"] == family) & (df["variant"] == variant) & np.isclose(df["level"], level)
    ]


def _higher(df: pd.DataFrame) -> bool:
    """Whether a higher success rate is better for the perturbed side (the pursuers')."""
    return str(df["side"].iloc[0]) == "pursuers" if len(df) else True


def robust_section(out: Path) -> str:
    """The robustness tables and figures of each side, and the claims under perturbation."""
    from pursuit.experiments.robustness_view import (
        aggregate,
        read_robustness,
        robustness_figure,
        robustness_table,
    )

    folder, dest = out / "eval" / "robust", out / "robust"
    parts = []
    for side in ("pursuers", "evaders"):
        path = folder / f"{side}.csv"
        if not path.is_file():
            continue
        df = read_robustness(path)
        agg = aggregate(df)
        dest.mkdir(exist_ok=True)
        (dest / f"{side}.md").write_text(robustness_table(df, agg))
        fig = robustness_figure(df, agg)
        for ext in ("png", "pdf"):
            fig.savefig(dest / f"{side}.{ext}")
        higher = side == "pursuers"
        comps, lines = [], []
        for what, got in robust_comparisons(df, PAPER_PAIRS):
            comps += got
            by_pair = {(x, y): imp for _, x, y, imp in got}
            cells_md = [_p(by_pair[p]) if p in by_pair else "—" for p in PAPER_PAIRS]
            lines.append(f"| {what} | " + " | ".join(cells_md) + " |")
        count = _verdicts(comps)
        head = " | ".join(f"{LABEL[x]} > {LABEL[y]}" for x, y in PAPER_PAIRS)
        parts.append(
            f"\n### {side.capitalize()} under test-time perturbation\n\n"
            f"Only the {side} are perturbed (except `shift`), against the opponents they trained "
            f"with; success is the pursuers' capture rate ({'higher' if higher else 'lower'} is "
            f"better for the {side}). Full tables: [robust/{side}.md](robust/{side}.md); "
            f"CSV: [eval/robust/{side}.csv](eval/robust/{side}.csv).\n\n"
            f"![robustness of the {side}](robust/{side}.png)\n\n"
            f"The paper's orderings, tested under each family's strongest level and under the "
            f"worst attack at each ε: P(X > Y) [95 % CI] and the seeds of X/Y "
            f"({count['supported']} supported, {count['contradicted']} contradicted, "
            f"{count['inconclusive']} inconclusive). "
            + calibration_note(comps)
            + f"\n| Measure | {head} |\n|---|---|---|---|\n"
            + "\n".join(lines)
            + "\n"
        )
        changes = changes_md(df, [p for p in PAPER_PAIRS if {*p} <= set(df["algorithm"])])
        if changes:
            parts.append(f"\n**Does it degrade less?** {changes}")
    if not parts:
        return ""
    return "\n## Robustness — policies under test-time perturbation\n" + "".join(parts)


def robust_comparisons(
    df: pd.DataFrame, pairs: Sequence[tuple[str, str]]
) -> list[tuple[str, list[tuple[str, str, str, stats.Improvement]]]]:
    """Per measure (the clean policy, each family's strongest level, the worst attack at each
    ε), P(X > Y) over seeds for each pair (X, Y) of ``pairs`` that has seeds on both sides;
    "better" is the perturbed side's: more captures for pursuers, fewer for evaders."""
    higher = _higher(df)
    measures = _robust_measures(df)
    todo = [[(what, x, y, robust_values(df, *key)) for x, y in pairs] for what, key in measures]
    return [(what, got) for (what, _), got in zip(measures, _compare_groups(todo, higher))]


def robust_changes(
    df: pd.DataFrame, family: str, variant: str, level: float
) -> dict[str, list[float]]:
    """Per algorithm, each seed's change in success rate at one perturbation level from its
    own unperturbed evaluation (perturbed − clean; both play the same episodes, so the
    difference is paired within the seed). A run without a clean row gives NaN (left out)."""
    key = ["run", "opponent"]
    clean = df[df["family"] == "clean"].drop_duplicates(key).set_index(key)["success_rate"]
    sub = _level_rows(df, family, variant, level)
    out = {}
    for algo, g in sub.groupby("algorithm"):
        base = clean.astype(float).reindex(pd.MultiIndex.from_frame(g[key])).to_numpy()
        out[str(algo)] = (g["success_rate"].astype(float).to_numpy() - base).tolist()
    return out


#: (measure, per-algorithm per-seed changes, the comparisons of those changes).
ChangeRow = tuple[str, dict[str, list[float]], list[Comparison]]


def robust_change_comparisons(
    df: pd.DataFrame, pairs: Sequence[tuple[str, str]]
) -> tuple[list[ChangeRow], list[str]]:
    """Does a policy *degrade less*? Per perturbed measure (each family's strongest level,
    the worst attack at each ε), each seed's change from its own clean success
    (:func:`robust_changes`) and P(X's change is better than Y's) — a smaller loss of
    captures for pursuers, a smaller rise for evaders — for each pair with seeds on both
    sides. Measures that change no seed's success at all (a shift to the game as trained,
    such as ``obstacle_speed = 0``) are handed back apart, by name, not compared."""
    higher = _higher(df)
    kept, same = [], []
    for what, key in _robust_measures(df):
        if key[0] == "clean":
            continue
        changes = robust_changes(df, *key)
        if all(v == 0.0 for vals in changes.values() for v in vals):
            same.append(what)
        else:
            kept.append((what, changes))
    todo = [[(what, x, y, ch) for x, y in pairs] for what, ch in kept]
    got = _compare_groups(todo, higher)
    return [(what, ch, g) for (what, ch), g in zip(kept, got)], same


def changes_md(df: pd.DataFrame, pairs: Sequence[tuple[str, str]]) -> str:
    """The "degrades less" table: per measure, each algorithm's mean change in success rate
    (percentage points, 95 % interval over seeds) and P(X > Y) of the changes per pair."""
    rows, same = robust_change_comparisons(df, pairs)
    if not rows or not pairs:
        return ""
    have = set(df["algorithm"].astype(str))
    algos = [a for a in (*paper.ALGOS, *sorted(have)) if a in have]
    algos = list(dict.fromkeys(algos))
    texts = iter(_texts([[100.0 * v for v in ch.get(a, [])] for _, ch, _ in rows for a in algos]))
    higher = _higher(df)
    comps = [c for _, _, got in rows for c in got]
    count = _verdicts(comps)
    head = [f"{LABEL.get(a, a)}: change (points)" for a in algos]
    head += [f"{LABEL.get(x, x)} > {LABEL.get(y, y)}" for x, y in pairs]
    lines = [
        "| Measure | " + " | ".join(head) + " |",
        "|---|" + "---|" * len(head),
    ]
    for what, _, got in rows:
        by_pair = {(x, y): imp for _, x, y, imp in got}
        cells = [next(texts) for _ in algos]
        cells += [_p(by_pair[p]) if p in by_pair else "—" for p in pairs]
        lines.append(f"| {what} | " + " | ".join(cells) + " |")
    note = (
        f" {', '.join(same)}: no seed's success changed (the game as trained); not compared."
        if same
        else ""
    )
    return (
        "A policy that captures less unperturbed can also capture less under error and still "
        "lose less: *more robust* may mean *degrades less*. Per seed, the change in success "
        "rate from its own unperturbed evaluation (the same episodes; percentage points, "
        f"{'a loss of captures is negative' if higher else 'a rise in captures is positive'}),"
        " its mean over seeds [95 % CI], and P(X > Y): the probability that the perturbation "
        "costs a seed of X less (or helps it more) than a seed of Y "
        f"({count['supported']} supported, {count['contradicted']} contradicted, "
        f"{count['inconclusive']} inconclusive). A policy with little to lose (pursuers that "
        "rarely capture, an evader nearly always caught) gains here: read it beside the levels."
        + note
        + "\n\n"
        + "\n".join(lines)
        + "\n"
    )


def comparison_pairs(algos: Sequence[str]) -> list[tuple[str, str]]:
    """The paper's orderings among ``algos``, then every other pair in their order."""
    have = list(dict.fromkeys(algos))
    pairs = [(x, y) for x, y in PAPER_PAIRS if x in have and y in have]
    seen = {frozenset(p) for p in pairs}
    for i, x in enumerate(have):
        for y in have[i + 1 :]:
            if frozenset((x, y)) not in seen:
                pairs.append((x, y))
    return pairs


def comparisons_md(df: pd.DataFrame) -> list[str]:
    """The "Comparisons" section of a robustness table: one row per measure and pair of
    algorithms (none with fewer than two algorithms)."""
    pairs = comparison_pairs(df["algorithm"].astype(str).tolist())
    comps = [c for _, got in robust_comparisons(df, pairs) for c in got] if pairs else []
    if not comps:
        return []
    count = _verdicts(comps)
    changes = changes_md(df, pairs).rstrip()
    return [
        "",
        "## Comparisons",
        "",
        "P(X > Y): the probability that a training seed of X is more robust than one of Y "
        "(the perturbed side's view), with its 95 % interval over seeds, under the clean "
        "policy, each family's strongest level and the worst attack at each ε; *supported* "
        "when the interval lies above 0.5, *contradicted* below "
        f"({count['supported']} supported, {count['contradicted']} contradicted, "
        f"{count['inconclusive']} inconclusive). " + calibration_note(comps).rstrip(),
        "",
        CLAIM_HEAD,
        *_rows(comps),
    ] + (["", "## Degradation from the unperturbed policy", "", changes] if changes else [])


def _robust_measures(df: pd.DataFrame) -> list[tuple[str, tuple[str, str, float]]]:
    """(label, (family, variant, level)): the clean policy, each family's strongest level
    (each attack's too: a critic-free attack such as MAD tells a weak critic guiding the
    attacker apart from a policy that is hard to fool), and the worst attack at each ε > 0."""
    out = [("clean", ("clean", "", 0.0))]
    for (fam, var), g in df.groupby(["family", "variant"], sort=False):
        if fam == "clean":
            continue
        levels = sorted(set(g["level"].astype(float)))
        if fam == "attack_worst":
            out += [(f"worst attack, ε = {lv:g}", (fam, var, lv)) for lv in levels if lv > 0]
        elif fam == "shift":
            out += [(f"shift {var} = {lv:g}", (fam, var, lv)) for lv in levels]
        elif levels:
            name = f"{fam}: {var}" if var else fam
            out.append((f"{name} {levels[-1]:g}", (fam, var, levels[-1])))
    return out


# ------------------------------------------------------------------ cross-play
def crossplay_section(out: Path) -> str:
    from pursuit.experiments.crossplay import (
        crossplay_figure,
        crossplay_matrix,
        crossplay_table,
        read_crossplay,
    )

    path = out / "eval" / "crossplay" / "crossplay.csv"
    if not path.is_file():
        return ""
    df = read_crossplay(path)
    mat = crossplay_matrix(df)
    md = crossplay_table(df, mat)
    dest = out / "crossplay"
    dest.mkdir(exist_ok=True)
    (dest / "crossplay.md").write_text(md)
    crossplay_figure(df, mat).savefig(dest / "crossplay.png")
    md = md.split("\n", 1)[1] if md.startswith("#") else md
    md = md.split("\n## Every pair")[0]  # the per-pair table stays in crossplay.md
    comps = crossplay_claims(df)
    rows = [
        f"| {w} | {LABEL.get(x, x)} > {LABEL.get(y, y)} | {_p(imp)} |" for w, x, y, imp in comps
    ]
    return (
        "\n## Cross-play — who beats whom\n\nEvery pursuer policy (exp1 runs of every seed, "
        "and the scripted players) against every evader policy (exp2 runs, scripted players), "
        "on the same paired episodes. Training opponents were MADDPG: cross-play shows whether "
        "a policy holds against opponents it never met. CSV: "
        "[eval/crossplay/crossplay.csv](eval/crossplay/crossplay.csv).\n\n"
        "![cross-play](crossplay/crossplay.png)\n"
        + md.replace("\n## ", "\n### ")
        + "\nEvery pair: [crossplay/crossplay.md](crossplay/crossplay.md). The "
        "paper's orderings on the mean over all opponents (a pursuer seed's mean success over "
        "every evader policy; an evader seed's mean escape over every pursuer policy): P(X > Y) "
        "[95 % CI] and the seeds of X/Y. "
        + calibration_note(comps)
        + "\n| Measure | Comparison | P(X > Y) |\n|---|---|---|\n"
        + "\n".join(rows)
        + "\n"
    )


#: (side, what is ranked) of the cross-play comparisons: a pursuer seed's mean success over
#: every evader policy, an evader seed's mean escape (1 - success) over every pursuer policy.
CROSSPLAY_MEASURES = (
    ("pursuers", "pursuers' success, all opponents"),
    ("evaders", "evaders' escape, all opponents"),
)


def crossplay_seed_means(df: pd.DataFrame, side: str) -> dict[str, list[float]]:
    """Per algorithm of ``side`` with trained seeds (not the scripted players), each seed's
    mean over all its opponents: the pursuers' success rate, or the evaders' escape rate."""
    algo, seed = f"{side}_algorithm", f"{side}_seed"
    if algo not in df:
        return {}
    learned = df[df[seed].notna()]
    means = {a: g.groupby(side)["success_rate"].mean() for a, g in learned.groupby(algo)}
    return {a: (m if side == "pursuers" else 1.0 - m).tolist() for a, m in means.items()}


def crossplay_claims(df: pd.DataFrame) -> list[tuple[str, str, str, stats.Improvement]]:
    """(measure, X, Y, P(X > Y)) for the paper's orderings in cross-play, on each side."""
    todo = []
    for side, what in CROSSPLAY_MEASURES:
        values = crossplay_seed_means(df, side)
        values = {a: v for a, v in values.items() if a in paper.ALGOS}
        todo += [(what, x, y, values) for x, y in PAPER_PAIRS]
    return _compare_all(todo)


# ------------------------------------------------------------------ ablation
def ablation_section(out: Path, seeds: Sequence[int]) -> str:
    folder = out / "eval" / "ablation"
    if not folder.is_dir():
        return ""
    base = [c for c in cells("ablation") if not c.tag]
    lines = [
        "| Variant | What it adds to MADDPG | "
        + " | ".join(h for _, h, _ in EVAL_COLS)
        + " | Worst attack, ε = 0.1: success (%) |",
        "|---" * (3 + len(EVAL_COLS)) + "|",
    ]
    from pursuit.algos.variants import VARIANTS

    robust = _robust_frame(out)
    at = robust_values(robust, "attack_worst", "", 0.1) if robust is not None else {}
    clean: dict[str, list[float]] = {}
    worst: dict[str, list[float]] = {}
    table = []
    for c in base:
        vals = [per_seed(folder, c, seeds, col, k) for col, _, k in EVAL_COLS]
        clean[c.pursuers] = vals[0]
        worst[c.pursuers] = [100.0 * v for v in at.get(c.pursuers, [])]
        table.append((c, [*vals, worst[c.pursuers]]))
    texts = iter(_texts([v for _, vals in table for v in vals]))
    for c, vals in table:
        cells_md = " | ".join(next(texts) for _ in vals)
        lines.append(f"| {LABEL[c.pursuers]} | {VARIANTS[c.pursuers].summary} | {cells_md} |")
    under = "success under the worst attack, ε = 0.1"
    pairs = [(p, "maddpg") for p in ("a2maddpg-sa", "a2maddpg-al", "maddpg-noise", "a2maddpg")]
    pairs.append(("a2maddpg-sa", "maddpg-noise"))
    comps = _compare_all(
        [("clean success", x, y, clean) for x, y in pairs]
        + [(under, x, y, worst) for x, y in pairs]
    )
    claim_rows = _rows(comps)
    return (
        "\n## Ablation — which part of A2-MADDPG does the work\n\nPursuers of each variant "
        "against their own MADDPG evaders, on the paired test episodes; the worst-attack "
        "column comes from the robustness suite ([robust/pursuers.md](robust/pursuers.md)). "
        "Each variant differs from MADDPG only where its name says (tested bit for bit).\n\n"
        + "\n".join(lines)
        + "\n\nEach part against MADDPG, and the state attack against plain noise of its "
        f"scale. {calibration_note(comps)}\n{CLAIM_HEAD}\n"
        + "\n".join(claim_rows)
        + "\n"
        + _sensitivity(out, seeds)
    )


def _robust_frame(out: Path) -> pd.DataFrame | None:
    from pursuit.experiments.robustness_view import read_robustness

    path = out / "eval" / "robust" / "pursuers.csv"
    return read_robustness(path) if path.is_file() else None


def _sensitivity(out: Path, seeds: Sequence[int]) -> str:
    folder = out / "eval" / "ablation"
    by_tag = {c.tag: c for c in cells("ablation")}
    parts = []
    for part, key, values, default, what in (
        ("a2maddpg-al", "eps", SENSITIVITY_EPS, 0.01, "ε (adversarial step)"),
        ("a2maddpg-sa", "sig", SENSITIVITY_SIGMA, 0.05, "σ_s (state attack noise)"),
    ):
        levels = sorted((*values, default))
        runs = [by_tag[f"{key}{v:g}"] if v != default else Cell(part, "maddpg") for v in levels]
        parts.append((part, what, levels, runs))
    texts = iter(  # both parts' strengths in one bootstrap call
        _texts([per_seed(folder, c, seeds, "success", 100.0) for *_, runs in parts for c in runs])
    )
    lines = []
    for part, what, levels, _ in parts:
        row = [f"{v:g}: {next(texts)}" for v in levels]
        lines.append(f"- {LABEL[part]}, {what}: " + "; ".join(row))
    return (
        "\nSensitivity — the pursuers' success rate (%) of each part alone at other strengths "
        "(the default in the middle):\n\n" + "\n".join(lines) + "\n"
    )


# ------------------------------------------------------------------ readings
READING_TEXT = {
    "": "docs/spec.md's defaults (fixed-length episodes, β3 = 1)",
    "r-literal": "the paper's literal episode end (a capture or a collision ends it)",
    "r-beta3": "β3 = 0.1 (the safety weight the spec raised to 1)",
}


def readings_section(out: Path, seeds: Sequence[int]) -> str:
    if not (out / "eval" / "readings").is_dir():
        return ""
    tables = {}
    for tag, text in READING_TEXT.items():
        folder = out / "eval" / ("exp4" if not tag else "readings")
        exp1 = [Cell(c.pursuers, c.evaders, tag) for c in cells("exp1")]
        table = {
            c.pursuers: [per_seed(folder, c, seeds, col, k) for col, _, k in EVAL_COLS]
            for c in exp1
        }
        if any(v[0] for v in table.values()):
            tables[text] = table
    success = [{a: v[0] for a, v in table.items()} for table in tables.values()]
    compared = _compare_groups(
        [[("success rate", x, y, s) for x, y in PAPER_PAIRS] for s in success]
    )
    # every reading's cells in one bootstrap call, read back table by table
    texts = iter(_texts([v for table in tables.values() for vals in table.values() for v in vals]))
    blocks = []
    for (text, table), comps in zip(tables.items(), compared):
        lines = [
            "| Algorithm | " + " | ".join(h for _, h, _ in EVAL_COLS) + " |",
            "|---" * (1 + len(EVAL_COLS)) + "|",
        ]
        lines += [
            f"| {LABEL[a]} | " + " | ".join(next(texts) for _ in vals) + " |"
            for a, vals in table.items()
        ]
        claim_rows = _rows(comps)
        means = {a: float(np.nanmean(v[0])) for a, v in table.items() if v[0]}
        order = " > ".join(LABEL[a] for a in sorted(means, key=lambda a: -means[a]))
        if len(means) < len(table):  # an algorithm without data has no place in an ordering
            order = f"not every algorithm has results yet (those with: {order})"
        claims = f"{calibration_note(comps)}\n{CLAIM_HEAD}\n" + "\n".join(claim_rows)
        blocks.append(
            f"\n### {text}\n\n" + "\n".join(lines) + f"\n\nOrdering of the means: {order} "
            "(the paper: A2-MADDPG > MADDPG > IMDDPG)." + (f" {claims}\n" if claim_rows else "\n")
        )
    return (
        "\n## Readings — does Table 6's ordering survive another reading of the paper?\n\n"
        "Experiment 1 retrained and Experiment 4 re-evaluated under each reading the paper "
        "leaves open; pursuers against their own MADDPG evaders in the reading's own world, "
        "on the paired test episodes.\n" + "".join(blocks)
    )


def sections(out: Path, exps: Sequence[str], seeds: Sequence[int]) -> str:
    """Every section of this module the reproduction's experiments call for."""
    text = ""
    if "robust" in exps:
        text += robust_section(out)
    if "crossplay" in exps:
        text += crossplay_section(out)
    if "ablation" in exps:
        text += ablation_section(out, seeds)
    if "readings" in exps:
        text += readings_section(out, seeds)
    return text
