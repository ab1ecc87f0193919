"""Invariants of the batched env on random scenarios and random actions (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pursuit.config import load_scenario
from pursuit.env.vector import make_vec_env

scenarios = st.fixed_dictionaries(
    {
        "num_pursuers": st.integers(1, 4),
        "num_evaders": st.integers(1, 4),
        "num_obstacles": st.integers(0, 4),
        "arena_size": st.sampled_from([8.0, 20.0]),
        "dt": st.sampled_from([0.5, 1.0, 2.0]),
        "max_steps": st.integers(3, 12),  # several auto-resets per run
        "obstacle_speed": st.sampled_from([0.0, 0.3]),
        "sensors_see_walls": st.booleans(),
        "sensor_rays": st.integers(1, 7),
        "obs_noise_std": st.sampled_from([0.0, 0.0, 0.2]),
        "action_noise_std": st.sampled_from([0.0, 0.3]),
    }
)

SETTINGS = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)


@SETTINGS
@given(overrides=scenarios, seed=st.integers(0, 2**31 - 1), num_envs=st.sampled_from([1, 5]))
def test_speed_position_and_readings_stay_in_bounds(overrides, seed, num_envs):
    cfg = load_scenario("paper", **overrides)
    env = make_vec_env(cfg, num_envs=num_envs, seed=seed)
    obs = env.reset()
    rng = np.random.default_rng(seed)
    n_p = cfg.num_pursuers
    vmax = np.array([cfg.pursuer.max_speed] * n_p + [cfg.evader.max_speed] * cfg.num_evaders)
    n_r = cfg.sensor_rays
    for _ in range(25):
        actions = rng.uniform(-1, 1, (num_envs, cfg.num_agents, 2))
        saturated = rng.random((num_envs, cfg.num_agents, 1)) < 0.3
        actions = np.where(saturated, np.sign(actions), actions)
        out = env.step(actions)
        s = env.state
        speed = np.linalg.norm(s.vel, axis=-1)
        assert (speed <= vmax + 1e-9).all(), speed.max()
        assert (np.abs(s.pos) <= cfg.half).all(), np.abs(s.pos).max()
        for team, sense in (
            ("pursuer", cfg.pursuer.detect_range),
            ("evader", cfg.evader.detect_range),
        ):
            for o in (out.obs[team], out.next_obs[team]):
                reads = o[..., -n_r:]
                assert (reads >= 0).all() and (reads <= np.float32(sense)).all()
                assert np.isfinite(o).all()
                if cfg.obs_noise_std == 0:  # own position and velocity are exact
                    assert (np.abs(o[..., 2:4]) <= np.float32(cfg.half)).all()
                    own_v = np.linalg.norm(o[..., :2].astype(np.float64), axis=-1)
                    team_vmax = vmax[:n_p] if team == "pursuer" else vmax[n_p:]
                    assert (own_v <= team_vmax * (1 + 1e-6)).all()
        assert np.isfinite(out.reward).all()
        assert not (out.terminated & out.truncated).any()
    assert obs["pursuer"].shape == (num_envs, n_p, cfg.pursuer_obs_dim)
