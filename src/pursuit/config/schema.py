"""The generic validation engine of every configuration: frozen dataclasses built from
(nested) mappings, each value type- and range-checked once, with messages that name the key
path, the value and the allowed range, and "did you mean" for near names. TOML presets and
files are read here too; the schemas live in :mod:`pursuit.config.scenario` (the world) and
:mod:`pursuit.config.run` (learners and training).
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
import tomllib
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin

import numpy as np

from pursuit.errors import ConfigError

T = TypeVar("T")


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

    def describe(self, integer: bool = False) -> str:
        """The interval as text, e.g. ``(0, 10]``; ``integer``: the field holds integers, so
        its ends print exactly (``[0, 9223372036854775807]``, not ``[0, 9.22337e+18]``)."""

        def end(x: float) -> str:
            if integer and float(x).is_integer():
                return str(int(x))
            return f"{x:g}"

        left = "-inf" if self.lo is None else end(self.lo)
        right = "inf" if self.hi is None else end(self.hi)
        lb = "(" if self.lo_open or self.lo is None else "["
        rb = ")" if self.hi_open or self.hi is None else "]"
        return f"{lb}{left}, {right}{rb}"


POSITIVE = Bound(0.0, None, lo_open=True)
NONNEG = Bound(0.0, None)
UNIT_OPEN_CLOSED = Bound(0.0, 1.0, lo_open=True)


def spec(
    default: Any = dataclasses.MISSING,
    bound: Bound | None = None,
    doc: str = "",
    choices: tuple[str, ...] | None = None,
) -> Any:
    """A dataclass field with a numeric bound (or allowed ``choices``) and a one-line
    description."""
    meta = {"bound": bound, "doc": doc, "choices": choices}
    if isinstance(default, (list, dict)):
        raise TypeError("use immutable defaults")
    return field(default=default, metadata=meta)


def as_int(value: Any) -> int | None:
    """``value`` as a plain int if it is an integer (Python or NumPy), else None; a bool
    (Python or ``np.bool_``) is not an integer here."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return int(value)
    return None


def toml_value(v: Any, text: Callable[[str], str] = json.dumps) -> str:
    """``v`` spelled as TOML spells it (``true``, ``"text"``, ``[1, 2]``, ``{a = 1}``, ``inf``),
    as config files are written; a value TOML cannot hold (None, an object) is shown by its
    Python repr. ``text`` spells strings (:func:`shown` gives TOML's 'literal' form)."""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, str):
        return text(v)
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "nan"
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x, text) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{k} = {toml_value(x, text)}" for k, x in v.items()) + "}"
    return repr(v)


def shown(v: Any) -> str:
    """A value a user gave, as messages show it: TOML's spelling (``true``, not Python's
    ``True``), strings in single quotes."""
    return toml_value(v, repr)


def check_bound(path: str, value: float, bound: Bound | None) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        allowed = f"; allowed {bound.describe()}" if bound is not None else ""
        raise ConfigError(path, f"{value} is not a finite number{allowed}")
    if bound is not None and not bound.contains(value):
        allowed = bound.describe(integer=isinstance(value, int))
        raise ConfigError(path, f"{shown(value)} is out of range; allowed {allowed}")


def check_choice(path: str, value: Any, choices: tuple[str, ...] | None) -> None:
    """A ConfigError naming the allowed values (and the nearest one) if ``value`` is not one."""
    if choices is None or value in choices:
        return
    near = difflib.get_close_matches(str(value), choices, n=1)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    allowed = ", ".join(map(repr, choices))
    raise ConfigError(path, f"{shown(value)} is not one of {allowed}{hint}")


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
        check_choice(path, value, get_args(tp))
        return value
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(path, f"expected a table, got {type(value).__name__} {shown(value)}")
        return build(tp, value, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, f"expected true or false, got {shown(value)}")
        return value
    if tp is int:
        # NumPy scalars count (stored as a plain int); bools (np.bool_ too) do not.
        n = as_int(value)
        if n is not None:
            value = n
        elif isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            raise ConfigError(path, f"expected an integer, got {shown(value)}")
        check_bound(path, value, bound)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ConfigError(path, f"expected a number, got {shown(value)}")
        value = float(value)
        check_bound(path, value, bound)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"expected a string, got {shown(value)}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise ConfigError(path, f"expected a list, got {shown(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(f"{path}[{i}]", v, args[0], bound) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(
                path, f"expected {len(args)} values, got {len(value)}: {shown(value)}"
            )
        return tuple(
            _coerce(f"{path}[{i}]", v, a, bound) for i, (v, a) in enumerate(zip(value, args))
        )
    if origin in (dict, Mapping, typing.Mapping):
        key_t, val_t = get_args(tp)
        if not isinstance(value, Mapping):
            raise ConfigError(path, f"expected a table, got {shown(value)}")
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
        check_choice(sub, kwargs[key], fields[key].metadata.get("choices"))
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


# --------------------------------------------------------------------------- presets
def preset_names(folder: str = "presets") -> list[str]:
    """Names of the TOML presets shipped in ``pursuit/config/<folder>``."""
    files = resources.files("pursuit.config").joinpath(*folder.split("/"))
    return sorted(p.name.removesuffix(".toml") for p in files.iterdir() if p.name.endswith(".toml"))


def read_preset(name: str, folder: str = "presets", key: str = "scenario") -> dict[str, Any]:
    """The parsed preset ``name`` of ``pursuit/config/<folder>``; an unknown name is a ConfigError
    at ``key`` suggesting the nearest preset."""
    names = preset_names(folder)
    if name not in names:
        near = difflib.get_close_matches(name, names, n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        if not near and os.path.exists(name):  # a file in the working folder, named bare
            hint = f"; a file of that name is here: give it as ./{name} (a TOML file)"
        raise ConfigError(key, f"unknown preset {name!r}{hint} (presets: {', '.join(names)})")
    text = resources.files("pursuit.config").joinpath(*folder.split("/"), f"{name}.toml")
    return tomllib.loads(text.read_text())


def names_a_file(value: object) -> bool:
    """A scenario (or config) given as a file rather than a preset name: a Path, a name ending
    in ``.toml``, or anything with a folder in it (``configs/x``, bash's ``<(…)`` =
    ``/dev/fd/63``). Preset names never hold a slash."""
    if isinstance(value, Path):
        return True
    return isinstance(value, str) and (value.endswith(".toml") or "/" in value or os.sep in value)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning syntax errors into a ConfigError naming the file."""
    p = Path(path)
    # Anything readable: a file, or a pipe such as bash's <(…) (/dev/fd/63), read once.
    if not os.path.exists(p):
        raise ConfigError("", f"config file {str(p)!r} does not exist")
    if p.is_dir():
        raise ConfigError("", f"config file {str(p)!r} is a folder, not a TOML file")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        why = exc.strerror if isinstance(exc, OSError) else str(exc)
        raise ConfigError("", f"config file {str(p)!r} cannot be read: {why}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("", f"{p}: invalid TOML: {exc}") from None
