"""Crash-safe checkpoints: temporary folder, fsync, manifest of SHA-256 hashes, rename.

A checkpoint is a folder ``checkpoints/ckpt-<episodes>-<updates>/`` holding ``state.pt``
(learners, optimisers, counters, every RNG, the env batch), ``buffer.pt`` (the replay
buffer) and ``manifest.json`` (format version, each file's size and SHA-256, a content
hash of every tensor). It is written into a hidden temporary folder, each file fsynced,
then renamed into place: a crash at any moment leaves either the old set or the new one.
Loading checks the manifest and every hash *before* deserialising, and deserialises with
``torch.load(weights_only=True)``, so a file carrying a pickle payload is never executed.
Older checkpoints are pruned only after the new one verifies.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import pickle
import shutil
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pursuit.errors import CheckpointError

#: 3: networks in NetSpec order (LayerNorm tensors when configured), the state attack's own
#: generator (pursuit 0.3). 2: (N, out, in) weights, per-team slices of the group Adam state.
FORMAT_VERSION = 3
#: Older formats this pursuit cannot read (2: pursuit 0.2's learner state and config; 1:
#: (N, in, out) weights, per-team torch Adam state).
OLDEST_FORMAT_VERSION = 3
FILES = ("state.pt", "buffer.pt")
MANIFEST = "manifest.json"
PREFIX = "ckpt-"
TMP_PREFIX = ".tmp-"


def _delay_hook_from_env() -> Callable[[str], None] | None:
    """Test-only: ``PURSUIT_TEST_SAVE_DELAY=<seconds>`` makes every save sleep that long after
    each of its writes (and after its rename), so a fault-injection test can ``kill -9`` a
    training process at random moments inside a save. Read once, at import; never set it
    for real runs."""
    raw = os.environ.get("PURSUIT_TEST_SAVE_DELAY", "").strip()
    if not raw:
        return None
    delay = float(raw)
    return lambda step: time.sleep(delay)


#: Test-only hook called between the writes of a save (fault injection slows it down).
_save_hook: Callable[[str], None] | None = _delay_hook_from_env()


# --------------------------------------------------------------------------- tree codec
def to_saveable(tree: Any) -> Any:
    """numpy arrays → tensors (what ``weights_only`` loading accepts), recursively."""
    if isinstance(tree, np.ndarray):
        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(tree).copy())}
    if isinstance(tree, dict):
        return {k: to_saveable(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return type(tree)(to_saveable(v) for v in tree)
    return tree


def from_saveable(tree: Any) -> Any:
    if isinstance(tree, dict):
        if set(tree) == {"__ndarray__"}:
            return tree["__ndarray__"].numpy()
        return {k: from_saveable(v) for k, v in tree.items()}
    if isinstance(tree, list):
        return [from_saveable(v) for v in tree]
    if isinstance(tree, tuple):
        return tuple(from_saveable(v) for v in tree)
    return tree


def content_hash(tree: Any) -> str:
    """SHA-256 over every leaf of a state tree in key order (tensors by their bytes)."""
    h = hashlib.sha256()

    def walk(node: Any, path: str) -> None:
        if isinstance(node, dict):
            for k in sorted(node, key=str):
                walk(node[k], f"{path}/{k}")
        elif isinstance(node, (list, tuple)):
            for i, v in enumerate(node):
                walk(v, f"{path}[{i}]")
        else:
            h.update(path.encode())
            if isinstance(node, torch.Tensor):
                t = node.detach().cpu().contiguous()
                h.update(str(t.dtype).encode() + str(tuple(t.shape)).encode())
                h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
            elif isinstance(node, np.ndarray):
                h.update(str(node.dtype).encode() + str(node.shape).encode() + node.tobytes())
            else:
                h.update(repr(node).encode())

    walk(tree, "")
    return h.hexdigest()


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class _Sink:
    """A file wrapper that remembers why a write failed: ``torch.save`` turns the OSError of a
    full disk into a RuntimeError ("unexpected pos …"), which would hide the real reason."""

    def __init__(self, fh: Any) -> None:
        self.fh = fh
        self.error: OSError | None = None

    def write(self, data: Any) -> int:
        try:
            return self.fh.write(data)
        except OSError as exc:
            self.error = exc
            raise

    def flush(self) -> None:
        self.fh.flush()


def _write_file(path: Path, write: Callable[[Any], None]) -> None:
    with open(path, "wb") as fh:
        sink = _Sink(fh)
        try:
            write(sink)
        except RuntimeError:
            if sink.error is not None:
                raise sink.error from None
            raise
        fh.flush()
        os.fsync(fh.fileno())


def _discard(path: Path) -> None:
    """Delete a checkpoint folder crash-safely: rename it to a temporary name first (atomic),
    so a crash half-way through the deletion leaves a temporary that the next start removes,
    never a half-deleted ``ckpt-*`` folder."""
    trash = path.with_name(f"{TMP_PREFIX}del-{path.name}-{os.getpid()}")
    try:
        os.replace(path, trash)
    except OSError:
        trash = path
    shutil.rmtree(trash, ignore_errors=True)


# --------------------------------------------------------------------------- save
def _torch_save(obj: Any, fh: Any) -> None:
    torch.save(obj, fh)


def save(
    ckpt_root: Path, name: str, parts: dict[str, Any], meta: dict[str, Any], keep: int
) -> Path:
    """Atomically write checkpoint ``name`` with ``parts`` {"state.pt": tree, "buffer.pt": tree}.

    Returns the final folder. Raises CheckpointError (with the path) if the disk is full
    or the written files do not verify; the previous checkpoints are then untouched.
    """
    ckpt_root.mkdir(parents=True, exist_ok=True)
    final = ckpt_root / name
    tmp = ckpt_root / f"{TMP_PREFIX}{name}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        files = {}
        hashes = {}
        for fname, tree in parts.items():
            obj = to_saveable(tree)
            hashes[fname] = content_hash(obj)
            _write_file(tmp / fname, functools.partial(_torch_save, obj))
            if _save_hook is not None:
                _save_hook(fname)
            files[fname] = {
                "bytes": (tmp / fname).stat().st_size,
                "sha256": sha256_file(tmp / fname),
            }
        manifest = {
            "format_version": FORMAT_VERSION,
            "name": name,
            "created": time.time(),
            "files": files,
            "content_sha256": hashes,
            "meta": meta,
        }
        text = json.dumps(manifest, indent=2, sort_keys=True).encode()
        _write_file(tmp / MANIFEST, lambda fh: fh.write(text))
        if _save_hook is not None:
            _save_hook(MANIFEST)
        _fsync_dir(tmp)
        if final.exists():
            _discard(final)
        os.replace(tmp, final)
        _fsync_dir(ckpt_root)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise CheckpointError(
            f"{final}: could not write the checkpoint ({exc.strerror or exc}); "
            "the previous checkpoints are kept"
        ) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if _save_hook is not None:
        _save_hook("renamed")
    try:
        verify(final)
    except CheckpointError:
        _discard(final)  # never leave a newest checkpoint that does not verify
        raise
    prune(ckpt_root, keep, protect=final)
    return final


def prune(ckpt_root: Path, keep: int, protect: Path | None = None) -> None:
    """Delete all but the ``keep`` newest *valid* checkpoints (and stale temporaries)."""
    clean_temporaries(ckpt_root)
    valid = [c for c in list_checkpoints(ckpt_root) if _is_valid(c)]
    for old in valid[:-keep] if keep > 0 else valid:
        if protect is None or old != protect:
            _discard(old)


def clean_temporaries(ckpt_root: Path) -> list[Path]:
    """Remove half-written temporary folders left by a crash; returns what was removed."""
    removed = []
    if ckpt_root.is_dir():
        for p in ckpt_root.iterdir():
            if p.name.startswith(TMP_PREFIX):
                shutil.rmtree(p, ignore_errors=True)
                removed.append(p)
    return removed


def list_checkpoints(ckpt_root: Path) -> list[Path]:
    """Checkpoint folders, oldest first (names sort by episodes, then updates)."""
    if not ckpt_root.is_dir():
        return []
    return sorted(p for p in ckpt_root.iterdir() if p.is_dir() and p.name.startswith(PREFIX))


def checkpoint_name(episodes: int, updates: int, vec_steps: int) -> str:
    return f"{PREFIX}{episodes:010d}-{updates:010d}-{vec_steps:012d}"


# --------------------------------------------------------------------------- verify / load
def verify(path: Path) -> dict[str, Any]:
    """Check a checkpoint without deserialising it; returns its manifest.

    Raises CheckpointError naming the path and the reason: missing or unreadable manifest,
    newer format version, missing file, wrong size (truncated), wrong hash (corrupt).
    """
    mpath = path / MANIFEST
    if not mpath.is_file():
        raise CheckpointError(f"{path}: no {MANIFEST} (incomplete or not a checkpoint)")
    try:
        manifest = json.loads(mpath.read_text())
        version = int(manifest["format_version"])
        files = manifest["files"]
        if not isinstance(files, dict) or not all(isinstance(v, dict) for v in files.values()):
            raise TypeError("'files' is not a table of tables")
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(
            f"{mpath}: unreadable manifest ({type(exc).__name__}: {exc})"
        ) from None
    if version < OLDEST_FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: format version {version} was written by an older pursuit, whose network "
            f"and optimiser layout this one ({FORMAT_VERSION}) does not read; retrain, or "
            "resume with the pursuit that wrote it"
        )
    if version > FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: format version {version} is newer than this pursuit "
            f"understands ({FORMAT_VERSION}); upgrade pursuit"
        )
    for fname in FILES:
        if fname not in files:
            raise CheckpointError(f"{mpath}: lists no {fname} (manifest edited?)")
        fpath = path / fname
        if not fpath.is_file():
            raise CheckpointError(f"{fpath}: missing")
        size = fpath.stat().st_size
        if size != files[fname].get("bytes"):
            raise CheckpointError(
                f"{fpath}: {size} bytes, manifest says {files[fname].get('bytes')} "
                "(truncated or modified)"
            )
        if sha256_file(fpath) != files[fname].get("sha256"):
            raise CheckpointError(f"{fpath}: SHA-256 does not match the manifest (corrupted)")
    return manifest


def _is_valid(path: Path) -> bool:
    try:
        verify(path)
        return True
    except CheckpointError:
        return False


def load(path: Path, files: tuple[str, ...] = FILES) -> dict[str, Any]:
    """Verify, then deserialise (weights only) the requested files of a checkpoint."""
    manifest = verify(path)
    out: dict[str, Any] = {"manifest": manifest}
    for fname in files:
        try:
            obj = torch.load(path / fname, map_location="cpu", weights_only=True)
        except Exception as exc:  # an unsafe or malformed pickle
            raise CheckpointError(
                f"{path / fname}: refused to load ({_load_reason(exc)})"
            ) from None
        out[fname] = from_saveable(obj)
    return out


def _load_reason(exc: Exception) -> str:
    """The informative line of a load error (torch's weights-only refusal opens with advice to
    turn the protection off, which is not what a user of a checkpoint should do)."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    if isinstance(exc, pickle.UnpicklingError) and len(lines) > 1:
        skip = ("Check the documentation", "Please file an issue", "(1)", "(2)")
        detail = []
        for ln in lines[1:]:
            if not ln.startswith(skip):
                ln = ln.split("WeightsUnpickler error:")[-1].split(" Please use")[0].strip()
                detail += [ln] if ln else []
        return f"the weights-only unpickler refused it: {'; '.join(detail)[:300]}"
    return f"{type(exc).__name__}: {lines[0][:200] if lines else ''}"


def named(ckpt_root: Path, name: str) -> Path:
    """The checkpoint ``name``, verified (CheckpointError if it is missing or damaged)."""
    path = ckpt_root / name
    verify(path)
    return path


def valid_names(ckpt_root: Path) -> list[str]:
    """Names of the checkpoints that verify, oldest first."""
    return [c.name for c in list_checkpoints(ckpt_root) if _is_valid(c)]


def latest(ckpt_root: Path, auto: bool = False) -> Path | None:
    """The newest checkpoint. If it does not verify: CheckpointError, or with ``auto`` the
    newest one that does (with a warning). None when there is no checkpoint at all."""
    found = list_checkpoints(ckpt_root)
    if not found:
        return None
    try:
        verify(found[-1])
        return found[-1]
    except CheckpointError as exc:
        if not auto:
            raise CheckpointError(
                f"{exc}. Use --resume auto to fall back to the newest valid checkpoint"
            ) from None
        for older in reversed(found[:-1]):
            if _is_valid(older):
                warnings.warn(f"{exc}; resuming from {older.name} instead", stacklevel=2)
                return older
        raise CheckpointError(f"{ckpt_root}: no checkpoint verifies (newest: {exc})") from None
