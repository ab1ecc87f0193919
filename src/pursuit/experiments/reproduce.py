"""``pursuit reproduce``: train the grid, evaluate, and build the report — resumable.

Layout of the output folder::

    runs/<run>/            one training run per (pursuers, evaders, seed); see pursuit.training.runs
    eval/exp3/<run>.npz    Table 5 start: trajectory (+ .json metrics) of each exp1 run
    eval/exp4/<run>.csv    exp1 policies on the paired random test episodes
    eval/exp5/<run>.csv    exp2 policies, likewise
    reproduce.json         what was asked: experiments, scale, seeds, version
    report.md, table*.md/.csv, exp3.md/.csv, fig9–fig13 .png/.pdf   (pursuit.experiments.report)

Every step skips what is already there: finished runs are reused, half-way runs resume,
evaluations are recomputed only when their run changed. The folder is locked
(``.lock``, :class:`pursuit.training.runs.FolderLock`) while a reproduction writes it; each
training run locks its own run folder too.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from pursuit.errors import UsageError
from pursuit.experiments.grid import SCALE_SPECS, SCALES, exp_pairs, run_name, training_specs
from pursuit.experiments.sweep import Backend, run_sweep
from pursuit.training.runs import DONE, FolderLock

EXPERIMENTS = ("exp1", "exp2", "exp3", "exp4", "exp5")
EVAL_SEED = 2021  # the paired test episodes: identical starts for every policy
TRAINS_FOR = {"exp1": "exp1", "exp2": "exp2", "exp3": "exp1", "exp4": "exp1", "exp5": "exp2"}


def expand(exps: list[str]) -> list[str]:
    out: list[str] = []
    for e in exps:
        todo = list(EXPERIMENTS) if e == "all" else [e]
        for x in todo:
            if x not in EXPERIMENTS:
                raise UsageError(f"experiment {x!r} is not one of {', '.join(EXPERIMENTS)}, all")
            if x not in out:
                out.append(x)
    return out


def _stale(target: Path, run_dir: Path) -> bool:
    done = run_dir / DONE
    return not target.is_file() or (
        done.is_file() and done.stat().st_mtime > target.stat().st_mtime
    )


def evaluations(exps: list[str], seeds: list[int]) -> int:
    """How many evaluations :func:`evaluate_runs` goes through (for the progress bar)."""
    return sum(
        len(exp_pairs(TRAINS_FOR[x])) * len(seeds) for x in exps if x in ("exp3", "exp4", "exp5")
    )


def evaluate_runs(
    out: Path,
    exps: list[str],
    seeds: list[int],
    scale: str,
    log: Any = print,
    tick: Any = None,
) -> None:
    """Experiments 3–5 on the finished runs (pure evaluation: nothing trains here);
    ``tick()`` after each run's evaluation, done or skipped."""
    import json as _json

    import pandas as pd

    from pursuit.policies.evaluate import play
    from pursuit.policies.policy import load_policy
    from pursuit.policies.rollout import rollout

    episodes = SCALE_SPECS[scale].eval_episodes
    for exp in (x for x in exps if x in ("exp3", "exp4", "exp5")):
        (out / "eval" / exp).mkdir(parents=True, exist_ok=True)
        for p, e in exp_pairs(TRAINS_FOR[exp]):
            for s in seeds:
                name = run_name(p, e, s)
                run_dir = out / "runs" / name
                target = out / "eval" / exp / (f"{name}.npz" if exp == "exp3" else f"{name}.csv")
                if tick is not None:
                    tick()
                if not (run_dir / DONE).is_file():
                    log(f"  {exp}: {name} has not finished training; skipped")
                    continue
                if not _stale(target, run_dir):
                    continue
                policy = load_policy(run_dir)
                if exp == "exp3":
                    traj = rollout(
                        "exp3", policy.team("pursuer"), policy.team("evader"), seed=EVAL_SEED
                    )
                    traj.save(target)
                    target.with_suffix(".json").write_text(
                        _json.dumps({"run": name, "metrics": traj.metrics}, indent=2)
                    )
                else:
                    rows = play(
                        policy.team("pursuer"),
                        policy.team("evader"),
                        policy.scenario,
                        episodes,
                        EVAL_SEED,
                    )
                    pd.DataFrame(rows).to_csv(target, index=False)
                log(f"  {exp}: evaluated {name}")


def reproduce(
    exps: list[str],
    scale: str = "smoke",
    seeds: int = 1,
    out: str | Path = "reproduction",
    backend: Backend = "local",
    address: str | None = None,
    workers: int | None = None,
    device: str = "cpu",
    log: Any = None,
    progress: Any = True,
) -> dict[str, Any]:
    """Run the requested experiments at ``scale`` with ``seeds`` training seeds into ``out``.

    ``progress``: one overall bar with an ETA over the training runs, then the evaluations
    (True), none (False), or a tqdm bar to add these steps to (the demo's). ``log``: where
    the one-line messages go (default: printed above the bar). Returns
    {"report": path, "failed": [run names]}.
    """
    if scale not in SCALES:
        raise UsageError(f"--scale: {scale!r} is not one of {', '.join(SCALES)}")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise UsageError(f"--seeds: {seeds!r} out of range; allowed [1, 100]")
    exps = expand(exps)
    out = Path(out)
    with FolderLock(out, "reproduction folder"):
        return _reproduce(exps, scale, seeds, out, backend, address, workers, device, log, progress)


def _reproduce(
    exps: list[str],
    scale: str,
    seeds: int,
    out: Path,
    backend: Backend,
    address: str | None,
    workers: int | None,
    device: str,
    log: Any,
    progress: Any,
) -> dict[str, Any]:
    from tqdm.auto import tqdm

    from pursuit import __version__
    from pursuit.experiments.report import build_report

    seed_list = _record_request(out, exps, scale, seeds, __version__)
    train_exps = sorted({TRAINS_FOR[x] for x in exps})
    specs = training_specs(train_exps, scale, seed_list, device)
    steps = len(specs) + evaluations(exps, seed_list)
    if isinstance(progress, bool):
        bar = tqdm(total=steps, desc="reproduce", unit="step", disable=not progress)
    else:
        bar = progress
        bar.total = (bar.total or 0) + steps
        bar.refresh()
    say = log or (bar.write if not bar.disable else print)
    say(
        f"reproduce {', '.join(exps)} at scale {scale!r}, seeds {seed_list}: {len(specs)} training "
        f"runs ({backend} backend) into {out / 'runs'}"
    )
    start = time.perf_counter()
    done = {"n": 0}

    def tick(res: dict[str, Any]) -> None:
        done["n"] += 1
        bar.update(1)
        say(
            f"  [{done['n']}/{len(specs)}] {res['name']}: {res['status']}"
            + (f" — {res['error']}" if res.get("error") else "")
        )

    try:
        result = run_sweep(
            specs, out / "runs", backend=backend, workers=workers, address=address, progress=tick
        )
        say(f"training finished in {time.perf_counter() - start:.0f} s; evaluating")
        evaluate_runs(out, exps, seed_list, scale, say, tick=lambda: bar.update(1))
    finally:
        if bar is not progress:
            bar.close()
    report = build_report(out)
    return {"report": report, "failed": result.failed}


def _record_request(out: Path, exps: list[str], scale: str, seeds: int, version: str) -> list[int]:
    """Write ``reproduce.json`` (what was asked, merged with earlier calls); the seeds."""
    meta_path = out / "reproduce.json"
    seed_list = list(range(seeds))
    meta = {"experiments": exps, "scale": scale, "seeds": seed_list, "version": version}
    if meta_path.is_file():  # a later call may add experiments or seeds, never change the scale
        old = json.loads(meta_path.read_text())
        if old.get("scale") != scale:
            raise UsageError(
                f"--out {out}: holds a reproduction at scale {old.get('scale')!r}, "
                f"not {scale!r}; use another folder"
            )
        meta["experiments"] = list(dict.fromkeys(old["experiments"] + exps))
        meta["seeds"] = sorted(set(old["seeds"]) | set(seed_list))
    meta_path.write_text(json.dumps(meta, indent=2))
    return seed_list
