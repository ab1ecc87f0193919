"""A sweep is a grid of independent runs, each writing its own run folder.

Rerunning a sweep is always safe: finished runs (``DONE``) are left untouched, runs that
stopped half-way resume from their newest valid checkpoint, pending runs start, and a run
that raised is reported as failed while the others finish — the next invocation retries
only it. Backends: a local process pool (default) or Ray (``pip install 'pursuit[ray]'``),
both calling :func:`run_job`, so results are identical for the same seeds.

Stopping a local sweep: SIGINT or SIGTERM to the parent (or to its whole process group, as
a terminal's Ctrl-C does) asks every running job to save a checkpoint and stop, starts no
further job, waits for the saves and raises :class:`pursuit.errors.Interrupted` (exit 75):
rerunning the same command continues. A second signal stops everything at once (exit 130;
the checkpoints already written stay valid). A worker whose parent is gone (``kill -9``)
saves, stops and exits on its own instead of training on unsupervised.

With ``batch`` > 1, the runs of one configuration that differ only in their seed train
together as seed batches of up to ``batch`` members (:mod:`pursuit.training.batch`): the
same run folders, bit for bit the same results as one run per job with the same thread
count. Members join a batch only with runs at the same point (fresh, or the same
checkpoint), so a half-done sweep resumes batch by batch.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Literal

from pursuit.config import to_dict
from pursuit.config.run import RunConfig, load_run
from pursuit.errors import (
    EXIT_INTERRUPTED,
    DiskFull,
    FolderBusy,
    Interrupted,
    UsageError,
    disk_full,
    full_disk_fact,
)
from pursuit.experiments.parallel import check_workers
from pursuit.signals import SignalScope
from pursuit.threads import usable_cores
from pursuit.training.runs import CONFIG, DONE

FAILED = "FAILED"
INTERRUPTED = "interrupted"  # a run's status when a stop request ended it (it resumes)
Backend = Literal["local", "ray"]
STOP_SIGNAL = signal.SIGUSR1  # parent → pool worker: save and stop (never "exit at once")


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: a folder name (unique in the sweep) and its configuration."""

    name: str
    run: RunConfig


@dataclass
class SweepResult:
    """What happened to each run: ``done`` (trained now), ``skipped`` (already finished),
    ``failed`` (with the error), ``interrupted`` (saved and stopped, or not started, by a
    stop request), keyed by run name."""

    status: dict[str, str] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)

    @property
    def failed(self) -> list[str]:
        return [k for k, v in self.status.items() if v == "failed"]

    @property
    def interrupted(self) -> list[str]:
        return [k for k, v in self.status.items() if v == INTERRUPTED]


class _Worker:
    """This process's part in a local pool: whether it is one, whether a stop was asked,
    and whether a job is running (state of the worker process, set by :func:`_worker_init`)."""

    parent: int | None = None
    asked = False
    running = False


def _ask_stop(signum: int, frame: object) -> None:
    """A pool worker's handler outside training: no job starts after it, and a job still
    loading stops at its first step (StopFlag.request)."""
    from pursuit.training.train import StopFlag

    _Worker.asked = True
    StopFlag.request(signum)


def _watch_parent(parent: int) -> None:
    """In a pool worker: once the parent is gone, stop the running job as a signal would
    (it saves), then exit — nobody is left to hand further jobs or read results."""
    while os.getppid() == parent:
        time.sleep(0.5)
    _Worker.asked = True
    if _Worker.running:
        os.kill(os.getpid(), STOP_SIGNAL)
    while _Worker.running:
        time.sleep(0.05)
    os._exit(EXIT_INTERRUPTED)


def _worker_init(parent: int) -> None:
    from pursuit.experiments.parallel import no_process_shared_bar_lock
    from pursuit.training.train import StopFlag

    _Worker.parent = parent
    StopFlag.quiet = True  # the parent tells the user what a stop does, once
    no_process_shared_bar_lock()  # nothing leaked if a second interrupt kills the worker
    for sig in (signal.SIGINT, signal.SIGTERM, STOP_SIGNAL):
        signal.signal(sig, _ask_stop)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _interrupted(names: Sequence[str]) -> list[dict[str, Any]]:
    return [{"name": n, "status": INTERRUPTED} for n in names]


def _failed(names: Sequence[str], dirs: Sequence[Path], exc: Exception) -> list[dict[str, Any]]:
    """The outcomes of runs whose job raised ``exc``. A full disk is no fault of the runs:
    they stay resumable (*interrupted*, ``disk_full``: the sweep stops and says so) and get
    no ``FAILED`` file; nor does a run whose folder another process holds (it is *failed*,
    the holder's folder left alone); any other error is written to each run's ``FAILED``."""
    full = disk_full(exc)
    if full is not None:
        _Worker.asked = _Worker.parent is not None  # this worker starts nothing more
        text = full_disk_fact(full)
        return [{"name": n, "status": INTERRUPTED, "error": text, "disk_full": True} for n in names]
    msg = f"{type(exc).__name__}: {exc}"
    for d in [] if isinstance(exc, FolderBusy) else dirs:  # a held folder is not ours
        with contextlib.suppress(OSError):  # never raises: the outcome is what counts
            d.mkdir(parents=True, exist_ok=True)
            (d / FAILED).write_text(msg + "\n\n" + traceback.format_exc())
    return [{"name": n, "status": "failed", "error": msg} for n in names]


def run_one(name: str, run_data: dict[str, Any], runs_dir: str) -> dict[str, Any]:
    """Train one run of a sweep to completion (or resume it); never raises.

    ``run_data`` is ``to_dict(RunConfig)``: plain data, so it crosses process and Ray
    boundaries unchanged.
    """
    from pursuit.training.train import train

    run_dir = Path(runs_dir) / name
    if (run_dir / DONE).is_file():
        return {"name": name, "status": "skipped"}
    if _Worker.asked:
        return _interrupted([name])[0]
    try:
        (run_dir / FAILED).unlink(missing_ok=True)
        run = load_run(None, overrides=run_data)
        _inject_fault([name])
        resume = "auto" if (run_dir / CONFIG).is_file() else False
        train(run, run_dir, resume=resume, progress=False)
        return {"name": name, "status": "done"}
    except Interrupted:  # saved; the next invocation resumes it
        _Worker.asked = _Worker.parent is not None
        return _interrupted([name])[0]
    except Exception as exc:  # a failed run is reported; the sweep goes on
        return _failed([name], [run_dir], exc)[0]


def _inject_fault(names: Sequence[str]) -> None:
    """Fault injection for the tests: ``PURSUIT_TEST_FAIL_RUN`` names a run whose job
    raises; ``PURSUIT_TEST_FULL_DISK_RUN`` one whose job meets a full disk."""
    if os.environ.get("PURSUIT_TEST_FAIL_RUN") in names:
        raise RuntimeError(f"injected failure in {os.environ['PURSUIT_TEST_FAIL_RUN']}")
    if os.environ.get("PURSUIT_TEST_FULL_DISK_RUN") in names:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def run_job(
    names: list[str], run_datas: list[dict[str, Any]], runs_dir: str
) -> list[dict[str, Any]]:
    """Train the runs ``names`` — one, or a seed batch of one configuration — to completion;
    never raises: one outcome per run (a failed batch fails each of its members)."""
    _Worker.running = True
    try:
        if len(names) == 1:
            return [run_one(names[0], run_datas[0], runs_dir)]
        return _run_batch(names, run_datas, runs_dir)
    finally:
        _Worker.running = False


def _run_batch(
    names: list[str], run_datas: list[dict[str, Any]], runs_dir: str
) -> list[dict[str, Any]]:
    from pursuit.training.batch import train_batch

    dirs = [Path(runs_dir) / n for n in names]
    if _Worker.asked:
        return _interrupted(names)
    try:
        for d in dirs:
            (d / FAILED).unlink(missing_ok=True)
        runs = [load_run(None, overrides=r) for r in run_datas]
        _inject_fault(names)
        members = [(r.train.seed, d) for r, d in zip(runs, dirs)]
        train_batch(runs[0], members, resume="auto", progress=False)
        return [{"name": n, "status": "done"} for n in names]
    except Interrupted:  # every member saved; the next invocation resumes the batch
        _Worker.asked = _Worker.parent is not None
        return _interrupted(names)
    except Exception as exc:  # a failed batch is reported; the sweep goes on
        return _failed(names, dirs, exc)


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


def _finished(job: Sequence[RunSpec], runs_dir: Path) -> bool:
    return all((runs_dir / s.name / DONE).is_file() for s in job)


def job_cost(job: Sequence[RunSpec], runs_dir: Path) -> float:
    """A job's rough relative cost, for starting the longest first: members × episodes ×
    steps × the teams' weights — a learning team 1, plus 0.25 for a perturbed acting view
    and 0.25 for adversarial learning (A2-MADDPG vs MADDPG measured 1.5× MADDPG vs MADDPG,
    README "Performance"), a scripted team 0.2. A finished job costs nothing."""
    from pursuit.algos.variants import VARIANTS

    if _finished(job, runs_dir):
        return 0.0
    run = job[0].run
    weight = 0.0
    for algo in (run.pursuers, run.evaders):
        v = VARIANTS.get(algo)
        weight += 0.2 if v is None else 1.0 + 0.25 * (v.acting != "clean") + 0.25 * v.adversarial
    return len(job) * run.train.episodes * run.scenario.max_steps * weight


def schedule(jobs: Sequence[list[RunSpec]], runs_dir: Path) -> list[list[RunSpec]]:
    """The jobs longest first (LPT: with fewer workers than jobs, the last job to start is a
    short one, so no core idles through a long tail); equal costs keep their order."""
    return sorted(jobs, key=lambda j: -job_cost(j, runs_dir))


def check_backend(backend: str) -> None:
    """Refuse an unknown backend, or Ray where it is not installed (UsageError, exit 2),
    before a sweep or reproduction prints or writes anything."""
    import importlib.util

    if backend not in ("local", "ray"):
        raise UsageError(f"--backend: {backend!r} is not one of 'local', 'ray'")
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise UsageError("--backend ray: Ray is not installed; pip install 'pursuit[ray]'")


def check_devices(specs: Sequence[RunSpec], backend: str) -> None:
    """Refuse runs on a device this machine lacks (UsageError, exit 2) before any runs;
    on Ray the runs train on the cluster's machines, so only the spelling is checked."""
    from pursuit.training.train import check_device

    for device in dict.fromkeys(s.run.train.device for s in specs):
        check_device(device, "train.device", here=backend == "local")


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
    workers = check_workers(workers)
    check_backend(backend)
    check_devices(specs, backend)
    runs_dir.mkdir(parents=True, exist_ok=True)
    planned = schedule(plan_jobs(specs, runs_dir, batch), runs_dir)
    # Finished runs are reported here, never sent to a worker: a stop can then only ever
    # leave unfinished runs "interrupted", and a rerun of a finished sweep starts nothing.
    outcomes = [
        {"name": s.name, "status": "skipped"} for j in planned if _finished(j, runs_dir) for s in j
    ]
    _report([], outcomes, progress)
    planned = [j for j in planned if not _finished(j, runs_dir)]
    # Not from the jobs left to run: a rerun must give each run the thread count it had.
    per_job = threads or max(1, usable_cores() // workers)
    jobs = [
        ([s.name for s in j], [to_dict(_threaded(s.run, per_job)) for s in j], str(runs_dir))
        for j in planned
    ]
    result = SweepResult()
    if jobs and backend == "ray":
        outcomes += _run_ray(jobs, address, retries, progress)
    elif jobs:
        outcomes += _run_local(jobs, workers, progress)
    rank = {n: i for i, n in enumerate(names)}
    for out in sorted(outcomes, key=lambda o: rank[o["name"]]):  # the specs' order
        result.status[out["name"]] = out["status"]
        if "error" in out:
            result.errors[out["name"]] = out["error"]
    (runs_dir / "sweep.json").write_text(
        json.dumps({"status": result.status, "errors": result.errors}, indent=2, sort_keys=True)
    )
    full = [o["error"] for o in outcomes if o.get("disk_full")]
    if full:
        n = len(result.interrupted)
        raise DiskFull(
            f"sweep stopped: {full[0]}; {n} run{'s' if n != 1 else ''} saved at their last "
            "checkpoint or not started"
        )
    if result.interrupted:
        n = len(result.interrupted)
        raise Interrupted(
            f"sweep stopped: {n} run{'s' if n != 1 else ''} saved mid-way or not started "
            f"({len(result.status) - n} finished or failed); rerun the same command to continue"
        )
    return result


Job = tuple[list[str], list[dict[str, Any]], str]


def _report(outs: list[dict[str, Any]], got: list[dict[str, Any]], progress: Any) -> None:
    for out in got:
        outs.append(out)
        if progress:
            progress(out)


def _run_local(
    jobs: list[Job],
    workers: int,
    progress: Callable[[dict[str, Any]], None] | None,
) -> list[dict[str, Any]]:
    outs: list[dict[str, Any]] = []
    if workers == 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs):  # the trainer's own StopFlag handles signals here
            got = run_job(*job)
            _report(outs, got, progress)
            if any(o["status"] == INTERRUPTED for o in got):
                _report(outs, _interrupted([n for j in jobs[i + 1 :] for n in j[0]]), progress)
                break
        return outs
    # "spawn": a fresh interpreter per worker (no forked torch/numba thread pools).
    with ProcessPoolExecutor(
        max_workers=min(workers, len(jobs)),
        mp_context=get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    ) as pool:
        futures = {pool.submit(run_job, *job): job for job in jobs}
        pending, full = set(futures), False
        with _PoolStopper(pool) as stopper:
            while pending:
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                for f in done:
                    got = _interrupted(futures[f][0]) if f.cancelled() else f.result()
                    _report(outs, got, progress)
                    full |= any(o.get("disk_full") for o in got)
                if stopper.signum is not None or full:  # jobs not yet started never start
                    for f in pending:
                        f.cancel()
    return outs


class _PoolStopper(SignalScope):
    """The parent's SIGINT/SIGTERM while a pool trains: the first asks every worker to save
    and stop (:data:`STOP_SIGNAL`, harmless if the signal reached the workers too) and
    ``signum`` tells the caller to cancel the jobs not yet started; a second kills the
    workers and exits 130."""

    def __init__(self, pool: ProcessPoolExecutor) -> None:
        self.pool = pool
        self.signum: int | None = None

    def _pids(self) -> list[int]:
        return list(getattr(self.pool, "_processes", None) or {})

    def _handle(self, signum: int, frame: object) -> None:
        if self.signum is not None:
            print("\npursuit: second interrupt, stopping every run now", file=sys.stderr)
            for pid in self._pids():
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            os._exit(130)
        self.signum = signum
        print(
            f"\npursuit: {signal.Signals(signum).name}: the running jobs save a checkpoint, "
            "then stop; no new runs start (interrupt again to stop at once)",
            file=sys.stderr,
        )
        for pid in self._pids():
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, STOP_SIGNAL)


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
        return outs
    finally:
        if started_here:
            ray.shutdown()
