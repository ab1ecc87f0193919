"""Every network option trains end to end through the autograd round: deterministically, with
checkpoints that resume bit-identically, and into run folders that ``load_policy`` reads."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

import pursuit
from pursuit.config.run import load_run
from pursuit.env.vector import VecEnv
from pursuit.training.train import train
from testkit import SMALL_TRAIN

SMALL = SMALL_TRAIN
OPTIONS = {
    "tanh-layernorm": {"activation": "tanh", "layer_norm": True},
    "elu": {"activation": "elu", "actor_hidden": [48], "critic_hidden": [32, 32, 16]},
    "leaky_relu": {"activation": "leaky_relu"},
    "relu-layernorm": {"layer_norm": True},
    "relu-autograd": {"round": "autograd", "critic_hidden": [128, 32]},
}


def _run(opts: dict[str, Any], episodes: int = 40):
    over = {
        "pursuers": "a2maddpg",
        "evaders": "imddpg",
        "learner": opts,
        "train": {**SMALL, "episodes": episodes},
    }
    return load_run("smoke", overrides=over)


def _hashes(run_dir: Path) -> dict:
    ckpts = sorted((run_dir / "checkpoints").glob("ckpt-*"))
    return json.loads((ckpts[-1] / "manifest.json").read_text())["content_sha256"]


@pytest.mark.parametrize("name", list(OPTIONS))
def test_network_option_trains_resumes_and_loads(tmp_path: Path, name: str) -> None:
    opts = OPTIONS[name]
    straight = train(_run(opts), tmp_path / "s", progress=False)
    assert straight.updates > 0
    train(_run(opts, episodes=20), tmp_path / "r", progress=False)
    train(_run(opts), tmp_path / "r", resume=True, progress=False)
    assert _hashes(tmp_path / "s") == _hashes(tmp_path / "r")
    assert (tmp_path / "s/metrics.csv").read_bytes() == (tmp_path / "r/metrics.csv").read_bytes()
    policy = pursuit.load_policy(tmp_path / "s")
    team = policy.learner.teams["pursuer"]
    assert team.actor.spec.activation == opts.get("activation", "relu")
    assert len(team.actor.norms) == (len(team.actor.layers) - 1 if opts.get("layer_norm") else 0)
    env = VecEnv(policy.scenario, 6, seed=3)
    obs = env.reset()
    act = policy.act(obs)
    assert act.shape == (6, 4, 2) and np.isfinite(act).all() and np.abs(act).max() <= 1
    with torch.no_grad():  # the loaded actor is the trained one, on scaled observations
        x = torch.as_tensor(obs["pursuer"]) * policy.learner.scale["pursuer"]
        want = team.actor(x.transpose(0, 1)).transpose(0, 1).numpy()
    np.testing.assert_allclose(act[:, :3], want, atol=1e-6)
