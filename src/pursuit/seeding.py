"""Every random stream of a run, derived from its one seed.

A run's seed is the root of a ``numpy.random.SeedSequence`` tree, and each consumer gets its
own child, so streams never overlap (children of seeds *s* and *s + 1* share nothing) and a
new consumer added at the end of a spawn list leaves the others' streams as they were:

- the run (``run_seeds``): the env batch (per-env SplitMix64 keys, :mod:`pursuit.env.rng`),
  the replay buffer's sampling, and the learner;
- the learner (``learner_seeds``): network initialisation, exploration noise, the scripted
  teams, and the state attack's (or observation noise's) candidates;
- an evaluation (``eval_rng``): its scripted players.

This module is the only place that spawns them; a batch of seeds derives each member's
streams exactly as the single run of that seed does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pursuit.config.schema import as_int
from pursuit.errors import UsageError

#: Seeds are integers in [0, MAX_SEED] (a 63-bit range, as ``train.seed``).
MAX_SEED = 2**63 - 1


def check_seed(value: Any, name: str = "seed", most: int | None = MAX_SEED) -> int:
    """``value`` as a seed: a Python or NumPy integer (not a bool) in [0, ``most``]
    (``None``: any size, as ``numpy.random.SeedSequence`` takes), returned as an int;
    anything else is a UsageError naming ``name``, the value and the range (a float is not
    truncated, a string not parsed)."""
    seed = as_int(value)
    if seed is None or seed < 0 or (most is not None and seed > most):
        allowed = "a non-negative integer" if most is None else f"an integer in [0, {most}]"
        raise UsageError(f"{name}: {value!r} is not {allowed}")
    return seed


def seed63(ss: np.random.SeedSequence) -> int:
    """A non-negative 63-bit integer seed drawn from a SeedSequence."""
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


@dataclass(frozen=True)
class RunSeeds:
    """The streams of one training run."""

    env: int  # seed of the env batch's per-env keys
    buffer: np.random.SeedSequence  # the replay buffer's sampling generator
    learner: int  # root of :func:`learner_seeds`


def run_seeds(seed: int) -> RunSeeds:
    env_ss, buf_ss, learn_ss = np.random.SeedSequence(check_seed(seed)).spawn(3)
    return RunSeeds(seed63(env_ss), buf_ss, seed63(learn_ss))


@dataclass(frozen=True)
class LearnerSeeds:
    """The streams of one learner (both teams of a game)."""

    init: int  # network initialisation (torch.Generator)
    noise: int  # exploration noise (torch.Generator on the learner's device)
    scripted: np.random.SeedSequence  # scripted teams (numpy Generator)
    attack: int  # state attack / observation-noise candidates (torch.Generator)


def learner_seeds(seed: int) -> LearnerSeeds:
    init_ss, noise_ss, scripted_ss, attack_ss = np.random.SeedSequence(check_seed(seed)).spawn(4)
    return LearnerSeeds(seed63(init_ss), seed63(noise_ss), scripted_ss, seed63(attack_ss))


def eval_rng(seed: int) -> np.random.Generator:
    """The generator the scripted players of one evaluation share (``random`` draws from it,
    pursuers before evaders each step): a fresh one per evaluation reproduces it exactly."""
    return np.random.default_rng(np.random.SeedSequence(check_seed(seed)).spawn(1)[0])
