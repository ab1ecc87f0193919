"""The state at an episode's true end, which an auto-resetting step has already replaced."""

from __future__ import annotations

from typing import Any

from pursuit.env import core
from pursuit.env.state import EnvState
from pursuit.env.vector import VecEnv, check_actions


def terminal_state(env: VecEnv, prev: EnvState, actions: Any) -> EnvState:
    """The state right after ``env.step(actions)`` from ``prev``, before any auto-reset.

    ``VecEnv.step`` restarts finished envs in the same pass, so its state after an
    episode's last step is already the next episode's start. This replays that step with
    episode ends switched off; the kernels are pure and each env's random stream lives in
    ``prev``, so the replay is exact (same action and observation noise draws).
    """
    p = env.params._replace(max_steps=1 << 62, term_capture=False, term_collision=False)
    a = check_actions(actions, env.num_envs, env.agent_names)
    return core.step(p, prev, a)[0]
