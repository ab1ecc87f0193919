"""Output paths a command will create: refused before any work when they cannot be.

Every command's output (``--out``, ``--json``, ``--run-dir``) is checked by the CLI before
its handler starts (:func:`check_output`): "cannot write <path>: <part> is a file, not a
folder" (or "… is not writable": no permission, a read-only file system), exit 2. A
``FileExistsError``, ``NotADirectoryError``, ``PermissionError`` or read-only file system
met later while creating one is reported the same way (:func:`clash_message`).
Imports nothing of pursuit but its errors.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Literal

from pursuit.errors import UsageError

__all__ = ["RUN_FILES", "blocking_part", "check_output", "clash_message", "run_file"]

Kind = Literal["folder", "file"]

#: The files of a run folder (:mod:`pursuit.training.runs`: its config, metrics, timing,
#: DONE mark and lock) and of the folders that hold runs (a seed batch's ``batch.json``, a
#: reproduction's ``reproduce.json``): another output written onto one would destroy what
#: it records, so :func:`check_output` refuses it.
RUN_FILES = frozenset(
    {"config.toml", "metrics.csv", "timing.json", "DONE", ".lock", "batch.json", "reproduce.json"}
)
#: A folder holding one of these is a run folder or a folder of runs.
RUN_MARKS = ("config.toml", "batch.json", "reproduce.json")
#: A run folder's subfolders that only training writes.
RUN_SUBFOLDERS = ("checkpoints", "tb")


def _holds_runs(folder: Path) -> bool:
    return any((folder / mark).is_file() for mark in RUN_MARKS)


def run_file(path: str | os.PathLike[str]) -> str | None:
    """What of a run ``path`` would overwrite or add to (its ``metrics.csv``, its
    ``checkpoints/`` folder …), or None when it is no part of one that training keeps."""
    p = Path(os.path.abspath(path))
    if p.name in RUN_FILES and _holds_runs(p.parent):
        return f"{p.parent}'s {p.name}"
    for part in (p, *p.parents):
        if part.name in RUN_SUBFOLDERS and (part.parent / RUN_MARKS[0]).is_file():
            return f"the {part.name}/ folder of the run {part.parent}"
    return None


def blocking_part(path: str | os.PathLike[str], kind: Kind = "folder") -> str | None:
    """Why ``path`` cannot be created as a ``kind``, or None when it can: ``path`` itself,
    or the nearest of its parents that exists, is a file where a folder must be — or, for
    a file, ``path`` is a folder — or that nearest part is not writable by this process
    (``os.access``: its permissions, or a read-only file system)."""
    p = Path(path)
    for part in (p, *p.parents):
        if not os.path.lexists(part):
            continue
        if part == p and kind == "file":
            if part.is_dir():
                return f"{part} is a folder, not a file"
            return None if os.access(part, os.W_OK) else f"{part} is not writable"
        if not part.is_dir():
            return f"{part} is a file, not a folder"
        return None if os.access(part, os.W_OK | os.X_OK) else f"{part} is not writable"
    return None


def check_output(path: str | os.PathLike[str], flag: str, kind: Kind = "folder") -> None:
    """Raise :class:`UsageError` (exit 2) naming ``flag`` when ``path`` cannot be created
    as a ``kind`` (:func:`blocking_part`), or is a file or folder of a run that only
    training writes (:func:`run_file`); call it before any work starts."""
    why = blocking_part(path, kind)
    if why is not None:
        raise UsageError(f"{flag}: cannot write {path}: {why}")
    ours = run_file(path)
    if ours is not None:
        raise UsageError(
            f"{flag}: {path} is {ours}, which training keeps; writing there would destroy "
            f"the run's record: choose another {kind}"
        )


def clash_message(exc: BaseException, outputs: dict[str, str]) -> str | None:
    """The one line for a ``FileExistsError``/``NotADirectoryError`` raised while creating
    one of ``outputs`` (flag → path) or something under it, or a ``PermissionError`` or
    read-only file system met there; None when ``exc`` is about another path (then it is
    not the user's input: a bug)."""
    denied = isinstance(exc, PermissionError) or getattr(exc, "errno", None) == errno.EROFS
    clash = isinstance(exc, FileExistsError | NotADirectoryError)
    filename = getattr(exc, "filename", None)
    if not (clash or denied) or filename is None:
        return None
    hit = Path(os.fsdecode(filename))
    where = Path(os.path.abspath(hit))
    for flag, out in outputs.items():
        root = Path(os.path.abspath(out))
        if where == root or root in where.parents:
            if denied:
                strerror = getattr(exc, "strerror", None) or "not writable"
                return f"{flag}: cannot write {hit}: {strerror.lower()}"
            why = blocking_part(hit) or f"{hit} exists and is not a folder"
            return f"{flag}: cannot write {hit}: {why}"
    return None
