"""Frozen, validated configuration: scenarios, teams, rewards; TOML presets.

Every value is checked once, when the config is built. A bad value raises
:class:`ConfigError` naming the key path, the value and the allowed range; an unknown
key names the nearest valid one. The CLI turns a ``ConfigError`` into exit code 2.

Defaults are SPEC.md's (which settles what the paper leaves open). Derived values are
properties, never stored twice.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin

import tomllib

__all__ = [
    "ConfigError",
    "RewardConfig",
    "ScenarioConfig",
    "TeamConfig",
    "build",
    "load_scenario",
    "preset_names",
    "to_dict",
]

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message
        super().__init__(f"{path}: {message}" if path else message)


# --------------------------------------------------------------------------- bounds
@dataclass(frozen=True)
class Bound:
    """Allowed interval of a numeric field; ``None`` means unbounded on that side."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def contains(self, x: float) -> bool:
        if self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo):
            return False
        return not (self.hi is not None and (x >= self.hi if self.hi_open else x > self.hi))

    def describe(self) -> str:
        left = "-inf" if self.lo is None else f"{self.lo:g}"
        right = "inf" if self.hi is None else f"{self.hi:g}"
        lb = "(" if self.lo_open or self.lo is None else "["
        rb = ")" if self.hi_open or self.hi is None else "]"
        return f"{lb}{left}, {right}{rb}"


POSITIVE = Bound(0.0, None, lo_open=True)
NONNEG = Bound(0.0, None)
UNIT_OPEN_CLOSED = Bound(0.0, 1.0, lo_open=True)


def spec(default: Any = dataclasses.MISSING, bound: Bound | None = None, doc: str = "") -> Any:
    """A dataclass field with a numeric bound and a one-line description."""
    meta = {"bound": bound, "doc": doc}
    if isinstance(default, (list, dict)):
        raise TypeError("use immutable defaults")
    return field(default=default, metadata=meta)


def check_bound(path: str, value: float, bound: Bound | None) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        allowed = f"; allowed {bound.describe()}" if bound is not None else ""
        raise ConfigError(path, f"{value} is not a finite number{allowed}")
    if bound is not None and not bound.contains(value):
        raise ConfigError(path, f"{value!r} is out of range; allowed {bound.describe()}")


# --------------------------------------------------------------------------- building
def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp)).replace("typing.", "")


def _coerce(path: str, value: Any, tp: Any, bound: Bound | None) -> Any:
    """Check ``value`` against the annotation ``tp`` and return it in canonical form."""
    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors: list[ConfigError] = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(path, value, arg, bound)
            except ConfigError as exc:
                errors.append(exc)
        if len(errors) == 1:  # keep the inner key path, e.g. obstacles[1][2]
            raise errors[0]
        raise ConfigError(path, "; or ".join(e.message for e in errors))
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            near = difflib.get_close_matches(str(value), [str(a) for a in allowed], n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            choices = ", ".join(repr(a) for a in allowed)
            raise ConfigError(path, f"{value!r} is not one of {choices}{hint}")
        return value
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(path, f"expected a table, got {type(value).__name__} {value!r}")
        return build(tp, value, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, f"expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise ConfigError(path, f"expected an integer, got {value!r}")
        check_bound(path, value, bound)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(path, f"expected a number, got {value!r}")
        value = float(value)
        check_bound(path, value, bound)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise ConfigError(path, f"expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(f"{path}[{i}]", v, args[0], bound) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(path, f"expected {len(args)} values, got {len(value)}: {value!r}")
        return tuple(
            _coerce(f"{path}[{i}]", v, a, bound) for i, (v, a) in enumerate(zip(value, args))
        )
    if origin in (dict, Mapping, typing.Mapping):
        key_t, val_t = get_args(tp)
        if not isinstance(value, Mapping):
            raise ConfigError(path, f"expected a table, got {value!r}")
        return types.MappingProxyType(
            {
                _coerce(path, k, key_t, None): _coerce(f"{path}.{k}", v, val_t, bound)
                for k, v in value.items()
            }
        )
    raise TypeError(f"unsupported config annotation {tp!r} at {path}")


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def build(cls: type[T], data: Mapping[str, Any] | None = None, path: str = "") -> T:
    """Build the frozen dataclass ``cls`` from a (nested) mapping, validating everything.

    Unknown keys are errors with a "did you mean" suggestion; missing keys take their
    defaults; each value is type- and range-checked, then ``cls.__post_init__`` checks
    the relations between fields.
    """
    data = dict(data or {})
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        sub = f"{path}.{key}" if path else str(key)
        if key not in fields:
            near = difflib.get_close_matches(str(key), list(fields), n=1, cutoff=0.6)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            valid = ", ".join(sorted(fields))
            raise ConfigError(sub, f"unknown key{hint} (valid keys: {valid})")
        kwargs[key] = _coerce(sub, value, hints[key], fields[key].metadata.get("bound"))
    try:
        obj = cls(**kwargs)
    except ConfigError as exc:
        raise ConfigError(
            f"{path}.{exc.path}" if path and exc.path else exc.path or path, exc.message
        ) from None
    return obj


def replace(obj: T, overrides: Mapping[str, Any], path: str = "") -> T:
    """A copy of ``obj`` with (nested) ``overrides`` applied and validated."""
    merged = _deep_merge(to_dict(obj), overrides)
    return build(type(obj), merged, path)


def _deep_merge(base: dict[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, Mapping) and not v and k in out:
            continue  # an empty table overrides nothing (never a bad value with the defaults)
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def to_dict(obj: Any) -> Any:
    """Plain, TOML/JSON-friendly nested dict of a config (tuples become lists)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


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
    """Eq 24 weights (SPEC §3): β1 per km of distance, β2 capture, β3 safety."""

    beta1: float = spec(-0.1, None, "distance weight, per km (negative for pursuers)")
    beta2: float = spec(10.0, None, "capture weight")
    beta3: float = spec(1.0, None, "safety weight")


Vec2 = tuple[float, float]


@dataclass(frozen=True)
class ScenarioConfig:
    """The world of SPEC §1–§3. Coordinates in km, centred on the origin."""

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

    @property
    def pursuer_obs_dim(self) -> int:
        """Eq 19: own [vx, vy, x, y] + other pursuers + evaders (relative) + rays."""
        return 4 + 2 * (self.num_pursuers - 1) + 2 * self.num_evaders + self.sensor_rays

    @property
    def evader_obs_dim(self) -> int:
        """Eq 20: own [vx, vy, x, y] + other evaders + pursuers (relative) + rays."""
        return 4 + 2 * (self.num_evaders - 1) + 2 * self.num_pursuers + self.sensor_rays


# --------------------------------------------------------------------------- presets
def preset_names(folder: str = "presets") -> list[str]:
    """Names of the TOML presets shipped in ``pursuit/<folder>``."""
    files = resources.files("pursuit").joinpath(*folder.split("/"))
    return sorted(p.name.removesuffix(".toml") for p in files.iterdir() if p.name.endswith(".toml"))


def read_preset(name: str, folder: str = "presets", key: str = "scenario") -> dict[str, Any]:
    """The parsed preset ``name`` of ``pursuit/<folder>``; an unknown name is a ConfigError
    at ``key`` suggesting the nearest preset."""
    names = preset_names(folder)
    if name not in names:
        near = difflib.get_close_matches(name, names, n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise ConfigError(key, f"unknown preset {name!r}{hint} (presets: {', '.join(names)})")
    text = resources.files("pursuit").joinpath(*folder.split("/"), f"{name}.toml").read_text()
    return tomllib.loads(text)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning syntax errors into a ConfigError naming the file."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError("", f"config file {str(p)!r} does not exist")
    try:
        return tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("", f"{p}: invalid TOML: {exc}") from None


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
    elif isinstance(scenario, Path) or str(scenario).endswith(".toml"):
        raw = read_toml(scenario)
        data = raw.get("scenario", raw)
    else:
        data = read_preset(str(scenario)).get("scenario", {})
    return build(ScenarioConfig, _deep_merge(data, overrides))
