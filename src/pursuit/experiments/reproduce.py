"""``pursuit reproduce``: train the grid, evaluate, and build the report — resumable.

Layout of the output folder::

    runs/<run>/            one training run per (pursuers, evaders[, tag], seed); see
                           pursuit.training.runs; seeds of one cell train in seed batches
    eval/…                 every evaluation (pursuit.experiments.evaluations)
    reproduce.json         what was asked: experiments, scale, seeds, version; "sessions":
                           each call's wall-clock ("stopped": ended by a signal, resumable;
                           "no_train": evaluated only); other keys (a "note") are kept
    report.md, claims.*, table*.*, exp3.*, robust/crossplay/ablation/readings tables,
    fig9–fig13, profiles, robustness and cross-play figures   (pursuit.experiments.report)

Experiments: the paper's exp1 … exp5, and ``robust`` (test-time perturbations of the exp1
pursuers and exp2 evaders), ``crossplay`` (exp1 pursuers × exp2 evaders and scripted
players), ``ablation`` (A2-MADDPG's parts alone, the noise control, sensitivity to ε and
σ_s) and ``readings`` (Exp 1 and 4 under the paper's literal episode end and β3 = 0.1).

Every step skips what is already there: finished runs are reused, half-way runs resume,
evaluations are recomputed only when their runs changed. The folder is locked
(``.lock``, :class:`pursuit.training.runs.FolderLock`) while a reproduction writes it; each
training run locks its own run folder too.
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pursuit.config.schema import as_int
from pursuit.errors import Interrupted, UsageError
from pursuit.experiments import evaluations
from pursuit.experiments.evaluations import EVAL_SEED
from pursuit.experiments.grid import SCALES, training_specs
from pursuit.experiments.parallel import check_workers
from pursuit.experiments.sweep import INTERRUPTED, Backend, check_backend, run_sweep
from pursuit.training.runs import DONE, FolderLock

__all__ = ["EVAL_SEED", "EXPERIMENTS", "TRAINS_FOR", "expand", "reproduce", "trained_for"]

EXPERIMENTS = (
    "exp1",
    "exp2",
    "exp3",
    "exp4",
    "exp5",
    "robust",
    "crossplay",
    "ablation",
    "readings",
)
#: The training experiments (grid cells) each experiment needs.
TRAINS_FOR: dict[str, tuple[str, ...]] = {
    "exp1": ("exp1",),
    "exp2": ("exp2",),
    "exp3": ("exp1",),
    "exp4": ("exp1",),
    "exp5": ("exp2",),
    "robust": ("exp1", "exp2"),
    "crossplay": ("exp1", "exp2"),
    "ablation": ("ablation",),
    "readings": ("readings",),
}


def trained_for(exps: list[str]) -> list[str]:
    """The training experiments (grid cells) that ``exps`` need, sorted, each once."""
    return sorted({t for x in exps for t in TRAINS_FOR[x]})


#: The most training seeds per algorithm a reproduction takes (``--seeds K``: 0 … K-1).
MAX_SEEDS = 100
#: The most seeds of one cell a reproduction trains as one batch (``--batch-seeds``).
MAX_BATCH = 10
REPORT_STEPS = 1  # the bar's part for writing report.md, its tables and figures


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


def auto_batch(seeds: int, run: Any) -> int:
    """Seeds per batch: all of a cell's seeds up to :data:`MAX_BATCH`, fewer where half the
    available memory would not hold their replay buffers."""
    from pursuit import memory
    from pursuit.config import TEAMS
    from pursuit.training.buffer import ReplayBuffer

    cfg = run.scenario
    shapes = {t: (cfg.team_size(t), cfg.obs_dim(t)) for t in TEAMS}
    per = ReplayBuffer.estimate_bytes(run.train.buffer_size, shapes, cfg.num_agents)
    avail = memory.available_memory()
    fit = MAX_BATCH if avail is None else max(1, int(0.5 * avail // max(per, 1)))
    return max(1, min(seeds, MAX_BATCH, fit))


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
    batch: int | None = None,
    train: bool = True,
) -> dict[str, Any]:
    """Run the requested experiments at ``scale`` with ``seeds`` training seeds into ``out``.

    ``batch``: the most seeds of one cell trained together (default :func:`auto_batch`; 1
    trains every run on its own — the same results, slower).

    ``train=False`` (``--no-train``): train nothing; evaluate and report the runs that have
    finished (a look at a reproduction still under way, stopped with Ctrl-C, or at runs
    trained elsewhere). The report says how many runs it is missing; the same command
    without ``--no-train`` trains them and brings every evaluation up to date.

    ``progress``: one overall bar with an ETA over the training runs, then the evaluations
    and the report (True), none (False), or a tqdm bar to add these steps to (the demo's).
    ``log``: where the one-line messages go (default: printed above the bar). Returns
    {"report": path, "failed": [run names]}.
    """
    from pursuit.training.train import check_device

    if scale not in SCALES:
        raise UsageError(f"--scale: {scale!r} is not one of {', '.join(SCALES)}")
    n_seeds, n_batch = as_int(seeds), as_int(batch)
    if n_seeds is None or not 1 <= n_seeds <= MAX_SEEDS:
        raise UsageError(f"--seeds: {seeds!r} out of range; allowed [1, {MAX_SEEDS}]")
    if batch is not None and (n_batch is None or not 1 <= n_batch <= 1024):
        raise UsageError(f"--batch-seeds: {batch!r} out of range; allowed [1, 1024]")
    seeds, batch = n_seeds, n_batch
    if workers is not None:
        check_workers(workers)
    # Where and on what the runs train, before anything is printed or written: a run
    # refused later would leave a "Partial" report of failed runs behind.
    if train:
        check_backend(backend)
    check_device(device, "--device", here=train and backend == "local")
    exps = expand(exps)
    out = Path(out)
    if not train:
        _some_finished(exps, scale, seeds, out)
    with FolderLock(out, "reproduction folder"):
        return _reproduce(
            exps, scale, seeds, out, backend, address, workers, device, log, progress, batch, train
        )


def _some_finished(exps: list[str], scale: str, seeds: int, out: Path) -> None:
    """``--no-train`` needs a finished run to evaluate: refuse before writing anything."""
    specs = training_specs(trained_for(exps), scale, list(range(seeds)))
    if not any((out / "runs" / s.name / DONE).is_file() for s in specs):
        raise UsageError(
            f"--no-train: none of the {len(specs)} training runs of {', '.join(exps)} with "
            f"--seeds {seeds} has finished in {out / 'runs'}; nothing to evaluate (drop "
            "--no-train to train them)"
        )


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
    batch: int | None,
    train: bool = True,
) -> dict[str, Any]:
    from tqdm.auto import tqdm

    from pursuit import __version__
    from pursuit.experiments.report import build_report

    seed_list = _record_request(out, exps, scale, seeds, __version__)
    specs = training_specs(trained_for(exps), scale, seed_list, device)
    size = batch if batch is not None else auto_batch(len(seed_list), specs[0].run)
    # Every part of the call is on the bar: the training runs, the evaluations and the
    # report (its tables, figures and bootstrap intervals take a while): it reaches 100 %
    # only once the report is written.
    steps = (len(specs) if train else 0) + evaluations.steps(exps, seed_list) + REPORT_STEPS
    if isinstance(progress, bool):
        bar = tqdm(total=steps, desc="reproduce", unit="step", disable=not progress)
    else:
        bar = progress
        bar.total = (bar.total or 0) + steps
        bar.refresh()
    say = log or (bar.write if not bar.disable else print)
    start = time.perf_counter()
    failed: list[str] = []
    try:
        if train:
            say(
                f"reproduce {', '.join(exps)} at scale {scale!r}, seeds {seed_list}: "
                f"{len(specs)} training runs in seed batches of up to {size} ({backend} "
                f"backend) into {out / 'runs'}"
            )
            failed = _train(specs, out, backend, workers, address, size, bar, say)
            say(
                f"training finished in {time.perf_counter() - start:.0f} s; evaluating and "
                "writing the report"
            )
        else:
            done = sum((out / "runs" / s.name / DONE).is_file() for s in specs)
            say(
                f"reproduce {', '.join(exps)} at scale {scale!r}, seeds {seed_list}, "
                f"--no-train: {done} of {len(specs)} training runs in {out / 'runs'} have "
                "finished; evaluating those"
            )
        t_eval = time.perf_counter()
        stage = _Stage(bar)
        evaluations.evaluate_all(
            out, exps, seed_list, scale, say, tick=stage.tick, workers=workers, part=stage.part
        )
        _record_time(out, exps, time.perf_counter() - start, time.perf_counter() - t_eval, train)
        report = build_report(out)
        bar.update(REPORT_STEPS)
    except (Interrupted, KeyboardInterrupt):  # saved and resumable: the call still counts
        _record_time(out, exps, time.perf_counter() - start, None, train)
        raise
    finally:
        if bar is not progress:
            bar.close()
    return {"report": report, "failed": failed}


class _Stage:
    """The bar's evaluation part: ``tick()`` a whole step; ``part(f)`` moves the bar to the
    fraction f of the step under way (the robustness and cross-play steps are long), so the
    bar never stands still while they run and never counts a step before it ends."""

    def __init__(self, bar: Any) -> None:
        self.bar = bar
        self.base: float | None = None  # the bar's count when the step under way began

    # Moved by update(), not by setting n, so that tqdm's rate and ETA follow the motion.
    def part(self, f: float) -> None:
        if self.base is None:
            self.base = float(self.bar.n)
        to = round(self.base + min(max(f, 0.0), 0.999), 3)
        if to > self.bar.n:
            self.bar.update(to - self.bar.n)

    def tick(self) -> None:
        base, self.base = self.base, None
        self.bar.update(1 if base is None else base + 1 - self.bar.n)


def _train(
    specs: Any,
    out: Path,
    backend: Backend,
    workers: int | None,
    address: str | None,
    size: int,
    bar: Any,
    say: Any,
) -> list[str]:
    """Train every run of ``specs`` not yet finished (in seed batches of up to ``size``),
    the bar following their episodes; the names of the runs that failed."""
    runs = RunsProgress(specs, out / "runs", bar)

    def tick(res: dict[str, Any]) -> None:
        # A run a stop interrupted (saved mid-way, or never started) is not finished: the
        # bar keeps what it trained, never counts it done.
        n = runs.count() if res["status"] == INTERRUPTED else runs.finished(res["name"])
        say(
            f"  [{n}/{len(specs)}] {res['name']}: {res['status']}"
            + (f" — {res['error']}" if res.get("error") else "")
        )

    with runs.polling():
        result = run_sweep(
            specs,
            out / "runs",
            backend=backend,
            workers=workers,
            address=address,
            progress=tick,
            batch=size,
        )
    return list(result.failed)


class RunsProgress:
    """The bar's training part: a finished run counts 1, a running one the fraction of its
    episodes in its ``metrics.csv`` (read incrementally every ``every`` seconds by a
    background thread), so the bar and its ETA move while long runs and seed batches
    train, whatever the backend (the run folders are on a shared file system)."""

    def __init__(self, specs: Any, runs_dir: Path, bar: Any, every: float = 5.0) -> None:
        self.target = {s.name: max(1, s.run.train.episodes) for s in specs}
        self.runs_dir, self.bar, self.every = runs_dir, bar, every
        self.base = float(bar.n)
        self.done: set[str] = set()
        self.rows: dict[str, tuple[int, int]] = {}  # name -> (bytes read, newlines seen)
        self.lock = threading.Lock()

    def _rows(self, name: str) -> int:
        path = self.runs_dir / name / "metrics.csv"
        pos, lines = self.rows.get(name, (0, 0))
        try:
            size = path.stat().st_size
            if size < pos:  # rewritten (a resume truncated it): count again
                pos, lines = 0, 0
            with open(path, "rb") as fh:
                fh.seek(pos)
                chunk = fh.read()
        except OSError:
            return 0
        self.rows[name] = (pos + len(chunk), lines + chunk.count(b"\n"))
        return max(0, self.rows[name][1] - 1)  # the header line

    def _show(self) -> None:
        part = sum(
            min(0.99, self._rows(n) / t) for n, t in self.target.items() if n not in self.done
        )
        self.bar.n = round(self.base + len(self.done) + part, 2)
        self.bar.refresh()

    def count(self) -> int:
        """How many runs are finished."""
        with self.lock:
            return len(self.done)

    def finished(self, name: str) -> int:
        """Count run ``name`` as finished; how many are."""
        with self.lock:
            self.done.add(name)
            self._show()
            return len(self.done)

    @contextlib.contextmanager
    def polling(self) -> Iterator[None]:
        stop = threading.Event()

        def loop() -> None:
            while not stop.wait(self.every):
                with self.lock:
                    self._show()

        thread = threading.Thread(target=loop, name="reproduce-progress", daemon=True)
        if not self.bar.disable:
            thread.start()
        try:
            yield
        finally:
            stop.set()
            if thread.is_alive():
                thread.join()
            with self.lock:
                self.bar.n = self.base + len(self.done)
                self.bar.refresh()


def _record_time(
    out: Path, exps: list[str], total: float, evaluation: float | None, trained: bool = True
) -> None:
    """Append this call's wall-clock (training + evaluation) to ``reproduce.json``;
    ``evaluation`` None: the call was stopped by a signal (``"stopped": true``) before it
    finished, after ``total`` seconds."""
    meta_path = out / "reproduce.json"
    meta = _stored_meta(meta_path)
    call: dict[str, Any] = {"experiments": exps, "wall_s": round(total, 1)}
    if evaluation is None:
        call["stopped"] = True
    else:
        call["evaluation_s"] = round(evaluation, 1)
    call["ended"] = time.time()
    if not trained:
        call["no_train"] = True
    meta.setdefault("sessions", []).append(call)
    meta_path.write_text(json.dumps(meta, indent=2))


def _stored_meta(path: Path) -> dict[str, Any]:
    """``reproduce.json`` as an earlier call wrote it; a damaged one is a UsageError naming
    it (:func:`pursuit.experiments.report.checked_meta`), before anything is trained."""
    from pursuit.experiments.report import checked_meta
    from pursuit.experiments.stored import read_json

    return checked_meta(path, read_json(path))


def _record_request(out: Path, exps: list[str], scale: str, seeds: int, version: str) -> list[int]:
    """Write ``reproduce.json`` (what was asked, merged with earlier calls: keys this
    function does not own, such as a hand-written ``"note"``, are kept); the seeds."""
    meta_path = out / "reproduce.json"
    seed_list = list(range(seeds))
    meta: dict[str, Any] = {"experiments": exps, "scale": scale, "seeds": seed_list}
    if meta_path.is_file():  # a later call may add experiments or seeds, never change the scale
        old = _stored_meta(meta_path)
        meta = {**old, **meta}
        if old.get("scale") != scale:
            raise UsageError(
                f"--out {out}: holds a reproduction at scale {old.get('scale')!r}, "
                f"not {scale!r}; use another folder"
            )
        meta["experiments"] = list(dict.fromkeys(old["experiments"] + exps))
        meta["seeds"] = sorted(set(old["seeds"]) | set(seed_list))
    meta["version"] = version
    meta_path.write_text(json.dumps(meta, indent=2))
    return seed_list
