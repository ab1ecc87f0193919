"""Run folders: the resolved config beside the metrics, checkpoints and TensorBoard logs.

Layout of ``run_dir``::

    config.toml        the resolved RunConfig (every field), the run's identity
    metrics.csv        one row per finished episode (SPEC §5), append-only
    checkpoints/       crash-safe checkpoints (pursuit.training.checkpoint)
    tb/                TensorBoard scalars
    DONE               written when training reached its episode count
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pursuit.config import to_dict
from pursuit.config.run import RunConfig, load_run
from pursuit.env.metrics import EPISODE_COLUMNS
from pursuit.errors import CheckpointError, UsageError

CONFIG = "config.toml"
METRICS = "metrics.csv"
DONE = "DONE"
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


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        return (
            repr(v)
            if np.isfinite(v)
            else ("inf" if v > 0 else "-inf")
            if not np.isnan(v)
            else "nan"
        )
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


def dump_toml(data: Mapping[str, Any], prefix: str = "") -> str:
    """A small TOML writer for config dicts (scalars, lists, nested tables; None omitted)."""
    lines, tables = [], []
    for k, v in data.items():
        if v is None:
            continue
        if isinstance(v, Mapping):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    out = ""
    if prefix:
        out += f"[{prefix}]\n"
    out += "\n".join(lines) + ("\n" if lines else "")
    for k, v in tables:
        out += "\n" + dump_toml(v, f"{prefix}.{k}" if prefix else k)
    return out


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, Mapping):
            out.update(flatten(v, key))
        else:
            out[key] = v
    return out


def config_diff(old: RunConfig, new: RunConfig) -> dict[str, tuple[Any, Any]]:
    """{dotted field: (old, new)} for every field that differs."""
    a, b = flatten(to_dict(old)), flatten(to_dict(new))
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def format_diff(diff: Mapping[str, tuple[Any, Any]]) -> str:
    return ", ".join(f"{k}: {a} → {b}" for k, (a, b) in diff.items())


def write_config(run_dir: Path, run: RunConfig) -> None:
    text = "# Resolved configuration of this run (written by pursuit train).\n" + dump_toml(
        to_dict(run)
    )
    tmp = run_dir / f".{CONFIG}.tmp"
    tmp.write_text(text)
    os.replace(tmp, run_dir / CONFIG)


def read_config(run_dir: Path) -> RunConfig:
    path = run_dir / CONFIG
    if not path.is_file():
        raise UsageError(f"{run_dir}: not a pursuit run folder (no {CONFIG})")
    return load_run(None, path)


def prepare_run_dir(run_dir: Path, run: RunConfig, resume: bool, overwrite: bool) -> bool:
    """Create or check ``run_dir``. Returns True when an existing run is to be resumed.

    A folder holding a different run is refused unless ``overwrite``; the same run is
    refused unless ``resume`` (so nothing is silently retrained or mixed).
    """
    if run_dir.exists() and not run_dir.is_dir():
        raise UsageError(f"--run-dir {run_dir}: exists and is not a folder")
    has_run = (run_dir / CONFIG).is_file()
    if has_run and overwrite:
        import shutil

        shutil.rmtree(run_dir)
        has_run = False
    if not has_run:
        if run_dir.is_dir() and any(run_dir.iterdir()) and not overwrite:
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
    blocking = {k: v for k, v in diff.items() if k not in RESUMABLE_CHANGES}
    if blocking:
        raise CheckpointError(
            f"{run_dir}: cannot resume with a different configuration: {format_diff(blocking)}"
        )
    if diff:
        write_config(run_dir, run)
    return True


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
        with open(self.path, newline="") as fh:
            lines = fh.readlines()
        if len(lines) - 1 < rows:
            raise CheckpointError(
                f"{self.path}: has {len(lines) - 1} rows, the checkpoint expects "
                f"{rows}; the metrics file was cut"
            )
        with open(self.path, "w", newline="") as fh:
            fh.writelines(lines[: rows + 1])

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
            self.writer.writerow(vals)

    def flush(self) -> None:
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        self.fh.close()
