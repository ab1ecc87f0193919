"""A sweep is a grid of independent runs, each writing its own run folder.

Rerunning a sweep is always safe: finished runs (``DONE``) are left untouched, runs that
stopped half-way resume from their newest valid checkpoint, pending runs start, and a run
that raised is reported as failed while the others finish — the next invocation retries
only it. Backends: a local process pool (default) or Ray (``pip install 'pursuit[ray]'``),
both calling :func:`run_job`, so results are identical for the same seeds.

With ``batch`` > 1, the runs of one configuration that differ only in their seed train
together as seed batches of up to ``batch`` members (:mod:`pursuit.training.batch`): the
same run folders, bit for bit the same results as one run per job with the same thread
count. Members join a batch only with runs at the same point (fresh, or the same
checkpoint), so a half-done sweep resumes batch by batch.
"""

from __future__ import annotations

import json
import os
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Literal

from pursuit.config import to_dict
from pursuit.config.run import RunConfig, load_run
from pursuit.errors import UsageError
from pursuit.training.runs import CONFIG, DONE

FAILED = "FAILED"
Backend = Literal["local", "ray"]


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: a folder name (unique in the sweep) and its configuration."""

    name: str
    run: RunConfig


@dataclass
class SweepResult:
    """What happened to each run: ``done`` (trained now), ``skipped`` (already finished),
    ``failed`` (with the error), keyed by run name."""

    status: dict[str, str] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)

    @property
    def failed(self) -> list[str]:
        return [k for k, v in self.status.items() if v == "failed"]


def run_one(name: str, run_data: dict[str, Any], runs_dir: str) -> dict[str, Any]:
    """Train one run of a sweep to completion (or resume it); never raises.

    ``run_data`` is ``to_dict(RunConfig)``: plain data, so it crosses process and Ray
    boundaries unchanged.
    """
    from pursuit.training.train import train

    run_dir = Path(runs_dir) / name
    if (run_dir / DONE).is_file():
        return {"name": name, "status": "skipped"}
    try:
        (run_dir / FAILED).unlink(missing_ok=True)
        run = load_run(None, overrides=run_data)
        hook = os.environ.get("PURSUIT_TEST_FAIL_RUN")  # fault injection for the tests
        if hook and hook == name:
            raise RuntimeError(f"injected failure in {name}")
        resume = "auto" if (run_dir / CONFIG).is_file() else False
        train(run, run_dir, resume=resume, progress=False)
        return {"name": name, "status": "done"}
    except Exception as exc:  # a failed run is reported; the sweep goes on
        run_dir.mkdir(parents=True, exist_ok=True)
        msg = f"{type(exc).__name__}: {exc}"
        (run_dir / FAILED).write_text(msg + "\n\n" + traceback.format_exc())
        return {"name": name, "status": "failed", "error": msg}


def run_job(
    names: list[str], run_datas: list[dict[str, Any]], runs_dir: str
) -> list[dict[str, Any]]:
    """Train the runs ``names`` — one, or a seed batch of one configuration — to completion;
    never raises: one outcome per run (a failed batch fails each of its members)."""
    if len(names) == 1:
        return [run_one(names[0], run_datas[0], runs_dir)]
    from pursuit.training.batch import train_batch

    dirs = [Path(runs_dir) / n for n in names]
    try:
        for d in dirs:
            (d / FAILED).unlink(missing_ok=True)
        runs = [load_run(None, overrides=r) for r in run_datas]
        hook = os.environ.get("PURSUIT_TEST_FAIL_RUN")  # fault injection for the tests
        if hook and hook in names:
            raise RuntimeError(f"injected failure in {hook}")
        members = [(r.train.seed, d) for r, d in zip(runs, dirs)]
        train_batch(runs[0], members, resume="auto", progress=False)
        return [{"name": n, "status": "done"} for n in names]
    except Exception as exc:  # a failed batch is reported; the sweep goes on
        msg = f"{type(exc).__name__}: {exc}"
        for d in dirs:
            d.mkdir(parents=True, exist_ok=True)
            (d / FAILED).write_text(msg + "\n\n" + traceback.format_exc())
        return [{"name": n, "status": "failed", "error": msg} for n in names]


def _threaded(run: RunConfig, threads: int) -> RunConfig:
    """Every run of a sweep gets the same torch thread count (part of bit-identity, the same
    on every backend): no oversubscription of the cores by parallel jobs."""
    return replace(run, train=replace(run.train, threads=threads))


def _point(run_dir: Path) -> str:
    """Where a run stands: "fresh", or the (update rounds, vec steps) of its newest valid
    checkpoint — a batch's members must share it."""
    from pursuit.training import checkpoint
    from pursuit.training.runs import RunPaths

    names = checkpoint.valid_names(RunPaths(run_dir).checkpoints) if run_dir.is_dir() else []
    return names[-1].split("-", 2)[2] if names else "fresh"


def plan_jobs(specs: Sequence[RunSpec], runs_dir: Path, batch: int) -> list[list[RunSpec]]:
    """The sweep's jobs: each run alone (``batch`` 1), or seed batches — runs whose configs
    differ only in the seed, at the same point, in chunks of at most ``batch``. Finished runs
    are their own (skipped) jobs."""
    if batch <= 1:
        return [[s] for s in specs]
    groups: dict[str, list[RunSpec]] = {}
    jobs: list[list[RunSpec]] = []
    for s in specs:
        d = runs_dir / s.name
        if (d / DONE).is_file():
            jobs.append([s])
            continue
        cfg = to_dict(s.run)
        cfg["train"].pop("seed")
        groups.setdefault(json.dumps([cfg, _point(d)], sort_keys=True), []).append(s)
    for group in groups.values():
        jobs += [group[i : i + batch] for i in range(0, len(group), batch)]
    return jobs


def run_sweep(
    specs: Sequence[RunSpec],
    runs_dir: str | Path,
    backend: Backend = "local",
    workers: int | None = None,
    address: str | None = None,
    retries: int = 1,
    progress: Callable[[dict[str, Any]], None] | None = None,
    batch: int = 1,
    threads: int | None = None,
) -> SweepResult:
    """Run every spec into ``runs_dir/<name>``; see the module docstring.

    ``workers``: parallel jobs (default: the number of cores). ``address``: a Ray cluster
    (default: a local Ray instance). ``retries``: Ray task retries for a crashed worker.
    ``batch``: the most seeds a job trains together. ``threads``: torch threads per job
    (default: the cores shared among the ``workers``).
    """
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise UsageError(f"sweep: run names must be unique, got {names}")
    runs_dir = Path(runs_dir)
    runs_dir.mkdir(parents=True, exist_ok=True)
    workers = max(1, workers or os.cpu_count() or 1)
    planned = plan_jobs(specs, runs_dir, batch)
    # Not from the jobs left to run: a rerun must give each run the thread count it had.
    per_job = threads or max(1, (os.cpu_count() or 1) // workers)
    jobs = [
        ([s.name for s in j], [to_dict(_threaded(s.run, per_job)) for s in j], str(runs_dir))
        for j in planned
    ]
    result = SweepResult()
    if backend == "ray":
        outcomes = _run_ray(jobs, address, retries, progress)
    elif backend == "local":
        outcomes = _run_local(jobs, workers, progress)
    else:
        raise UsageError(f"--backend: {backend!r} is not one of 'local', 'ray'")
    for out in outcomes:
        result.status[out["name"]] = out["status"]
        if "error" in out:
            result.errors[out["name"]] = out["error"]
    (runs_dir / "sweep.json").write_text(
        json.dumps({"status": result.status, "errors": result.errors}, indent=2, sort_keys=True)
    )
    return result


Job = tuple[list[str], list[dict[str, Any]], str]


def _report(outs: list[dict[str, Any]], got: list[dict[str, Any]], progress: Any) -> None:
    for out in got:
        outs.append(out)
        if progress:
            progress(out)


def _in_order(outs: list[dict[str, Any]], jobs: list[Job]) -> list[dict[str, Any]]:
    order = {n: i for i, n in enumerate(n for j in jobs for n in j[0])}
    return sorted(outs, key=lambda o: order[o["name"]])


def _run_local(
    jobs: list[Job],
    workers: int,
    progress: Callable[[dict[str, Any]], None] | None,
) -> list[dict[str, Any]]:
    outs: list[dict[str, Any]] = []
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            _report(outs, run_job(*job), progress)
        return outs
    # "spawn": a fresh interpreter per worker (no forked torch/numba thread pools).
    with ProcessPoolExecutor(
        max_workers=min(workers, len(jobs)), mp_context=get_context("spawn")
    ) as pool:
        futures = [pool.submit(run_job, *job) for job in jobs]
        for f in as_completed(futures):
            _report(outs, f.result(), progress)
    return _in_order(outs, jobs)


def _run_ray(
    jobs: list[Job],
    address: str | None,
    retries: int,
    progress: Callable[[dict[str, Any]], None] | None,
) -> list[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        raise UsageError(
            "--backend ray: Ray is not installed; pip install 'pursuit[ray]'"
        ) from None
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(
            address=address, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True
        )
    try:
        refs = {}
        for job in jobs:
            cpus = max(1, int(job[1][0]["train"]["threads"]))
            task = ray.remote(num_cpus=cpus, max_retries=retries)(run_job)
            refs[task.remote(*job)] = job[0]
        outs: list[dict[str, Any]] = []
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                try:
                    got = ray.get(ref)
                except Exception as exc:  # the worker died beyond its retries
                    got = [
                        {"name": n, "status": "failed", "error": f"ray: {exc}"} for n in refs[ref]
                    ]
                _report(outs, got, progress)
        return _in_order(outs, jobs)
    finally:
        if started_here:
            ray.shutdown()
