"""The PettingZoo adapter: PettingZoo's own checkers (warnings as errors) and the contract."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from pursuit import ActionError, VecEnv, load_scenario
from pursuit.errors import UsageError
from pursuit.pettingzoo import PursuitParallelEnv, parallel_env
from pursuit.policies.scripted import make_scripted

pytestmark = pytest.mark.filterwarnings("error")


@pytest.mark.parametrize("overrides", [{}, {"obs_noise_std": 0.1, "obstacle_speed": 0.1}])
def test_parallel_api(overrides: dict) -> None:
    parallel_api_test(parallel_env("paper", **overrides), num_cycles=120)


def test_parallel_seed() -> None:
    parallel_seed_test(lambda: parallel_env("paper"), num_cycles=60)


def test_agents_and_spaces() -> None:
    env = parallel_env("paper", render_mode="rgb_array")
    assert env.possible_agents == ["pursuer_0", "pursuer_1", "pursuer_2", "evader_0"]
    assert env.agents == []
    for a in env.possible_agents:
        assert env.observation_space(a) is env.observation_space(a)
        assert env.action_space(a) is env.action_space(a)
        assert env.observation_space(a).shape == (15,)
        assert env.observation_space(a).dtype == np.float32
    assert env.action_space("pursuer_0") is not env.action_space("pursuer_1")
    assert env.metadata["name"] == "pursuit_v0" and env.metadata["is_parallelizable"]
    with pytest.raises(KeyError, match="did you mean 'pursuer_1'"):
        env.observation_space("pursuer_01")


def _greedy_episode(env: PursuitParallelEnv, seed: int) -> list[tuple]:
    """Play greedy pursuers against a still evader; every step's returns."""
    cfg = env.config
    pol = make_scripted("greedy", "pursuer", cfg)
    obs, _ = env.reset(seed=seed)
    steps = []
    while env.agents:
        batch = np.stack([obs[f"pursuer_{i}"] for i in range(cfg.num_pursuers)])[None]
        force = pol.act(batch)[0]
        actions = {f"pursuer_{i}": force[i] for i in range(cfg.num_pursuers)}
        actions["evader_0"] = [0.0, 0.0]  # a Python list works too
        obs, rew, term, trunc, info = env.step(actions)
        steps.append((actions, obs, rew, term, trunc, info))
    return steps


def test_episode_contract_and_infos() -> None:
    env = parallel_env("exp3")
    steps = _greedy_episode(env, seed=0)
    assert len(steps) == env.config.max_steps
    assert env.agents == []
    spaces = {a: env.observation_space(a) for a in env.possible_agents}
    events, first = 0, None
    for t, (_, obs, rew, term, trunc, info) in enumerate(steps, start=1):
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(info) == set(spaces)
        for a, o in obs.items():
            assert o.dtype == np.float32 and spaces[a].contains(o), (t, a, o)
            assert isinstance(rew[a], float)
            assert info[a]["t"] == t
            assert {"collided", "unsafe"} <= set(info[a])
        in_range = [info[f"pursuer_{i}"]["in_attack_range"] for i in range(3)]
        assert info["evader_0"]["captured_by"] == sum(in_range)
        events += sum(in_range)
        if first is None and any(in_range):
            first = t
        last = t == len(steps)
        assert all(trunc.values()) == last and not any(term.values())
        assert all(("episode" in i) == last for i in info.values())
    episode = steps[-1][5]["pursuer_0"]["episode"]
    assert first is not None, "greedy pursuers should reach a still evader at the exp3 start"
    assert episode["capture_events"] == events
    assert episode["first_capture_step"] == first
    assert episode["success"] == 1 and episode["length"] == len(steps)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({a: [0.0, 0.0] for a in env.possible_agents})


def test_final_observations_are_the_true_ones() -> None:
    """The last step's observations equal a VecEnv's pre-reset next_obs for the same play."""
    env = parallel_env("paper", max_steps=6, obs_noise_std=0.05, action_noise_std=0.1)
    vec = VecEnv(
        load_scenario("paper", max_steps=6, obs_noise_std=0.05, action_noise_std=0.1),
        num_envs=1,
        seed=9,
    )
    steps = _greedy_episode(env, seed=9)
    vec.reset(seed=9)
    for actions, *_ in steps:
        out = vec.step(np.stack([actions[a] for a in env.possible_agents])[None])
    obs = steps[-1][1]
    assert out.done[0]
    np.testing.assert_array_equal(obs["pursuer_2"], out.next_obs["pursuer"][0, 2])
    np.testing.assert_array_equal(obs["evader_0"], out.next_obs["evader"][0, 0])
    assert not np.array_equal(obs["evader_0"], out.obs["evader"][0, 0])  # that is the reset


def test_reset_seed_reproducible() -> None:
    env = parallel_env("paper")
    a = _greedy_episode(env, seed=5)
    b = _greedy_episode(env, seed=5)
    for (_, o1, r1, *_), (_, o2, r2, *_) in zip(a, b, strict=True):
        assert r1 == r2
        for k in o1:
            np.testing.assert_array_equal(o1[k], o2[k])
    o5, _ = env.reset(seed=5)
    o6, _ = env.reset(seed=6)
    assert not np.array_equal(o5["evader_0"], o6["evader_0"])
    o_next, _ = env.reset()  # unseeded: the stream goes on, a new episode
    assert not np.array_equal(o6["evader_0"], o_next["evader_0"])


def test_render() -> None:
    env = parallel_env("paper", render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="reset"):
        env.render()
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[0] > 100
    env2 = parallel_env("paper", max_steps=3, render_mode="rgb_array")
    env2.reset(seed=0)
    start = env2.render()
    while env2.agents:
        env2.step({a: [1.0, 1.0] for a in env2.agents})
    end = env2.render()  # the final state, not the auto-reset start
    assert start is not None and end is not None and end.shape == frame.shape
    assert not np.array_equal(start, end)
    with pytest.warns(UserWarning, match="render_mode"):
        assert parallel_env("paper").render() is None
    with pytest.raises(UsageError, match="human"):
        parallel_env("paper", render_mode="human")


@pytest.mark.parametrize(
    ("bad", "needle"),
    [
        ({"pursuer_1": [2.0, 0.0]}, r"pursuer_1.*\[-1, 1\]"),
        ({"evader_0": [np.nan, 0.0]}, r"evader_0.*finite"),
        ({"pursuer_0": [0.1, 0.2, 0.3]}, r"pursuer_0.*expected 2 numbers"),
        ({"pursuer_0": "left"}, r"pursuer_0.*expected 2 numbers"),
        # a complex array was once cut to its real part (NumPy's ComplexWarning) and played
        ({"pursuer_0": np.array([0.5 + 1j, 0.0])}, r"'pursuer_0'\] = ndarray of complex128"),
        ({"pursuer_0": {"x": 0.0, "y": 0.0}}, r"pursuer_0.*expected 2 numbers.*real"),
        ({"pursuer_9": [0.0, 0.0]}, r"unknown or finished agents \['pursuer_9'\]"),
    ],
)
def test_bad_actions(bad: dict, needle: str) -> None:
    env = parallel_env("paper")
    env.reset(seed=0)
    actions = {a: [0.0, 0.0] for a in env.agents}
    actions.update(bad)
    with pytest.raises(ActionError, match=needle):
        env.step(actions)
    actions = {a: [0.0, 0.0] for a in env.agents if a != "evader_0"}
    with pytest.raises(ActionError, match=r"missing for \['evader_0'\]"):
        env.step(actions)
    with pytest.raises(ActionError, match="dict"):
        env.step([[0.0, 0.0]] * 4)  # type: ignore[arg-type]


def test_termination_on_capture() -> None:
    env = parallel_env("exp3", terminate_on_capture=True, render_mode="rgb_array")
    steps = _greedy_episode(env, seed=0)
    _, obs, _, term, trunc, info = steps[-1]
    assert all(term.values()) and not any(trunc.values()) and env.agents == []
    assert info["evader_0"]["captured_by"] >= 1
    episode = info["evader_0"]["episode"]
    assert episode["length"] == len(steps) == episode["first_capture_step"] < 50
    # The final observation is the capture itself: some pursuer is within attack range.
    rel = obs["evader_0"][4:10].reshape(3, 2)
    assert np.linalg.norm(rel, axis=1).min() <= env.config.pursuer.attack_range
    frame = env.render()
    assert frame is not None and frame.dtype == np.uint8


@pytest.mark.parametrize("overrides", [{}, {"num_pursuers": 2, "num_evaders": 2}])
def test_every_agent_shares_one_observation_space_holding_both_teams(overrides: dict) -> None:
    """SuperSuit stacks agents and needs one space; it must hold every team's observations
    (the evaders are faster: their velocity bound is the wider one)."""
    env = parallel_env("paper", **overrides)
    spaces = [env.observation_space(a) for a in env.possible_agents]
    assert all(s == spaces[0] for s in spaces)
    cfg, vec = env.config, env._vec
    assert spaces[0].high[0] == max(cfg.pursuer.max_speed, cfg.evader.max_speed)
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        assert all(spaces[0].contains(o) for o in obs.values())
        obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert vec.observation_spaces["pursuer"].shape == vec.observation_spaces["evader"].shape


def test_supersuit_vector_env_pipeline() -> None:
    ss = pytest.importorskip("supersuit", reason="supersuit is in the test extra")
    vec = ss.pettingzoo_env_to_vec_env_v1(parallel_env("paper"))
    obs, _infos = vec.reset(seed=0)
    assert obs.shape == (4, 15) and obs.dtype == np.float32
    for _ in range(60):  # past the episode's end (T = 50): SuperSuit resets it
        obs, rew, _term, _trunc, _infos = vec.step(np.zeros((4, 2), np.float32))
    assert obs.shape == (4, 15) and rew.shape == (4,)
    stacked = ss.concat_vec_envs_v1(vec, 2, num_cpus=0, base_class="gymnasium")
    obs, _ = stacked.reset(seed=0)
    assert obs.shape == (8, 15)


def test_the_game_imports_no_plotting_or_training() -> None:
    """PettingZoo users get the game alone: an episode played to its end (terminal states
    reconstructed by env/terminal.py) imports neither matplotlib nor the training code."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from pursuit.pettingzoo import parallel_env\n"
        "env = parallel_env('paper')\n"
        "env.reset(seed=0)\n"
        "while env.agents:\n"
        "    env.step({a: env.action_space(a).sample() for a in env.agents})\n"
        "heavy = ('matplotlib', 'pursuit.training', 'pursuit.experiments', 'pursuit.algos')\n"
        "print(sorted(m for m in sys.modules if m.startswith(heavy)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
