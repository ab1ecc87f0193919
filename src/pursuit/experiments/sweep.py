"""A sweep is a grid of independent runs, each writing its own run folder.

Rerunning a sweep is always safe: finished runs (``DONE``) are left untouched, runs that
stopped half-way resume from their newest valid checkpoint, pending runs start, and a run
that raised is reported as failed while the others finish — the next invocation retries
only it. Backends: a local process pool (default) or Ray (``pip install 'pursuit[ray]'``),
both calling :func:`run_one`, so results are identical for the same seeds.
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


def _single_threaded(run: RunConfig) -> RunConfig:
    """Parallel runs each get one torch thread: no oversubscription, and thread count is
    part of bit-identity (the same on every backend)."""
    return replace(run, train=replace(run.train, threads=1))


def run_sweep(
    specs: Sequence[RunSpec],
    runs_dir: str | Path,
    backend: Backend = "local",
    workers: int | None = None,
    address: str | None = None,
    retries: int = 1,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> SweepResult:
    """Run every spec into ``runs_dir/<name>``; see the module docstring.

    ``workers``: parallel runs (default: the number of cores). ``address``: a Ray cluster
    (default: a local Ray instance). ``retries``: Ray task retries for a crashed worker.
    """
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise UsageError(f"sweep: run names must be unique, got {names}")
    runs_dir = Path(runs_dir)
    runs_dir.mkdir(parents=True, exist_ok=True)
    jobs = [(s.name, to_dict(_single_threaded(s.run)), str(runs_dir)) for s in specs]
    workers = max(1, workers or os.cpu_count() or 1)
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


def _run_local(
    jobs: list[tuple[str, dict, str]],
    workers: int,
    progress: Callable[[dict[str, Any]], None] | None,
) -> list[dict[str, Any]]:
    if workers == 1 or len(jobs) <= 1:
        outs = []
        for job in jobs:
            outs.append(run_one(*job))
            if progress:
                progress(outs[-1])
        return outs
    outs = []
    # "spawn": a fresh interpreter per worker (no forked torch/numba thread pools).
    with ProcessPoolExecutor(
        max_workers=min(workers, len(jobs)), mp_context=get_context("spawn")
    ) as pool:
        futures = [pool.submit(run_one, *job) for job in jobs]
        for f in as_completed(futures):
            outs.append(f.result())
            if progress:
                progress(outs[-1])
    order = {j[0]: i for i, j in enumerate(jobs)}
    return sorted(outs, key=lambda o: order[o["name"]])


def _run_ray(
    jobs: list[tuple[str, dict, str]],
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
        task = ray.remote(num_cpus=1, max_retries=retries)(run_one)
        refs = {task.remote(*job): job[0] for job in jobs}
        outs = []
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                try:
                    out = ray.get(ref)
                except Exception as exc:  # the worker died beyond its retries
                    out = {"name": refs[ref], "status": "failed", "error": f"ray: {exc}"}
                outs.append(out)
                if progress:
                    progress(out)
        order = {j[0]: i for i, j in enumerate(jobs)}
        return sorted(outs, key=lambda o: order[o["name"]])
    finally:
        if started_here:
            ray.shutdown()
