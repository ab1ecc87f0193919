"""Seeds: same seed -> bitwise-identical runs; env i independent of the batch size E."""

from __future__ import annotations

import numpy as np
import pytest

from pursuit.env import core
from pursuit.env.rng import env_keys
from pursuit.env.vector import make_vec_env

# Every random consumer on: spawning, moving obstacles, observation and actuator noise.
NOISY = dict(
    max_steps=7, obstacle_speed=0.2, num_obstacles=3, obs_noise_std=0.1, action_noise_std=0.2
)


def actions_for(step: int, num_envs: int, num_agents: int) -> np.ndarray:
    """Actions whose row i depends only on (step, i), whatever num_envs is."""
    rows = [
        np.random.default_rng([step, i]).uniform(-1, 1, (num_agents, 2)) for i in range(num_envs)
    ]
    return np.stack(rows)


def rollout(num_envs: int, seed: int, steps: int = 20, envs=None, **overrides) -> list:
    """Everything a run produces, per step: obs, rewards, dones and the full state."""
    env = make_vec_env("paper", num_envs=num_envs, seed=seed, **{**NOISY, **overrides})
    pick = slice(None) if envs is None else envs
    obs = env.reset()
    frames = [(obs["pursuer"][pick].copy(), obs["evader"][pick].copy())]
    for t in range(steps):
        a = actions_for(t, num_envs, env.num_agents)
        out = env.step(a)
        frames.append(
            (
                out.obs["pursuer"][pick],
                out.obs["evader"][pick],
                out.next_obs["pursuer"][pick],
                out.next_obs["evader"][pick],
                out.reward[pick],
                out.terminated[pick],
                out.truncated[pick],
                *(x[pick] for x in env.state),
            )
        )
    return frames


def assert_bitwise_equal(run_a: list, run_b: list) -> None:
    assert len(run_a) == len(run_b)
    for t, (fa, fb) in enumerate(zip(run_a, run_b, strict=True)):
        for k, (a, b) in enumerate(zip(fa, fb, strict=True)):
            assert a.dtype == b.dtype and a.shape == b.shape, (t, k)
            assert a.tobytes() == b.tobytes(), f"step {t}, item {k} differs"


def test_same_seed_gives_bitwise_identical_trajectories():
    assert_bitwise_equal(rollout(6, seed=123), rollout(6, seed=123))


def test_different_seeds_differ():
    a, b = rollout(6, seed=123, steps=3), rollout(6, seed=124, steps=3)
    assert not np.array_equal(a[0][0], b[0][0])  # first observations
    assert not np.array_equal(a[-1][-4], b[-1][-4])  # episode returns


def test_envs_in_a_batch_differ():
    obs = rollout(4, seed=0, steps=0)[0][0]
    assert len({obs[e].tobytes() for e in range(4)}) == 4


def test_env_trajectory_is_independent_of_batch_size_and_threading(monkeypatch):
    # Chunked, threaded path: core._run splits E envs into min(threads, E // 256) chunks.
    monkeypatch.setenv("PURSUIT_NUM_THREADS", "3")
    chunks = []
    real_sliced = core._sliced

    def spy(tree, a, b):
        chunks.append((a, b))
        return real_sliced(tree, a, b)

    monkeypatch.setattr(core, "_sliced", spy)
    big = 3 * core.PARALLEL_MIN_ENVS + 50  # 818 envs -> 3 uneven chunks
    picks = [3, big - 1]
    big_run = rollout(big, seed=9, envs=picks)
    assert len(set(chunks)) == 3, "the threaded chunked path was not taken"
    for num_envs in (8, 64):
        assert_bitwise_equal(rollout(num_envs, seed=9, envs=[3]), _rows(big_run, 0))
    # The same batch in one pass (1 thread) equals the chunked one, every env.
    monkeypatch.setenv("PURSUIT_NUM_THREADS", "1")
    chunks.clear()
    assert_bitwise_equal(rollout(big, seed=9, envs=picks), big_run)
    assert not chunks


def _rows(run: list, k: int) -> list:
    """Row k of every array in every frame (keeping a length-1 env axis)."""
    return [tuple(a[k : k + 1] for a in frame) for frame in run]


def test_reset_with_a_seed_restarts_the_same_run():
    env = make_vec_env("paper", num_envs=4, seed=0, **NOISY)
    first = env.reset(seed=77)["pursuer"].copy()
    for t in range(10):
        env.step(actions_for(t, 4, env.num_agents))
    again = env.reset(seed=77)["pursuer"]
    np.testing.assert_array_equal(first, again)
    other = env.reset(seed=78)["pursuer"]
    assert not np.array_equal(first, other)
    # A seed given at construction is the same as one given to reset.
    env2 = make_vec_env("paper", num_envs=4, seed=77, **NOISY)
    np.testing.assert_array_equal(env2.reset()["pursuer"], first)


@pytest.mark.parametrize("seed", [0, 1, 41, 2**31 - 2])
def test_env_keys_come_from_seed_sequence_and_neighbouring_seeds_share_none(seed):
    a, b = env_keys(seed, 4096), env_keys(seed + 1, 4096)
    assert a.dtype == np.uint64
    assert len(np.unique(a)) == a.size
    assert np.intersect1d(a, b).size == 0
    # Key i depends on (seed, i) only.
    np.testing.assert_array_equal(env_keys(seed, 8), a[:8])
    np.testing.assert_array_equal(env_keys(seed, 5, first=100), a[100:105])


def test_env_keys_accept_any_seed_sequence_entropy():
    # SeedSequence takes arbitrary non-negative integers, beyond 64 bits too.
    big = env_keys(2**70, 16)
    assert np.intersect1d(big, env_keys(2**70 + 1, 16)).size == 0
    assert np.intersect1d(big, env_keys(2**70 - 2**64, 16)).size == 0  # no 64-bit wrap


def test_env_keys_refuse_what_is_no_seed_or_episode():
    from pursuit.errors import UsageError

    with pytest.raises(UsageError, match=r"^seed: -1 is not a non-negative integer"):
        env_keys(-1, 4)
    with pytest.raises(UsageError, match=r"^seed: 1.5 is not a non-negative integer"):
        env_keys(1.5, 4)  # not truncated to 1
    with pytest.raises(UsageError, match=r"^episode: -2 is not an integer in \[0, "):
        env_keys(0, 4, first=-2)
