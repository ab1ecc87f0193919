"""Per-episode metrics (docs/spec.md §5) from a batched step's end-of-episode accumulators."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from pursuit.env.core import StepOut
from pursuit.env.state import EnvState

#: Columns of one episode's metrics row, in file order.
EPISODE_COLUMNS = (
    "return_pursuers",  # mean over pursuers of their undiscounted returns
    "return_evaders",  # mean over evaders
    "first_capture_step",  # 1-based step of the first capture; NaN when none
    "capture_events",  # Σ_steps Σ_pursuers 1[pursuer within attack range of an evader]
    "success",  # 1 when any capture happened
    "collision_steps_pursuers",  # Σ over pursuers of steps spent inside an obstacle
    "collision_steps_evaders",
    "collided_pursuers",  # 1 when some pursuer entered an obstacle during the episode
    "collided_evaders",
    "length",  # steps in the episode
)


def episode_metrics(out: StepOut, num_pursuers: int) -> dict[str, np.ndarray]:
    """Metrics of the episodes that ended in this step, one entry per finished env.

    Returns a dict of 1-D arrays (length = number of finished envs, in env order), keyed
    by :data:`EPISODE_COLUMNS`, plus ``env`` (which env each row came from).
    """
    done = np.flatnonzero(out.terminated | out.truncated)
    ep = out.episode
    ret = ep["return"][done]
    coll = ep["collision_steps"][done]
    first = ep["first_capture_step"][done].astype(np.float64)
    first[first == 0] = np.nan
    p = num_pursuers
    return {
        "env": done,
        "return_pursuers": ret[:, :p].mean(axis=1),
        "return_evaders": ret[:, p:].mean(axis=1),
        "first_capture_step": first,
        "capture_events": ep["capture_events"][done].astype(np.int64),
        "success": (ep["first_capture_step"][done] > 0).astype(np.int64),
        "collision_steps_pursuers": coll[:, :p].sum(axis=1),
        "collision_steps_evaders": coll[:, p:].sum(axis=1),
        "collided_pursuers": (coll[:, :p].sum(axis=1) > 0).astype(np.int64),
        "collided_evaders": (coll[:, p:].sum(axis=1) > 0).astype(np.int64),
        "length": ep["length"][done].astype(np.int64),
    }


def json_ready(tree: Any) -> Any:
    """``tree`` (dicts, lists, tuples, scalars; numpy scalars too) as JSON can hold it: every
    NaN or infinity becomes None (``null``; JSON has no NaN), numpy scalars Python ones. The
    one conversion of every JSON file pursuit writes; dump the result with
    ``allow_nan=False``."""
    if isinstance(tree, Mapping):
        return {k: json_ready(v) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return [json_ready(v) for v in tree]
    if isinstance(tree, np.generic):
        tree = tree.item()
    if isinstance(tree, float) and not math.isfinite(tree):
        return None
    return tree


def episode_record(metrics: Mapping[str, np.ndarray], k: int = 0) -> dict[str, float | int | None]:
    """Row ``k`` of :func:`pursuit.env.metrics.episode_metrics` as JSON-ready Python scalars.

    ``first_capture_step`` is an int, or ``None`` for an episode without capture (NaN).
    """
    row: dict[str, float | int | None] = {}
    for key, col in metrics.items():
        if key == "env":
            continue
        v = json_ready(col[k].item())
        row[key] = int(v) if key == "first_capture_step" and v is not None else v
    return row


def partial_metrics(state: EnvState, out: StepOut, num_pursuers: int) -> dict[str, np.ndarray]:
    """Metrics of the episodes in progress (every env), from the state's running accumulators."""
    ep = {
        "return": state.ep_return,
        "capture_events": state.ep_capture_events,
        "first_capture_step": state.ep_first_capture,
        "collision_steps": state.ep_collision_steps,
        "length": state.t,
    }
    ones = np.ones(state.num_envs, dtype=np.bool_)
    return episode_metrics(out._replace(truncated=ones, episode=ep), num_pursuers)
