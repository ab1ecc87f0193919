"""A stack of K members computes, bit for bit, what K single learners of the same seeds do:
acting (with exploration, the state attack, scripted teams) and update rounds."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
import torch

from pursuit.algos.learner import Learner
from pursuit.algos.stack import MemberStack
from pursuit.config import TEAMS
from pursuit.config.run import load_run
from pursuit.env.vector import VecEnv

SEEDS = (4, 0, 9)
PAIRS = [
    ("maddpg", "maddpg"),
    ("a2maddpg", "maddpg"),
    ("imddpg", "a2maddpg"),
    ("a2maddpg-al", "random"),
    ("greedy", "maddpg-noise"),
]


def _run(pursuers: str, evaders: str, **learner: Any):
    over = {
        "pursuers": pursuers,
        "evaders": evaders,
        "learner": {"adv_eps_teammates": 0.05, **learner},
        "train": {"batch_size": 48, "buffer_size": 96, "warmup": 48},
    }
    return load_run("smoke", overrides=over)


def _obs(run, e: int, seed: int) -> dict[str, np.ndarray]:
    env = VecEnv(run.scenario, e, seed=seed)
    obs = env.reset()
    for _ in range(4):
        obs = env.step(np.random.default_rng(seed).uniform(-1, 1, (e, 4, 2))).obs
    return obs


def _batch(seed: int, b: int = 48) -> dict[str, np.ndarray]:
    r = np.random.default_rng(seed)
    out = {
        f"{p}obs_{t}": r.normal(0, 3, (b, n, 15)).astype(np.float32)
        for p in ("", "next_")
        for t, n in (("pursuer", 3), ("evader", 1))
    }
    out |= {"act": r.uniform(-1, 1, (b, 4, 2)).astype(np.float32), "term": r.random(b) < 0.2}
    return out | {"rew": r.normal(size=(b, 4)).astype(np.float32)}


@pytest.mark.parametrize("pair", PAIRS, ids="-".join)
@pytest.mark.parametrize("net", ["paper", "layernorm-tanh"])
@pytest.mark.parametrize("chunk", [3, 2])
def test_a_stack_acts_and_learns_exactly_as_its_members_alone(
    pair: tuple[str, str], net: str, chunk: int | None
) -> None:
    """``chunk=2`` over 3 members: the round runs over members {0, 1} then {2}; 3: all at once."""
    opts = {} if net == "paper" else {"layer_norm": True, "activation": "tanh"}
    run = _run(*pair, **opts)
    alone = [Learner(run, seed=s) for s in SEEDS]
    stack = MemberStack([Learner(run, seed=s) for s in SEEDS], chunk=chunk)
    assert len(stack.chunks) == (1 if chunk == 3 else 2)
    e = 7
    for step in range(3):
        obs = [_obs(run, e, 10 * step + k) for k in range(len(SEEDS))]
        joint = {t: np.concatenate([o[t] for o in obs]) for t in TEAMS}
        got = stack.act(joint, explore=True).reshape(len(SEEDS), e, 4, 2)
        for k, lrn in enumerate(alone):
            np.testing.assert_array_equal(got[k], lrn.act(obs[k], explore=True))
        batches = [_batch(100 * step + k) for k in range(len(SEEDS))]
        losses = stack.update(batches)
        for k, lrn in enumerate(alone):
            mine = lrn.update(batches[k])
            assert list(mine) == list(losses[k])
            for key in mine:
                assert torch.equal(mine[key], losses[k][key]), (k, key)
    for k, lrn in enumerate(alone):
        a, b = lrn.state_dict(), stack.members[k].state_dict()
        assert _flat(a) == _flat(b)  # parameters, targets, Adam moments and every generator


def _flat(tree: Any) -> list[Any]:
    """Every leaf of a state tree, tensors as bytes, in key order."""
    if isinstance(tree, dict):
        return [x for k in sorted(tree, key=str) for x in [k, *_flat(tree[k])]]
    if isinstance(tree, (list, tuple)):
        return [x for v in tree for x in _flat(v)]
    if isinstance(tree, torch.Tensor):
        return [tree.detach().contiguous().numpy().tobytes()]
    return [repr(tree)]


def test_a_member_restored_into_a_stack_continues_as_alone() -> None:
    run = _run("a2maddpg", "imddpg")
    a = Learner(run, seed=3)
    for k in range(3):
        a.update(_batch(k))
    saved = copy.deepcopy(a.state_dict())
    stack = MemberStack([Learner(run, seed=3), Learner(run, seed=5)])
    stack.members[0].load_state_dict(saved)
    batch = _batch(9)
    ref = a.update(batch)
    got = stack.update([batch, _batch(10)])[0]
    for key in ref:
        assert torch.equal(ref[key], got[key])
    assert _flat(a.state_dict()) == _flat(stack.members[0].state_dict())


def test_a_stack_of_one_is_the_single_learner() -> None:
    run = _run("a2maddpg", "maddpg")
    alone, stack = Learner(run, seed=1), MemberStack([Learner(run, seed=1)])
    for k in range(2):
        batch = _batch(k)
        ref, got = alone.update(batch), stack.update([batch])[0]
        assert all(torch.equal(ref[key], got[key]) for key in ref)
    assert _flat(alone.state_dict()) == _flat(stack.members[0].state_dict())


def test_members_must_share_one_configuration() -> None:
    with pytest.raises(ValueError, match="one run configuration"):
        MemberStack([Learner(_run("maddpg", "maddpg")), Learner(_run("a2maddpg", "maddpg"))])
