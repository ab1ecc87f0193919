"""The variant table composes: each ablation differs from MADDPG only where its name says.

A2-MADDPG = MADDPG + the state attack (acting) + adversarial learning (the round);
``a2maddpg-sa`` has only the first, ``a2maddpg-al`` only the second, ``maddpg-noise`` acts on
one noisy copy instead of the attack's worst. With their knob at 0 (σ_s, ε) the ablations
train bit-identically to MADDPG; with it on, each changes only its own part.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from pursuit.algos.learner import Learner
from pursuit.algos.variants import ALGOS, PAPER_ALGOS, VARIANTS
from pursuit.config.run import load_run
from pursuit.env.vector import VecEnv
from pursuit.training.train import train
from testkit import SMALL_TRAIN

SMALL = {**SMALL_TRAIN, "episodes": 30, "checkpoint_every": 30}


def _run(pursuers: str, **learner: Any):
    over = {"pursuers": pursuers, "evaders": "maddpg", "learner": learner, "train": SMALL}
    return load_run("smoke", overrides=over)


def _final(run_dir: Path) -> tuple[dict, bytes]:
    (ckpt,) = sorted((run_dir / "checkpoints").glob("ckpt-*"))[-1:]
    hashes = json.loads((ckpt / "manifest.json").read_text())["content_sha256"]
    return hashes, (run_dir / "metrics.csv").read_bytes()


def test_the_table_holds_the_papers_algorithms_and_the_ablations() -> None:
    assert set(PAPER_ALGOS) <= set(ALGOS)
    assert {"a2maddpg-sa", "a2maddpg-al", "maddpg-noise"} <= set(ALGOS)
    a2, sa, al = VARIANTS["a2maddpg"], VARIANTS["a2maddpg-sa"], VARIANTS["a2maddpg-al"]
    assert (a2.acting, a2.adversarial) == (sa.acting, al.adversarial) == ("state_attack", True)
    assert VARIANTS["maddpg"].acting == al.acting == "clean" and not sa.adversarial


@pytest.mark.parametrize(
    ("algo", "knob"),
    [
        ("a2maddpg-al", {"adv_eps_teammates": 0.0, "adv_eps_opponents": 0.0}),
        ("a2maddpg-sa", {"attack_std": 0.0}),
        ("maddpg-noise", {"attack_std": 0.0}),
        ("a2maddpg", {"attack_std": 0.0, "adv_eps_teammates": 0.0, "adv_eps_opponents": 0.0}),
    ],
)
def test_an_ablation_with_its_knob_at_zero_trains_exactly_as_maddpg(
    tmp_path: Path, algo: str, knob: dict[str, float]
) -> None:
    train(_run("maddpg"), tmp_path / "maddpg", progress=False)
    train(_run(algo, **knob), tmp_path / algo, progress=False)
    assert _final(tmp_path / algo) == _final(tmp_path / "maddpg")


def _learners(*algos: str) -> list[Learner]:
    return [Learner(_run(a), seed=5) for a in algos]  # same seed: same init and noise


def _obs() -> dict[str, np.ndarray]:
    env = VecEnv(_run("maddpg").scenario, 16, seed=2)
    obs = env.reset()
    for _ in range(3):
        obs = env.step(np.random.default_rng(1).uniform(-1, 1, (16, 4, 2))).obs
    return obs


def _batch(seed: int) -> dict[str, np.ndarray]:
    r = np.random.default_rng(seed)
    b = {
        f"{p}obs_{t}": r.normal(0, 3, (32, n, 15)).astype(np.float32)
        for p in ("", "next_")
        for t, n in (("pursuer", 3), ("evader", 1))
    }
    b |= {"act": r.uniform(-1, 1, (32, 4, 2)).astype(np.float32), "term": np.zeros(32, bool)}
    return b | {"rew": r.normal(size=(32, 4)).astype(np.float32)}


def _params(lrn: Learner) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for t in lrn.teams.values() for p in t.parameters()])


def test_each_part_changes_only_what_its_name_says() -> None:
    names = ("maddpg", "a2maddpg-sa", "a2maddpg-al", "maddpg-noise", "a2maddpg")
    lrns = dict(zip(names, _learners(*names)))
    obs = _obs()
    acts = {k: lrn.act(obs, explore=True) for k, lrn in lrns.items()}
    for k in names:  # evaluation acts on the true observation for every variant
        np.testing.assert_array_equal(lrns[k].act(obs), lrns["maddpg"].act(obs))
    # Acting: the state attack and the noise change the pursuers' actions; AL does not.
    np.testing.assert_array_equal(acts["a2maddpg-al"], acts["maddpg"])
    for k in ("a2maddpg-sa", "maddpg-noise", "a2maddpg"):
        assert not np.allclose(acts[k][:, :3], acts["maddpg"][:, :3]), k
        np.testing.assert_array_equal(acts[k][:, 3:], acts["maddpg"][:, 3:])  # evader: MADDPG
    np.testing.assert_array_equal(acts["a2maddpg"], acts["a2maddpg-sa"])
    assert not np.allclose(acts["maddpg-noise"], acts["a2maddpg-sa"])  # random ≠ worst case
    # Learning: adversarial learning changes the round; the acting-only parts do not.
    for k in range(3):
        for lrn in lrns.values():
            lrn.update(_batch(k))
    base = _params(lrns["maddpg"])
    assert torch.equal(_params(lrns["a2maddpg-sa"]), base)
    assert torch.equal(_params(lrns["maddpg-noise"]), base)
    assert not torch.allclose(_params(lrns["a2maddpg-al"]), base)
    assert torch.equal(_params(lrns["a2maddpg"]), _params(lrns["a2maddpg-al"]))
