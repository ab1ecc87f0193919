"""Episodes: truncation with auto-reset, the terminate options, and docs/spec.md §5's metrics on a
scripted, hand-checkable game.

The script: 1 pursuer at (0, 0) pushing +x at full force (a = 0.3 km/s², v_max = 1), a still
evader at (2.5, 0), one obstacle at (6, 0) of radius 0.5, T = 10. Pursuer x per step:
0.3, 0.9, 1.8, then +1.0 per step (speed limit): 2.8, 3.8, 4.8, 5.8, 6.8, 7.8, 8.8.
Distance to the evader: 2.2, 1.6, 0.7, 0.3, 1.3, 2.3, 3.3, 4.3, 5.3, 6.3 (sum 27.6): in
attack range (<= 1.2) at steps 3 and 4; inside the obstacle at step 7 only (x = 5.8).
"""

from __future__ import annotations

import numpy as np
import pytest

from pursuit.config import load_scenario
from pursuit.env.metrics import episode_metrics
from pursuit.env.vector import make_vec_env

X = [0.3, 0.9, 1.8, 2.8, 3.8, 4.8, 5.8, 6.8, 7.8, 8.8]
D = [abs(2.5 - x) for x in X]
IN_RANGE = [d <= 1.2 for d in D]  # steps 3, 4
INSIDE = [abs(x - 6.0) < 0.5 for x in X]  # step 7


def scripted(num_envs: int = 2, **overrides):
    """The script's VecEnv (any field overridable) and its first observation."""
    fields = dict(
        max_steps=10,
        obstacles=[[6.0, 0.0, 0.5]],
        initial_positions={"pursuer_0": [0.0, 0.0], "evader_0": [2.5, 0.0]},
        initial_headings={"pursuer_0": 0.0, "evader_0": 90.0},
    )
    env = make_vec_env(load_scenario("chase1v1", **{**fields, **overrides}), num_envs, seed=0)
    return env, env.reset()


PUSH = np.array([[1.0, 0.0], [0.0, 0.0]])  # pursuer full force +x, evader still


def test_script_step_by_step_rewards_and_events():
    assert IN_RANGE == [False, False, True, True] + [False] * 6
    assert INSIDE == [False] * 6 + [True] + [False] * 3
    env, _ = scripted()
    for t in range(10):
        out = env.step(np.broadcast_to(PUSH, (2, 2, 2)))
        r_p = -0.1 * D[t] + 10 * IN_RANGE[t] + (0.0 if INSIDE[t] else 1.0)
        r_e = 0.1 * D[t] - 10 * IN_RANGE[t] + 1.0
        np.testing.assert_allclose(out.reward[0], [r_p, r_e], rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(out.next_obs["pursuer"][0, 0, 2], X[t], rtol=1e-6)
        assert out.in_range[0, 0] == IN_RANGE[t]
        assert out.caught_by[0, 0] == IN_RANGE[t]
        assert out.collided[0, 0] == INSIDE[t] and not out.collided[0, 1]
        assert not out.terminated.any()
        assert out.truncated.all() == (t == 9)


def test_truncation_auto_resets_and_keeps_the_true_next_observation():
    env, first = scripted()
    for _ in range(10):
        out = env.step(np.broadcast_to(PUSH, (2, 2, 2)))
    assert out.truncated.all() and not out.terminated.any()
    # next_obs: the last state of the finished episode (Eq 19: v, p, evader - p, rays).
    np.testing.assert_allclose(
        out.next_obs["pursuer"][0, 0, :6], [1, 0, 8.8, 0, 2.5 - 8.8, 0], atol=1e-5
    )
    # obs: the first observation of the new episode, equal to the very first one.
    np.testing.assert_array_equal(out.obs["pursuer"], first["pursuer"])
    np.testing.assert_array_equal(out.obs["evader"], first["evader"])
    np.testing.assert_array_equal(env.state.t, 0)
    np.testing.assert_array_equal(env.state.ep_return, 0.0)
    # The new episode counts from 1 again.
    out = env.step(np.broadcast_to(PUSH, (2, 2, 2)))
    np.testing.assert_array_equal(env.state.t, 1)
    np.testing.assert_allclose(env.state.ep_return[0], out.reward[0], rtol=1e-6)


def test_episode_metrics_of_the_script():
    env, _ = scripted()
    for t in range(10):
        out = env.step(np.broadcast_to(PUSH, (2, 2, 2)))
        m = episode_metrics(out, num_pursuers=1)
        assert len(m["env"]) == (2 if t == 9 else 0)
    np.testing.assert_array_equal(m["env"], [0, 1])
    ret_p = -0.1 * sum(D) + 10 * 2 + (10 - 1)  # two captures, one step inside
    ret_e = 0.1 * sum(D) - 10 * 2 + 10
    assert sum(D) == pytest.approx(27.6)
    np.testing.assert_allclose(m["return_pursuers"], ret_p, rtol=1e-9)
    np.testing.assert_allclose(m["return_evaders"], ret_e, rtol=1e-9)
    np.testing.assert_array_equal(m["first_capture_step"], [3.0, 3.0])  # 1-based
    np.testing.assert_array_equal(m["capture_events"], [2, 2])
    np.testing.assert_array_equal(m["success"], [1, 1])
    np.testing.assert_array_equal(m["collision_steps_pursuers"], [1, 1])
    np.testing.assert_array_equal(m["collision_steps_evaders"], [0, 0])
    np.testing.assert_array_equal(m["collided_pursuers"], [1, 1])
    np.testing.assert_array_equal(m["collided_evaders"], [0, 0])
    np.testing.assert_array_equal(m["length"], [10, 10])


def test_an_episode_without_capture_has_no_first_capture_step():
    env, _ = scripted()
    away = np.array([[-1.0, 0.0], [1.0, 0.0]])  # both flee: never in range
    for _ in range(10):
        out = env.step(np.broadcast_to(away, (2, 2, 2)))
    m = episode_metrics(out, num_pursuers=1)
    assert np.isnan(m["first_capture_step"]).all()
    np.testing.assert_array_equal(m["success"], [0, 0])
    np.testing.assert_array_equal(m["capture_events"], [0, 0])


def test_terminate_on_capture_ends_the_episode_at_the_first_capture():
    env, first = scripted(terminate_on_capture=True)
    for t in range(3):
        out = env.step(np.broadcast_to(PUSH, (2, 2, 2)))
        assert out.terminated.all() == (t == 2) and not out.truncated.any()
    m = episode_metrics(out, num_pursuers=1)
    np.testing.assert_array_equal(m["length"], [3, 3])
    np.testing.assert_array_equal(m["first_capture_step"], [3.0, 3.0])
    np.testing.assert_array_equal(m["capture_events"], [1, 1])
    np.testing.assert_allclose(m["return_pursuers"], -0.1 * sum(D[:3]) + 10 + 3, rtol=1e-9)
    np.testing.assert_allclose(out.next_obs["pursuer"][0, 0, 2], 1.8, rtol=1e-6)
    np.testing.assert_array_equal(out.obs["pursuer"], first["pursuer"])  # auto-reset


def test_terminate_on_collision_ends_the_episode_when_any_agent_enters_an_obstacle():
    env, _ = scripted(terminate_on_collision=True)
    for t in range(7):
        out = env.step(np.broadcast_to(PUSH, (2, 2, 2)))
        assert out.terminated.all() == (t == 6) and not out.truncated.any()
    m = episode_metrics(out, num_pursuers=1)
    np.testing.assert_array_equal(m["length"], [7, 7])
    np.testing.assert_array_equal(m["collision_steps_pursuers"], [1, 1])
    np.testing.assert_array_equal(m["capture_events"], [2, 2])  # captures do not end it
    # An evader starting inside an obstacle ends the episode at step 1 too.
    env, _ = scripted(terminate_on_collision=True, obstacles=[[2.5, 0.0, 0.5]])
    out = env.step(np.zeros((2, 2, 2)))
    assert out.terminated.all() and out.collided[:, 1].all() and not out.collided[:, 0].any()


def test_options_are_off_by_default():
    env, _ = scripted()
    for _ in range(9):
        out = env.step(np.broadcast_to(PUSH, (2, 2, 2)))
        assert not out.done.any()


def test_first_capture_step_is_one_based():
    # The pursuer starts 1.3 km away and moves 0.3 km in: 1.0 km, in range at step 1.
    env, _ = scripted(initial_positions={"pursuer_0": [1.2, 0.0], "evader_0": [2.5, 0.0]})
    out = env.step(np.broadcast_to(PUSH, (2, 2, 2)))
    assert out.in_range.all()
    np.testing.assert_array_equal(env.state.ep_first_capture, [1, 1])
    for _ in range(9):
        out = env.step(np.broadcast_to(PUSH, (2, 2, 2)))
    m = episode_metrics(out, num_pursuers=1)
    np.testing.assert_array_equal(m["first_capture_step"], [1.0, 1.0])
    np.testing.assert_array_equal(env.state.ep_first_capture, [0, 0])  # reset for the next one
