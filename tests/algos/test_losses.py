"""The critic target and losses against a hand computation on a tiny batch."""

import numpy as np
import torch

from pursuit.algos.autograd import team_batch
from pursuit.algos.learner import Learner
from pursuit.algos.losses import critic_loss, critic_target
from pursuit.config.run import load_run


def _mlp(net, k, x):
    """Agent k's MLP written out by hand."""
    for j, layer in enumerate(net.layers):
        x = x @ layer.weight[k].T + layer.bias[k]
        if j < len(net.layers) - 1:
            x = torch.relu(x)
    return torch.tanh(x) if net.tanh_out else x


def test_critic_target_by_hand_imddpg_1v1() -> None:
    run = load_run(
        "smoke",
        overrides={
            "pursuers": "imddpg",
            "evaders": "imddpg",
            "scenario": {"num_pursuers": 1, "num_obstacles": 0},
            "train": {"batch_size": 2, "buffer_size": 8, "warmup": 2},
        },
    )
    learner = Learner(run, seed=0)
    r = np.random.default_rng(0)
    f = np.float32
    batch = {
        "obs_pursuer": r.normal(size=(2, 1, 11)).astype(f),
        "next_obs_pursuer": r.normal(size=(2, 1, 11)).astype(f),
        "obs_evader": r.normal(size=(2, 1, 11)).astype(f),
        "next_obs_evader": r.normal(size=(2, 1, 11)).astype(f),
        "act": r.uniform(-1, 1, (2, 2, 2)).astype(f),
        "rew": np.array([[1.0, -1.0], [2.0, 0.5]], f),
        "term": np.array([False, True]),
    }
    team = learner.teams["pursuer"]
    b = team_batch(learner, "pursuer", batch)
    y = critic_target(team.critic_target, "local", b, team.idx, 0.9, None)
    scale = learner.scale["pursuer"]
    with torch.no_grad():
        for i in range(2):
            s2 = torch.as_tensor(batch["next_obs_pursuer"][i, 0]) * scale
            a2 = _mlp(team.actor_target, 0, s2)
            q2 = _mlp(team.critic_target, 0, torch.cat([s2, a2]))
            expect = batch["rew"][i, 0] + 0.9 * (1.0 - float(batch["term"][i])) * float(q2[0])
            assert abs(float(y[0, i]) - expect) < 1e-5
        # The loss is the mean squared error against y at the stored actions.
        loss = critic_loss(team.critic, "local", b, team.idx, y)
        qs = [
            float(
                _mlp(
                    team.critic,
                    0,
                    torch.cat(
                        [
                            torch.as_tensor(batch["obs_pursuer"][i, 0]) * scale,
                            torch.as_tensor(batch["act"][i, 0]),
                        ]
                    ),
                )[0]
            )
            for i in range(2)
        ]
        expect_loss = np.mean([(float(y[0, i]) - qs[i]) ** 2 for i in range(2)])
        assert abs(float(loss[0]) - expect_loss) < 1e-4


def test_same_seed_same_parameters_after_updates() -> None:
    def run_updates(seed: int) -> list[torch.Tensor]:
        run = load_run(
            "smoke",
            overrides={
                "pursuers": "a2maddpg",
                "evaders": "imddpg",
                "train": {"batch_size": 16, "buffer_size": 32, "warmup": 16},
            },
        )
        learner = Learner(run, seed=seed)
        r = np.random.default_rng(5)
        f = np.float32
        for _ in range(3):
            batch = {
                "obs_pursuer": r.normal(size=(16, 3, 15)).astype(f),
                "next_obs_pursuer": r.normal(size=(16, 3, 15)).astype(f),
                "obs_evader": r.normal(size=(16, 1, 15)).astype(f),
                "next_obs_evader": r.normal(size=(16, 1, 15)).astype(f),
                "act": r.uniform(-1, 1, (16, 4, 2)).astype(f),
                "rew": r.normal(size=(16, 4)).astype(f),
                "term": np.zeros(16, bool),
            }
            learner.update(batch)
        return [p.detach().clone() for t in learner.teams.values() for p in t.parameters()]

    a, b, c = run_updates(0), run_updates(0), run_updates(1)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    assert not all(torch.equal(x, y) for x, y in zip(a, c))
