"""Learning actually works: on 1 pursuer vs a still evader (no obstacles) every algorithm's
pursuer — and MADDPG with every network option, through the autograd round — captures far
more often than a random pursuer, after a few seconds of CPU.

This fails when learning is broken (wrong target, sign, unused gradient, broken buffer):
random pursuers capture in ~13 % of these episodes; each learner reaches ~100 % here.
"""

from pathlib import Path

import pytest

from pursuit.algos.learner import Learner
from pursuit.algos.variants import ALGOS
from pursuit.config.run import load_run
from pursuit.policies.evaluate import evaluate
from pursuit.training.train import train

TRAIN = {
    "episodes": 600,
    "num_envs": 50,
    "batch_size": 256,
    "buffer_size": 50_000,
    "warmup": 2500,
    "update_every": 25,
    "checkpoint_every": 10_000,
    "threads": 1,
}


@pytest.fixture(scope="module")
def random_rate() -> float:
    res = evaluate("random", "still", scenario="chase1v1", episodes=400, seed=7)
    return res.summary["success_rate"]["mean"]


def _learns(tmp_path: Path, algo: str, random_rate: float, **learner: object) -> str:
    run = load_run(
        "smoke",
        overrides={
            "pursuers": algo,
            "evaders": "still",
            "scenario": {"preset": "chase1v1"},
            "learner": learner,
            "train": TRAIN,
        },
    )
    train(run, tmp_path / algo, progress=False)
    learned = evaluate(tmp_path / algo, "still", episodes=400, seed=7).summary["success_rate"]
    assert random_rate < 0.35
    assert learned["lo"] > random_rate + 0.4, (algo, learner, learned, random_rate)
    return Learner(run).round


@pytest.mark.parametrize("algo", ALGOS)
def test_pursuer_learns_to_capture_a_still_evader(
    tmp_path: Path, algo: str, random_rate: float
) -> None:
    assert _learns(tmp_path, algo, random_rate) == "fused"


NETWORKS = {
    "tanh": {"activation": "tanh"},
    "elu": {"activation": "elu"},
    "leaky_relu": {"activation": "leaky_relu"},
    "layernorm": {"layer_norm": True},
    "shapes": {"actor_hidden": [32], "critic_hidden": [96, 48, 24]},
}


@pytest.mark.parametrize("net", list(NETWORKS))
def test_every_network_option_learns_through_autograd(
    tmp_path: Path, net: str, random_rate: float
) -> None:
    options = {**NETWORKS[net], "round": "autograd"}
    assert _learns(tmp_path, "maddpg", random_rate, **options) == "autograd"
