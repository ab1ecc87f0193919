"""pursuit — multi-agent pursuit–evasion (Wan et al., 2021): environment, learners, experiments."""

from pursuit.config import ConfigError, ScenarioConfig, load_scenario
from pursuit.env.core import SpawnError, StepOut
from pursuit.env.vector import ActionError, VecEnv, make_vec_env

__version__ = "0.2.0"

__all__ = [
    "ActionError",
    "ConfigError",
    "ScenarioConfig",
    "SpawnError",
    "StepOut",
    "VecEnv",
    "__version__",
    "load_scenario",
    "make_vec_env",
]
