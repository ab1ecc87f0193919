"""Every exception a user can meet, and the CLI's documented exit codes.

This module imports nothing of pursuit, so that every layer (the environment included) can
raise these without importing the layers above it.
"""

from __future__ import annotations

import errno

EXIT_OK = 0
EXIT_INTERNAL = 1  # a bug: please report it with the traceback (PURSUIT_DEBUG=1)
EXIT_USAGE = 2  # bad input: configuration, command line, actions, unplaceable geometry
EXIT_CHECKPOINT = 3  # a checkpoint is corrupt, of a newer format, or incompatible; or disk full
EXIT_NUMERIC = 4  # training stopped on a NaN/inf; the last good checkpoint is kept
EXIT_PARTIAL = 5  # a sweep/reproduction finished, but some runs failed (rerun to retry them)
EXIT_INTERRUPTED = 75  # stopped by SIGINT/SIGTERM after saving: resumable with --resume
EXIT_ABORTED = 130  # a second interrupt (exited at once), or one outside training

#: Every exit code and what it means: the one source of ``pursuit --help``'s list and of the
#: README's "Exit codes" table, whose "meaning" column says the same (tests/test_readme.py).
EXIT_MEANINGS: tuple[tuple[int, str], ...] = (
    (EXIT_OK, "success"),
    (EXIT_INTERNAL, "internal error (a bug)"),
    (
        EXIT_USAGE,
        "bad input: configuration, command line, actions, unplaceable geometry, not enough "
        "memory, an output path at or under a file, not writable, or onto a run's own files; "
        "an earlier recording or drawing that rollout or render would replace; a run or "
        "reproduction folder another process is writing; --resume on a folder with no run",
    ),
    (
        EXIT_CHECKPOINT,
        "a checkpoint is corrupt, of a newer or retired format, or incompatible; or the disk "
        "is full (a checkpoint, the metrics or a result could not be written)",
    ),
    (
        EXIT_NUMERIC,
        "training stopped on a NaN/inf; the message says where; the last good checkpoint is kept",
    ),
    (EXIT_PARTIAL, "a sweep or reproduction finished, but some runs failed"),
    (
        EXIT_INTERRUPTED,
        "stopped by SIGINT/SIGTERM after saving a verified checkpoint (a run, a seed batch, "
        "or every running job of a sweep or reproduction)",
    ),
    (
        EXIT_ABORTED,
        "a second SIGINT: exited at once, without saving; or SIGINT/SIGTERM outside training "
        "(evaluating, writing reports)",
    ),
)


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message
        super().__init__(f"{path}: {message}" if path else message)

    def __reduce__(self) -> tuple[type[ConfigError], tuple[str, str]]:
        # From a pool worker to its parent: rebuilt from both fields, not the joined text.
        return (type(self), (self.path, self.message))


class UsageError(ValueError):
    """Bad command-line input that is not a config field (paths, run folders, names)."""


class FolderBusy(UsageError):
    """A run or reproduction folder is locked by another live pursuit process."""


class SpawnError(RuntimeError):
    """The scenario's geometry left no room to place an obstacle or an agent."""


class ActionError(ValueError):
    """Actions of the wrong shape, non-finite, or outside [-1, 1]."""


class CheckpointError(RuntimeError):
    """A checkpoint cannot be used: corrupt, missing, of a newer format, or incompatible."""


class NumericalError(RuntimeError):
    """A non-finite value appeared in training; says where it came from."""


class DiskFull(RuntimeError):
    """The disk filled up while pursuit was writing (metrics, results, a sweep's records):
    what was saved before is kept. Its text says what could not be written; the CLI adds
    what to do (:func:`user_message`)."""


class Interrupted(Exception):
    """Training was stopped by a signal after a checkpoint was written."""


EXIT_CODES: tuple[tuple[type[BaseException], int], ...] = (
    (ConfigError, EXIT_USAGE),
    (UsageError, EXIT_USAGE),
    (SpawnError, EXIT_USAGE),
    (ActionError, EXIT_USAGE),
    (CheckpointError, EXIT_CHECKPOINT),
    (DiskFull, EXIT_CHECKPOINT),
    (NumericalError, EXIT_NUMERIC),
    (Interrupted, EXIT_INTERRUPTED),
)


#: What a write fails with when the disk (or the user's quota) is full.
FULL_DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})


def disk_full(exc: BaseException | None) -> BaseException | None:
    """The full-disk error behind ``exc`` — itself, or what it was raised from or while
    handling (a close that fails again after a failed write) — preferring a
    :class:`DiskFull`, then one that names its file; None when the disk is not the reason."""
    chain: list[BaseException] = []
    while exc is not None and exc not in chain and len(chain) < 16:
        chain.append(exc)
        exc = exc.__cause__ or exc.__context__
    full: list[BaseException] = [e for e in chain if isinstance(e, DiskFull)]
    oses: list[OSError] = [
        e for e in chain if isinstance(e, OSError) and e.errno in FULL_DISK_ERRNOS
    ]
    oses.sort(key=lambda e: not e.filename)  # one naming its file first
    full += oses
    return full[0] if full else None


def user_message(exc: BaseException) -> str:
    """The one line the CLI prints for a user-facing error; for a full disk, what could not
    be written and what to do."""
    full = None if isinstance(exc, CheckpointError) else disk_full(exc)
    if full is None:
        return str(exc)
    return (
        f"{full_disk_fact(full)}: free space, then run the same command again (what was "
        "saved is kept: a sweep or reproduction continues where it stopped, a training run "
        "resumes from its last checkpoint with --resume auto)"
    )


def full_disk_fact(full: BaseException) -> str:
    """What could not be written, from :func:`disk_full`'s error."""
    if isinstance(full, OSError) and not isinstance(full, DiskFull):
        return "no space left on device" + (f" writing {full.filename}" if full.filename else "")
    return str(full)


def exit_code(exc: BaseException) -> int | None:
    """The documented exit code for a user-facing error, None for a bug."""
    if disk_full(exc) is not None:
        return EXIT_CHECKPOINT
    for cls, code in EXIT_CODES:
        if isinstance(exc, cls):
            return code
    return None
