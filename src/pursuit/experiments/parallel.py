"""Independent evaluation jobs on several processes, results in submission order.

``pursuit robustness --workers N`` and ``pursuit crossplay --workers N`` (and a
reproduction's robustness and cross-play steps) hand their jobs to :func:`ordered_map`.
Every job seeds its own generators from the evaluation seed, so the rows are the same,
in the same order, for any number of workers (tests check it bit for bit).

Workers are fresh interpreters ("spawn": no forked torch or numba thread pools), each
with its share of the cores for the environment's threads. They ignore SIGINT and SIGTERM:
the parent notes them, kills the workers at once (an evaluation has nothing to save) and
then lets the signal do what it would have done (the CLI: "pursuit: interrupted", exit
130). A worker whose parent is gone (``kill -9``) exits by itself within a second.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import active_children, get_context
from typing import Any, TypeVar

from pursuit.config.schema import as_int
from pursuit.errors import UsageError
from pursuit.signals import SignalScope
from pursuit.threads import usable_cores

T = TypeVar("T")
R = TypeVar("R")


def check_workers(workers: Any, flag: str = "--workers") -> int:
    """``workers`` as a positive plain int (a NumPy integer counts; None: the number of
    cores); anything else is a UsageError naming ``flag``, the value and the allowed range."""
    if workers is None:
        return usable_cores()
    n = as_int(workers)
    if n is None or not 1 <= n <= 1024:
        raise UsageError(f"{flag}: {workers!r} out of range; allowed [1, 1024]")
    return n


_IN_WORKER = False
STOPS = {signal.SIGINT, signal.SIGTERM}


def in_worker() -> bool:
    """True in a process that :func:`ordered_map` started."""
    return _IN_WORKER


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(130)


def no_process_shared_bar_lock() -> None:
    """In a pool worker: tqdm bars (disabled ones too) lock with a threading lock only.
    tqdm's default also makes a multiprocessing lock, a named semaphore in the resource
    tracker shared with the parent; a worker killed at a stop never releases it, and the
    tracker then warns of "leaked semaphore objects" as the command exits. A worker's bars
    print nothing, so no lock shared across processes is needed."""
    from tqdm import std

    std.TqdmDefaultWriteLock.mp_lock = None


def _init(parent: int, threads: int) -> None:
    global _IN_WORKER
    _IN_WORKER = True
    no_process_shared_bar_lock()
    # A terminal's Ctrl-C or a group's SIGTERM reaches the workers too: the parent alone
    # decides (it kills them), so a job never dies half-way into an error it would report.
    for sig in STOPS:
        signal.signal(sig, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOPS)  # blocked since the spawn (below)
    os.environ["PURSUIT_NUM_THREADS"] = str(threads)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def ordered_map(
    fn: Callable[[T], R],
    items: Sequence[T],
    workers: int = 1,
    done: Callable[[T], None] | None = None,
) -> list[R]:
    """``[fn(x) for x in items]``, on up to ``workers`` processes when there is more than
    one job (``fn`` and the items must pickle). ``done(x)`` runs in this process as each
    job finishes (a progress bar). A job's exception is raised here, the other jobs
    cancelled. SIGINT or SIGTERM kills the workers, then acts as it would have without the
    pool (under Python's Ctrl-C handler or the CLI's SIGTERM one: KeyboardInterrupt)."""
    tick = done or (lambda x: None)
    n = min(check_workers(workers), len(items))
    if n <= 1:
        out = []
        for x in items:
            out.append(fn(x))
            tick(x)
        return out
    threads = max(1, usable_cores() // n)
    with _Stop() as stop:
        pool = ProcessPoolExecutor(
            max_workers=n,
            mp_context=get_context("spawn"),
            initializer=_init,
            initargs=(os.getpid(), threads),
        )
        before = set(active_children())
        try:
            # The workers start in submit(). Until their initializer ignores the stop
            # signals, a group's Ctrl-C would kill one mid-import with a traceback: they
            # start with the signals blocked (a mask survives exec), as multiprocessing's
            # resource tracker does.
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, STOPS)
            try:
                futures = [pool.submit(fn, x) for x in items]
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            index = {f: i for i, f in enumerate(futures)}
            pending = set(futures)
            while pending and stop.signum is None:
                finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                for f in finished:
                    f.result()  # a job's error ends the map now, not after the others
                    tick(items[index[f]])
            if stop.signum is None:
                out = [f.result() for f in futures]
                pool.shutdown(wait=True)
                return out
        except BaseException:
            _kill(pool, before)
            raise
        _kill(pool, before)
    _resignal(stop)  # outside the scope: the signal does what it would have done here
    raise KeyboardInterrupt  # (a handler that returned: the results are lost all the same)


class _Stop(SignalScope):
    """SIGINT/SIGTERM while a pool evaluates: only noted, so that no KeyboardInterrupt can
    land inside the pool's own bookkeeping (a worker started but not yet registered would
    outlive the kill); the map's loop sees it within 0.2 s."""

    signum: int | None = None

    def _handle(self, signum: int, frame: object) -> None:
        if self.signum is None and self._old.get(signum) != signal.SIG_IGN:
            self.signum = signum

    def previous(self) -> Any:
        return self._old.get(self.signum) if self.signum is not None else None


def _kill(pool: ProcessPoolExecutor, before: set[Any]) -> None:
    """SIGKILL every worker of ``pool`` (also one it started and had not registered)."""
    procs = {p.pid for p in set(active_children()) - before if p.pid is not None}
    procs |= set(getattr(pool, "_processes", None) or {})
    for pid in procs:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    pool.shutdown(wait=False, cancel_futures=True)


def _resignal(stop: _Stop) -> None:
    """Do what ``stop.signum`` would have done without the scope: call the handler that was
    there (Python's Ctrl-C one, the CLI's SIGTERM one: KeyboardInterrupt), or for the
    default action, deliver the signal again."""
    old, signum = stop.previous(), stop.signum
    assert signum is not None
    if callable(old):
        old(signum, None)
    elif old == signal.SIG_DFL:
        os.kill(os.getpid(), signum)
        time.sleep(1.0)  # the default action (termination) lands here
