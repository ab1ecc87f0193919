"""How many threads pursuit uses when not told: the cores this process may run on.

``os.cpu_count()`` counts the machine's cores, also those a container, a cluster scheduler or
``taskset`` keeps this process off; :func:`usable_cores` counts the ones it may use.
Training's ``train.threads = 0`` follows the user's ``OMP_NUM_THREADS`` when it is set, as
torch itself does (:func:`torch_threads`): a 2-thread torch round sharing its cores with
another busy process waits at every OpenMP barrier, so ``OMP_NUM_THREADS=1`` is how a user
says "one core is taken".
"""

from __future__ import annotations

import os

from pursuit.errors import UsageError


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity; the machine's count elsewhere)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def _positive(name: str) -> int | None:
    """The environment variable ``name`` as a positive integer; None when unset or empty."""
    raw = os.environ.get(name, "").strip()
    if not raw:
        return None
    if not raw.isdigit() or int(raw) < 1:
        raise UsageError(f"{name}={raw!r}: expected a positive integer (a thread count)")
    return int(raw)


def torch_threads(requested: int) -> int:
    """torch's CPU threads for ``train.threads = requested``: itself when positive; for 0,
    ``OMP_NUM_THREADS`` when set, else :func:`usable_cores`."""
    if requested > 0:
        return requested
    return _positive("OMP_NUM_THREADS") or usable_cores()


def env_threads() -> int:
    """Worker threads of the environment for large batches: ``PURSUIT_NUM_THREADS`` when
    set, else :func:`usable_cores`."""
    return _positive("PURSUIT_NUM_THREADS") or usable_cores()
