"""Every exception a user can meet, and the CLI's documented exit codes.

This module imports nothing of pursuit, so that every layer (the environment included) can
raise these without importing the layers above it.
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_INTERNAL = 1  # a bug: please report it with the traceback (PURSUIT_DEBUG=1)
EXIT_USAGE = 2  # bad input: configuration, command line, actions, unplaceable geometry
EXIT_CHECKPOINT = 3  # a checkpoint is corrupt, of a newer format, or incompatible
EXIT_NUMERIC = 4  # training stopped on a NaN/inf; the last good checkpoint is kept
EXIT_PARTIAL = 5  # a sweep/reproduction finished, but some runs failed (rerun to retry them)
EXIT_INTERRUPTED = 75  # stopped by SIGINT/SIGTERM after saving: resumable with --resume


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


class SpawnError(RuntimeError):
    """The scenario's geometry left no room to place an obstacle or an agent."""


class ActionError(ValueError):
    """Actions of the wrong shape, non-finite, or outside [-1, 1]."""


class CheckpointError(RuntimeError):
    """A checkpoint cannot be used: corrupt, missing, of a newer format, or incompatible."""


class NumericalError(RuntimeError):
    """A non-finite value appeared in training; says where it came from."""


class Interrupted(Exception):
    """Training was stopped by a signal after a checkpoint was written."""


EXIT_CODES: tuple[tuple[type[BaseException], int], ...] = (
    (ConfigError, EXIT_USAGE),
    (UsageError, EXIT_USAGE),
    (SpawnError, EXIT_USAGE),
    (ActionError, EXIT_USAGE),
    (CheckpointError, EXIT_CHECKPOINT),
    (NumericalError, EXIT_NUMERIC),
    (Interrupted, EXIT_INTERRUPTED),
)


def exit_code(exc: BaseException) -> int | None:
    """The documented exit code for a user-facing error, None for a bug."""
    for cls, code in EXIT_CODES:
        if isinstance(exc, cls):
            return code
    return None
