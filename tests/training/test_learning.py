"""Learning actually works: on 1 pursuer vs a still evader (no obstacles) every algorithm's
pursuer captures far more often than a random pursuer, after a few seconds of CPU.

This fails when learning is broken (wrong target, sign, unused gradient, broken buffer):
random pursuers capture in ~13 % of these episodes; each learner reaches ~100 % here.
"""

from pathlib import Path

import pytest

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


@pytest.mark.parametrize("algo", ["imddpg", "maddpg", "a2maddpg"])
def test_pursuer_learns_to_capture_a_still_evader(
    tmp_path: Path, algo: str, random_rate: float
) -> None:
    run = load_run(
        "smoke",
        overrides={
            "pursuers": algo,
            "evaders": "still",
            "scenario": {"preset": "chase1v1"},
            "train": TRAIN,
        },
    )
    train(run, tmp_path / algo, progress=False)
    learned = evaluate(tmp_path / algo, "still", episodes=400, seed=7).summary["success_rate"]
    assert random_rate < 0.35
    assert learned["lo"] > random_rate + 0.4, (algo, learned, random_rate)
