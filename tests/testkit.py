"""What many tests share (``pythonpath = ["tests"]`` in pyproject.toml makes it importable)."""

from __future__ import annotations

from typing import Any

#: A training run small enough for a test (seconds), with a checkpoint every 20 episodes.
SMALL_TRAIN: dict[str, Any] = {
    "episodes": 40,
    "num_envs": 10,
    "batch_size": 32,
    "buffer_size": 2000,
    "warmup": 200,
    "checkpoint_every": 20,
    "threads": 1,
}
