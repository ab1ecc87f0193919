"""The learner as training uses it: acting (the state attack, exploration, observation scaling),
the round's choice and its adversarial targets — each checked against an independent
computation, so that a wrong learner fails here even when every formula is right alone.

Mutations these tests were written against (each applied alone must fail one of them): the
state attack scoring with the online critic; the true observation dropped from the
candidates; the other agents' attacked (not clean) actions used when scoring; observation
scaling switched off; the adversarial step's sign flipped in its one implementation.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest
import torch

from pursuit.algos.autograd import AutogradRound
from pursuit.algos.learner import Learner
from pursuit.config.run import load_run
from pursuit.env.vector import VecEnv


def _learner(pursuers: str = "a2maddpg", evaders: str = "a2maddpg", **learner: Any) -> Learner:
    over = {
        "pursuers": pursuers,
        "evaders": evaders,
        "learner": learner,
        "train": {"batch_size": 64, "buffer_size": 128, "warmup": 64},
    }
    return Learner(load_run("smoke", overrides=over), seed=3)


def _obs(lrn: Learner, e: int = 64) -> dict[str, np.ndarray]:
    env = VecEnv(lrn.run.scenario, e, seed=11)
    obs = env.reset()
    for _ in range(5):  # move the agents so velocities and headings are not zero
        obs = env.step(np.random.default_rng(0).uniform(-1, 1, (e, 4, 2))).obs
    return obs


def _expected_scale(lrn: Learner, team: str) -> torch.Tensor:
    """The scaling of docs/spec.md §2, written out from the scenario's numbers."""
    cfg = lrn.run.scenario
    t = getattr(cfg, team)
    d, r = cfg.obs_dim(team), cfg.sensor_rays
    s = [1 / t.max_speed] * 2 + [1 / cfg.half] * (d - 2 - r) + [1 / t.detect_range] * r
    return torch.tensor(s, dtype=torch.float32)


def _brute_force_attack(lrn: Learner, obs: dict[str, np.ndarray], gen: torch.Generator):
    """Algorithm 1 by hand: for every env and agent of each attacking team, score the true
    (scaled) observation and N_a noisy copies by the *target* critic at the true joint
    observation, with every other agent's action at its *clean* value."""
    lc = lrn.run.learner
    s = {t: torch.as_tensor(obs[t]) * _expected_scale(lrn, t) for t in ("pursuer", "evader")}
    clean = torch.cat([lrn.teams[t].actor(s[t].transpose(0, 1)).transpose(0, 1) for t in s], 1)
    x = torch.cat([s["pursuer"].flatten(1), s["evader"].flatten(1)], 1)
    out = clean.clone()
    for t, team in lrn.teams.items():
        e, n, d = s[t].shape
        noise = torch.randn((n, lc.attack_candidates, e, d), generator=gen)
        for k in range(n):
            cands = torch.cat([s[t][None, :, k], s[t][None, :, k] + lc.attack_std * noise[k]])
            inp = torch.zeros(n, len(cands) * e, d)
            inp[k] = cands.reshape(-1, d)
            acts = team.actor(inp)[k].reshape(len(cands), e, 2)  # μ_k(candidate)
            i = int(team.idx[k])
            scores = []
            for c in range(len(cands)):
                joint = clean.clone()
                joint[:, i] = acts[c]
                if team.spec.view == "joint":
                    z = torch.cat([x, joint.reshape(e, -1)], 1).expand(n, -1, -1)
                else:  # critic k: its own observation and (candidate) action
                    z = torch.cat([s[t][:, k], acts[c]], 1).expand(n, -1, -1)
                scores.append(team.critic_target(z)[k, :, 0])
            best = torch.stack(scores).argmin(0)  # (E,)
            out[:, i] = acts[best, torch.arange(e)]
    return out


def _acts_as_brute_force(lrn: Learner, obs: dict[str, np.ndarray]) -> np.ndarray:
    """The learner's training-time actions, checked against :func:`_brute_force_attack`
    drawing from a copy of its attack generator."""
    gen = torch.Generator().manual_seed(0)
    gen.set_state(lrn.attack_gen.get_state())
    with torch.no_grad():
        expect = _brute_force_attack(lrn, obs, gen)
        got = lrn.act(obs, explore=True)
    np.testing.assert_allclose(got, expect.numpy(), rtol=0, atol=1e-5)
    return got


@pytest.mark.parametrize("candidates", [1, 8])
def test_state_attack_acts_on_the_lowest_target_q_candidate_with_clean_others(
    candidates: int,
) -> None:
    lrn = _learner(exploration_std=0.0, attack_std=0.3, attack_candidates=candidates)
    with torch.no_grad():  # online and target critics far apart: scoring with either differs
        for team in lrn.teams.values():
            for p in team.critic.parameters():
                p.add_(torch.randn(p.shape, generator=torch.Generator().manual_seed(5)))
    obs = _obs(lrn)
    got = _acts_as_brute_force(lrn, obs)
    # With one noisy copy the attack keeps the true observation about half of the time (so a
    # learner that dropped it from the candidates fails above), and moves the others.
    moved = (np.abs(got - lrn.act(obs)).max(axis=-1) > 1e-6).mean()
    assert 0.2 < moved < 0.8 if candidates == 1 else moved > 0.9


def test_state_attack_scores_with_a_local_critic_too() -> None:
    """A variant of IMDDPG's own-view critics with Algorithm 1's acting (none is registered,
    but a row of the variants table may combine them): each critic scores its agent's own
    (true) observation with the candidate's action."""
    lrn = _learner("imddpg", "imddpg", exploration_std=0.0, attack_std=0.3)
    for team in lrn.teams.values():
        team.spec = replace(team.spec, acting="state_attack")
    obs = _obs(lrn)
    got = _acts_as_brute_force(lrn, obs)
    assert (np.abs(got - lrn.act(obs)).max(axis=-1) > 1e-6).mean() > 0.9


def test_acting_scales_observations_as_documented() -> None:
    lrn = _learner("maddpg", "imddpg")
    obs = _obs(lrn)
    with torch.no_grad():
        for t, team in lrn.teams.items():
            x = torch.as_tensor(obs[t]) * _expected_scale(lrn, t)
            want = team.actor(x.transpose(0, 1)).transpose(0, 1)
            sl = slice(0, 3) if t == "pursuer" else slice(3, 4)
            np.testing.assert_allclose(lrn.act(obs)[:, sl], want.numpy(), atol=1e-6)


def test_round_inputs_scale_observations_as_documented() -> None:
    lrn = _learner("maddpg", "maddpg")
    r = np.random.default_rng(0)
    b = 32
    batch = {
        f"{p}obs_{t}": r.normal(0, 5, (b, n, 15)).astype(np.float32)
        for p in ("", "next_")
        for t, n in (("pursuer", 3), ("evader", 1))
    }
    batch |= {"act": r.uniform(-1, 1, (b, 4, 2)).astype(np.float32)}
    batch |= {"rew": np.zeros((b, 4), np.float32), "term": np.zeros(b, bool)}
    inp = lrn.round_inputs(batch)
    for p, got in (("", inp.xT), ("next_", inp.xnT)):
        want = torch.cat(
            [
                (torch.as_tensor(batch[f"{p}obs_{t}"]) * _expected_scale(lrn, t)).flatten(1)
                for t in ("pursuer", "evader")
            ],
            1,
        )
        torch.testing.assert_close(got, want.t()[None])  # (K = 1, Dx, B)
    torch.testing.assert_close(inp.aT, torch.as_tensor(batch["act"]).reshape(b, -1).t()[None])


def test_auto_round_is_fused_for_the_paper_networks_and_autograd_otherwise() -> None:
    assert _learner().round == "fused"
    assert {g.name for g in _learner().groups} == {"fused"}
    for opts in ({"activation": "tanh"}, {"layer_norm": True}, {"critic_hidden": []}):
        lrn = _learner(**opts)
        assert lrn.round == "autograd" and "assumes" in lrn.round_reason, opts
        assert {g.name for g in lrn.groups} == {"autograd"}
    assert _learner(round="autograd").round == "autograd"


@pytest.mark.parametrize("round_", ["fused", "autograd"])
def test_the_trained_rounds_adversarial_step_lowers_q(round_: str) -> None:
    """Eq 28–32 moves the others' actions *down* the critic: the critic targets and the
    actor's −Q-loss of the round that trains, with ε, against the same round without."""
    eps = {"adv_eps_teammates": 0.05, "adv_eps_opponents": 0.05}
    lrn = _learner("a2maddpg", "a2maddpg", round=round_, **eps)
    r = np.random.default_rng(1)
    b = 256
    batch = {
        f"{p}obs_{t}": r.normal(0, 4, (b, n, 15)).astype(np.float32)
        for p in ("", "next_")
        for t, n in (("pursuer", 3), ("evader", 1))
    }
    batch |= {"act": r.uniform(-0.9, 0.9, (b, 4, 2)).astype(np.float32)}
    batch |= {"rew": r.normal(size=(b, 4)).astype(np.float32), "term": np.zeros(b, bool)}
    inp = lrn.round_inputs(batch)
    (g,) = lrn.groups
    plain = g.rebuilt(eps=None)
    with torch.no_grad():
        y_adv, y = g.critic_target_values(inp, 0.95), plain.critic_target_values(inp, 0.95)
        la_adv, la = g.actor_grads(inp, 0.0)[0], plain.actor_grads(inp, 0.0)[0]
    assert (y_adv < y).float().mean() > 0.95
    assert bool((la_adv > la).all())  # −Q is larger when the others act against agent k
    # The autograd round agrees (the fused one is held to it).
    ref = g.rebuilt(AutogradRound)
    torch.testing.assert_close(ref.critic_target_values(inp, 0.95), y_adv, rtol=1e-4, atol=1e-5)


def _big_batches(k: int) -> list[dict[str, np.ndarray]]:
    """Batches with rewards large enough that every gradient is far above the clip norm."""
    out = []
    for i in range(k):
        r = np.random.default_rng(10 + i)
        b = {
            f"{p}obs_{t}": r.normal(0, 4, (64, n, 15)).astype(np.float32)
            for p in ("", "next_")
            for t, n in (("pursuer", 3), ("evader", 1))
        }
        b |= {"act": r.uniform(-1, 1, (64, 4, 2)).astype(np.float32), "term": np.zeros(64, bool)}
        out.append(b | {"rew": (1000 * r.normal(size=(64, 4))).astype(np.float32)})
    return out


@pytest.mark.parametrize("round_", ["fused", "autograd"])
@pytest.mark.parametrize("mode", ["per_tensor", "global"])
def test_the_learner_clips_every_gradient_it_applies(
    round_: str, mode: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every gradient handed to an optimiser (critics and actors) is clipped as configured:
    per tensor and agent to ≤ 0.5 (openai/maddpg), or per agent's whole network."""
    from pursuit.algos import learner as learner_mod

    applied: list[list[torch.Tensor]] = []
    real_step = learner_mod._step

    def recording_step(opt: Any, params: Any, grads: list[torch.Tensor]) -> None:
        applied.append([g.clone() for g in grads])
        real_step(opt, params, grads)

    monkeypatch.setattr(learner_mod, "_step", recording_step)
    lrn = _learner("maddpg", "maddpg", round=round_, grad_clip=mode, grad_clip_norm=0.5)
    with torch.no_grad():  # steep critics: the actors' gradients need clipping too
        for team in lrn.teams.values():
            for p in team.critic.parameters():
                p.mul_(30.0)
    for batch in _big_batches(2):
        lrn.update(batch)
    assert len(applied) == 4  # critic then actor, twice
    for k, grads in enumerate(applied):
        per = torch.stack([g.reshape(g.shape[0], -1).norm(dim=1) for g in grads])  # (T, G)
        total = per.square().sum(0).sqrt()
        if mode == "per_tensor":
            assert 0.49 < float(per.max()) <= 0.5 + 1e-4, k
        else:
            torch.testing.assert_close(total, torch.full_like(total, 0.5), rtol=1e-4, atol=0)


def test_adam_steps_equal_the_optimisers_own_steps() -> None:
    """One fused-Adam call over several optimisers' tensors is each optimiser's step()."""
    from pursuit.algos.learner import _adam, adam_steps

    gen = torch.Generator().manual_seed(0)
    shapes = [(4, 64, 68), (4, 64), (4, 1, 64), (4, 1)]
    a = [torch.randn(s, generator=gen) for s in shapes]
    b = [t.clone() for t in a]
    opts_a, opts_b = (
        [_adam(a[:2], 0.01), _adam(a[2:], 0.02)],
        [_adam(b[:2], 0.01), _adam(b[2:], 0.02)],
    )
    for _ in range(3):
        grads = [torch.randn(s, generator=gen) for s in shapes]
        for opt, ps, gs in zip(opts_a, (a[:2], a[2:]), (grads[:2], grads[2:])):
            for p, g in zip(ps, gs):
                p.grad = g.clone()
            opt.step()
        adam_steps([(opts_b[0], b[:2], grads[:2]), (opts_b[1], b[2:], grads[2:])])
    for x, y in zip(a, b):
        assert torch.equal(x, y)
    for oa, ob in zip(opts_a, opts_b):
        for pa, pb in zip(oa.param_groups[0]["params"], ob.param_groups[0]["params"]):
            for key in ("exp_avg", "exp_avg_sq", "step"):
                assert torch.equal(oa.state[pa][key], ob.state[pb][key])
