"""Critic inputs: the paper's 17-input IMDDPG critic, MADDPG's joint view, N vs M teams."""

import numpy as np
import pytest
import torch

from pursuit.algos.learner import Learner
from pursuit.algos.views import critic_input_dim, joint_input, local_input, with_own
from pursuit.config.run import load_run


@pytest.mark.parametrize(
    ("n_p", "n_e", "algo", "expected_p", "expected_e"),
    [
        (3, 1, "imddpg", 17, 17),  # the paper's "17 × 64 × 64 × 1" critic
        (3, 1, "maddpg", 4 * 15 + 8, 4 * 15 + 8),
        (2, 3, "imddpg", 4 + 2 + 6 + 5 + 2, 4 + 4 + 4 + 5 + 2),
        (2, 3, "maddpg", 5 * 17 + 10, 5 * 17 + 10),  # obs of 2v3: 4 + 2·(n−1) + 2·m + 5 = 17
    ],
)
def test_critic_input_dims(n_p: int, n_e: int, algo: str, expected_p: int, expected_e: int) -> None:
    run = load_run(
        "smoke",
        overrides={
            "pursuers": algo,
            "evaders": algo,
            "scenario": {"num_pursuers": n_p, "num_evaders": n_e},
        },
    )
    learner = Learner(run)
    d_p = learner.teams["pursuer"].critic.d_in
    d_e = learner.teams["evader"].critic.d_in
    assert (d_p, d_e) == (expected_p, expected_e)
    assert learner.teams["pursuer"].actor.d_in == run.scenario.pursuer_obs_dim


def test_local_input_takes_own_observation_and_action() -> None:
    b, n, num, d = 5, 3, 4, 15
    obs = torch.randn(b, n, d)
    A = torch.randn(n, b, num, 2)
    idx = torch.tensor([0, 1, 2])
    inp = local_input(obs, A, idx)
    assert inp.shape == (n, b, d + 2)
    for k in range(n):
        torch.testing.assert_close(inp[k, :, :d], obs[:, k])
        torch.testing.assert_close(inp[k, :, d:], A[k, :, idx[k]])


def test_joint_input_sees_everything() -> None:
    b, n, num = 4, 1, 4
    x = torch.randn(b, 60)
    A = torch.randn(n, b, num, 2)
    inp = joint_input(x, A)
    assert inp.shape == (n, b, 60 + 8)
    torch.testing.assert_close(inp[0, :, :60], x)
    torch.testing.assert_close(inp[0, :, 60:], A[0].reshape(b, 8))
    assert critic_input_dim("joint", 15, 60, 4) == 68
    assert critic_input_dim("local", 15, 60, 4) == 17


def test_with_own_replaces_only_own_slot() -> None:
    A = torch.zeros(2, 3, 4, 2)
    own = torch.ones(2, 3, 2, requires_grad=True)
    idx = torch.tensor([1, 3])
    out = with_own(A, own, idx)
    expect = np.zeros((2, 3, 4, 2))
    expect[0, :, 1] = 1
    expect[1, :, 3] = 1
    np.testing.assert_array_equal(out.detach().numpy(), expect)
    out.sum().backward()
    assert torch.all(own.grad == 1)
