"""Robustness-evaluation wall-clock on 1 process against N (``--workers``), side by side.

The same jobs (every run × family × level of ``--families``, ``--episodes`` paired episodes
each) are evaluated by ``pursuit.experiments.robustness.evaluate_robustness`` with
``workers=1`` and ``workers=N``, alternating which goes first over ``--reps`` repetitions,
each in a fresh subprocess (no warm caches carried from one to the other). The rows are
checked to be identical; the figure is the median wall-clock of each and
``ratio_eval_workers<N>_over_1: <1-process seconds / N-process seconds>`` (above 1: the pool
is faster). No peer has a robustness suite, so this compares pursuit with itself.

Without ``--runs``, four small run folders are trained first (untimed; smoke preset, MADDPG
and IMDDPG pursuers, two seeds each). The load average is printed before and after: take
the figure only on an otherwise idle machine.

Usage: ``python benchmarks/eval_workers.py [--runs R ...] [--workers 2] [--episodes 1000]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = """
import json, sys, time
from pursuit.experiments.robustness import evaluate_robustness, load_robustness
runs, families, episodes, workers = json.loads(sys.argv[1])
cfg = load_robustness({"families": families})
t = time.perf_counter()
df = evaluate_robustness(runs, "pursuers", episodes=episodes, config=cfg, workers=workers)
print(json.dumps({"s": time.perf_counter() - t, "rows": df.to_csv(index=False)}))
"""


def _train(root: Path) -> list[str]:
    from pursuit.config.run import load_run
    from pursuit.training.train import train

    runs = []
    for algo in ("maddpg", "imddpg"):
        for seed in (0, 1):
            over = {"pursuers": algo, "evaders": "maddpg", "train": {"episodes": 100, "seed": seed}}
            train(load_run("smoke", overrides=over), root / f"{algo}_s{seed}", progress=False)
            runs.append(str(root / f"{algo}_s{seed}"))
    return runs


def _time(runs: list[str], families: list[str], episodes: int, workers: int) -> dict:
    arg = json.dumps([runs, families, episodes, workers])
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", CHILD, arg], check=True, capture_output=True, text=True, env=env
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", help="run folders (default: train four small ones)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--families", default="obs_noise,attack_pgd")
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}; cores: {os.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp:
        runs = args.runs or _train(Path(tmp))
        families = [f for f in args.families.split(",") if f]
        times: dict[int, list[float]] = {1: [], args.workers: []}
        rows: dict[int, str] = {}
        for rep in range(args.reps):
            order = (1, args.workers) if rep % 2 == 0 else (args.workers, 1)
            for w in order:
                got = _time(runs, families, args.episodes, w)
                times[w].append(got["s"])
                rows[w] = got["rows"]
                print(f"  rep {rep}: workers={w}: {got['s']:.1f} s", flush=True)
    assert rows[1] == rows[args.workers], "the rows differ between 1 and N workers"
    one, many = statistics.median(times[1]), statistics.median(times[args.workers])
    print(f"{len(runs)} runs, families {families}, {args.episodes} episodes per level")
    print(f"eval_s_workers1: {one:.1f} (min {min(times[1]):.1f}, max {max(times[1]):.1f})")
    w = args.workers
    print(f"eval_s_workers{w}: {many:.1f} (min {min(times[w]):.1f}, max {max(times[w]):.1f})")
    print(f"ratio_eval_workers{w}_over_1: {one / many:.2f}")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
