"""pursuit.torchrl (TorchRL-native batched env) and pursuit.benchmarl (its BenchMARL task).

Skipped without the extras (``pip install -e '.[benchmarl]'``; ``make test-slow`` installs
them and runs these).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torchrl", reason="needs the [torchrl] extra: pip install -e '.[torchrl]'")
import torch
from torchrl.envs.utils import check_env_specs

from pursuit import make_vec_env
from pursuit.errors import ActionError, ConfigError, UsageError
from pursuit.torchrl import GROUPS, make_env

pytestmark = pytest.mark.torchrl

GAMES = {
    "paper": {},
    "2v3": {"num_pursuers": 2, "num_evaders": 3},
    "1v1": {"num_pursuers": 1, "num_evaders": 1},
}


def actions_for(n_steps: int, num_envs: int, num_agents: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, (n_steps, num_envs, num_agents, 2)).astype(np.float32)


def with_actions(td, a: np.ndarray, p: int):
    td.set(("pursuer", "action"), torch.from_numpy(a[:, :p].copy()))
    td.set(("evader", "action"), torch.from_numpy(a[:, p:].copy()))
    return td


def drive(env, actions: np.ndarray, td=None) -> list:
    """Step ``env`` the way a TorchRL collector does (step_and_maybe_reset), from a fresh
    reset or from ``td``; returns the per-step output tensordicts (each with its ``next``),
    and the tensordict to act on next as ``env.current``."""
    td = env.reset() if td is None else td
    steps = []
    for a in actions:
        out, td = env.step_and_maybe_reset(with_actions(td, a, env.n["pursuer"]))
        steps.append(out.clone())
    env.current = td
    return steps


@pytest.mark.parametrize("game", list(GAMES))
def test_check_env_specs(game: str) -> None:
    env = make_env("paper", num_envs=5, seed=0, **GAMES[game])
    check_env_specs(env)
    check_env_specs(env, break_when_any_done="both")
    assert env.batch_size == torch.Size([5])
    assert env.group_map == {
        "pursuer": [f"pursuer_{i}" for i in range(env.n["pursuer"])],
        "evader": [f"evader_{i}" for i in range(env.n["evader"])],
    }
    for g in GROUPS:
        d = env.config.pursuer_obs_dim if g == "pursuer" else env.config.evader_obs_dim
        assert env.full_observation_spec[g, "observation"].shape == (5, env.n[g], d)
        assert env.full_action_spec[g, "action"].shape == (5, env.n[g], 2)
        assert env.full_reward_spec[g, "reward"].shape == (5, env.n[g], 1)
    assert set(env.full_done_spec.keys()) == {"done", "terminated", "truncated"}


def test_random_rollout_ends_episodes_at_the_step_limit() -> None:
    env = make_env("paper", num_envs=4, seed=0, max_steps=6)
    td = env.rollout(20, break_when_any_done=False)  # random actions from the spec
    assert td.batch_size == torch.Size([4, 20])
    done = td["next", "done"].squeeze(-1)
    expected = torch.zeros(20, dtype=torch.bool)
    expected[5::6] = True  # steps 6, 12, 18
    assert (done == expected).all()
    assert (td["next", "truncated"] == td["next", "done"]).all()
    assert not td["next", "terminated"].any()
    for g in GROUPS:
        assert torch.isfinite(td["next", g, "observation"]).all()
        assert torch.isfinite(td["next", g, "reward"]).all()
        assert td["next", g, "reward"].abs().sum() > 0


def test_trajectory_equals_vecenv_under_the_same_seed_and_actions() -> None:
    """Every observation, reward and flag equals the raw VecEnv's, across auto-resets at
    uneven times (termination on capture)."""
    over = {"max_steps": 15, "terminate_on_capture": True, "obs_noise_std": 0.05}
    env = make_env("paper", num_envs=16, seed=3, **over)
    vec = make_vec_env("paper", num_envs=16, seed=3, **over)
    acts = actions_for(60, 16, 4, seed=1)
    steps = drive(env, acts)
    obs = vec.reset()
    assert np.array_equal(steps[0]["pursuer", "observation"].numpy(), obs["pursuer"])
    terminated = 0
    for a, td in zip(acts, steps):
        assert np.array_equal(td["pursuer", "observation"].numpy(), obs["pursuer"])
        assert np.array_equal(td["evader", "observation"].numpy(), obs["evader"])
        out = vec.step(a)
        for g, sl in (("pursuer", slice(0, 3)), ("evader", slice(3, 4))):
            assert np.array_equal(td["next", g, "observation"].numpy(), out.next_obs[g])
            assert np.array_equal(td["next", g, "reward"].numpy()[..., 0], out.reward[:, sl])
        assert np.array_equal(td["next", "terminated"].numpy()[:, 0], out.terminated)
        assert np.array_equal(td["next", "truncated"].numpy()[:, 0], out.truncated)
        assert np.array_equal(td["next", "done"].numpy()[:, 0], out.done)
        assert np.array_equal(
            td["next", "pursuer", "info", "in_attack_range"].numpy()[..., 0], out.in_range
        )
        assert np.array_equal(
            td["next", "evader", "info", "captured_by"].numpy()[..., 0], out.caught_by
        )
        terminated += int(out.terminated.sum())
        obs = out.obs
    assert terminated > 0  # the check went through terminations, not only time limits


def test_next_holds_the_true_final_observation_and_the_reset_comes_after() -> None:
    env = make_env("paper", num_envs=3, seed=0, max_steps=4)
    steps = drive(env, actions_for(5, 3, 4))
    last, after = steps[3], steps[4]
    assert last["next", "done"].all()
    final = last["next", "pursuer", "observation"]
    first = after["pursuer", "observation"]
    assert final[..., :2].abs().sum() > 0  # moving: the final observation, not a new start
    assert (first[..., :2] == 0).all()  # a new episode starts at rest
    assert not torch.equal(final, first)
    assert int(env.state.t.max()) == 1  # the step after the reset is the new episode's 1st


def test_partial_reset_resets_only_the_masked_envs() -> None:
    over = {"obs_noise_std": 0.05}  # observation noise: every observe draws from the stream
    env = make_env("paper", num_envs=4, seed=0, **over)
    twin = make_env("paper", num_envs=4, seed=0, **over)
    acts = actions_for(10, 4, 4)
    drive(env, acts[:5])
    drive(twin, acts[:5])
    td = env.current.clone()
    before = td.clone()
    td.set("_reset", torch.tensor([[False], [True], [False], [False]]))
    td = env.reset(td)
    assert env.state.t.tolist() == [5, 0, 5, 5]
    for g in GROUPS:
        got, was = td[g, "observation"], before[g, "observation"]
        assert torch.equal(got[[0, 2, 3]], was[[0, 2, 3]])
        assert not torch.equal(got[1], was[1])
        assert torch.equal(got, torch.from_numpy(env._obs[g]))  # what the env shows
    assert (env.state.vel[1] == 0).all() and (env.state.vel[[0, 2, 3]] != 0).any()
    # The untouched envs' random streams did not move: they go on exactly like the twin's.
    ours, theirs = drive(env, acts[5:], td), drive(twin, acts[5:], twin.current)
    for x, y in zip(ours, theirs):
        for g in GROUPS:
            a, b = x["next", g, "observation"], y["next", g, "observation"]
            assert torch.equal(a[[0, 2, 3]], b[[0, 2, 3]])
            assert not torch.equal(a[1], b[1])


def test_partial_reset_hands_out_the_episode_the_core_already_drew() -> None:
    """After a done, a masked reset of that env gives VecEnv's first observation of the
    next episode (the core drew it in the step); the unmasked env keeps its final one."""
    from torchrl.envs.utils import step_mdp

    env = make_env("paper", num_envs=2, seed=0, max_steps=3)
    vec = make_vec_env("paper", num_envs=2, seed=0, max_steps=3)
    acts = actions_for(3, 2, 4)
    drive(env, acts[:2])
    last = env.step(with_actions(env.current, acts[2], 3))  # no maybe_reset
    vec.reset()
    for a in acts:
        out = vec.step(a)
    assert last["next", "done"].all()
    td = step_mdp(last)
    assert np.array_equal(td["pursuer", "observation"].numpy(), out.next_obs["pursuer"])
    td.set("_reset", torch.tensor([[True], [False]]))
    td = env.reset(td)
    assert np.array_equal(td["pursuer", "observation"][0].numpy(), out.obs["pursuer"][0])
    assert np.array_equal(td["pursuer", "observation"][1].numpy(), out.next_obs["pursuer"][1])
    assert np.array_equal(td["evader", "observation"][0].numpy(), out.obs["evader"][0])
    assert td["done"][:, 0].tolist() == [False, True]  # the unmasked env is still done


def test_seeding_is_reproducible_through_set_seed() -> None:
    a = make_env("paper", num_envs=3, seed=7)
    b = make_env("paper", num_envs=3, seed=7)
    acts = actions_for(8, 3, 4)
    first = torch.stack(drive(a, acts))
    assert torch.equal(
        first["next", "pursuer", "observation"],
        torch.stack(drive(b, acts))["next", "pursuer", "observation"],
    )
    a.set_seed(8)
    other = torch.stack(drive(a, acts))
    assert not torch.equal(first["pursuer", "observation"], other["pursuer", "observation"])
    a.set_seed(7)
    again = torch.stack(drive(a, acts))
    assert torch.equal(
        first["next", "evader", "observation"], again["next", "evader", "observation"]
    )
    assert a.set_seed(7) != 7  # TorchRL's convention: the next seed to use is returned


@pytest.mark.parametrize(
    ("kwargs", "error", "words"),
    [
        ({"num_envs": 0}, UsageError, "num_envs"),
        ({"num_envs": 2.5}, UsageError, "num_envs"),
        ({"seed": -1}, UsageError, "seed"),
        ({"seed": "x"}, UsageError, "seed"),
        ({"device": "nonsense"}, UsageError, "device"),
        ({"num_pursuers": 0}, ConfigError, "num_pursuers"),
        ({"not_a_field": 1}, ConfigError, "not_a_field"),
    ],
)
def test_bad_input_gets_our_errors(kwargs: dict, error: type, words: str) -> None:
    with pytest.raises(error, match=words):
        make_env("paper", **{"num_envs": 2, **kwargs})


def test_bad_actions_get_an_action_error() -> None:
    env = make_env("paper", num_envs=2, seed=0)
    td = env.reset()
    td.set(("pursuer", "action"), torch.full((2, 3, 2), 2.0))
    td.set(("evader", "action"), torch.zeros(2, 1, 2))
    with pytest.raises(ActionError, match=r"\[-1, 1\]"):
        env.step(td)
    fresh = make_env("paper", num_envs=2, seed=0)
    with pytest.raises(UsageError, match="reset"):
        fresh._step(td)


# ------------------------------------------------------------------ BenchMARL task
def test_benchmarl_task_builds_our_env_with_scaled_observations() -> None:
    pytest.importorskip("benchmarl", reason="needs the [benchmarl] extra")
    import sys

    import benchmarl.environments as bm
    from torchrl.envs import Compose, TransformedEnv

    from pursuit.algos.learner import obs_scale
    from pursuit.benchmarl import PursuitTask

    assert bm.task_config_registry["pursuit/paper"] is PursuitTask.PAPER
    assert PursuitTask in bm.tasks
    task = PursuitTask.PAPER.get_from_yaml()
    assert task.config == {"overrides": {}, "scale_obs": True}
    task = PursuitTask.PAPER.get_task({"overrides": {"num_pursuers": 2, "num_evaders": 3}})
    env = task.get_env_fun(num_envs=4, continuous_actions=True, seed=0, device="cpu")()
    assert task.group_map(env) == {
        "pursuer": ["pursuer_0", "pursuer_1"],
        "evader": ["evader_0", "evader_1", "evader_2"],
    }
    assert task.max_steps(env) == 50
    assert "info" not in task.observation_spec(env)["pursuer"]
    assert "observation" not in task.info_spec(env)["evader"]
    tenv = TransformedEnv(env, Compose(*task.get_env_transforms(env)))
    check_env_specs(tenv)
    td = tenv.reset()
    raw = env._obs["pursuer"] * obs_scale(env.config, "pursuer")
    assert np.allclose(td["pursuer", "observation"].numpy(), raw, rtol=1e-6)
    with pytest.raises(ConfigError, match=r"task\.bogus"):
        PursuitTask.PAPER.get_task({"bogus": 1})
    assert "torchvision" not in sys.modules


@pytest.mark.slow
def test_benchmarl_maddpg_trains_a_few_iterations_on_our_task(tmp_path) -> None:
    pytest.importorskip("benchmarl", reason="needs the [benchmarl] extra")
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "examples" / "benchmarl_mappo.py"
    spec = importlib.util.spec_from_file_location("benchmarl_example", path)
    assert spec is not None and spec.loader is not None
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    exp = example.main(["--tiny", "--algorithm", "maddpg", "--out", str(tmp_path)])
    assert exp.total_frames > 0 and exp.n_iters_performed >= 1
