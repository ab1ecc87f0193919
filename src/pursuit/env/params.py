"""Numeric parameters of a scenario as a flat, numba-friendly named tuple."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from pursuit.config import ScenarioConfig


class EnvParams(NamedTuple):
    """Everything a kernel needs, as scalars and small arrays. Agents: pursuers, then evaders."""

    n_p: int  # pursuers
    n_e: int  # evaders
    n_o: int  # obstacles
    half: float  # km, arena is [-half, half]²
    dt: float  # s
    max_steps: int
    vmax: np.ndarray  # (N,) km/s
    amax: np.ndarray  # (N,) km/s²
    sense: np.ndarray  # (N,) km, sensor range L
    attack: float  # km, pursuers' capture radius
    r_min: float  # km
    r_max: float  # km
    obst_speed: float  # km/s
    fixed_obst: np.ndarray  # (K, 3) x, y, r — used when has_fixed_obst
    has_fixed_obst: bool
    fixed_pos: np.ndarray  # (N, 2)
    fixed_pos_mask: np.ndarray  # (N,) bool
    fixed_head: np.ndarray  # (N,) rad
    fixed_head_mask: np.ndarray  # (N,) bool
    ray_angles: np.ndarray  # (R,) rad, relative to the heading
    ray_cos: np.ndarray  # (R,) cos of ray_angles
    ray_sin: np.ndarray  # (R,) sin of ray_angles
    see_walls: bool
    dis_safe: float  # km
    spawn_margin: float  # km
    spawn_tries: int
    term_capture: bool
    term_collision: bool
    beta1: float
    beta2: float
    beta3: float
    obs_noise: float
    act_noise: float
    obs_dim_p: int  # a pursuer's observation size (ScenarioConfig.obs_dim)
    obs_dim_e: int  # an evader's


def ray_angles(num_rays: int, fov_deg: float) -> np.ndarray:
    """(R,) rad: rays evenly spread over the sector, centred on the heading."""
    if num_rays == 1:
        return np.zeros(1)
    half = math.radians(fov_deg) / 2.0
    return np.linspace(-half, half, num_rays)


def make_params(cfg: ScenarioConfig) -> EnvParams:
    """Flatten a validated scenario into kernel parameters."""
    n_p, n_e = cfg.num_pursuers, cfg.num_evaders
    team = np.array([0] * n_p + [1] * n_e)

    def per_team(a: float, b: float) -> np.ndarray:
        return np.where(team == 0, a, b).astype(np.float64)

    n = n_p + n_e
    fixed_pos = np.zeros((n, 2))
    pos_mask = np.zeros(n, dtype=np.bool_)
    fixed_head = np.zeros(n)
    head_mask = np.zeros(n, dtype=np.bool_)
    names = cfg.agent_names
    for name, xy in (cfg.initial_positions or {}).items():
        i = names.index(name)
        fixed_pos[i], pos_mask[i] = xy, True
    for name, deg in (cfg.initial_headings or {}).items():
        i = names.index(name)
        fixed_head[i], head_mask[i] = math.radians(deg) % (2 * math.pi), True
    rays = ray_angles(cfg.sensor_rays, cfg.sensor_fov_deg)
    obst = np.asarray(cfg.obstacles if cfg.obstacles is not None else [], dtype=np.float64)
    return EnvParams(
        n_p=n_p,
        n_e=n_e,
        n_o=cfg.n_obstacles,
        half=cfg.half,
        dt=cfg.dt,
        max_steps=cfg.max_steps,
        vmax=per_team(cfg.pursuer.max_speed, cfg.evader.max_speed),
        amax=per_team(cfg.pursuer.max_accel, cfg.evader.max_accel),
        sense=per_team(cfg.pursuer.detect_range, cfg.evader.detect_range),
        attack=cfg.pursuer.attack_range,
        r_min=cfg.obstacle_radius[0],
        r_max=cfg.obstacle_radius[1],
        obst_speed=cfg.obstacle_speed,
        fixed_obst=obst.reshape(-1, 3),
        has_fixed_obst=cfg.obstacles is not None,
        fixed_pos=fixed_pos,
        fixed_pos_mask=pos_mask,
        fixed_head=fixed_head,
        fixed_head_mask=head_mask,
        ray_angles=rays,
        ray_cos=np.cos(rays),
        ray_sin=np.sin(rays),
        see_walls=cfg.sensors_see_walls,
        dis_safe=cfg.dis_safe,
        spawn_margin=cfg.spawn_margin,
        spawn_tries=cfg.spawn_tries,
        term_capture=cfg.terminate_on_capture,
        term_collision=cfg.terminate_on_collision,
        beta1=cfg.reward.beta1,
        beta2=cfg.reward.beta2,
        beta3=cfg.reward.beta3,
        obs_noise=cfg.obs_noise_std,
        act_noise=cfg.action_noise_std,
        obs_dim_p=cfg.obs_dim("pursuer"),
        obs_dim_e=cfg.obs_dim("evader"),
    )
