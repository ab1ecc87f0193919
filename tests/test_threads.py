"""Default thread counts: the cores this process may use, and the user's OMP_NUM_THREADS."""

from __future__ import annotations

import os

import pytest
import torch

from pursuit.config.run import load_run
from pursuit.env import core
from pursuit.errors import UsageError
from pursuit.threads import env_threads, torch_threads, usable_cores
from pursuit.training.train import Trainer


def test_usable_cores_is_the_affinity_not_the_machine(monkeypatch) -> None:
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {3}, raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    assert usable_cores() == 1
    monkeypatch.delattr(os, "sched_getaffinity")
    assert usable_cores() == 64


def test_threads_zero_follows_omp_num_threads_else_the_cores(monkeypatch) -> None:
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3}, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert torch_threads(0) == 1
    assert torch_threads(3) == 3  # an explicit train.threads wins
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert torch_threads(0) == 4
    monkeypatch.setenv("PURSUIT_NUM_THREADS", "2")
    assert env_threads() == core.num_threads() == 2
    monkeypatch.delenv("PURSUIT_NUM_THREADS")
    assert env_threads() == 4


@pytest.mark.parametrize("value", ["0", "-1", "two", "1.5"])
def test_a_bad_thread_variable_is_named(monkeypatch, value: str) -> None:
    monkeypatch.setenv("OMP_NUM_THREADS", value)
    with pytest.raises(UsageError, match=rf"OMP_NUM_THREADS={value!r}: expected a positive"):
        torch_threads(0)
    monkeypatch.setenv("PURSUIT_NUM_THREADS", value)
    with pytest.raises(UsageError, match="PURSUIT_NUM_THREADS"):
        env_threads()


def test_training_uses_omp_num_threads_when_told_nothing(monkeypatch, tmp_path) -> None:
    """A user who sets OMP_NUM_THREADS=1 (one core busy elsewhere) gets one torch thread,
    not every core: at 2 threads on a shared core each round waits at OpenMP barriers."""
    before = torch.get_num_threads()
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    try:
        for omp, want in (("1", 1), (None, 2)):
            if omp is None:
                monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
            else:
                monkeypatch.setenv("OMP_NUM_THREADS", omp)
            run = load_run("smoke", overrides={"train": {"episodes": 2, "num_envs": 2}})
            assert run.train.threads == 0
            t = Trainer(run, tmp_path / f"r{want}", progress=False)
            try:
                assert torch.get_num_threads() == want
            finally:
                t.close()
    finally:
        torch.set_num_threads(before)
