"""Small trained run folders shared by the robustness and cross-play tests (made once)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pursuit.config.run import load_run
from pursuit.training.train import train

#: A few update rounds: policies that are trained networks, not good ones.
TINY = {
    "episodes": 20,
    "num_envs": 10,
    "batch_size": 64,
    "buffer_size": 2000,
    "warmup": 500,
    "checkpoint_every": 20,
    "log_every": 10,
}


@pytest.fixture(scope="session")
def trained_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """{"maddpg_s0", "maddpg_s1", "imddpg_s0", "evaders_a2maddpg_s0"}: run folders of
    pursuers trained by each algorithm against MADDPG evaders (the last: MADDPG pursuers
    against A2-MADDPG evaders)."""
    root = tmp_path_factory.mktemp("trained")
    runs = {}
    for name, (p, e, seed) in {
        "maddpg_s0": ("maddpg", "maddpg", 0),
        "maddpg_s1": ("maddpg", "maddpg", 1),
        "imddpg_s0": ("imddpg", "maddpg", 0),
        "evaders_a2maddpg_s0": ("maddpg", "a2maddpg", 0),
    }.items():
        run = load_run(
            "smoke", overrides={"pursuers": p, "evaders": e, "train": {**TINY, "seed": seed}}
        )
        train(run, root / name, progress=False)
        runs[name] = root / name
    return runs


@pytest.fixture
def as_reproduction(trained_runs: dict[str, Path]):
    """``make(root, {cell name: trained_runs key})``: those runs copied into ``root/runs``
    under a reproduction's cell names (``p-maddpg_e-maddpg_s0``); returns ``root``."""

    def make(root: Path, runs: dict[str, str]) -> Path:
        for cell, key in runs.items():
            shutil.copytree(trained_runs[key], root / "runs" / cell)
        return root

    return make
