"""The two A2-MADDPG additions: adversarial actions (Eq 28–32) and the state attack (Alg 1)."""

import numpy as np
import pytest
import torch

from pursuit.algos.autograd import team_batch
from pursuit.algos.learner import Learner
from pursuit.algos.losses import actor_loss, critic_target
from pursuit.algos.networks import BatchedMLP, NetSpec
from pursuit.algos.perturbations import adversarial_actions, perturbation_eps, state_attack
from pursuit.algos.views import joint_input, with_own
from pursuit.config.run import load_run

IDX = torch.tensor([0, 1, 2])  # a team of 3 pursuers among 4 agents
TEAM_OF = torch.tensor([0, 0, 0, 1])


def _critic(seed: int = 0, n: int = 3, d_in: int = 10 + 8) -> BatchedMLP:
    return BatchedMLP(n, NetSpec((d_in, 32, 32, 1)), generator=torch.Generator().manual_seed(seed))


def _setup(eps: float = 0.01, b: int = 64):
    g = torch.Generator().manual_seed(3)
    critic = _critic()
    x = torch.randn(b, 10, generator=g)
    A = (torch.rand(b, 4, 2, generator=g) * 1.6 - 0.8).unsqueeze(0).expand(3, -1, -1, -1)
    E = perturbation_eps(IDX, TEAM_OF, eps, eps, "all")

    def q(a: torch.Tensor) -> torch.Tensor:
        return critic(joint_input(x, a))

    return critic, x, A, E, q


def test_eps_matrix_options() -> None:
    e = perturbation_eps(IDX, TEAM_OF, 0.1, 0.2, "all")
    assert e.shape == (3, 4)
    np.testing.assert_allclose(
        e.numpy(), [[0, 0.1, 0.1, 0.2], [0.1, 0, 0.1, 0.2], [0.1, 0.1, 0, 0.2]], atol=1e-7
    )
    e = perturbation_eps(IDX, TEAM_OF, 0.1, 0.2, "teammates")
    assert e[:, 3].abs().sum() == 0 and e[0, 1] > 0
    e = perturbation_eps(IDX, TEAM_OF, 0.1, 0.2, "opponents")
    np.testing.assert_allclose(e.numpy(), [[0, 0, 0, 0.2]] * 3, atol=1e-7)


def test_step_norm_at_most_eps_and_own_action_untouched() -> None:
    _, _, A, E, q = _setup(eps=0.05)
    A2 = adversarial_actions(q, A, E)
    step = (A2 - A).norm(dim=-1)  # (n, B, N)
    assert step.max() <= 0.05 + 1e-6
    for k in range(3):
        assert torch.equal(A2[k, :, k], A[k, :, k])  # own slot
        assert step[k][:, [j for j in range(4) if j != k]].min() > 0.05 - 1e-5  # others moved by ε


def test_first_order_decrease_of_q() -> None:
    _, _, A, E, q = _setup(eps=1e-3)
    a = A.detach().requires_grad_(True)
    (g,) = torch.autograd.grad(q(a).sum(), a)
    A2 = adversarial_actions(q, A, E)
    dq = (q(A2) - q(A)).squeeze(-1)  # (n, B)
    predicted = -(E[:, None, :] * g.norm(dim=-1)).sum(-1)  # −Σ_j ε ‖g_j‖
    assert (dq < 0).float().mean() > 0.95
    torch.testing.assert_close(dq, predicted, rtol=0.05, atol=2e-6)


def test_gradient_is_per_sample() -> None:
    """Perturbing sample 0 must not depend on the other samples of the batch."""
    _, _, A, E, q = _setup()
    full = adversarial_actions(q, A, E)
    critic, x, *_ = _setup()

    def q0(a: torch.Tensor) -> torch.Tensor:
        return critic(joint_input(x[:1], a))

    one = adversarial_actions(q0, A[:, :1], E)
    torch.testing.assert_close(full[:, :1], one)


def _learners(**learner_overrides):
    base = {
        "pursuers": "a2maddpg",
        "evaders": "maddpg",
        "learner": learner_overrides,
        "train": {"batch_size": 32, "buffer_size": 64, "warmup": 32},
    }
    return Learner(load_run("smoke", overrides=base), seed=0)


def _batch(b: int = 32, seed: int = 0) -> dict[str, np.ndarray]:
    r = np.random.default_rng(seed)
    f = np.float32
    return {
        "obs_pursuer": r.normal(0, 3, (b, 3, 15)).astype(f),
        "next_obs_pursuer": r.normal(0, 3, (b, 3, 15)).astype(f),
        "obs_evader": r.normal(0, 3, (b, 1, 15)).astype(f),
        "next_obs_evader": r.normal(0, 3, (b, 1, 15)).astype(f),
        "act": r.uniform(-0.9, 0.9, (b, 4, 2)).astype(f),
        "rew": r.normal(size=(b, 4)).astype(f),
        "term": r.random(b) < 0.2,
    }


def _actor_grads(learner: Learner, eps_on: bool) -> list[torch.Tensor]:
    team = learner.teams["pursuer"]
    b = team_batch(learner, "pursuer", _batch())
    loss = actor_loss(
        team.actor, team.critic, "joint", b, team.idx, team.eps if eps_on else None, 0.0
    )
    return list(torch.autograd.grad(loss.sum(), list(team.actor.parameters())))


def test_adversarial_perturbation_changes_the_actor_gradient() -> None:
    """Fails if the actor-side perturbation is computed but never used (the M3DDPG bug)."""
    learner = _learners(adv_eps_teammates=0.5, adv_eps_opponents=0.5)
    with_adv = _actor_grads(learner, eps_on=True)
    without = _actor_grads(learner, eps_on=False)
    diff = max(float((a - b).abs().max()) for a, b in zip(with_adv, without))
    assert diff > 1e-4


def test_adversarial_perturbation_changes_the_critic_target() -> None:
    learner = _learners(adv_eps_teammates=0.5, adv_eps_opponents=0.5)
    team = learner.teams["pursuer"]
    b = team_batch(learner, "pursuer", _batch())
    y_adv = critic_target(team.critic_target, "joint", b, team.idx, 0.95, team.eps)
    y_plain = critic_target(team.critic_target, "joint", b, team.idx, 0.95, None)
    assert (y_adv < y_plain + 1e-6).float().mean() > 0.9  # pushed towards lower Q'
    assert float((y_adv - y_plain).abs().max()) > 1e-4


def test_eps_zero_is_exactly_maddpg() -> None:
    a2 = _learners(adv_eps_teammates=0.0, adv_eps_opponents=0.0)
    plain = Learner(
        load_run(
            "smoke",
            overrides={
                "pursuers": "maddpg",
                "evaders": "maddpg",
                "train": {"batch_size": 32, "buffer_size": 64, "warmup": 32},
            },
        ),
        seed=0,
    )
    for k in range(3):
        a2.update(_batch(seed=k))
        plain.update(_batch(seed=k))
    for pa, pb in zip(a2.teams["pursuer"].parameters(), plain.teams["pursuer"].parameters()):
        assert torch.equal(pa, pb)


@pytest.mark.parametrize("seed", [0, 1])
def test_state_attack_picks_lowest_q_candidate(seed: int) -> None:
    n, e, d, c = 3, 5, 15, 8
    g = torch.Generator().manual_seed(seed)
    actor = BatchedMLP(n, NetSpec((d, 16, 2)), tanh_out=True, generator=g)
    critic = _critic(seed + 10, d_in=4 * d + 8)
    obs = torch.randn(n, e, d, generator=g)
    x = torch.cat([obs.transpose(0, 1).reshape(e, -1), torch.randn(e, d, generator=g)], 1)
    clean = torch.cat([actor(obs).transpose(0, 1), torch.rand(e, 1, 2, generator=g)], 1)

    def q_fn(acts: torch.Tensor, cc: int) -> torch.Tensor:
        A = clean.repeat(cc, 1, 1).unsqueeze(0).expand(n, -1, -1, -1)
        A = with_own(A, acts.reshape(n, cc * e, 2), IDX)
        return critic(joint_input(x.repeat(cc, 1), A)).reshape(n, cc, e)

    chosen, chosen_act = state_attack(actor, q_fn, obs, c, 0.3, torch.Generator().manual_seed(99))
    # Brute force: regenerate the same candidates, score each one on its own.
    with torch.no_grad():
        noise = torch.randn((n, c, e, d), generator=torch.Generator().manual_seed(99))
        for k in range(n):
            for env in range(e):
                cands = [obs[k, env]] + [obs[k, env] + 0.3 * noise[k, j, env] for j in range(c)]
                scores = []
                for s in cands:
                    a_k = actor(s.expand(n, 1, d))[k, 0]
                    A = clean[env].clone()
                    A[k] = a_k
                    scores.append(
                        float(critic(joint_input(x[env : env + 1], A.expand(n, 1, 4, 2)))[k, 0, 0])
                    )
                best = int(np.argmin(scores))
                torch.testing.assert_close(chosen[k, env], cands[best])
                torch.testing.assert_close(
                    chosen_act[k, env], actor(cands[best].expand(n, 1, d))[k, 0]
                )
