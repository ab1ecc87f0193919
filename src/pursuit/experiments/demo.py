"""``pursuit demo``: the main job on an embedded default, in a few minutes on 2 cores.

The job is the whole reproduction pipeline at smoke scale — ``pursuit reproduce all
--scale smoke --seeds 2``: every experiment trained, evaluated and reported (tables 3, 4,
6, 7, Experiment 3, figures 9–13) — plus the scripted baselines: one episode of greedy
pursuers against a fleeing evader in the ``paper`` scenario (figure and GIF) and at the
fixed start of Experiment 3, and greedy vs random pursuers over the same random starts.

Outputs, under ``out``::

    reproduction/report.md          the report, with its tables and figures beside it
    summary.md, summary.json        the scripted baselines' evaluation table
    rollout-paper/                  trajectory-0.npz, metrics.json (pursuit rollout) and
                                    trajectory-0.png, trajectory-0.gif (pursuit render)
    rollout-exp3/                   trajectory-0.npz, metrics.json, trajectory-0.png

One progress bar with an ETA covers every step: the training runs, the evaluations, the
baselines.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from pursuit.env.metrics import json_ready
from pursuit.experiments.stats import fmt_ci
from pursuit.policies.evaluate import evaluate
from pursuit.policies.render import record_players, render_trajectory

__all__ = ["run_demo", "summary_markdown"]

EVAL_EPISODES = 200
EVAL_PURSUERS = ("greedy", "random")
EVADERS = "flee"
SCENARIO = "paper"


def _fmt(c: dict[str, Any], digits: int = 2) -> str:
    """``mean [lo, hi]`` of a :func:`pursuit.policies.evaluate.mean_ci` / ``wilson_ci`` record."""
    mean, lo, hi = (math.nan if c.get(k) is None else float(c[k]) for k in ("mean", "lo", "hi"))
    return fmt_ci(mean, lo, hi, digits)


def summary_markdown(summary: dict[str, Any]) -> str:
    """The evaluation as a Markdown table (means with 95 % CIs in brackets)."""
    lines = [
        f"# Scripted baselines: pursuers vs a `{summary['evaders']}` evader",
        "",
        f"Scenario `{summary['scenario']}`, {summary['episodes']} random episodes per row "
        f"(the same starts for every row, seed {summary['seed']}).",
        "Means with 95 % confidence intervals: Wilson for the capture rate, normal "
        "approximation otherwise. First-capture step: over the episodes with a capture (n).",
        "The paper reports no scripted baselines; its learned-policy numbers belong to exp1-5.",
        "",
        "| pursuers | capture rate | first capture step (n) | capture events "
        "| evader entered an obstacle | return pursuers | return evader |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in summary["rows"]:
        first = r["first_capture_step"]
        lines.append(
            f"| {r['pursuers']} | {_fmt(r['success_rate'])} | {_fmt(first, 1)} ({first['n']}) "
            f"| {_fmt(r['capture_events'], 1)} | {_fmt(r['collision_rate_evaders'])} "
            f"| {_fmt(r['return_pursuers'], 1)} | {_fmt(r['return_evaders'], 1)} |"
        )
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- the job
def run_demo(
    out: Path,
    seed: int = 0,
    episodes: int = EVAL_EPISODES,
    seeds: int = 2,
    reproduction: bool = True,
) -> dict[str, Path]:
    """The smoke-scale reproduction, scripted rollouts (paper, exp3) and the greedy-vs-random
    evaluation, into ``out``. Prints progress and, at the end, where every output went;
    returns the main paths.
    """
    from pursuit.experiments.reproduce import reproduce

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    baseline_steps = 2 + len(EVAL_PURSUERS)  # two recorded rollouts, the evaluations
    with tqdm(total=baseline_steps, desc="demo", unit="step", dynamic_ncols=True) as bar:
        if reproduction:
            bar.write(f"pursuit demo: reproduce all --scale smoke --seeds {seeds} (a few minutes)")
            res = reproduce(
                ["all"], scale="smoke", seeds=seeds, out=out / "reproduction", progress=bar
            )
            paths["report"] = res["report"]
        bar.write(f"pursuit demo (seed {seed}): scripted baselines")
        for scenario, gif in (("paper", True), ("exp3", False)):
            folder = out / f"rollout-{scenario}"
            # the demo's own folders: a rerun replaces them
            rec = record_players(
                "greedy", EVADERS, scenario, {}, seed, 1, folder, False, overwrite=True
            )
            drawn = render_trajectory(rec["trajectories"][0], folder, gif, overwrite=True)
            paths.update({f"{scenario}_{k}": p for k, p in drawn.items()})
            paths[f"{scenario}_trajectory"] = rec["trajectories"][0]
            paths[f"{scenario}_metrics"] = rec["metrics"]
            bar.update(1)
        rows = []
        for pursuers in EVAL_PURSUERS:
            result = evaluate(pursuers, EVADERS, SCENARIO, episodes=episodes, seed=seed)
            rows.append(json_ready(result.summary))
            bar.update(1)
    summary = {
        "scenario": SCENARIO,
        "evaders": EVADERS,
        "episodes": episodes,
        "seed": seed,
        "rows": rows,
    }
    paths["summary_json"] = out / "summary.json"
    paths["summary_md"] = out / "summary.md"
    paths["summary_json"].write_text(json.dumps(summary, indent=2) + "\n")
    paths["summary_md"].write_text(summary_markdown(summary))
    print()
    print(summary_markdown(summary))
    print(f"outputs in {out.resolve()}:")
    names = ["summary.md", "summary.json", "rollout-paper/", "rollout-exp3/"]
    if reproduction:
        names.insert(0, "reproduction/report.md  <- the reproduction report (tables, figures)")
    for name in names:
        print(f"  {out}/{name}")
    return paths
