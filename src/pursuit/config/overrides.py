"""``--set KEY=VALUE`` overrides: parsed once, with one meaning in every command.

A scenario field may be written bare or under ``scenario.``: ``--set num_pursuers=2`` and
``--set scenario.num_pursuers=2`` mean the same in ``train``, ``evaluate``, ``render``,
``rollout``, ``replay``, ``crossplay`` and ``robustness`` (beside the ``[robustness]``
table's own keys); ``--set scenario=exp3`` (or ``scenario.preset=exp3``) picks the scenario
preset.
``train`` also takes the run's own keys (``pursuers``, ``evaders``, ``learner.*``,
``train.*``); the commands that play existing players refuse those, since they would not
change what a trained policy does.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from collections.abc import Mapping, Sequence
from typing import Any

from pursuit.config.run import RunConfig
from pursuit.config.scenario import ScenarioConfig
from pursuit.config.schema import _deep_merge
from pursuit.errors import ConfigError

__all__ = ["normalize_overrides", "parse_overrides"]

SCENARIO_KEYS = tuple(f.name for f in dataclasses.fields(ScenarioConfig))
RUN_KEYS = tuple(f.name for f in dataclasses.fields(RunConfig) if f.name != "scenario")
assert not set(SCENARIO_KEYS) & set(RUN_KEYS), "a key must not name both a scenario and a run field"


def _section_keys() -> dict[str, str]:
    """Each key of a run section (``gamma``) → its dotted name (``learner.gamma``)."""
    hints = typing.get_type_hints(RunConfig)
    out: dict[str, str] = {}
    for name in RUN_KEYS:
        kind = hints[name]
        if dataclasses.is_dataclass(kind):
            for f in dataclasses.fields(kind):
                out.setdefault(f.name, f"{name}.{f.name}")
    return out


#: ``gamma`` → ``learner.gamma``: what a bare run-section key most likely meant.
SECTION_KEYS = _section_keys()


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["a.b=1", "c=true"]`` → ``{"a": {"b": 1}, "c": True}``; values parsed as TOML (a
    bare word that is not TOML is a string)."""
    import tomllib

    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError("--set", f"{item!r} is not KEY=VALUE")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw  # a bare word: a string
        node = out
        parts = key.strip().split(".")
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ConfigError(".".join(parts[:-1]), "set both as a value and as a table")
            node = child
        node[parts[-1]] = value
    return out


def normalize_overrides(tree: Mapping[str, Any], run: bool) -> dict[str, Any]:
    """The overrides of either spelling in one form.

    ``run=True`` (``train``): the nested run overrides, every scenario field moved under
    ``"scenario"`` (a preset as ``scenario.preset``). ``run=False`` (``evaluate``,
    ``render``, ``rollout``): the scenario's own overrides, a preset as ``"preset"``; a run
    key is refused, and so is an unknown key (with the nearest valid one).
    """
    scenario: dict[str, Any] = {}
    rest: dict[str, Any] = {}
    for key, value in tree.items():
        if key == "scenario":
            scenario = _deep_merge(scenario, _scenario_table(value))
        elif key in SCENARIO_KEYS:
            scenario = _deep_merge(scenario, {key: value})
        elif key in RUN_KEYS and run:
            rest[key] = value
        elif key in RUN_KEYS:
            raise ConfigError(
                _first_leaf(key, value),
                "a training setting; a trained or scripted player is played as it is here, "
                "so only scenario keys can be set (e.g. --set num_obstacles=3)",
            )
        elif key in SECTION_KEYS and not run:
            raise ConfigError(
                key,
                f"a training setting ({SECTION_KEYS[key]}); a trained or scripted player is "
                "played as it is here, so only scenario keys can be set (e.g. --set "
                "num_obstacles=3)",
            )
        else:
            valid = (*SCENARIO_KEYS, *RUN_KEYS, "scenario") if run else (*SCENARIO_KEYS, "scenario")
            near = [SECTION_KEYS[key]] if key in SECTION_KEYS else []
            near = near or difflib.get_close_matches(str(key), valid, n=1, cutoff=0.6)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ConfigError(key, f"unknown key{hint} (valid keys: {', '.join(sorted(valid))})")
    if not run:
        return scenario
    return {**rest, "scenario": scenario} if scenario else rest


def _first_leaf(key: str, value: Any) -> str:
    """``learner`` with ``{"gamma": 0.9}`` → ``learner.gamma`` (the key as it was written)."""
    while isinstance(value, Mapping) and value:
        sub, value = next(iter(value.items()))
        key = f"{key}.{sub}"
    return key


def _scenario_table(value: Any) -> dict[str, Any]:
    if isinstance(value, str):
        return {"preset": value}
    if isinstance(value, Mapping):
        return dict(value)
    raise ConfigError("scenario", f"{value!r}: expected a preset name or scenario keys")
