"""``pursuit report DIR``: every table and figure of a reproduction, from its stored folders.

A pure function of ``DIR/runs`` and ``DIR/eval``: it never trains or evaluates, so it can
be rebuilt at any time (and on another machine) from the same files.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

import torch

from pursuit.errors import UsageError
from pursuit.experiments import figures, paper, tables
from pursuit.experiments.grid import SCALE_SPECS


def _meta(out: Path) -> dict:
    path = out / "reproduce.json"
    if not path.is_file():
        raise UsageError(
            f"{out}: no reproduce.json — not a reproduction folder "
            "(run `pursuit reproduce ... --out DIR` first)"
        )
    return json.loads(path.read_text())


def _cpu_time(out: Path) -> tuple[float, float, int]:
    from pursuit.training.train import run_seconds

    wall = cpu = 0.0
    n = 0
    for run in sorted((out / "runs").glob("*/")):
        w, c = run_seconds(run)
        wall, cpu, n = wall + w, cpu + c, n + 1
    return wall, cpu, n


def build_report(out: str | Path) -> Path:
    """Write tables 3, 4, 6, 7, exp3, figures 9–13 and ``report.md`` into ``out``."""
    out = Path(out)
    meta = _meta(out)
    exps, seeds, scale = meta["experiments"], meta["seeds"], meta["scale"]
    spec = SCALE_SPECS[scale]
    sections: list[str] = []
    notes: list[str] = []
    for exp, table, figs, who, rows in (
        (
            "exp1",
            "table3",
            ("fig9", "fig10"),
            "pursuers trained by each algorithm vs MADDPG evaders",
            (
                ("return_pursuers", "Exp 1, pursuers' return"),
                ("capture_events_mean", "Exp 1, capture events"),
            ),
        ),
        (
            "exp2",
            "table4",
            ("fig11", "fig12"),
            "evaders trained by each algorithm vs MADDPG pursuers",
            (("return_evaders", "Exp 2, evaders' return"),),
        ),
    ):
        if exp not in exps:
            continue
        num = table.removeprefix("table")
        df = tables.training_table(out, exp, seeds, spec.table_window, spec.smooth)
        tables.write_table(df, tables.to_markdown(df), out, table, f"Table {num} — training, {exp}")
        figures.save(figures.returns_figure(out, exp, seeds, spec.smooth), out, figs[0])
        figures.save(figures.capture_figure(out, exp, seeds, spec.smooth), out, figs[1])
        sections.append(
            _section(f"Table {num} — Experiment {exp[-1]} ({who})", df, table, list(figs), spec)
        )
        notes.extend(tables.ordering_sentence(df, row, what) for row, what in rows)
    if "exp3" in exps:
        df = tables.exp3_table(out, seeds)
        md = tables.to_markdown(df, digits=1)
        tables.write_table(
            df, md, out, "exp3", "Experiment 3 — steps to the first capture, Table 5 start"
        )
        figures.save(figures.trajectories_figure(out, seeds[0]), out, "fig13")
        sections.append(
            "## Experiment 3 — Table 5 start (Fig 13)\n\nSteps until a pursuer is first "
            "within attack range (mean over seeds that captured at all; `n` counts them).\n\n"
            f"{md}\n![Fig 13](fig13.png)\n"
        )
        notes.append(
            tables.ordering_sentence(
                df, "first_capture_step", "Exp 3, steps to capture", higher_is_better=False
            )
        )
    for exp, n_tab, title, row, better in (
        ("exp4", 6, "Experiment 4 — pursuit on random test episodes", "success_rate_pct", True),
        ("exp5", 7, "Experiment 5 — escape on random test episodes", "escape_rate_pct", True),
    ):
        if exp in exps:
            df = tables.eval_table(out, exp, seeds)
            md = tables.to_markdown(df, tables.EVAL_FRAMEWORK[exp], digits=1)
            tables.write_table(df, md, out, f"table{n_tab}", f"Table {n_tab} — {title}")
            sections.append(
                f"## Table {n_tab} — {title}\n\n{spec.eval_episodes} paired test episodes "
                "(identical starts for every policy) per training seed.\n\n" + md
            )
            notes.append(
                tables.ordering_sentence(
                    df, row, f"Table {n_tab}, {row.replace('_pct', '')}", better
                )
            )
    report = out / "report.md"
    report.write_text(
        _header(out, meta)
        + "\n## Our results against the paper's\n\n"
        + "\n".join(notes)
        + "\n\n"
        + "\n".join(sections)
    )
    return report


def _section(title: str, df, name: str, figs: list[str], spec) -> str:
    md = tables.to_markdown(df)
    pics = "\n".join(f"![{f}]({f}.png)" for f in figs)
    return (
        f"## {title}\n\nTraining episodes in the last {spec.table_window:.0%} of each run "
        f"(the paper: episodes 40,000–50,000). Maxima are of the {spec.smooth}-episode moving "
        f"average. CSV: [{name}.csv]({name}.csv).\n\n{md}\n{pics}\n"
    )


def _header(out: Path, meta: dict) -> str:
    from pursuit import __version__

    wall, cpu, n = _cpu_time(out)
    spec = SCALE_SPECS[meta["scale"]]
    eps = spec.train["episodes"]
    return (
        "# pursuit — reproduction of Wan et al. (2021)\n\n"
        f"- scale **{meta['scale']}**: {eps:,} training episodes per run (the paper: 50,000), "
        f"batch {spec.train['batch_size']}, buffer {spec.train['buffer_size']:,}; "
        f"{spec.eval_episodes} evaluation episodes\n"
        f"- training seeds: {meta['seeds']} — every interval is a 95 % bootstrap over seeds "
        "(n = seeds with data); with one seed there is no interval\n"
        f"- {n} training runs: {cpu:,.0f} CPU seconds ({cpu / 3600:.2f} h), {wall:,.0f} s of "
        "wall-clock summed over runs (parallel runs overlap)\n"
        f"- pursuit {__version__}, torch {torch.__version__}, Python {platform.python_version()}, "
        f"{platform.machine()}\n"
        "- the paper's numbers are printed beside ours; nothing here was tuned toward them\n"
        + (
            "\n> **Smoke scale exercises the pipeline only; its numbers say nothing about the "
            "algorithms.**\n"
            if meta["scale"] == "smoke"
            else ""
        )
        + f"\nExperiments: {', '.join(meta['experiments'])}. Labels: "
        + ", ".join(f"{v} = `{k}`" for k, v in paper.LABELS.items())
        + ".\n"
    )
