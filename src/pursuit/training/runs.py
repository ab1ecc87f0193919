"""Run folders: where everything of one training run lies, and who may write it.

Layout of ``run_dir`` (:class:`RunPaths` names each path)::

    config.toml        the resolved RunConfig (every field), the run's identity
    metrics.csv        one row per finished episode (docs/spec.md §5), append-only
    checkpoints/       crash-safe checkpoints (pursuit.training.checkpoint)
    tb/                TensorBoard scalars
    timing.json        wall and CPU seconds of each training session and the machine it ran
                       on (not in checkpoints)
    DONE               written when training reached its episode count
    .lock              held (flock) by the one process writing the folder; holds its PID

This module owns the layout, the lock, the one resume rule (:func:`blocking_changes`),
the timing record and reading the metrics back; :mod:`pursuit.training.train` keeps the
loop.
"""

from __future__ import annotations

import csv
import dataclasses
import fcntl
import json
import os
import shlex
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pursuit.config import to_dict
from pursuit.config.run import RunConfig, load_run
from pursuit.config.schema import toml_value
from pursuit.env.metrics import EPISODE_COLUMNS
from pursuit.errors import FULL_DISK_ERRNOS, CheckpointError, DiskFull, FolderBusy, UsageError
from pursuit.outputs import check_output

if TYPE_CHECKING:
    import pandas as pd

CONFIG = "config.toml"
METRICS = "metrics.csv"
CHECKPOINTS = "checkpoints"
TB = "tb"
TIMING = "timing.json"
DONE = "DONE"
LOCK = ".lock"
METRIC_FIELDS = ("episode", "env", *EPISODE_COLUMNS, "env_steps", "updates")

#: Fields that may change on resume without changing what is computed.
RESUMABLE_CHANGES = frozenset(
    {
        "train.episodes",
        "train.device",
        "train.threads",
        "train.log_every",
        "train.checkpoint_every",
        "train.keep_checkpoints",
    }
)


@dataclass(frozen=True)
class RunPaths:
    """Every path of a run folder."""

    root: Path

    @property
    def config(self) -> Path:
        return self.root / CONFIG

    @property
    def metrics(self) -> Path:
        return self.root / METRICS

    @property
    def checkpoints(self) -> Path:
        return self.root / CHECKPOINTS

    @property
    def tb(self) -> Path:
        return self.root / TB

    @property
    def timing(self) -> Path:
        return self.root / TIMING

    @property
    def done(self) -> Path:
        return self.root / DONE

    @property
    def lock(self) -> Path:
        return self.root / LOCK


#: Seconds a new writer waits for a killed holder whose exit is still under way.
EXIT_GRACE_S = 10.0


def _exiting(pid: int) -> bool:
    """Whether process ``pid`` is gone or on its way out: a zombie, or a SIGKILL pending
    (a process killed inside an fsync keeps its locks until the call returns)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        except OSError:
            return False
        return False
    fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
    if fields.get("State", "").strip().startswith(("Z", "X")):
        return True
    sigkill = 1 << (9 - 1)
    return any(int(fields.get(k, "0").strip() or "0", 16) & sigkill for k in ("SigPnd", "ShdPnd"))


def resume_command(run_dir: Path | str) -> str:
    """The exact command that continues the run in ``run_dir``."""
    return f"pursuit train --run-dir {shlex.quote(str(run_dir))} --resume"


# --------------------------------------------------------------------------- the lock
class FolderLock:
    """An exclusive ``flock`` on ``folder/.lock`` for the life of the writing process.

    The kernel drops a flock when its holder exits, however it exits (``kill -9``
    included), so a stale lock file never blocks. The file is never deleted: deleting it
    would let a second process lock a fresh file while a first still holds the old one.
    """

    def __init__(self, folder: Path | str, what: str = "run folder") -> None:
        self.folder, self.what = Path(folder), what
        self.path = self.folder / LOCK
        self._fh: Any = None

    def acquire(self) -> FolderLock:
        """Create the folder if needed and take the lock, or raise FolderBusy (a UsageError)
        at once.

        A holder that is already exiting (killed, its kernel-side teardown pending) is
        waited for up to :data:`EXIT_GRACE_S`; a live holder is refused at once.
        """
        self.folder.mkdir(parents=True, exist_ok=True)
        fh = open(self.path, "a+")  # noqa: SIM115 (held until release())
        deadline = time.monotonic() + EXIT_GRACE_S
        while True:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                fh.seek(0)
                pid = fh.read().strip() or "unknown"
                if not (pid.isdigit() and _exiting(int(pid))) or time.monotonic() > deadline:
                    fh.close()
                    raise FolderBusy(
                        f"{self.folder}: this {self.what} is being written by another pursuit "
                        f"process (PID {pid}); wait for it to finish or stop it (a stopped "
                        "run resumes with --resume)"
                    ) from None
                time.sleep(0.05)
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        self._fh = fh
        return self

    def release(self) -> None:
        if self._fh is not None:
            fh, self._fh = self._fh, None
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
            fh.close()

    @property
    def held(self) -> bool:
        return self._fh is not None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


# --------------------------------------------------------------------------- config
def dump_toml(data: Mapping[str, Any], prefix: str = "") -> str:
    """A small TOML writer for config dicts (scalars, lists, nested tables; None omitted)."""
    lines, tables = [], []
    for k, v in data.items():
        if v is None:
            continue
        if isinstance(v, Mapping):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {toml_value(v)}")
    out = ""
    if prefix:
        out += f"[{prefix}]\n"
    out += "\n".join(lines) + ("\n" if lines else "")
    for k, v in tables:
        out += "\n" + dump_toml(v, f"{prefix}.{k}" if prefix else k)
    return out


def config_toml(run: RunConfig, header: str = "written by pursuit train") -> str:
    """``run`` as the TOML text of a ``config.toml`` (loadable back with ``--config``)."""
    return f"# Resolved configuration of this run ({header}).\n" + dump_toml(to_dict(run))


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, Mapping):
            out.update(flatten(v, key))
        else:
            out[key] = v
    return out


def config_diff(
    old: RunConfig | Mapping[str, Any], new: RunConfig | Mapping[str, Any]
) -> dict[str, tuple[Any, Any]]:
    """{dotted field: (old, new)} for every field that differs (configs or their dicts)."""
    a, b = (flatten(x if isinstance(x, Mapping) else to_dict(x)) for x in (old, new))
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def blocking_changes(
    old: RunConfig | Mapping[str, Any], new: RunConfig | Mapping[str, Any]
) -> dict[str, tuple[Any, Any]]:
    """The resume rule: the differing fields a resume may not change (all but
    :data:`RESUMABLE_CHANGES`, which change the speed or the length, not the computation)."""
    return {k: v for k, v in config_diff(old, new).items() if k not in RESUMABLE_CHANGES}


def format_diff(diff: Mapping[str, tuple[Any, Any]]) -> str:
    return ", ".join(f"{k}: {a} → {b}" for k, (a, b) in diff.items())


def write_config(run_dir: Path, run: RunConfig) -> None:
    tmp = run_dir / f".{CONFIG}.tmp"
    tmp.write_text(config_toml(run))
    os.replace(tmp, run_dir / CONFIG)


def has_run(run_dir: Path | str) -> bool:
    return (Path(run_dir) / CONFIG).is_file()


def read_config(run_dir: Path | str) -> RunConfig:
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise UsageError(f"{run_dir}: no such folder (a run folder: the --run-dir of train)")
    if not run_dir.is_dir():
        raise UsageError(f"{run_dir}: is a file, not a run folder (the --run-dir of train)")
    if not has_run(run_dir):
        raise UsageError(f"{run_dir}: not a pursuit run folder (no {CONFIG}){_batch_hint(run_dir)}")
    return load_run(None, run_dir / CONFIG)


#: The file of a ``train --seeds`` batch folder (:data:`pursuit.training.batch.BATCH_FILE`).
BATCH = "batch.json"


def _batch_members(folder: Path) -> tuple[list[tuple[int, Path]], str]:
    """The run folders ``seed-N`` of a ``train --seeds`` batch in ``folder``, by seed, and
    their names for a message (``seed-0 … seed-4``); empty for any other folder."""
    members = []
    for d in folder.glob("seed-*") if folder.is_dir() else ():
        seed = d.name.removeprefix("seed-")
        if seed.isdigit() and has_run(d):
            members.append((int(seed), d))
    members.sort()
    if not members:
        return [], ""
    names = members[0][1].name
    if len(members) > 1:
        names = f"{names} … {members[-1][1].name}"
    return members, names


def _batch_hint(folder: Path) -> str:
    """For the folder of a ``train --seeds`` batch: which members it holds and how to pass
    one; else empty."""
    members, names = _batch_members(folder)
    if not members:
        return ""
    return f"; it holds seed batch members {names}: pass one of them, e.g. {members[0][1]}"


# --------------------------------------------------------------------------- opening
def check_resumable(run_dir: Path, resume: bool) -> None:
    """Refuse, before anything is created, a folder that cannot hold this run's writer."""
    check_output(run_dir, "--run-dir")  # a file at or above it: refused, as every output
    if resume and not has_run(run_dir):
        raise UsageError(
            f"--run-dir {run_dir}: holds no pursuit run to resume (no {CONFIG}); drop "
            "--resume to start a new run there"
        )


def open_run_dir(
    run_dir: Path, run: RunConfig, resume: bool, overwrite: bool
) -> tuple[FolderLock, bool]:
    """Lock ``run_dir`` and create or check it; returns (the held lock, whether to resume).

    The lock is taken before anything is read or written, so a second writer is refused
    at once (UsageError naming the folder and the holder's PID) and never touches it.
    """
    check_resumable(run_dir, resume)
    lock = FolderLock(run_dir).acquire()
    try:
        return lock, prepare_run_dir(run_dir, run, resume, overwrite)
    except BaseException:
        lock.release()
        raise


def prepare_run_dir(run_dir: Path, run: RunConfig, resume: bool, overwrite: bool) -> bool:
    """Create or check ``run_dir`` (the caller holds its lock). Returns True when an
    existing run is to be resumed.

    A folder holding a different run is refused unless ``overwrite``; the same run is
    refused unless ``resume`` (so nothing is silently retrained or mixed); ``resume``
    without a run is refused (:func:`check_resumable`).
    """
    check_resumable(run_dir, resume)
    found = has_run(run_dir)
    if not found and (run_dir / BATCH).is_file():
        names = _batch_members(run_dir)[1]
        raise UsageError(
            f"--run-dir {run_dir}: holds a seed batch of pursuit train --seeds ({BATCH}"
            f"{', members ' + names if names else ''}), not a run: continue it with --resume, "
            "train this run in another folder, or delete the batch to start again "
            "(--overwrite replaces a run, not a batch)"
        )
    if found and overwrite:
        _empty(run_dir)
        found = False
    if not found:
        if run_dir.is_dir() and _entries(run_dir) and not overwrite:
            raise UsageError(
                f"--run-dir {run_dir}: folder is not empty and holds no pursuit run; "
                "choose another folder or pass --overwrite"
            )
        run_dir.mkdir(parents=True, exist_ok=True)
        write_config(run_dir, run)
        return False
    old = read_config(run_dir)
    diff = config_diff(old, run)
    if not resume:
        what = f"a different run ({format_diff(diff)})" if diff else "this run already"
        raise UsageError(
            f"--run-dir {run_dir}: holds {what}; pass --resume to continue it "
            "or --overwrite to start again"
        )
    blocking = blocking_changes(old, run)
    if blocking:
        raise CheckpointError(
            f"{run_dir}: cannot resume with a different configuration: {format_diff(blocking)}"
        )
    if diff:
        if run.train.episodes < episodes_saved(run_dir):  # nothing to train: the folder
            # keeps its own target rather than one below the episodes it already holds
            train = dataclasses.replace(run.train, episodes=old.train.episodes)
            run = dataclasses.replace(run, train=train)
        if config_diff(old, run):
            write_config(run_dir, run)
    return True


def episodes_saved(run_dir: Path) -> int:
    """The episode count of the run's newest checkpoint (its name says it), 0 without one."""
    folder = RunPaths(run_dir).checkpoints
    names = [p.name for p in folder.iterdir()] if folder.is_dir() else []
    counts = [n.removeprefix("ckpt-").split("-")[0] for n in names if n.startswith("ckpt-")]
    return max((int(c) for c in counts if c.isdigit()), default=0)


def _entries(folder: Path) -> list[Path]:
    """The folder's contents, less the lock file (which a writer creates first)."""
    return [p for p in folder.iterdir() if p.name != LOCK]


def _empty(folder: Path) -> None:
    """Delete everything in ``folder`` but its lock (held by the caller)."""
    import shutil

    for p in _entries(folder):
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()


# --------------------------------------------------------------------------- metrics
class MetricsWriter:
    """Append-only CSV of per-episode rows; truncated back to a checkpoint on resume."""

    def __init__(self, path: Path, keep_rows: int | None = None) -> None:
        self.path = path
        if keep_rows is None or not path.exists():
            with open(path, "w", newline="") as fh:
                csv.writer(fh).writerow(METRIC_FIELDS)
        else:
            self._truncate(keep_rows)
        self.fh = open(path, "a", newline="")  # noqa: SIM115 (closed by close())
        self.writer = csv.writer(self.fh)

    def _truncate(self, rows: int) -> None:
        """Keep the header and the first ``rows`` rows, cutting in place: no block is
        written, so a resume on a full disk cannot lose the rows it keeps (a row torn by a
        full disk after the checkpoint goes with the rest)."""
        with open(self.path, "rb") as fh:
            data = fh.read()
        kept = data.split(b"\n", rows + 1)  # the header, the rows, then the rest
        if len(kept) < rows + 2:
            have = max(data.count(b"\n") - 1, 0)
            raise CheckpointError(
                f"{self.path}: has {have} rows, the checkpoint expects "
                f"{rows}; the metrics file was cut"
            )
        os.truncate(self.path, len(data) - len(kept[-1]))

    def write(
        self, first_episode: int, rows: Mapping[str, np.ndarray], env_steps: int, updates: int
    ) -> None:
        n = len(rows["env"])
        for k in range(n):
            vals: list[object] = [first_episode + k, int(rows["env"][k])]
            for c in EPISODE_COLUMNS:
                v = rows[c][k]
                vals.append(
                    ""
                    if isinstance(v, float | np.floating) and np.isnan(v)
                    else (repr(float(v)) if isinstance(v, float | np.floating) else int(v))
                )
            vals += [env_steps, updates]
            try:
                self.writer.writerow(vals)
            except OSError as exc:
                if exc.errno not in FULL_DISK_ERRNOS:
                    raise
                raise DiskFull(
                    f"no space left on device writing {self.path} (the run's last "
                    "checkpoint is kept)"
                ) from exc

    def flush(self) -> None:
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        self.fh.close()


def read_metrics(run_dir: Path | str, columns: Sequence[str] | None = None) -> pd.DataFrame | None:
    """A run's ``metrics.csv`` as a DataFrame (one row per episode), None if it has none;
    only ``columns`` (in the file's order) when given."""
    import pandas as pd

    path = Path(run_dir) / METRICS
    if not path.is_file():
        return None
    cols = None if columns is None else list(dict.fromkeys(columns))
    return pd.read_csv(path, usecols=cols, float_precision="round_trip")


# --------------------------------------------------------------------------- timing
def record_timing(
    run_dir: Path, wall: float, cpu: float, episodes: int, device: str = "cpu"
) -> None:
    """Append this session's wall and CPU seconds to ``timing.json`` (kept out of the
    checkpoints, which must be bit-identical between runs), with the machine they were
    measured on (:func:`pursuit.host.describe`: CPU, cores, torch threads, GPU)."""
    from pursuit.host import describe

    path = Path(run_dir) / TIMING
    sessions = json.loads(path.read_text()) if path.is_file() else []
    sessions.append(
        {
            "wall_s": round(wall, 3),
            "cpu_s": round(cpu, 3),
            "episodes_end": episodes,
            "ended": time.time(),
            "host": describe(device),
        }
    )
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(sessions, indent=1))
    os.replace(tmp, path)


def run_seconds(run_dir: Path | str) -> tuple[float, float]:
    """(wall, CPU) seconds spent training a run folder, over all its sessions."""
    path = Path(run_dir) / TIMING
    sessions = json.loads(path.read_text()) if path.is_file() else []
    return sum(x["wall_s"] for x in sessions), sum(x["cpu_s"] for x in sessions)
