"""Pool the robustness suites of two reproductions into one comparison over all their seeds.

Two reproductions of the same experiments with different code (or BLAS) draw every training
seed anew (the training is chaotic: README, "Does today's code give these numbers?"), so
their seeds are independent draws of each algorithm, and together they rank the algorithms
with twice the seeds. This reads each folder's ``eval/robust/<side>.csv`` (Experiment 1's
pursuers, or Experiment 2's evaders, each against its own trained opponents), keeps the
runs of the three learners of that experiment, and prints the report's robustness
comparisons — P(X > Y) over the pooled seeds, with its 95 % stratified-bootstrap interval
and verdict — as a Markdown table, then the same question asked of each seed's change from
its own unperturbed success (does a learner *degrade less*?)::

    python examples/pool_robustness.py docs/results/paper docs/results/paper-recheck

``--ablation`` pools the pursuers of the ablation's variants too (A2-MADDPG's two parts
alone and the noise control, each against its own MADDPG evaders, as ``reproduce ablation
robust`` evaluates them) and asks the ablation's questions: each part and the control
against MADDPG, the state attack against plain noise, and A2-MADDPG against each of its
parts.

The two folders must be different reproductions of one scale (the same folder twice would
count every seed twice).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections import Counter
from pathlib import Path

import pandas as pd

from pursuit.experiments.report_robust import changes_md, robust_comparisons
from pursuit.experiments.robustness_view import read_robustness
from pursuit.experiments.stats import fmt_ci

PAIRS = [("a2maddpg", "maddpg"), ("maddpg", "imddpg"), ("a2maddpg", "imddpg")]
ABLATION_PAIRS = [
    ("a2maddpg-sa", "maddpg"),
    ("a2maddpg-al", "maddpg"),
    ("maddpg-noise", "maddpg"),
    ("a2maddpg", "maddpg"),
    ("a2maddpg-sa", "maddpg-noise"),
    ("a2maddpg", "a2maddpg-sa"),
    ("a2maddpg", "a2maddpg-al"),
]
LEARNERS = ("imddpg", "maddpg", "a2maddpg")
VARIANTS = ("maddpg", "a2maddpg-sa", "a2maddpg-al", "maddpg-noise", "a2maddpg")
# each side's runs at the default settings, "p-<learner>_e-maddpg_sK" / "p-maddpg_e-<learner>_sK"
# (not a tagged run such as the ablation's sensitivity levels, "..._e-maddpg_sig0.1_sK")
SIDES = {"pursuers": "runs/p-{}_e-maddpg_s[0-9]+", "evaders": "runs/p-maddpg_e-{}_s[0-9]+"}


def runs_pattern(side: str, algos: tuple[str, ...]) -> re.Pattern[str]:
    """The run names of ``algos`` on ``side``, at their default settings."""
    return re.compile("|".join(SIDES[side].format(re.escape(a)) for a in algos))


def _scale(folder: Path) -> str:
    meta = folder / "reproduce.json"
    if not meta.is_file():
        sys.exit(f"error: {folder} holds no reproduce.json: not a pursuit reproduce --out folder")
    return str(json.loads(meta.read_text())["scale"])


def pooled(folders: list[Path], side: str, algos: tuple[str, ...] = LEARNERS) -> pd.DataFrame:
    """The side's rows of every folder's runs of ``algos``, each run named by its folder."""
    keep = runs_pattern(side, algos)
    frames = []
    for i, folder in enumerate(folders):
        df = read_robustness(folder / "eval" / "robust" / f"{side}.csv")
        df = df[[keep.fullmatch(str(r)) is not None for r in df["run"]]].copy()
        df["run"] = f"{i}:" + df["run"].astype(str)
        frames.append(df)
    return pd.concat(frames, ignore_index=True)


def table(df: pd.DataFrame, pairs: list[tuple[str, str]]) -> list[str]:
    rows = [
        "| measure | X > Y | P(X > Y) [95 % CI] | seeds X / Y | verdict |",
        "|---|---|---|---|---|",
    ]
    count: Counter[tuple[str, str, str]] = Counter()
    for what, got in robust_comparisons(df, pairs):
        for _, x, y, imp in got:
            v = f"**{imp.verdict}**" if imp.verdict != "inconclusive" else imp.verdict
            rows.append(
                f"| {what} | {x} > {y} | {fmt_ci(imp.p, imp.lo, imp.hi, 2)} | "
                f"{imp.n_x} / {imp.n_y} | {v} |"
            )
            count[(x, y, imp.verdict)] += 1
    rows.append("")
    for x, y in pairs:
        n = {v: count[(x, y, v)] for v in ("supported", "contradicted", "inconclusive")}
        rows.append(f"- {x} > {y}: " + ", ".join(f"{k} {c}" for k, c in n.items()))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs=2, type=Path, help="two pursuit reproduce --out folders")
    ap.add_argument("--side", choices=sorted(SIDES), default="pursuers", help="the team perturbed")
    ap.add_argument(
        "--ablation", action="store_true", help="the ablation's variants and questions (pursuers)"
    )
    args = ap.parse_args(argv)
    if args.ablation and args.side != "pursuers":
        sys.exit("error: --ablation: the ablation trains pursuers only; drop --side evaders")
    a, b = args.folders
    if a.resolve() == b.resolve():
        sys.exit("error: the same folder twice would count each of its seeds twice")
    scales = {_scale(a), _scale(b)}
    if len(scales) > 1:
        sys.exit(f"error: the folders are reproductions of different scales {sorted(scales)}")
    for folder in (a, b):
        if not (folder / "eval" / "robust" / f"{args.side}.csv").is_file():
            sys.exit(f"error: {folder} holds no eval/robust/{args.side}.csv (reproduce robust)")
    algos, pairs = (VARIANTS, ABLATION_PAIRS) if args.ablation else (LEARNERS, PAIRS)
    df = pooled([a, b], args.side, algos)
    seeds = df.groupby("algorithm")["run"].nunique().to_dict()
    print(f"{args.side}, {a} + {b}: seeds per learner {seeds}\n")
    print("\n".join(table(df, pairs)))
    print(f"\nDoes it degrade less? {changes_md(df, pairs)}", end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
