"""Promise 1 — determinism: the same config and seed give bit-identical checkpoints and
metrics files for every algorithm, in another process too; a different seed differs; the
env sub-seeds come from SeedSequence, so seeds s and s + 1 share no stream."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from reliability_helpers import final_hashes, metrics, pursuit_cmd, run_config, train_argv

from pursuit.algos.learner import Learner
from pursuit.env.rng import _GOLDEN, env_keys
from pursuit.seeding import learner_seeds, run_seeds
from pursuit.training.train import train

ALGOS = ("imddpg", "maddpg", "a2maddpg")


def test_same_seed_bit_identical_across_processes_for_every_algorithm(
    tmp_path: Path, children
) -> None:
    # One child process trains every algorithm through the CLI ...
    argvs = [train_argv(tmp_path / f"child-{a}", pursuers=a, evaders=a) for a in ALGOS]
    script = (
        "import sys; from pursuit.cli import main; "
        f"sys.exit(max(main(a) for a in {json.dumps(argvs)}))"
    )
    kid = children.start([pursuit_cmd([])[0], "-c", script])
    # ... while this process trains the same runs, and the same runs with seed 1.
    for a in ALGOS:
        train(run_config(a, a), tmp_path / f"here-{a}", progress=False)
        train(run_config(a, a, seed=1), tmp_path / f"seed1-{a}", progress=False)
    assert kid.wait() == 0, kid.stderr()
    for a in ALGOS:
        here, child, other = (
            final_hashes(tmp_path / f"{w}-{a}") for w in ("here", "child", "seed1")
        )
        assert here == child, a
        assert metrics(tmp_path / f"here-{a}") == metrics(tmp_path / f"child-{a}"), a
        assert here["state.pt"] != other["state.pt"] and here["buffer.pt"] != other["buffer.pt"], a
        assert metrics(tmp_path / f"here-{a}") != metrics(tmp_path / f"seed1-{a}"), a


def _draws_apart(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For SplitMix64 (state += GOLDEN per draw): how many draws stream a must advance to
    reach stream b's state, for every pair — two streams overlap within n draws iff this is
    below n (in either direction)."""
    inv = pow(int(_GOLDEN), -1, 2**64)
    with np.errstate(over="ignore"):
        d = (b[None, :] - a[:, None]) * np.uint64(inv)
    return np.minimum(d, np.uint64(0) - d)


def test_env_streams_of_seeds_s_and_s_plus_1_never_overlap() -> None:
    n = 2000
    for s in (0, 1, 41, 2**40):
        ka = env_keys(run_seeds(s).env, n)
        kb = env_keys(run_seeds(s + 1).env, n)
        # Between the runs, and between the envs of one run: > 2^32 draws apart (an episode
        # uses a few hundred, a paper-scale run a few million per env), so no env of one run
        # ever replays another's numbers.
        assert _draws_apart(ka, kb).min() > 2**32
        within = _draws_apart(ka, ka)
        np.fill_diagonal(within, np.uint64(2**63))
        assert within.min() > 2**32
        # Raw seeds s and s+1 also give unrelated keys (SeedSequence, not seed + i).
        assert _draws_apart(env_keys(s, n), env_keys(s + 1, n)).min() > 2**32


def test_learner_generators_of_seeds_s_and_s_plus_1_share_nothing() -> None:
    run = run_config("a2maddpg", "maddpg")
    seeds = {}
    learners = {}
    for s in (0, 1):
        rs = run_seeds(s)
        ls = learner_seeds(rs.learner)
        buf = int(rs.buffer.generate_state(1, np.uint64)[0] >> np.uint64(1))
        scripted = int(ls.scripted.generate_state(1, np.uint64)[0] >> np.uint64(1))
        seeds[s] = [rs.env, buf, rs.learner, ls.init, ls.noise, scripted, ls.attack]
        learners[s] = Learner(run, seed=rs.learner)
    assert len(set(seeds[0]) | set(seeds[1])) == 14  # every generator has its own seed
    a, b = learners[0], learners[1]
    wa = a.teams["pursuer"].critic.layers[0].weight.detach()
    wb = b.teams["pursuer"].critic.layers[0].weight.detach()
    assert (wa == wb).float().mean() < 0.01  # initial weights: unrelated
    # The exploration-noise and scripted-policy streams: 62-bit draws, no common value.
    na = torch.randint(0, 2**62, (10_000,), generator=a.noise_gen).numpy()
    nb = torch.randint(0, 2**62, (10_000,), generator=b.noise_gen).numpy()
    assert len(np.intersect1d(na, nb)) == 0
    na = torch.randint(0, 2**62, (10_000,), generator=a.attack_gen).numpy()
    nb = torch.randint(0, 2**62, (10_000,), generator=b.attack_gen).numpy()
    assert len(np.intersect1d(na, nb)) == 0
    ra = a.scripted_rng.integers(0, 2**62, 10_000)
    rb = b.scripted_rng.integers(0, 2**62, 10_000)
    assert len(np.intersect1d(ra, rb)) == 0
