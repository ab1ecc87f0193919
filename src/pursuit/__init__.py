"""pursuit — multi-agent pursuit–evasion (Wan et al., 2021): environment, learners, experiments.

The package reads as its pipeline: ``env`` (the world) → ``algos`` and ``training``
(learning) → ``policies`` (using a policy: evaluate, record, draw) → ``experiments``
(the paper's grid, reports); ``config`` holds every schema, ``cli`` the command on top, and
``pettingzoo`` (and the optional ``torchrl``, ``benchmarl``) adapt the world to other tools.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pursuit import blas as blas  # first: asks MKL for its strict mode before any product
from pursuit.config import ConfigError, ScenarioConfig, load_scenario
from pursuit.env.core import StepOut
from pursuit.env.vector import VecEnv, make_vec_env
from pursuit.errors import ActionError, CheckpointError, SpawnError, UsageError

if TYPE_CHECKING:
    from pursuit.policies.evaluate import evaluate
    from pursuit.policies.policy import Policy, load_policy

__version__ = "0.3.0"

#: Public names that need torch: imported on first use, so ``import pursuit`` stays light.
_LAZY = {
    "load_policy": "pursuit.policies.policy",
    "Policy": "pursuit.policies.policy",
    "evaluate": "pursuit.policies.evaluate",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'pursuit' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The public names (the lazy ones included) and the subpackages, as ``help`` and tab
    completion should list them, without the typing helpers this file imports."""
    import pkgutil

    return sorted({*__all__, *(m.name for m in pkgutil.iter_modules(__path__))})


__all__ = [
    "ActionError",
    "CheckpointError",
    "ConfigError",
    "Policy",
    "ScenarioConfig",
    "SpawnError",
    "StepOut",
    "UsageError",
    "VecEnv",
    "__version__",
    "evaluate",
    "load_policy",
    "load_scenario",
    "make_vec_env",
]
