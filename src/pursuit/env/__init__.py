"""The pursuit–evasion world: pure batched kernels (core) inside a thin stateful shell (vector)."""

from pursuit.env.core import SpawnError, StepOut, reset, step
from pursuit.env.params import EnvParams, make_params
from pursuit.env.state import EnvState

__all__ = ["EnvParams", "EnvState", "SpawnError", "StepOut", "make_params", "reset", "step"]
