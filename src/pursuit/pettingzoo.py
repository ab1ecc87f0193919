"""PettingZoo ``ParallelEnv`` adapter: one game, agent-keyed dicts (the only place they exist).

>>> env = parallel_env("paper", render_mode="rgb_array")
>>> obs, infos = env.reset(seed=0)
>>> while env.agents:
...     actions = {a: env.action_space(a).sample() for a in env.agents}
...     obs, rewards, terminations, truncations, infos = env.step(actions)
>>> infos["pursuer_0"]["episode"]["capture_events"]

The adapter wraps a :class:`pursuit.VecEnv` with one env. When the episode ends, every
agent is terminated or truncated together, ``agents`` becomes empty and the returned
observations are the true final ones; ``step`` then refuses until ``reset``. An unseeded
first ``reset`` draws its seed from OS entropy (Gymnasium's convention); a later unseeded
``reset`` continues the env's random stream.
"""

from __future__ import annotations

import copy
import difflib
from typing import Any, ClassVar

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from pursuit.config import ScenarioConfig, load_scenario
from pursuit.env.metrics import episode_metrics, episode_record
from pursuit.env.state import EnvState
from pursuit.env.terminal import terminal_state
from pursuit.env.vector import (
    ActionError,
    VecEnv,
    describe,
    real_array,
    shared_observation_space,
)
from pursuit.errors import UsageError

__all__ = ["PursuitParallelEnv", "parallel_env"]

RENDER_MODES = ("rgb_array",)


class PursuitParallelEnv(ParallelEnv[str, np.ndarray, np.ndarray]):
    """Pursuers ``pursuer_0 …`` and evaders ``evader_0 …`` of one game (docs/spec.md §1–§3).

    Observations: float32 (D,) in the paper's units (Eq 19/20, layout in
    ``help(pursuit.VecEnv)``); every agent has the same observation space, the union of
    the two teams' bounds (SuperSuit's vector envs need one space); actions: (2,) force
    commands in [-1, 1]. Per-step ``infos[agent]``: ``t`` (steps so far), ``collided``
    (inside an obstacle), ``unsafe`` (a teammate closer than dis_safe); pursuers also
    ``in_attack_range``, evaders ``captured_by`` (pursuers within attack range, c_j).
    At the episode's end every agent's info also holds ``episode``: the metrics of
    docs/spec.md §5 (:data:`pursuit.env.metrics.EPISODE_COLUMNS`; ``first_capture_step`` is None
    without a capture).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": list(RENDER_MODES),
        "name": "pursuit_v0",
        "is_parallelizable": True,
        "render_fps": 10,  # the GIF rate of pursuit.policies.draw
    }

    def __init__(self, config: ScenarioConfig, render_mode: str | None = None) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise UsageError(
                f"render_mode {render_mode!r} is not supported "
                f"(allowed: None, {', '.join(map(repr, RENDER_MODES))})"
            )
        self.config = config
        self.render_mode = render_mode
        self._vec = VecEnv(config, num_envs=1, seed=None)
        self.possible_agents: list[str] = list(config.agent_names)
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._team = {
            a: ("pursuer" if i < config.num_pursuers else "evader")
            for i, a in enumerate(self.possible_agents)
        }
        self._row = {
            a: (i if i < config.num_pursuers else i - config.num_pursuers)
            for i, a in enumerate(self.possible_agents)
        }
        # Every agent shares one observation Box, the union of the two teams' bounds (their
        # widths are equal): tools that stack agents (SuperSuit) need one space for all.
        # One space object per agent (copies), so seeding one agent's space leaves the
        # others' sample streams alone.
        shared = shared_observation_space(config)
        self.observation_spaces = {a: copy.deepcopy(shared) for a in self.possible_agents}
        self.action_spaces = {
            a: copy.deepcopy(self._vec.action_space) for a in self.possible_agents
        }
        self._seeded = False
        self._shown: EnvState | None = None  # what render() draws: the final state at the end

    # spaces ----------------------------------------------------------------------
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.action_spaces[self._known(agent)]

    def _known(self, agent: str) -> str:
        if agent not in self._team:
            near = difflib.get_close_matches(str(agent), self.possible_agents, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise KeyError(f"no agent {agent!r}{hint} (agents: {', '.join(self.possible_agents)})")
        return agent

    # episode ---------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode; ``seed`` reseeds the game's stream. ``options`` is unused."""
        if seed is None and not self._seeded:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        obs = self._vec.reset(seed=seed)
        self._seeded = True
        self.agents = list(self.possible_agents)
        self._shown = self._vec.state
        return self._per_agent(obs), {a: {} for a in self.agents}

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Advance the game one step with every live agent's (2,) force command."""
        if not self.agents:
            raise RuntimeError(
                "step() with no live agents: the episode is over (or never started); call reset()"
            )
        a = self._joint_action(actions)
        prev = self._vec.state
        out = self._vec.step(a)
        done = bool(out.done[0])
        self._shown = self._vec.state
        if done and self.render_mode is not None:  # the VecEnv has already reset: replay
            self._shown = terminal_state(self._vec, prev, a)
        obs = self._per_agent(out.next_obs if done else out.obs)
        rewards = {ag: float(out.reward[0, self._index[ag]]) for ag in self.agents}
        term = {ag: bool(out.terminated[0]) for ag in self.agents}
        trunc = {ag: bool(out.truncated[0]) for ag in self.agents}
        infos = self._infos(out, done)
        if done:
            self.agents = []
        return obs, rewards, term, trunc, infos

    def _joint_action(self, actions: Any) -> np.ndarray:
        """(1, N, 2) float64 from the agent-keyed dict; names every wrong agent or value."""
        if not isinstance(actions, dict):
            raise ActionError(
                f"actions: expected a dict keyed by agent, got {type(actions).__name__}"
            )
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self.agents]
        if missing or extra:
            raise ActionError(
                f"actions: missing for {missing or 'none'}, given for unknown or "
                f"finished agents {extra or 'none'} (live: {', '.join(self.agents)})"
            )
        joint = np.empty((1, len(self.possible_agents), 2))
        for i, agent in enumerate(self.possible_agents):
            v = real_array(actions[agent])
            if v is None or v.shape != (2,):
                raise ActionError(
                    f"actions[{agent!r}] = {describe(actions[agent])}: expected 2 numbers "
                    "(force x, y; real, in [-1, 1])"
                )
            joint[0, i] = v
        return joint  # range and finiteness are checked by VecEnv.step

    def _per_agent(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {a: obs[self._team[a]][0, self._row[a]].copy() for a in self.agents}

    def _infos(self, out: Any, done: bool) -> dict[str, dict[str, Any]]:
        t = int(out.episode["length"][0]) if done else int(self._vec.state.t[0])
        episode = episode_record(episode_metrics(out, self.config.num_pursuers)) if done else None
        infos: dict[str, dict[str, Any]] = {}
        for agent in self.agents:
            i = self._index[agent]
            info: dict[str, Any] = {
                "t": t,
                "collided": bool(out.collided[0, i]),
                "unsafe": bool(out.unsafe[0, i]),
            }
            if self._team[agent] == "pursuer":
                info["in_attack_range"] = bool(out.in_range[0, i])
            else:
                info["captured_by"] = int(out.caught_by[0, self._row[agent]])
            if episode is not None:
                info["episode"] = dict(episode)
            infos[agent] = info
        return infos

    # pictures --------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """(H, W, 3) uint8 picture of the current state (the final one after the end)."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode; pass "
                "render_mode='rgb_array' to parallel_env()"
            )
            return None
        if self._shown is None:
            raise RuntimeError("render() before reset(): call reset() first")
        from pursuit.policies.draw import render_frame  # matplotlib only when drawing

        return render_frame(self._shown, self.config)

    def close(self) -> None:
        """Nothing to release: frames are drawn on throwaway figures."""

    def __repr__(self) -> str:
        return f"PursuitParallelEnv({self._vec!r}, render_mode={self.render_mode!r})"


def parallel_env(
    scenario: str | ScenarioConfig | dict[str, Any] = "paper",
    render_mode: str | None = None,
    **overrides: Any,
) -> PursuitParallelEnv:
    """The game of a preset, TOML file, mapping or config, with scenario ``overrides``.

    >>> env = parallel_env("paper", num_obstacles=3, obstacle_speed=0.05)
    """
    return PursuitParallelEnv(load_scenario(scenario, **overrides), render_mode=render_mode)
