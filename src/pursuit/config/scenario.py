"""The world's schema (docs/spec.md §1–§3): scenario, teams, rewards; TOML presets.

Defaults are docs/spec.md's (which settles what the paper leaves open). Derived values are
properties, never stored twice.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

from pursuit.config.schema import (
    NONNEG,
    POSITIVE,
    Bound,
    _deep_merge,
    build,
    check_bound,
    names_a_file,
    read_preset,
    read_toml,
    replace,
    spec,
)
from pursuit.errors import ConfigError

Team = Literal["pursuer", "evader"]
#: The two teams, in agent order (pursuers first): the one source of the team names.
TEAMS: tuple[str, ...] = get_args(Team)


# --------------------------------------------------------------------------- scenario
@dataclass(frozen=True)
class TeamConfig:
    """Table 1: one team's platform. Units km, km/s, km/s²."""

    max_speed: float = spec(1.0, POSITIVE, "v_max, km/s")
    max_accel: float = spec(0.3, POSITIVE, "a_max, km/s² (force limit F_max = m_u a_max)")
    detect_range: float = spec(1.5, POSITIVE, "sensor range L, km")
    attack_range: float = spec(1.2, NONNEG, "capture radius, km (unused for evaders)")


def _evader_default() -> TeamConfig:
    return TeamConfig(max_speed=1.3, max_accel=0.4, detect_range=1.5, attack_range=0.0)


@dataclass(frozen=True)
class RewardConfig:
    """Eq 24 weights (docs/spec.md §3): β1 per km of distance, β2 capture, β3 safety."""

    beta1: float = spec(-0.1, None, "distance weight, per km (negative for pursuers)")
    beta2: float = spec(10.0, None, "capture weight")
    beta3: float = spec(1.0, None, "safety weight")


Vec2 = tuple[float, float]


@dataclass(frozen=True)
class ScenarioConfig:
    """The world of docs/spec.md §1–§3. Coordinates in km, centred on the origin."""

    num_pursuers: int = spec(3, Bound(1, 64), "pursuers")
    num_evaders: int = spec(1, Bound(1, 64), "evaders")
    num_obstacles: int = spec(2, Bound(0, 64), "random obstacles (ignored if `obstacles` given)")
    arena_size: float = spec(20.0, Bound(0.0, 1e4, lo_open=True), "side of the square arena, km")
    dt: float = spec(1.0, Bound(0.0, 60.0, lo_open=True), "time step, s")
    max_steps: int = spec(50, Bound(1, 100_000), "episode length T (truncation)")
    obstacle_radius: tuple[float, float] = spec((0.6, 1.3), POSITIVE, "(min, max) radius, km")
    obstacles: tuple[tuple[float, float, float], ...] | None = spec(
        None, None, "fixed obstacles as [x, y, r] km; replaces random ones"
    )
    obstacle_speed: float = spec(0.0, NONNEG, "speed of moving obstacles, km/s (0 = static)")
    initial_positions: Mapping[str, Vec2] | None = spec(None, None, "fixed starts by agent name")
    initial_headings: Mapping[str, float] | None = spec(None, None, "fixed headings, degrees")
    terminate_on_capture: bool = spec(False, None, "end the episode at the first capture")
    terminate_on_collision: bool = spec(False, None, "end the episode when any agent collides")
    sensor_rays: int = spec(5, Bound(1, 64), "range rays per agent")
    sensor_fov_deg: float = spec(90.0, Bound(0.0, 360.0), "sector the rays span, degrees")
    sensors_see_walls: bool = spec(False, None, "rays also stop at the arena walls")
    dis_safe: float = spec(0.5, NONNEG, "teammates closer than this are unsafe, km")
    spawn_margin: float = spec(0.5, NONNEG, "spawn this far outside obstacles, km")
    spawn_tries: int = spec(1000, Bound(1, 1_000_000), "rejection-sampling tries per object")
    obs_noise_std: float = spec(0.0, NONNEG, "Gaussian observation noise σ (observation units)")
    action_noise_std: float = spec(0.0, NONNEG, "Gaussian actuator noise σ (action units)")
    pursuer: TeamConfig = field(default_factory=TeamConfig)
    evader: TeamConfig = field(default_factory=_evader_default)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        lo, hi = self.obstacle_radius
        if lo > hi:
            raise ConfigError("obstacle_radius", f"min {lo} > max {hi}; give (min, max)")
        if self.obstacles is not None:
            for k, (x, y, r) in enumerate(self.obstacles):
                p = f"obstacles[{k}]"
                for name, v in (("x", x), ("y", y), ("r", r)):
                    check_bound(f"{p}.{name}", v, None)
                if r <= 0:
                    raise ConfigError(f"{p}.r", f"radius {r} out of range; allowed (0, inf)")
                if abs(x) > self.half or abs(y) > self.half:
                    raise ConfigError(
                        p, f"centre ({x}, {y}) outside the arena [-{self.half:g}, {self.half:g}]²"
                    )
        names = set(self.agent_names)
        for table in ("initial_positions", "initial_headings"):
            values = getattr(self, table)
            for name, v in (values or {}).items():
                if name not in names:
                    near = difflib.get_close_matches(name, sorted(names), n=1)
                    hint = f"; did you mean {near[0]!r}?" if near else ""
                    raise ConfigError(
                        f"{table}.{name}",
                        f"no such agent{hint} (agents: {', '.join(self.agent_names)})",
                    )
                if table == "initial_positions":
                    for axis, c in zip("xy", v):
                        check_bound(f"{table}.{name}.{axis}", c, Bound(-self.half, self.half))
                else:
                    check_bound(f"{table}.{name}", v, None)
        if 2.0 * self.spawn_margin >= self.arena_size:
            raise ConfigError(
                "spawn_margin",
                f"{self.spawn_margin} leaves no room in a {self.arena_size} km arena; "
                f"allowed [0, {self.half:g})",
            )
        if self.pursuer.attack_range <= 0:
            raise ConfigError(
                "pursuer.attack_range",
                f"{self.pursuer.attack_range} out of range; allowed (0, inf)",
            )
        self._check_room()

    def _check_room(self) -> None:
        """Refuse geometry that obviously cannot be spawned (area argument)."""
        if self.obstacles is None and self.num_obstacles > 0:
            r_min = self.obstacle_radius[0]
            # Non-overlapping discs of radius >= r_min cover at most ~0.907 of the plane.
            covered = self.num_obstacles * math.pi * r_min**2
            if covered > 0.9 * self.arena_size**2:
                raise ConfigError(
                    "num_obstacles",
                    f"{self.num_obstacles} obstacles of radius >= {r_min} km cannot fit without "
                    f"overlap in a {self.arena_size} km arena",
                )

    # derived ------------------------------------------------------------------
    @property
    def half(self) -> float:
        return self.arena_size / 2.0

    @property
    def num_agents(self) -> int:
        return self.num_pursuers + self.num_evaders

    @property
    def n_obstacles(self) -> int:
        return len(self.obstacles) if self.obstacles is not None else self.num_obstacles

    @property
    def agent_names(self) -> tuple[str, ...]:
        return tuple(f"pursuer_{i}" for i in range(self.num_pursuers)) + tuple(
            f"evader_{j}" for j in range(self.num_evaders)
        )

    def team_size(self, team: str) -> int:
        return self.num_pursuers if team == "pursuer" else self.num_evaders

    def obs_dim(self, team: str) -> int:
        """Eq 19 / Eq 20, the one formula of an observation's size: own [vx, vy, x, y], the
        teammates' relative positions, the opponents' relative positions, the ray readings."""
        own = self.team_size(team)
        other = self.num_agents - own
        return 4 + 2 * (own - 1) + 2 * other + self.sensor_rays

    @property
    def pursuer_obs_dim(self) -> int:
        return self.obs_dim("pursuer")

    @property
    def evader_obs_dim(self) -> int:
        return self.obs_dim("evader")


def load_scenario(
    scenario: str | Path | Mapping[str, Any] | ScenarioConfig = "paper", **overrides: Any
) -> ScenarioConfig:
    """Resolve a scenario: a preset name, a TOML path, a mapping or a config; then overrides.

    A TOML file may hold the fields at top level or under a ``[scenario]`` table.
    """
    if isinstance(scenario, ScenarioConfig):
        return replace(scenario, overrides) if overrides else scenario
    if isinstance(scenario, Mapping):
        data = dict(scenario)
    elif names_a_file(scenario):
        raw = read_toml(scenario)
        data = raw.get("scenario", raw)
    else:
        data = read_preset(str(scenario)).get("scenario", {})
    return build(ScenarioConfig, _deep_merge(data, overrides))
