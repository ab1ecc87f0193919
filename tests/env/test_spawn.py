"""Spawning (docs/spec.md §1): where obstacles and agents start, fixed starts, bad geometry."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from pursuit.config import load_scenario
from pursuit.env.core import SpawnError
from pursuit.env.vector import make_vec_env


def check_spawn_rules(cfg, s, envs) -> None:
    """Assert docs/spec.md §1's spawn rules on the given envs of state ``s``."""
    n_p, h = cfg.num_pursuers, cfg.half
    lo, hi = cfg.obstacle_radius
    for e in envs:
        pos, obst = s.pos[e], s.obst[e]
        assert (np.abs(pos) <= h).all() and (np.abs(obst[:, :2]) <= h).all()
        np.testing.assert_array_equal(s.vel[e], 0.0)
        assert ((s.heading[e] >= 0) & (s.heading[e] < 2 * math.pi)).all()
        assert ((obst[:, 2] >= lo) & (obst[:, 2] <= hi)).all(), obst
        gap = np.linalg.norm(obst[:, None, :2] - obst[None, :, :2], axis=-1)
        r_sum = obst[:, None, 2] + obst[None, :, 2]
        off_diag = ~np.eye(len(obst), dtype=bool)
        assert (gap[off_diag] >= r_sum[off_diag]).all(), "obstacles overlap"
        to_centre = np.linalg.norm(pos[:, None] - obst[None, :, :2], axis=-1)
        assert (to_centre >= obst[None, :, 2] + cfg.spawn_margin).all(), (
            "agent too near an obstacle"
        )
        p_to_e = np.linalg.norm(pos[:n_p, None] - pos[None, n_p:], axis=-1)
        assert (p_to_e > cfg.pursuer.attack_range).all(), "pursuer starts within attack range"
        speed = np.linalg.norm(s.obst_vel[e], axis=-1)
        np.testing.assert_allclose(speed, cfg.obstacle_speed, atol=1e-12)


@pytest.mark.parametrize(
    "overrides",
    [
        {},
        dict(num_obstacles=4, num_pursuers=4, num_evaders=3, obstacle_speed=0.2),
        dict(arena_size=8.0, num_obstacles=3, obstacle_radius=(0.5, 1.5), spawn_margin=1.0),
    ],
)
def test_reset_follows_the_spawn_rules(overrides):
    cfg = load_scenario("paper", **overrides)
    env = make_vec_env(cfg, num_envs=300, seed=4)
    env.reset()
    check_spawn_rules(cfg, env.state, range(env.num_envs))


def test_auto_reset_inside_step_follows_the_spawn_rules():
    cfg = load_scenario("paper", max_steps=3, num_obstacles=4, obstacle_speed=0.3)
    env = make_vec_env(cfg, num_envs=64, seed=2)
    env.reset()
    rng = np.random.default_rng(0)
    for k in range(1, 10):
        out = env.step(rng.uniform(-1, 1, (64, cfg.num_agents, 2)))
        assert out.truncated.all() == (k % 3 == 0)
        if k % 3 == 0:  # every env was just respawned inside step()
            assert (env.state.t == 0).all()
            check_spawn_rules(cfg, env.state, range(64))


def test_spawn_is_spread_over_the_arena():
    cfg = load_scenario("paper")
    env = make_vec_env(cfg, num_envs=500, seed=8)
    env.reset()
    pos = env.state.pos.reshape(-1, 2) / cfg.half
    quadrant = (pos[:, 0] > 0).astype(int) * 2 + (pos[:, 1] > 0)
    share = np.bincount(quadrant, minlength=4) / len(quadrant)
    np.testing.assert_allclose(share, 0.25, atol=0.04)
    assert np.abs(pos).max() > 0.97  # reaches near the walls
    head = env.state.heading.ravel()
    assert abs(np.cos(head).mean()) < 0.1 and abs(np.sin(head).mean()) < 0.1
    obst = env.state.obst.reshape(-1, 3)
    assert obst[:, 2].min() < 0.7 and obst[:, 2].max() > 1.2  # radius spans [0.6, 1.3]


def test_exp3_fixed_start_is_table_5():
    cfg = load_scenario("exp3")
    env = make_vec_env(cfg, num_envs=3, seed=5)
    obs = env.reset()
    want_pos = [(-7.3, 7.7), (4.2, 4.0), (-8.0, -2.9), (2.0, 8.0)]
    want_obst = [(6.0, 7.0, 1.0), (3.0, 4.0, 1.0)]
    s = env.state
    np.testing.assert_array_equal(s.pos, np.broadcast_to(want_pos, (3, 4, 2)))
    np.testing.assert_array_equal(s.obst, np.broadcast_to(want_obst, (3, 2, 3)))
    np.testing.assert_array_equal(s.heading, 0.0)
    np.testing.assert_array_equal(s.vel, 0.0)
    np.testing.assert_array_equal(s.obst_vel, 0.0)
    # The first observation is the same in every env (nothing random left).
    np.testing.assert_array_equal(obs["pursuer"][0], obs["pursuer"][2])
    np.testing.assert_allclose(obs["evader"][0, 0, :4], [0, 0, 2.0, 8.0])
    # ... and an auto-reset starts from Table 5 again.
    for _ in range(cfg.max_steps):
        out = env.step(np.ones((3, 4, 2)))
    assert out.truncated.all()
    np.testing.assert_array_equal(env.state.pos, np.broadcast_to(want_pos, (3, 4, 2)))
    np.testing.assert_array_equal(env.state.heading, 0.0)


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    ("overrides", "why"),
    [
        (dict(pursuer={"attack_range": 30.0}), "attack range wider than the arena's diagonal"),
        (dict(obstacles=[[0.0, 0.0, 15.0]]), "one obstacle covers the arena"),
        (dict(spawn_margin=9.0, obstacles=[[0.0, 0.0, 6.0]]), "margin leaves no free corner"),
        (
            dict(num_obstacles=60, obstacle_radius=(1.3, 1.3)),
            "60 discs: beyond random packing's jamming limit (~53)",
        ),
    ],
)
def test_impossible_geometry_raises_spawn_error_promptly(overrides, why):
    cfg = load_scenario("paper", spawn_tries=20_000, **overrides)
    env = make_vec_env(cfg, num_envs=2, seed=0)
    start = time.perf_counter()
    with pytest.raises(SpawnError) as info:
        env.reset()
    assert time.perf_counter() - start < 10.0, why
    msg = str(info.value)
    for field in ("spawn_tries", "arena_size", "num_obstacles", "obstacle_radius", "spawn_margin"):
        assert field in msg, (field, msg)
    assert "attack_range" in msg and "20000" in msg
