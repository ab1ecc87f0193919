"""The written-out update round (pursuit.algos.fused) against the autograd round
(pursuit.algos.autograd), which states the losses readably and lets torch differentiate them.

Gradients are compared at the same weights, on the same group tensors (tight); whole rounds
of a learner training with each (looser: Adam divides by the gradient's own size, so float
rounding in a near-zero gradient moves a weight by up to ~1e-5).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
import torch

from pursuit.algos import fused
from pursuit.algos.autograd import AutogradRound
from pursuit.algos.capabilities import FUSED_ASSUMPTIONS
from pursuit.algos.fused import FusedRound
from pursuit.algos.learner import Learner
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
    ("a2maddpg-sa", "a2maddpg-al"),
    ("maddpg-noise", "imddpg"),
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


@pytest.mark.parametrize("pair", PAIRS, ids="-".join)
@pytest.mark.parametrize("teams", [(3, 1), (2, 3)], ids=["3v1", "2v3"])
def test_gradients_equal_autograd(pair: tuple[str, str], teams: tuple[int, int]) -> None:
    lrn = _learner(*pair, teams=teams)
    if not lrn.teams:
        pytest.skip("no learned team")
    assert all(isinstance(g, FusedRound) for g in lrn.groups)  # auto picks it for these nets
    # Move the weights off their init so every term (targets, ReLU masks) is exercised.
    for k in range(2):
        lrn.update(_batch(lrn, 100 + k))
    batch = _batch(lrn, 1)
    inp = copy.deepcopy(lrn).round_inputs(batch)  # scripted teams draw from the learner
    lc = lrn.run.learner
    for g in lrn.groups:
        ref = g.rebuilt(AutogradRound)  # the same tensors, the autograd round
        with torch.no_grad():
            loss_c, g_c = g.critic_grads(inp, lc.gamma)
            loss_a, g_a = g.actor_grads(inp, lc.action_reg)
        r_lc, r_gc = ref.critic_grads(inp, lc.gamma)
        r_la, r_ga = ref.actor_grads(inp, lc.action_reg)
        torch.testing.assert_close(loss_c, r_lc, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(loss_a, r_la, rtol=1e-5, atol=1e-6)
        for mine, theirs in zip(g_c, r_gc, strict=True):
            torch.testing.assert_close(mine, theirs, rtol=1e-4, atol=1e-6)
        for mine, theirs in zip(g_a, r_ga, strict=True):
            torch.testing.assert_close(mine, theirs, rtol=1e-4, atol=1e-6)
        torch.testing.assert_close(g.act_target(inp.xnT), ref.act_target(inp.xnT))


@pytest.mark.parametrize("pair", PAIRS[:6], ids="-".join)
@pytest.mark.parametrize("hidden", [(64, 64), (32,), (16, 24, 8)], ids=str)
def test_rounds_equal_the_autograd_rounds(pair: tuple[str, str], hidden: tuple[int, ...]) -> None:
    lrn = _learner(*pair, actor_hidden=list(hidden), critic_hidden=list(hidden[::-1]))
    twin = _learner(
        *pair, actor_hidden=list(hidden), critic_hidden=list(hidden[::-1]), round="autograd"
    )
    assert [g.name for g in lrn.groups] == ["fused"] * len(lrn.groups)
    assert [g.name for g in twin.groups] == ["autograd"] * len(twin.groups)
    for k in range(4):
        batch = _batch(lrn, k)
        mine, theirs = lrn.update(batch), twin.update(batch)
        assert list(mine) == list(theirs)
        for key in mine:
            torch.testing.assert_close(mine[key], theirs[key], rtol=1e-4, atol=1e-5)
    for t in lrn.teams:
        a = dict(lrn.teams[t].named_parameters())
        b = dict(twin.teams[t].named_parameters())
        for name in a:
            torch.testing.assert_close(a[name], b[name], rtol=0, atol=1e-4, msg=name)


def test_every_assumption_of_the_fused_round_is_in_its_docstring() -> None:
    assert fused.__doc__ is not None
    for _, need, _ in FUSED_ASSUMPTIONS:
        assert f"- {need}" in fused.__doc__, need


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
