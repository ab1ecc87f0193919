"""Kernel units against closed forms and hand-computed values (docs/spec.md §1–§3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pursuit.config import load_scenario
from pursuit.env import reference
from pursuit.env.dynamics import integrate_agent, move_obstacles_env
from pursuit.env.observe import observe_env
from pursuit.env.params import make_params, ray_angles
from pursuit.env.rewards import events_env, rewards_env
from pursuit.env.sensors import ray_circle, readings_agent

HALF = 10.0
FIVE_RAYS = np.radians([-45.0, -22.5, 0.0, 22.5, 45.0])


def step_agent(p, v, heading, force, amax=0.3, vmax=1.0, dt=1.0, half=HALF):
    """integrate_agent with tuples in and out: (p, v, heading)."""
    px, py, vx, vy, h = integrate_agent(
        p[0], p[1], v[0], v[1], heading, force[0], force[1], amax, vmax, dt, half
    )
    return np.array([px, py]), np.array([vx, vy]), h


def angle_gap(a: float, b: float) -> float:
    """|a - b| modulo 2π, in [0, π]."""
    d = (a - b) % (2 * math.pi)
    return min(d, 2 * math.pi - d)


# --------------------------------------------------------------------------- dynamics
@pytest.mark.parametrize(
    ("force", "amax", "vmax", "dt"),
    [((1.0, 0.0), 0.3, 1.0, 1.0), ((0.6, -0.8), 0.4, 1.3, 1.0), ((-1.0, 0.0), 0.3, 1.0, 0.5)],
)
def test_constant_force_from_rest_matches_semi_implicit_euler_closed_form(force, amax, vmax, dt):
    # a = F a_max (|F| <= 1 here, so no accel clipping): v_t = a dt t and
    # p_t = p_0 + a dt² t(t+1)/2 while a dt t <= v_max; from the step where a dt t
    # first exceeds v_max on, |v| = v_max and p advances v_max dt per step.
    a = np.array(force) * amax
    a_hat = a / np.linalg.norm(a)
    t_clip = math.floor(vmax / (np.linalg.norm(a) * dt)) + 1  # first clipped step
    p0 = np.array([-50.0, 20.0])
    p, v, h = p0.copy(), np.zeros(2), 0.0
    for t in range(1, t_clip + 4):
        p, v, h = step_agent(p, v, h, force, amax, vmax, dt, half=1000.0)
        if t < t_clip:
            np.testing.assert_allclose(v, a * dt * t, rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(p, p0 + a * dt**2 * t * (t + 1) / 2, rtol=1e-12)
        else:
            p_before = p0 + a * dt**2 * (t_clip - 1) * t_clip / 2
            np.testing.assert_allclose(v, vmax * a_hat, rtol=1e-12)
            np.testing.assert_allclose(
                p, p_before + vmax * a_hat * dt * (t - t_clip + 1), rtol=1e-12
            )
    # The clip really binds at t_clip: the unclipped speed would be a dt t_clip > v_max.
    assert np.linalg.norm(a) * dt * t_clip > vmax


def test_diagonal_command_has_acceleration_norm_amax():
    p, v, _ = step_agent((0.0, 0.0), (0.0, 0.0), 0.0, (1.0, 1.0), amax=0.3, vmax=5.0)
    np.testing.assert_allclose(np.linalg.norm(v), 0.3, rtol=1e-12)
    np.testing.assert_allclose(v, [0.3 / math.sqrt(2)] * 2, rtol=1e-12)
    np.testing.assert_allclose(p, v)  # p = v dt with the new v


def test_force_below_limit_is_not_clipped():
    _, v, _ = step_agent((0.0, 0.0), (0.0, 0.0), 0.0, (0.5, -0.5), amax=0.3, vmax=5.0)
    np.testing.assert_allclose(v, [0.15, -0.15], rtol=1e-12)


@pytest.mark.parametrize(
    ("v0", "force"),
    [((0.9, 0.0), (1.0, 0.0)), ((0.8, 0.8), (0.0, 0.0)), ((0.0, -1.0), (0.0, -1.0))],
)
def test_speed_is_clipped_to_vmax_keeping_direction(v0, force):
    unclipped = np.array(v0) + np.array(force) * 0.3
    p, v, _ = step_agent((0.0, 0.0), v0, 0.0, force, amax=0.3, vmax=1.0)
    np.testing.assert_allclose(np.linalg.norm(v), 1.0, rtol=1e-12)
    np.testing.assert_allclose(v, unclipped / np.linalg.norm(unclipped), rtol=1e-12)
    np.testing.assert_allclose(p, v)


@pytest.mark.parametrize(
    ("p0", "v0", "p_want", "v_want"),
    [
        ((9.5, 0.0), (1.0, 0.5), (10.0, 0.5), (0.0, 0.5)),  # east wall: tangential vy kept
        ((-9.8, 3.0), (-0.6, -0.4), (-10.0, 2.6), (0.0, -0.4)),  # west wall
        ((2.0, 9.9), (0.3, 0.9), (2.3, 10.0), (0.3, 0.0)),  # north wall: vx kept
        ((-1.0, -9.7), (-0.2, -0.5), (-1.2, -10.0), (-0.2, 0.0)),  # south wall
        ((9.6, -9.6), (0.6, -0.6), (10.0, -10.0), (0.0, 0.0)),  # corner: both zeroed
        ((9.0, 9.0), (0.6, -0.6), (9.6, 8.4), (0.6, -0.6)),  # inside: untouched
    ],
)
def test_walls_clamp_position_and_zero_only_the_component_into_the_wall(p0, v0, p_want, v_want):
    p, v, _ = step_agent(p0, v0, 1.0, (0.0, 0.0), vmax=2.0)
    np.testing.assert_allclose(p, p_want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v, v_want, rtol=1e-12, atol=1e-12)


def test_agent_at_a_wall_pushing_into_it_stays_and_keeps_heading():
    p, v, h = step_agent((10.0, 0.0), (0.0, 0.0), 2.5, (1.0, 0.0))
    np.testing.assert_array_equal(p, [10.0, 0.0])
    np.testing.assert_array_equal(v, [0.0, 0.0])
    assert h == 2.5


def test_heading_is_kept_while_still_and_atan2_otherwise():
    _, v, h = step_agent((0.0, 0.0), (0.0, 0.0), 1.234, (0.0, 0.0))
    np.testing.assert_array_equal(v, [0.0, 0.0])
    assert h == 1.234
    for force, want in [
        ((0.0, -1.0), -math.pi / 2),
        ((-1.0, 0.0), math.pi),
        ((1.0, 1.0), math.pi / 4),
    ]:
        _, v, h = step_agent((0.0, 0.0), (0.0, 0.0), 1.234, force)
        assert angle_gap(h, want) < 1e-12
        assert angle_gap(h, math.atan2(v[1], v[0])) < 1e-12
    _, _, h = step_agent((0.0, 0.0), (0.3, 0.4), 0.0, (0.0, 0.0))  # coasting
    assert angle_gap(h, math.atan2(0.4, 0.3)) < 1e-12


@pytest.mark.parametrize(
    ("c0", "v0", "c_want", "v_want"),
    [
        ((9.8, 0.0), (0.5, 0.0), (9.7, 0.0), (-0.5, 0.0)),
        ((0.0, -9.9), (0.2, -0.3), (0.2, -9.8), (0.2, 0.3)),
        ((9.9, 9.9), (0.3, 0.3), (9.8, 9.8), (-0.3, -0.3)),
        ((1.0, 2.0), (0.3, -0.4), (1.3, 1.6), (0.3, -0.4)),
    ],
)
def test_moving_obstacles_reflect_at_walls(c0, v0, c_want, v_want):
    obst = np.array([[c0[0], c0[1], 1.0]])
    vel = np.array([v0])
    move_obstacles_env(obst, vel, 1.0, HALF)
    np.testing.assert_allclose(obst[0, :2], c_want, rtol=1e-12, atol=1e-12)
    assert obst[0, 2] == 1.0
    np.testing.assert_allclose(vel[0], v_want)
    c_ref, v_ref = reference.move_obstacle(c0, v0, 1.0, HALF)
    np.testing.assert_allclose(c_ref, c_want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v_ref, v_want)


# --------------------------------------------------------------------------- sensors
def read(p, heading, obstacles, sense=10.0, see_walls=False, rays=FIVE_RAYS, half=HALF):
    out = np.empty(len(rays))
    obst = np.array(obstacles, dtype=np.float64).reshape(-1, 3)
    readings_agent(p[0], p[1], heading, obst, rays, sense, see_walls, half, out)
    return out


def test_default_rays_are_the_spec_angles():
    np.testing.assert_allclose(ray_angles(5, 90.0), FIVE_RAYS)
    np.testing.assert_allclose(make_params(load_scenario("paper")).ray_angles, FIVE_RAYS)


def test_head_on_hit_reads_distance_to_the_boundary():
    # Off-centre rays pass the centre at 5 sin(22.5°) = 1.91 km > r: they miss.
    np.testing.assert_allclose(read((0.0, 0.0), 0.0, [(5.0, 0.0, 1.0)]), [10, 10, 4, 10, 10])


def test_heading_rotates_the_rays_and_positive_angles_turn_left():
    np.testing.assert_allclose(
        read((1.0, 1.0), math.pi / 2, [(1.0, 6.0, 1.0)]), [10, 10, 4, 10, 10]
    )
    a = math.radians(22.5)
    got = read((0.0, 0.0), 0.0, [(5 * math.cos(a), 5 * math.sin(a), 1.0)])
    np.testing.assert_allclose(got, [10, 10, 10, 4, 10], rtol=1e-12)


def test_tangent_ray_hits_at_the_tangent_point():
    # Ray along +x touches the circle centred (3, 1), r = 1, at (3, 0).
    assert ray_circle(0.0, 0.0, 1.0, 0.0, 3.0, 1.0, 1.0) == pytest.approx(3.0, abs=1e-12)
    assert read((0.0, 0.0), 0.0, [(3.0, 1.0, 1.0)])[2] == pytest.approx(3.0, abs=1e-12)
    assert ray_circle(0.0, 0.0, 1.0, 0.0, 3.0, 1.001, 1.0) == math.inf  # just missed


def test_ray_pointing_away_reads_L():
    np.testing.assert_array_equal(read((0.0, 0.0), 0.0, [(-3.0, 0.0, 1.0)]), [10.0] * 5)
    assert ray_circle(0.0, 0.0, 1.0, 0.0, -3.0, 0.0, 1.0) == math.inf


def test_out_of_range_obstacle_reads_L():
    np.testing.assert_array_equal(read((0.0, 0.0), 0.0, [(3.0, 0.0, 1.0)], sense=1.5), [1.5] * 5)
    # Exactly at L still reads L; just inside reads the distance.
    assert read((0.0, 0.0), 0.0, [(2.5, 0.0, 1.0)], sense=1.5)[2] == 1.5
    assert read((0.0, 0.0), 0.0, [(2.4, 0.0, 1.0)], sense=1.5)[2] == pytest.approx(1.4)


def test_inside_an_obstacle_every_ray_reads_zero():
    obst = [(9.0, 9.0, 0.5), (0.2, 0.0, 1.0)]
    np.testing.assert_array_equal(read((0.0, 0.0), 0.0, obst, see_walls=True), [0.0] * 5)


def test_nearest_of_two_obstacles_wins_in_either_order():
    for obst in ([(5.0, 0.0, 1.0), (3.0, 0.0, 0.5)], [(3.0, 0.0, 0.5), (5.0, 0.0, 1.0)]):
        assert read((0.0, 0.0), 0.0, obst)[2] == pytest.approx(2.5)


def test_walls_are_seen_only_with_the_option():
    s45, s22 = 2 / math.cos(math.radians(45)), 2 / math.cos(math.radians(22.5))
    got = read((8.0, 0.0), 0.0, [], sense=5.0, see_walls=True)
    np.testing.assert_allclose(got, [s45, s22, 2.0, s22, s45], rtol=1e-12)
    np.testing.assert_array_equal(read((8.0, 0.0), 0.0, [], sense=5.0), [5.0] * 5)
    # An obstacle before the wall wins; a wall before the obstacle wins.
    assert read((8.0, 0.0), 0.0, [(9.0, 0.0, 0.5)], sense=5, see_walls=True)[2] == pytest.approx(
        0.5
    )
    assert read((5.0, 0.0), 0.0, [(13.0, 0.0, 2.0)], sense=9, see_walls=True)[2] == pytest.approx(5)
    # Standing on the east wall, looking out: 0; looking in: the far wall.
    on_wall = read((10.0, 0.0), math.pi, [], sense=30.0, see_walls=True)
    np.testing.assert_allclose(on_wall[2], 20.0)
    assert read((10.0, 0.0), 0.0, [], sense=30.0, see_walls=True)[2] == 0.0


def test_reference_readings_agree_on_the_hand_cases():
    cfg = load_scenario("paper", pursuer={"detect_range": 10.0})
    assert reference.readings(cfg, 0, (0.0, 0.0), 0.0, [(5.0, 0.0, 1.0)]) == pytest.approx(
        [10, 10, 4, 10, 10]
    )
    assert reference.readings(cfg, 0, (0.0, 0.0), 0.0, [(3.0, 1.0, 1.0)])[2] == pytest.approx(3)
    assert reference.readings(cfg, 0, (0.0, 0.0), 0.0, [(0.2, 0.0, 1.0)]) == [0.0] * 5


# --------------------------------------------------------------------------- events, rewards
def run_events(pos, obst, n_p, attack=1.2, dis_safe=0.5, betas=(-0.1, 10.0, 1.0)):
    pos = np.array(pos, dtype=np.float64)
    obst = np.array(obst, dtype=np.float64).reshape(-1, 3)
    n = pos.shape[0]
    nearest, in_range = np.empty(n), np.zeros(n_p, np.bool_)
    caught_by = np.zeros(n - n_p, np.int64)
    collided, unsafe = np.zeros(n, np.bool_), np.zeros(n, np.bool_)
    events_env(pos, obst, n_p, attack, dis_safe, nearest, in_range, caught_by, collided, unsafe)
    r = np.empty(n)
    rewards_env(nearest, in_range, caught_by, collided, unsafe, *betas, r)
    return nearest, in_range, caught_by, collided, unsafe, r


def test_events_and_rewards_3v1_by_hand():
    pos = [
        (-1.0, 0.0),  # p0: 1.0 km from the evader, in range
        (-1.0, 0.4),  # p1: in range, 0.4 km from p0 -> both unsafe
        (0.0, 3.0),  # p2: 3 km away, inside the obstacle at (0, 3)
        (0.0, 0.0),  # evader
    ]
    nearest, in_range, caught_by, collided, unsafe, r = run_events(pos, [(0.0, 3.0, 0.5)], 3)
    d1 = math.hypot(1.0, 0.4)
    np.testing.assert_allclose(nearest, [1.0, d1, 3.0, 1.0])
    np.testing.assert_array_equal(in_range, [True, True, False])
    np.testing.assert_array_equal(caught_by, [2])
    np.testing.assert_array_equal(collided, [False, False, True, False])
    np.testing.assert_array_equal(unsafe, [True, True, False, False])
    want = [-0.1 * 1.0 + 10.0, -0.1 * d1 + 10.0, -0.1 * 3.0, 0.1 * 1.0 - 2 * 10.0 + 1.0]
    np.testing.assert_allclose(r, want, rtol=1e-12)


def test_attack_range_is_inclusive_and_credit_goes_only_to_pursuers_in_range():
    # p0 exactly at 1.2 km (<= captures), p1 just outside, p2 far; all safe.
    pos = [(1.2, 0.0), (0.0, -1.2000001), (5.0, 5.0), (0.0, 0.0)]
    _, in_range, caught_by, collided, unsafe, r = run_events(pos, [], 3)
    np.testing.assert_array_equal(in_range, [True, False, False])
    np.testing.assert_array_equal(caught_by, [1])
    assert not collided.any() and not unsafe.any()
    np.testing.assert_allclose(
        r, [-0.12 + 10 + 1, -0.12000001 + 1, -0.1 * math.hypot(5, 5) + 1, 0.12 - 10 + 1], rtol=1e-9
    )


def test_evader_signs_and_its_safety_keep_their_sign_2v2():
    # Evaders 0.3 km apart (unsafe), e1 inside an obstacle; no pursuer in range.
    pos = [(-5.0, 0.0), (5.0, 0.0), (0.0, 0.0), (0.3, 0.0)]
    nearest, in_range, caught_by, collided, unsafe, r = run_events(pos, [(0.3, 0.0, 0.1)], 2)
    assert not in_range.any()
    np.testing.assert_allclose(nearest, [5.0, 4.7, 5.0, 4.7])
    np.testing.assert_array_equal(caught_by, [0, 0])
    np.testing.assert_array_equal(unsafe, [False, False, True, True])
    np.testing.assert_array_equal(collided, [False, False, False, True])
    np.testing.assert_allclose(r, [-0.5 + 1, -0.47 + 1, 0.5, 0.47], rtol=1e-12)
    # With everybody safe the evader earns -β1 d + β3: positive distance term.
    pos = [(-5.0, 0.0), (5.0, 0.0), (0.0, 0.0), (0.0, 3.0)]
    *_, r = run_events(pos, [], 2)
    np.testing.assert_allclose(r[2:], [0.1 * 5.0 + 1.0, 0.1 * math.hypot(5, 3) + 1.0])


def test_two_evaders_in_range_of_one_pursuer_count_once_for_it_and_once_each():
    pos = [(0.0, 0.0), (9.0, 9.0), (1.0, 0.0), (-1.0, 0.0)]
    _, in_range, caught_by, *_, r = run_events(pos, [], 2)
    np.testing.assert_array_equal(in_range, [True, False])
    np.testing.assert_array_equal(caught_by, [1, 1])
    assert r[0] == pytest.approx(-0.1 + 10 + 1)  # r_final is 1, not 2


def test_reference_events_agree_on_the_hand_case():
    cfg = load_scenario("paper")
    pos = [(-1.0, 0.0), (-1.0, 0.4), (0.0, 3.0), (0.0, 0.0)]
    ev = reference.events(cfg, pos, [(0.0, 3.0, 0.5)])
    assert ev.in_range == [True, True, False] and ev.caught_by == [2]
    assert ev.unsafe == [True, True, False, False] and ev.collided == [False, False, True, False]


# --------------------------------------------------------------------------- observations
def run_observe(pos, vel, reads, n_p):
    pos, vel, reads = (np.array(a, dtype=np.float64) for a in (pos, vel, reads))
    n, n_r = reads.shape
    n_e = n - n_p
    out_p = np.full((n_p, 4 + 2 * (n_p - 1) + 2 * n_e + n_r), np.nan)
    out_e = np.full((n_e, 4 + 2 * (n_e - 1) + 2 * n_p + n_r), np.nan)
    observe_env(pos, vel, reads, n_p, out_p, out_e)
    return out_p, out_e


def test_observation_layout_3v1():
    pos = [(1.0, 2.0), (3.0, 5.0), (-4.0, 0.5), (7.0, -1.0)]
    vel = [(0.1, 0.2), (0.3, 0.4), (0.5, 0.6), (0.7, 0.8)]
    reads = np.arange(20, dtype=float).reshape(4, 5)
    out_p, out_e = run_observe(pos, vel, reads, 3)
    assert out_p.shape == (3, 15) and out_e.shape == (1, 15)
    # pursuer 1: own v, own p, pursuers 0 and 2 relative, the evader relative, its reads
    want_p1 = [0.3, 0.4, 3.0, 5.0, -2.0, -3.0, -7.0, -4.5, 4.0, -6.0, 5, 6, 7, 8, 9]
    np.testing.assert_allclose(out_p[1], want_p1)
    want_p0 = [0.1, 0.2, 1.0, 2.0, 2.0, 3.0, -5.0, -1.5, 6.0, -3.0, 0, 1, 2, 3, 4]
    np.testing.assert_allclose(out_p[0], want_p0)
    want_e = [0.7, 0.8, 7.0, -1.0, -6.0, 3.0, -4.0, 6.0, -11.0, 1.5, 15, 16, 17, 18, 19]
    np.testing.assert_allclose(out_e[0], want_e)


def test_observation_layout_2v2():
    pos = [(0.0, 0.0), (1.0, 1.0), (2.0, 0.0), (0.0, -3.0)]
    vel = [(0.0, 1.0), (1.0, 0.0), (-1.0, 0.0), (0.0, -1.0)]
    reads = np.arange(8, dtype=float).reshape(4, 2) + 0.5
    out_p, out_e = run_observe(pos, vel, reads, 2)
    assert out_p.shape == (2, 4 + 2 + 4 + 2) and out_e.shape == (2, 4 + 2 + 4 + 2)
    np.testing.assert_allclose(out_p[0], [0, 1, 0, 0, 1, 1, 2, 0, 0, -3, 0.5, 1.5])
    np.testing.assert_allclose(out_p[1], [1, 0, 1, 1, -1, -1, 1, -1, -1, -4, 2.5, 3.5])
    np.testing.assert_allclose(out_e[0], [-1, 0, 2, 0, -2, -3, -2, 0, -1, 1, 4.5, 5.5])
    np.testing.assert_allclose(out_e[1], [0, -1, 0, -3, 2, 3, 0, 3, 1, 4, 6.5, 7.5])
    # The reference builds the same layout from the spec's wording.
    cfg = load_scenario("paper", num_pursuers=2, num_evaders=2, sensor_rays=2)
    for i in range(4):
        want = out_p[i] if i < 2 else out_e[i - 2]
        np.testing.assert_allclose(reference.observation(cfg, i, pos, vel, list(reads[i])), want)
