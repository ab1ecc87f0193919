"""The written-out update round (pursuit.algos.fused) against the autograd reference.

Gradients are compared at the same weights (tight); whole rounds — clipping, Adam, soft
updates, the order of teams — over several rounds (looser: Adam divides by the gradient's
own size, so float rounding in a near-zero gradient moves a weight by up to ~1e-5).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
import torch

from pursuit.algos.autograd import ReferenceUpdate, batch_tensors, team_batch
from pursuit.algos.learner import Learner
from pursuit.algos.losses import actor_loss, critic_loss, critic_target
from pursuit.config.run import load_run

PAIRS = [
    ("maddpg", "maddpg"),
    ("a2maddpg", "maddpg"),
    ("a2maddpg", "a2maddpg"),
    ("imddpg", "maddpg"),
    ("imddpg", "imddpg"),
    ("maddpg", "a2maddpg"),
    ("a2maddpg", "random"),
    ("greedy", "imddpg"),
    ("still", "maddpg"),
]


def _learner(pursuers: str, evaders: str, teams: tuple[int, int] = (3, 1), **learner: Any):
    over = {
        "pursuers": pursuers,
        "evaders": evaders,
        "scenario": {"num_pursuers": teams[0], "num_evaders": teams[1]},
        "learner": {"adv_eps_teammates": 0.05, "adv_eps_opponents": 0.1, **learner},
        "train": {"batch_size": 48, "buffer_size": 96, "warmup": 48},
    }
    return Learner(load_run("smoke", overrides=over), seed=7)


def _batch(lrn: Learner, seed: int, b: int = 48) -> dict[str, np.ndarray]:
    r = np.random.default_rng(seed)
    cfg, f = lrn.run.scenario, np.float32
    n = cfg.num_pursuers + cfg.num_evaders
    out = {
        "act": r.uniform(-1, 1, (b, n, 2)).astype(f),
        "rew": r.normal(0, 1, (b, n)).astype(f),
        "term": r.random(b) < 0.3,
    }
    for t, k, d in (
        ("pursuer", cfg.num_pursuers, cfg.pursuer_obs_dim),
        ("evader", cfg.num_evaders, cfg.evader_obs_dim),
    ):
        out[f"obs_{t}"] = r.normal(0, 2, (b, k, d)).astype(f)
        out[f"next_obs_{t}"] = r.normal(0, 2, (b, k, d)).astype(f)
    return out


def _reference_grads(lrn: Learner, t: str, batch: dict[str, np.ndarray]):
    """Autograd gradients of team t's critic and actor losses at the current weights."""
    lc = lrn.run.learner
    team = lrn.teams[t]
    b = team_batch(lrn, t, batch_tensors(lrn, batch))
    eps = team.eps if team.adversarial else None
    y = critic_target(team.critic_target, team.spec.view, b, team.idx, lc.gamma, eps)
    loss_c = critic_loss(team.critic, team.spec.view, b, team.idx, y)
    g_c = torch.autograd.grad(loss_c.sum(), list(team.critic.parameters()))
    loss_a = actor_loss(team.actor, team.critic, team.spec.view, b, team.idx, eps, lc.action_reg)
    g_a = torch.autograd.grad(loss_a.sum(), list(team.actor.parameters()))
    return loss_c.detach(), g_c, loss_a.detach(), g_a


@pytest.mark.parametrize("pair", PAIRS, ids="-".join)
@pytest.mark.parametrize("teams", [(3, 1), (2, 3)], ids=["3v1", "2v3"])
def test_gradients_equal_autograd(pair: tuple[str, str], teams: tuple[int, int]) -> None:
    lrn = _learner(*pair, teams=teams)
    if not lrn.teams:
        pytest.skip("no learned team")
    # Move the weights off their init so every term (targets, ReLU masks) is exercised.
    for k in range(2):
        lrn.update(_batch(lrn, 100 + k))
    batch = _batch(lrn, 1)
    twin = copy.deepcopy(lrn)  # scripted teams draw from the learner's generator: one each
    ref = {t: _reference_grads(twin, t, batch) for t in twin.teams}
    inp = lrn.round_inputs(batch)
    lc = lrn.run.learner
    for g in lrn.groups:
        with torch.no_grad():
            loss_c, g_c = g.critic_grads(inp, lc.gamma)
            loss_a, g_a = g.actor_grads(inp, lc.action_reg)
        for t, sl in g.team_rows.items():
            r_lc, r_gc, r_la, r_ga = ref[t]
            torch.testing.assert_close(loss_c[sl], r_lc, rtol=1e-5, atol=1e-6)
            torch.testing.assert_close(loss_a[sl], r_la, rtol=1e-5, atol=1e-6)
            for mine, theirs in zip(g_c, r_gc):
                torch.testing.assert_close(mine[sl], theirs, rtol=1e-4, atol=1e-6)
            for mine, theirs in zip(g_a, r_ga):
                torch.testing.assert_close(mine[sl], theirs, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("pair", PAIRS[:6], ids="-".join)
@pytest.mark.parametrize("hidden", [(64, 64), (32,), (16, 24, 8)], ids=str)
def test_rounds_equal_the_reference(pair: tuple[str, str], hidden: tuple[int, ...]) -> None:
    lrn = _learner(*pair, hidden=list(hidden))
    twin = copy.deepcopy(lrn)
    ref = ReferenceUpdate(twin)
    for k in range(4):
        batch = _batch(lrn, k)
        mine, theirs = lrn.update(batch), ref.update(batch)
        assert list(mine) == list(theirs)
        for key in mine:
            torch.testing.assert_close(mine[key], theirs[key], rtol=1e-4, atol=1e-5)
    for t in lrn.teams:
        a = dict(lrn.teams[t].named_parameters())
        b = dict(twin.teams[t].named_parameters())
        for name in a:
            torch.testing.assert_close(a[name], b[name], rtol=0, atol=1e-4, msg=name)


def test_groups_follow_the_critic_view() -> None:
    assert [g.teams for g in _learner("a2maddpg", "maddpg").groups] == [["pursuer", "evader"]]
    assert [g.teams for g in _learner("imddpg", "maddpg").groups] == [["pursuer"], ["evader"]]
    assert [g.teams for g in _learner("maddpg", "flee").groups] == [["pursuer"]]
    mixed = _learner("a2maddpg", "maddpg").groups[0]
    assert mixed.eps is not None
    assert mixed.eps[:3].abs().sum() > 0 and mixed.eps[3:].abs().sum() == 0  # MADDPG rows: 0


def test_team_networks_are_views_of_the_group() -> None:
    lrn = _learner("maddpg", "maddpg")
    g = lrn.groups[0]
    w_e = lrn.teams["evader"].critic.layers[0].weight
    with torch.no_grad():
        w_e[0, 1, 2] = 42.0
    assert g.critic[0][3, 1, 2] == 42.0  # the evader is agent 3 of the group
    lrn.update(_batch(lrn, 0))
    assert w_e[0, 1, 2] != 42.0  # the round moved the team's view too


def test_state_dict_round_trip_continues_identically() -> None:
    a = _learner("a2maddpg", "imddpg")
    for k in range(3):
        a.update(_batch(a, k))
    b = _learner("a2maddpg", "imddpg")
    b.load_state_dict(copy.deepcopy(a.state_dict()))
    batch = _batch(a, 9)
    sa, sb = a.update(batch), b.update(batch)
    for key in sa:
        assert torch.equal(sa[key], sb[key])
    for t in a.teams:
        for pa, pb in zip(a.teams[t].parameters(), b.teams[t].parameters()):
            assert torch.equal(pa, pb)


def test_round_inputs_from_the_buffer_blocks_equal_the_per_team_arrays() -> None:
    from pursuit.training.buffer import ReplayBuffer

    lrn = _learner("a2maddpg", "random")
    cfg = lrn.run.scenario
    shapes = {
        "pursuer": (cfg.num_pursuers, cfg.pursuer_obs_dim),
        "evader": (cfg.num_evaders, cfg.evader_obs_dim),
    }
    buf = ReplayBuffer(64, shapes, cfg.num_agents, seed=0)
    t = _batch(lrn, 5, b=64)
    buf.add(
        {k: t[f"obs_{k}"] for k in shapes},
        t["act"],
        t["rew"],
        {k: t[f"next_obs_{k}"] for k in shapes},
        t["term"],
    )
    batch = buf.sample(32)
    assert "joint" in batch
    twin = copy.deepcopy(lrn)  # the random evader draws from the learner's generator
    fast = lrn.round_inputs(batch)
    slow = twin.round_inputs({k: v for k, v in batch.items() if not k.startswith("joint")})
    for name in ("zT", "xT", "aT", "xnT", "anT", "rew", "not_term"):
        assert torch.equal(getattr(fast, name), getattr(slow, name)), name
