"""The batched env (core.step, VecEnv) against the per-agent oracle in ``reference.py``.

Each step starts from the kernel's own state and is compared with the oracle's step from
that same state, so differences cannot accumulate: any mismatch is one step's bug.
States are random but built to visit the awkward places: agents on and near walls,
inside obstacles, within attack range and too close to teammates; obstacles about to
bounce off a wall.
"""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest

from pursuit.config import ScenarioConfig, load_scenario
from pursuit.env import core, reference
from pursuit.env.params import make_params
from pursuit.env.rng import env_keys
from pursuit.env.state import EnvState, copy_state
from pursuit.env.vector import make_vec_env

SCENARIOS = {
    "paper": {},
    "busy_2v2": dict(
        num_pursuers=2,
        num_evaders=2,
        num_obstacles=4,
        arena_size=10.0,
        obstacle_speed=0.4,
        sensors_see_walls=True,
        sensor_rays=7,
        sensor_fov_deg=120.0,
        dis_safe=1.5,
        pursuer={"attack_range": 2.0, "detect_range": 3.0},
    ),
    "terminate_3v2": dict(
        num_pursuers=3,
        num_evaders=2,
        num_obstacles=3,
        arena_size=8.0,
        max_steps=6,
        terminate_on_capture=True,
        terminate_on_collision=True,
        obstacle_speed=0.2,
    ),
    "collision_only_1v1": dict(
        num_pursuers=1,
        num_evaders=1,
        num_obstacles=3,
        arena_size=6.0,
        dt=0.5,
        sensor_rays=1,
        sensors_see_walls=True,
        terminate_on_collision=True,
        obstacle_radius=(1.0, 1.5),
        max_steps=4,
    ),
    "fixed_obstacles_exp3": dict(obstacle_speed=0.3),  # on top of the exp3 preset
    "open_4v3": dict(
        num_pursuers=4,
        num_evaders=3,
        num_obstacles=0,
        dt=2.0,
        arena_size=12.0,
        reward={"beta1": -0.3, "beta2": 5.0, "beta3": 2.0},
        evader={"detect_range": 2.5},
    ),
}


def scenario(name: str) -> ScenarioConfig:
    base = "exp3" if name.endswith("exp3") else "paper"
    return load_scenario(base, **SCENARIOS[name])


def random_state(cfg: ScenarioConfig, e_n: int, rng: np.random.Generator) -> EnvState:
    """Random but awkward states of ``e_n`` games (not necessarily spawnable ones)."""
    n, k, h, n_p = cfg.num_agents, cfg.n_obstacles, cfg.half, cfg.num_pursuers
    vmax = np.array([cfg.pursuer.max_speed] * n_p + [cfg.evader.max_speed] * cfg.num_evaders)
    if cfg.obstacles is not None:
        obst = np.broadcast_to(np.array(cfg.obstacles), (e_n, k, 3)).copy()
    else:
        obst = np.empty((e_n, k, 3))
        obst[..., :2] = rng.uniform(-h, h, (e_n, k, 2))
        obst[..., 2] = rng.uniform(*cfg.obstacle_radius, (e_n, k))
        near_wall = rng.random((e_n, k, 2)) < 0.2  # about to bounce
        obst[..., :2] = np.where(near_wall, np.sign(obst[..., :2]) * (h - 0.1), obst[..., :2])
    ang = rng.uniform(0, 2 * math.pi, (e_n, k))
    speed = cfg.obstacle_speed if reference.obstacles_move(cfg) else 0.0
    obst_vel = speed * np.stack([np.cos(ang), np.sin(ang)], axis=-1)

    pos = rng.uniform(-h, h, (e_n, n, 2))
    kind = rng.integers(0, 8, (e_n, n))
    on_wall = rng.random((e_n, n, 2)) < 0.5
    wall_pos = np.sign(pos) * np.where(on_wall, h, h - rng.uniform(0, 0.3, pos.shape))
    pos = np.where((kind == 1)[..., None], wall_pos, pos)
    if k > 0:  # kind 2: inside a random obstacle
        which = rng.integers(0, k, (e_n, n))
        centre = np.take_along_axis(obst, which[..., None], axis=1)
        a, rho = rng.uniform(0, 2 * math.pi, (e_n, n)), rng.uniform(0, 0.9, (e_n, n))
        inside = centre[..., :2] + (rho * centre[..., 2])[..., None] * np.stack(
            [np.cos(a), np.sin(a)], axis=-1
        )
        pos = np.where((kind == 2)[..., None], inside, pos)
    # kind 3: close to evader 0 (captures); kind 4: close to agent 0 (unsafe pursuers)
    pos = np.where(
        (kind == 3)[..., None], pos[:, n_p : n_p + 1] + rng.normal(0, 1.0, pos.shape), pos
    )
    pos = np.where((kind == 4)[..., None], pos[:, :1] + rng.normal(0, 0.4, pos.shape), pos)
    pos = np.clip(pos, -h, h)

    v_ang = rng.uniform(0, 2 * math.pi, (e_n, n))
    v_mag = vmax * np.where(rng.random((e_n, n)) < 0.2, 0.0, rng.uniform(0, 1, (e_n, n)))
    v_mag = np.where(kind == 5, vmax, v_mag)  # at the speed limit
    vel = v_mag[..., None] * np.stack([np.cos(v_ang), np.sin(v_ang)], axis=-1)
    return EnvState(
        pos=pos,
        vel=vel,
        heading=rng.uniform(0, 2 * math.pi, (e_n, n)),
        obst=np.ascontiguousarray(obst),
        obst_vel=np.ascontiguousarray(obst_vel),
        t=rng.integers(0, cfg.max_steps, e_n).astype(np.int64),
        rng=env_keys(int(rng.integers(1 << 30)), e_n),
        ep_return=rng.normal(0, 5, (e_n, n)),
        ep_capture_events=rng.integers(0, 20, e_n).astype(np.int64),
        ep_first_capture=np.where(rng.random(e_n) < 0.5, 0, rng.integers(1, 5, e_n)).astype(
            np.int64
        ),
        ep_collision_steps=rng.integers(0, 3, (e_n, n)).astype(np.int64),
    )


def random_actions(e_n: int, n: int, rng: np.random.Generator) -> np.ndarray:
    a = rng.uniform(-1, 1, (e_n, n, 2))
    kind = rng.integers(0, 5, (e_n, n))[..., None]
    a = np.where(kind == 0, 0.0, a)  # still
    return np.where(kind == 1, np.sign(a), a)  # corners of [-1, 1]²: |F| = √2, clipped


def angle_gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.mod(np.asarray(a) - np.asarray(b), 2 * math.pi)
    return np.minimum(d, 2 * math.pi - d)


def team_rows(obs: dict, e: int) -> list[np.ndarray]:
    """Env e's observation rows, one per agent, pursuers then evaders."""
    return list(obs["pursuer"][e]) + list(obs["evader"][e])


def ill_conditioned(r: reference.RefState) -> list[int]:
    """Agents whose new speed is a rounding error (e.g. a force exactly cancelling v).

    Whether such a velocity comes out as exactly 0 (heading kept) or as 1e-17 (heading =
    its atan2) depends on the order of floating-point operations, so either heading is
    right; the comparison then uses the kernel's heading for the oracle's readings.
    """
    return [i for i, v in enumerate(r.vel) if 0.0 < math.hypot(*v) < 1e-9]


def compare(cfg: ScenarioConfig, s: EnvState, actions: np.ndarray, s2: EnvState, out) -> int:
    """Assert every env of one batched step equals the oracle's step; return #done envs."""
    n_p, n_r = cfg.num_pursuers, cfg.sensor_rays
    done = 0
    for e in range(s.num_envs):
        ref = reference.step(cfg, reference.state_from_batch(s, e), actions[e])
        where = f"env {e}"
        is_done = ref.terminated or ref.truncated
        ill = ill_conditioned(ref.state)
        for i in ill:  # adopt the kernel's (equally valid) heading where it is known
            if not is_done:
                ref.state.heading[i] = float(s2.heading[e, i])
        ref.obs = reference.observe(cfg, ref.state)
        for i, row in enumerate(team_rows(out.next_obs, e)):
            want = np.float32(ref.obs[i])
            if is_done and i in ill:  # heading lost in the reset: readings not comparable
                row, want = row[:-n_r], want[:-n_r]
            np.testing.assert_allclose(
                row, want, rtol=1e-5, atol=1e-5, err_msg=f"{where} agent {i} obs"
            )
        np.testing.assert_allclose(
            out.reward[e], np.float32(ref.reward), rtol=1e-5, atol=1e-5, err_msg=where
        )
        ev = ref.events
        np.testing.assert_array_equal(out.in_range[e], ev.in_range, err_msg=where)
        np.testing.assert_array_equal(out.caught_by[e], ev.caught_by, err_msg=where)
        np.testing.assert_array_equal(out.collided[e], ev.collided, err_msg=where)
        np.testing.assert_array_equal(out.unsafe[e], ev.unsafe, err_msg=where)
        assert bool(out.terminated[e]) == ref.terminated, where
        assert bool(out.truncated[e]) == ref.truncated, where
        r = ref.state
        if is_done:
            done += 1
            ep = out.episode
            np.testing.assert_allclose(ep["return"][e], r.ep_return, rtol=1e-12, atol=1e-9)
            assert ep["capture_events"][e] == r.ep_capture_events, where
            assert ep["first_capture_step"][e] == r.ep_first_capture, where
            np.testing.assert_array_equal(ep["collision_steps"][e], r.ep_collision_steps)
            assert ep["length"][e] == r.t, where
            assert s2.t[e] == 0, where  # auto-reset
            continue
        np.testing.assert_allclose(s2.pos[e], r.pos, rtol=1e-12, atol=1e-12, err_msg=where)
        np.testing.assert_allclose(s2.vel[e], r.vel, rtol=1e-12, atol=1e-12, err_msg=where)
        assert angle_gap(s2.heading[e], r.heading).max() < 1e-12, where
        np.testing.assert_allclose(s2.obst[e], np.array(r.obstacles).reshape(-1, 3), atol=1e-12)
        np.testing.assert_allclose(s2.obst_vel[e], np.array(r.obstacle_vel).reshape(-1, 2), atol=0)
        assert s2.t[e] == r.t, where
        np.testing.assert_allclose(s2.ep_return[e], r.ep_return, rtol=1e-12, atol=1e-9)
        assert s2.ep_capture_events[e] == r.ep_capture_events, where
        assert s2.ep_first_capture[e] == r.ep_first_capture, where
        np.testing.assert_array_equal(s2.ep_collision_steps[e], r.ep_collision_steps)
        for team in ("pursuer", "evader"):  # not done: the obs to act on is next_obs
            np.testing.assert_array_equal(out.obs[team][e], out.next_obs[team][e])
    assert out.reward.shape == (s.num_envs, cfg.num_agents)
    assert out.next_obs["pursuer"].shape == (s.num_envs, n_p, cfg.pursuer_obs_dim)
    assert out.next_obs["evader"].shape == (s.num_envs, cfg.num_evaders, cfg.evader_obs_dim)
    return done


@pytest.mark.parametrize("num_envs", [1, 64])
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_core_step_matches_reference_on_random_states(name: str, num_envs: int) -> None:
    cfg = scenario(name)
    p = make_params(cfg)
    rng = np.random.default_rng(zlib.crc32(f"{name}/{num_envs}".encode()))
    rounds, steps = (60, 4) if num_envs == 1 else (5, 4)
    seen = {"done": 0, "collided": 0, "in_range": 0, "unsafe": 0}
    for _ in range(rounds):
        s = random_state(cfg, num_envs, rng)
        for _ in range(steps):
            actions = random_actions(num_envs, cfg.num_agents, rng)
            before = copy_state(s)
            s2, out = core.step(p, s, actions)
            for a, b in zip(before, s, strict=True):  # pure: the input state is untouched
                np.testing.assert_array_equal(a, b)
            seen["done"] += compare(cfg, s, actions, s2, out)
            seen["collided"] += int(out.collided.sum())
            seen["in_range"] += int(out.in_range.sum())
            seen["unsafe"] += int(out.unsafe.sum())
            s = s2
    # The random states really visited the cases the oracle is there to check.
    has_mates = max(cfg.num_pursuers, cfg.num_evaders) > 1
    assert seen["in_range"] > 0, seen
    assert seen["collided"] > 0 or cfg.n_obstacles == 0, seen
    assert seen["unsafe"] > 0 or not has_mates, seen
    if cfg.max_steps < 10 or cfg.terminate_on_capture or cfg.terminate_on_collision:
        assert seen["done"] > 0, seen


def test_vec_env_natural_trajectories_match_reference() -> None:
    cfg = load_scenario("paper", max_steps=15, obstacle_speed=0.1, num_obstacles=4)
    env = make_vec_env(cfg, num_envs=8, seed=11)
    env.reset()
    rng = np.random.default_rng(5)
    for _ in range(40):  # crosses two auto-resets
        actions = random_actions(env.num_envs, env.num_agents, rng)
        s = env.state
        out = env.step(actions)
        compare(cfg, s, actions, env.state, out)


def test_observation_after_reset_matches_reference() -> None:
    cfg = load_scenario("paper", num_obstacles=4, sensors_see_walls=True)
    env = make_vec_env(cfg, num_envs=16, seed=3)
    obs = env.reset()
    for e in range(env.num_envs):
        want = reference.observe(cfg, reference.state_from_batch(env.state, e))
        for i, row in enumerate(team_rows(obs, e)):
            np.testing.assert_allclose(row, np.float32(want[i]), rtol=1e-5, atol=1e-5)
