"""Frozen, validated configuration: the engine (:mod:`.schema`), the world (:mod:`.scenario`)
and the run schema (:mod:`.run`: learners and training, imported from there).

Every value is checked once, when the config is built. A bad value raises
:class:`pursuit.errors.ConfigError` naming the key path, the value and the allowed range; an
unknown key names the nearest valid one. The CLI turns a ``ConfigError`` into exit code 2.
"""

from pursuit.config.scenario import (
    TEAMS,
    RewardConfig,
    ScenarioConfig,
    Team,
    TeamConfig,
    load_scenario,
)
from pursuit.config.schema import (
    NONNEG,
    POSITIVE,
    UNIT_OPEN_CLOSED,
    Bound,
    build,
    check_bound,
    preset_names,
    read_preset,
    read_toml,
    replace,
    spec,
    to_dict,
)
from pursuit.errors import ConfigError

__all__ = [
    "NONNEG",
    "POSITIVE",
    "TEAMS",
    "UNIT_OPEN_CLOSED",
    "Bound",
    "ConfigError",
    "RewardConfig",
    "ScenarioConfig",
    "Team",
    "TeamConfig",
    "build",
    "check_bound",
    "load_scenario",
    "preset_names",
    "read_preset",
    "read_toml",
    "replace",
    "spec",
    "to_dict",
]
