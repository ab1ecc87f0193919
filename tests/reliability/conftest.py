"""Fixtures of the fault-injection suite: child processes that never outlive a test."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # reliability_helpers, next to this file

from reliability_helpers import Children, run_config

from pursuit.training import checkpoint
from pursuit.training.train import train


@pytest.fixture
def children(tmp_path: Path):
    """Start ``pursuit`` children in their own process groups; every group is SIGKILLed at
    teardown, whatever the test did, so no process outlives it."""
    kids = Children(tmp_path / "child-logs")
    try:
        yield kids
    finally:
        kids.kill_all()


@pytest.fixture(scope="session")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished SMALL run (a2maddpg pursuers, maddpg evaders, 40 episodes) with two
    checkpoints, at episodes 20 and 40. Read-only: damage a copy (``run_dir``)."""
    run_dir = tmp_path_factory.mktemp("base") / "run"
    train(run_config(), run_dir, progress=False)
    assert len(checkpoint.list_checkpoints(run_dir / "checkpoints")) == 2
    return run_dir


@pytest.fixture
def run_dir(base: Path, tmp_path: Path) -> Path:
    """A copy of the base run without its DONE marker, free to damage and resume."""
    dst = tmp_path / "run"
    shutil.copytree(base, dst)
    (dst / "DONE").unlink()
    return dst
