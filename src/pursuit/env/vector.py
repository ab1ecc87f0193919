"""The stateful shell around the pure batched kernels: ``VecEnv`` and ``make_vec_env``.

The API is native, not Gymnasium's: ``reset`` returns one observation mapping
(:class:`TeamObs`), ``step`` one :class:`StepOut` read by field name. PettingZoo's API is
in :mod:`pursuit.pettingzoo`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np

from pursuit import memory
from pursuit.config import ScenarioConfig, load_scenario
from pursuit.env import announce_compile, core
from pursuit.env.core import StepOut, TeamObs
from pursuit.env.params import make_params
from pursuit.env.rng import env_keys
from pursuit.env.state import EnvState, empty_state, state_bytes
from pursuit.errors import ActionError, ConfigError
from pursuit.seeding import check_seed

MAX_ENVS = 1 << 20


def real_array(value: Any) -> np.ndarray | None:
    """``value`` as a float64 array when it holds real numbers (floats, integers or bools:
    a list, an array, a CPU tensor), else None (text, complex numbers, dicts, ragged lists,
    objects) — never a complex number silently cut to its real part."""
    if isinstance(value, str | bytes | Mapping):
        return None
    try:
        a = np.asarray(value)
    except (TypeError, ValueError, RuntimeError):  # ragged lists; a CUDA or grad tensor
        return None
    return a.astype(np.float64, copy=False) if a.dtype.kind in "biuf" else None


def describe(value: Any) -> str:
    """A one-line description of a value given as actions, for an error message."""
    if isinstance(value, Mapping):
        return f"a {type(value).__name__} with keys {', '.join(map(repr, value))}"
    dtype, shape = getattr(value, "dtype", None), getattr(value, "shape", None)
    if dtype is not None and shape is not None:  # an array or a tensor: not its numbers
        return f"{type(value).__name__} of {dtype}, shape {tuple(shape)}"
    shown = " ".join(repr(value).split())
    return shown if len(shown) <= 60 else shown[:57] + "..."


def check_actions(actions: Any, num_envs: int, names: tuple[str, ...]) -> np.ndarray:
    """``actions`` as a float64 (E, N, 2) array, or an ActionError saying what is wrong."""
    want = (num_envs, len(names), 2)
    expected = (
        f"expected one float array of shape {want} (envs, agents {', '.join(names)}, "
        "force x/y) in [-1, 1]"
    )
    if isinstance(actions, Mapping):  # a plausible slip: the observations are keyed by team
        teams = list(dict.fromkeys(n.rsplit("_", 1)[0] for n in names))
        parts = ", ".join(f"actions[{t!r}]" for t in teams)
        raise ActionError(
            f"actions: {describe(actions)}; {expected}, not one array per team: join the team "
            f"arrays along the agent axis in team order, np.concatenate([{parts}], axis=1)"
        )
    a = real_array(actions)
    if a is None:
        hint = ""
        if type(actions).__name__ == "Tensor":
            hint = " (a tensor that requires grad or is on a GPU: pass t.detach().cpu().numpy())"
        raise ActionError(
            f"actions: {describe(actions)} is not an array of real numbers{hint}; {expected}"
        )
    if a.shape != want:
        raise ActionError(f"actions: shape {a.shape}, {expected}")
    bad = ~np.isfinite(a).all(axis=-1) | (np.abs(a) > 1.0 + 1e-6).any(axis=-1)
    if bad.any():
        e, i = (int(v) for v in np.argwhere(bad)[0])
        raise ActionError(
            f"actions[env {e}, {names[i]}] = {a[e, i].tolist()}: each force component must be "
            "a finite number in [-1, 1]"
        )
    return np.clip(a, -1.0, 1.0)


class VecEnv:
    """E independent games stepped together; finished games restart automatically.

    >>> env = VecEnv(load_scenario("paper"), num_envs=64, seed=0)
    >>> obs = env.reset()                 # TeamObs: obs["pursuer"] (64, 3, 15) float32
    >>> out = env.step(actions)           # actions (64, 4, 2) in [-1, 1] -> StepOut
    >>> out.reward, out.done, out.obs     # (64, 4), (64,), the observations to act on next

    ``seed`` (an integer in [0, 2⁶³ − 1]) keys every env's stream; ``None`` is seed 0, so an
    unseeded VecEnv is deterministic (PettingZoo's :func:`pursuit.pettingzoo.parallel_env`
    draws fresh entropy for an unseeded ``reset()``, as Gymnasium does).

    Agents are ordered pursuers first, then evaders (``agent_names``: ``pursuer_0 …``,
    ``evader_0 …``). Actions are one (E, N, 2) array of force commands [F_x, F_y] in
    [-1, 1] (scaled by the agent's a_max, docs/spec.md §1).

    Observations are a :class:`TeamObs` mapping ``{"pursuer": (E, P, D), "evader": (E, V,
    D)}`` float32 in the paper's units (km, km/s). One agent's row (Eq 19 / Eq 20,
    docs/spec.md §2), 15 numbers in the 3-vs-1 game:

    ====================  =========================================================
    index (3 vs 1)        content
    ====================  =========================================================
    0–3                   own [v_x, v_y, x, y] (km/s, km)
    4–7                   teammates' positions relative to it, (x_l − x_i, y_l − y_i),
                          in index order (2 (n_team − 1) numbers)
    8–9                   every opponent's relative position (2 n_opponents numbers)
    10–14                 the 5 range readings, rays at −45°, −22.5°, 0°, 22.5°, 45° of
                          the heading (km to the first obstacle, L = 1.5 if none)
    ====================  =========================================================

    Both teams' rows have the same width, 4 + 2 (P + V − 1) + R. ``step`` returns a
    :class:`pursuit.StepOut` (``help(pursuit.StepOut)`` lists every field): ``obs`` to act
    on next (auto-reset), ``next_obs`` (true, pre-reset), ``reward`` (E, N),
    ``terminated`` / ``truncated`` (E,), capture and collision events, end-of-episode
    accumulators. Neither result unpacks like Gymnasium's: ``obs, info = env.reset()`` and
    ``obs, r, term, trunc, info = env.step(a)`` raise a TypeError saying what to write.
    """

    def __init__(self, config: ScenarioConfig, num_envs: int = 1, seed: int | None = 0) -> None:
        if not isinstance(config, ScenarioConfig):
            named = repr(config) if isinstance(config, str) else "scenario"
            raise ConfigError(
                "config",
                f"{config!r:.80} ({type(config).__name__}) is not a ScenarioConfig; for a "
                f"preset, TOML file or mapping use make_vec_env({named}, num_envs=...) or "
                f"VecEnv(load_scenario({named}), ...)",
            )
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ConfigError("num_envs", f"expected an integer, got {num_envs!r}")
        if not 1 <= num_envs <= MAX_ENVS:
            raise ConfigError("num_envs", f"{num_envs} out of range; allowed [1, {MAX_ENVS}]")
        check_memory(config, int(num_envs))
        self.config = config
        self.params = make_params(config)
        self.num_envs = int(num_envs)
        self.agent_names = config.agent_names
        self.num_agents = config.num_agents
        self.team_sizes = {"pursuer": config.num_pursuers, "evader": config.num_evaders}
        self.obs_dims = {"pursuer": config.pursuer_obs_dim, "evader": config.evader_obs_dim}
        self.action_dim = 2
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_spaces = {t: observation_space(config, t) for t in self.team_sizes}
        self._seed = 0 if seed is None else check_seed(seed)  # None: seed 0 (deterministic)
        self.state: EnvState = empty_state(self.num_envs, self.num_agents, config.n_obstacles)
        self.obs: TeamObs | None = None

    def reset(self, seed: int | None = None) -> TeamObs:
        """Start every env anew; ``seed`` (if given) reseeds the per-env streams.

        Returns the observations (:class:`TeamObs`, not an ``(obs, info)`` pair).
        """
        announce_compile()
        if seed is not None or not self.state.rng.any():
            self._seed = self._seed if seed is None else check_seed(seed)
            self.state = self.state._replace(rng=env_keys(self._seed, self.num_envs))
        self.state, self.obs = core.reset(self.params, self.state)
        return self.obs

    def step(self, actions: Any) -> StepOut:
        """Apply (E, N, 2) force commands in [-1, 1]; returns one :class:`StepOut` (read
        its fields by name: ``out.obs``, ``out.reward``, ``out.terminated``, …)."""
        if self.obs is None:
            raise RuntimeError("VecEnv.step() before reset(): call reset() first")
        a = check_actions(actions, self.num_envs, self.agent_names)
        self.state, out = core.step(self.params, self.state, a)
        self.obs = out.obs
        return out

    def __repr__(self) -> str:
        c = self.config
        return (
            f"VecEnv(num_envs={self.num_envs}, pursuers={c.num_pursuers}, "
            f"evaders={c.num_evaders}, obstacles={c.n_obstacles})"
        )


def estimate_bytes(config: ScenarioConfig, num_envs: int) -> int:
    """Bytes a batch of ``num_envs`` games holds while it steps: the state, the copy a step
    makes of it, and one step's outputs (observations twice, rewards, events, accumulators)
    and actions."""
    e, n, k = num_envs, config.num_agents, config.n_obstacles
    p, v = config.num_pursuers, config.num_evaders
    obs = p * config.pursuer_obs_dim + v * config.evader_obs_dim
    per_env = (
        2 * obs * 4  # obs and next_obs (float32)
        + n * 4
        + 2  # reward (float32), terminated, truncated
        + p
        + v * 8
        + 2 * n
        + n * 8
        + 1  # in_range, caught_by, collided, unsafe, nearest, failed
        + n * 8
        + 3 * 8
        + n * 8  # episode accumulators
        + 2 * n * 2 * 8
    )  # actions as float64, and their clipped copy
    return 2 * state_bytes(e, n, k) + e * per_env


def check_memory(config: ScenarioConfig, num_envs: int) -> None:
    """Refuse (ConfigError, before allocating) a batch whose estimate exceeds 80 % of the
    available memory, naming ``num_envs``, the estimate and what is available."""
    need = estimate_bytes(config, num_envs)
    avail = memory.available_memory()
    if avail is not None and need > 0.8 * avail:
        raise ConfigError(
            "num_envs",
            f"{num_envs} envs need about {need / 2**20:,.0f} MiB (state, its copy and one step's "
            f"outputs), but only {avail / 2**20:,.0f} MiB of memory is available (allowed: at "
            "most 80 %); use fewer envs",
        )


def observation_space(config: ScenarioConfig, team: str) -> gymnasium.spaces.Box:
    """Box of one agent's observation (Eq 19/20): bounds from the arena, speeds and L."""
    h, cfg = config.half, getattr(config, team)
    n_own = config.num_pursuers if team == "pursuer" else config.num_evaders
    n_other = config.num_evaders if team == "pursuer" else config.num_pursuers
    n_rel = 2 * (n_own - 1 + n_other)
    # With observation noise any value is possible; without, these bounds are exact.
    wide = config.obs_noise_std > 0
    v, big = (np.inf, np.inf) if wide else (cfg.max_speed, 2 * h)
    lo = [-v, -v, -h if not wide else -np.inf, -h if not wide else -np.inf]
    lo += [-big] * n_rel + [0.0] * config.sensor_rays
    hi = [v, v, h if not wide else np.inf, h if not wide else np.inf]
    hi += [big] * n_rel + [cfg.detect_range] * config.sensor_rays
    return gymnasium.spaces.Box(
        np.array(lo, np.float32), np.array(hi, np.float32), dtype=np.float32
    )


def shared_observation_space(config: ScenarioConfig) -> gymnasium.spaces.Box:
    """One Box holding every agent's observation: the component-wise union of the two
    teams' boxes (both teams' observations have the same width). Tools that stack agents
    (SuperSuit's vector envs) need one space for all of them."""
    a, b = (observation_space(config, t) for t in ("pursuer", "evader"))
    return gymnasium.spaces.Box(np.minimum(a.low, b.low), np.maximum(a.high, b.high), dtype=a.dtype)


def make_vec_env(
    scenario: str | ScenarioConfig | dict = "paper",
    num_envs: int = 1,
    seed: int | None = 0,
    **overrides: Any,
) -> VecEnv:
    """A batch of ``num_envs`` games of a preset, TOML file, mapping or config, with overrides.

    >>> env = make_vec_env("paper", num_envs=64, seed=0, obstacle_speed=0.05)
    >>> obs = env.reset()               # {"pursuer": (64, 3, 15), "evader": (64, 1, 15)}
    >>> out = env.step(actions)         # actions (64, 4, 2) in [-1, 1]
    >>> out.reward, out.terminated, out.truncated, out.obs

    Observation layout, every field of the step result, units: see :class:`VecEnv`
    (``help(pursuit.VecEnv)``) and :class:`pursuit.StepOut`. Presets: ``paper``, ``exp3``
    (Table 5's fixed start), ``chase1v1``; a bad key or value raises ConfigError naming it.
    """
    return VecEnv(load_scenario(scenario, **overrides), num_envs=num_envs, seed=seed)
