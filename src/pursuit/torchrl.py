"""TorchRL-native batched environment: the numba core behind TorchRL's ``EnvBase``.

>>> from pursuit.torchrl import make_env
>>> env = make_env("paper", num_envs=64, seed=0)
>>> td = env.rollout(50)              # random actions; td has batch size (64, 50)
>>> td["next", "pursuer", "reward"].shape
torch.Size([64, 50, 3, 1])

Layout (TorchRL's multi-agent conventions, as its VMAS wrapper): agents are grouped by team,
``env.group_map == {"pursuer": ["pursuer_0", …], "evader": ["evader_0", …]}``, and each
group's entries live under its name with an agent dimension:

* ``(g, "observation")`` float32 (E, n_g, D_g), the paper's units (Eq 19/20; unscaled);
* ``(g, "action")`` float32 (E, n_g, 2), force commands in [-1, 1];
* ``(g, "reward")`` float32 (E, n_g, 1), Eq 24;
* ``(g, "info")``: ``collided``, ``unsafe`` (bool (E, n_g, 1)); pursuers also
  ``in_attack_range`` (bool), evaders ``captured_by`` (int64, pursuers within range);
* ``"done"``, ``"terminated"``, ``"truncated"`` bool (E, 1) at the root: a game ends for
  every agent at once (terminated: capture or collision where the scenario says so;
  truncated: the step limit T reached without termination).

Episodes end the TorchRL way: ``step`` returns the true final observation in ``next``; the
next episode starts in the following ``reset`` call, for the envs its ``"_reset"`` mask names
(``step_and_maybe_reset`` and the collectors do this). Internally the core has already drawn
the new episode inside the step (from each env's own random stream, so the trajectory is
the same as :class:`pursuit.VecEnv`'s under the same seed and actions); ``reset`` hands out
its first observation. Stepping a finished env without resetting it continues that new
episode. ``set_seed(s)`` reseeds every env's stream (env i's stream depends on s and i only);
the next ``reset`` then starts every env anew.
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:
    import torch
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        f"pursuit.torchrl needs TorchRL ({exc}); install the extra: pip install 'pursuit[torchrl]'"
    ) from exc

from pursuit.config import ScenarioConfig, load_scenario
from pursuit.env import core
from pursuit.env.params import make_params
from pursuit.env.rng import env_keys
from pursuit.env.state import EnvState, copy_state, empty_state
from pursuit.env.vector import MAX_ENVS, check_actions, check_memory
from pursuit.errors import UsageError

__all__ = ["GROUPS", "PursuitEnv", "make_env"]

GROUPS = ("pursuer", "evader")
DONE_KEYS = ("done", "terminated", "truncated")


def _check_num_envs(num_envs: Any) -> int:
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
        raise UsageError(f"num_envs: expected an integer, got {num_envs!r}")
    if not 1 <= num_envs <= MAX_ENVS:
        raise UsageError(f"num_envs: {num_envs} out of range; allowed [1, {MAX_ENVS}]")
    return int(num_envs)


def _check_seed(seed: Any) -> int:
    """A seed as an int in [0, 2**63); None draws one from OS entropy."""
    if seed is None:
        return int(np.random.SeedSequence().generate_state(1, np.uint64)[0] >> np.uint64(1))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise UsageError(f"seed: expected a non-negative integer or None, got {seed!r}")
    if not 0 <= seed < 2**63:
        raise UsageError(f"seed: {seed} out of range; allowed [0, {2**63 - 1}]")
    return int(seed)


def _check_device(device: Any) -> torch.device:
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise UsageError(f"device: {device!r} is not a torch device ({exc})") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise UsageError(f"device: {device!r}, but CUDA is not available here; use 'cpu'")
    return dev


class PursuitEnv(EnvBase):  # type: ignore[misc, unused-ignore]
    """E games of one scenario stepped together, as a TorchRL env with ``batch_size=[E]``.

    See the module docstring for the keys, shapes and episode convention. ``config``,
    ``params`` and ``state`` (:class:`pursuit.env.state.EnvState`, env axis first) expose
    the game; ``agent_names`` lists pursuers, then evaders.
    """

    def __init__(
        self,
        config: ScenarioConfig,
        num_envs: int = 64,
        seed: int | None = 0,
        device: Any = "cpu",
    ) -> None:
        e = _check_num_envs(num_envs)
        check_memory(config, e)
        super().__init__(device=_check_device(device), batch_size=torch.Size([e]))
        self.config = config
        self.params = make_params(config)
        self.num_envs = e
        self.agent_names = config.agent_names
        self.n = {"pursuer": config.num_pursuers, "evader": config.num_evaders}
        self.group_map = {
            "pursuer": list(self.agent_names[: config.num_pursuers]),
            "evader": list(self.agent_names[config.num_pursuers :]),
        }
        self._make_specs()
        self.state: EnvState = empty_state(e, config.num_agents, config.n_obstacles)
        self._obs: dict[str, np.ndarray] | None = None  # what each env shows now
        self._pending = np.zeros(e, np.bool_)  # next episode already drawn by the core
        self._pending_obs: dict[str, np.ndarray] = {}
        self._seed = 0
        self.set_seed(seed)

    # ------------------------------------------------------------------ specs
    def _group_spec(self, g: str, leaves: dict[str, Any]) -> Composite:
        return Composite(leaves, shape=(self.num_envs, self.n[g]), device=self.device)

    def _make_specs(self) -> None:
        c, dev = self.config, self.device
        dims = {"pursuer": c.pursuer_obs_dim, "evader": c.evader_obs_dim}
        obs, act, rew = {}, {}, {}
        for g in GROUPS:
            shape = (self.num_envs, self.n[g])
            flag = Categorical(2, (*shape, 1), dtype=torch.bool, device=dev)
            info = {"collided": flag.clone(), "unsafe": flag.clone()}
            if g == "pursuer":
                info["in_attack_range"] = flag.clone()
            else:
                n_p = c.num_pursuers + 1
                info["captured_by"] = Categorical(n_p, (*shape, 1), dtype=torch.int64, device=dev)
            obs[g] = self._group_spec(
                g,
                {
                    "observation": Unbounded((*shape, dims[g]), dtype=torch.float32, device=dev),
                    "info": Composite(info, shape=shape, device=dev),
                },
            )
            bound = Bounded(-1.0, 1.0, (*shape, 2), dtype=torch.float32, device=dev)
            act[g] = self._group_spec(g, {"action": bound})
            rew[g] = self._group_spec(
                g, {"reward": Unbounded((*shape, 1), dtype=torch.float32, device=dev)}
            )
        e = (self.num_envs,)
        self.full_observation_spec = Composite(obs, shape=e, device=dev)
        self.full_action_spec = Composite(act, shape=e, device=dev)
        self.full_reward_spec = Composite(rew, shape=e, device=dev)
        self.full_done_spec = Composite(
            {k: Categorical(2, (*e, 1), dtype=torch.bool, device=dev) for k in DONE_KEYS},
            shape=e,
            device=dev,
        )

    # ------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        """Reseed every env's stream; the next ``reset`` starts every env anew."""
        self._seed = _check_seed(seed)
        self.state = self.state._replace(rng=env_keys(self._seed, self.num_envs))
        self._obs = None
        self._pending[:] = False

    # ------------------------------------------------------------------ reset
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():  # noqa: SIM118
            mask = tensordict.get("_reset").reshape(self.num_envs).cpu().numpy()
        if mask is None or self._obs is None:
            self.state, self._obs = core.reset(self.params, self.state)
            self._pending[:] = False
        else:
            self._obs = self._reset_some(mask.astype(np.bool_))
        zeros = np.zeros((self.num_envs, self.config.num_agents), np.bool_)
        ev = {"collided": zeros, "unsafe": zeros, "in_range": zeros[:, : self.n["pursuer"]]}
        ev["caught_by"] = np.zeros((self.num_envs, self.n["evader"]), np.int64)
        done = np.zeros(self.num_envs, np.bool_)
        return self._tensordict(self._obs, None, ev, done, done, done)

    def _reset_some(self, mask: np.ndarray) -> dict[str, np.ndarray]:
        """Observations after starting new episodes in the envs of ``mask`` (E,) only.

        Envs whose next episode the core already drew in the last step show its first
        observation; others (a reset forced mid-episode) are reset here, on their own rows,
        so the other envs' random streams do not move.
        """
        assert self._obs is not None
        obs = {g: self._obs[g].copy() for g in GROUPS}
        drawn = mask & self._pending
        for g in GROUPS:
            obs[g][drawn] = self._pending_obs[g][drawn]
        rows = np.flatnonzero(mask & ~self._pending)
        if rows.size:
            sub, sub_obs = core.reset(self.params, EnvState(*(x[rows] for x in self.state)))
            state = copy_state(self.state)
            for whole, part in zip(state, sub):
                whole[rows] = part
            self.state = state
            for g in GROUPS:
                obs[g][rows] = sub_obs[g]
        self._pending &= ~mask
        return obs

    # ------------------------------------------------------------------ step
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self._obs is None:
            raise UsageError("step() before reset(): call env.reset() first")
        parts = []
        for g in GROUPS:
            a = tensordict.get((g, "action"), None)
            if a is None:
                raise UsageError(f"the input tensordict has no ({g!r}, 'action') entry")
            parts.append(a.detach().to("cpu", torch.float64).numpy())
        actions = check_actions(np.concatenate(parts, axis=1), self.num_envs, self.agent_names)
        self.state, out = core.step(self.params, self.state, actions)
        # The core has already started the next episode of the finished envs: keep its
        # first observation for the reset that TorchRL calls next, show the true final one.
        self._pending = out.done
        self._pending_obs = out.obs
        self._obs = out.next_obs
        ev = {
            "collided": out.collided,
            "unsafe": out.unsafe,
            "in_range": out.in_range,
            "caught_by": out.caught_by,
        }
        return self._tensordict(
            out.next_obs, out.reward, ev, out.done, out.terminated, out.truncated
        )

    def _tensordict(
        self,
        obs: dict[str, np.ndarray],
        reward: np.ndarray | None,
        ev: dict[str, np.ndarray],
        done: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
    ) -> TensorDictBase:
        """The output tensordict from NumPy arrays (shared memory on the CPU).

        Built with ``TensorDict._new_unsafe``: every shape here is the spec's by
        construction, and TensorDict's per-leaf validation would cost more than the step of
        a small batch (check_env_specs and the tests check the layout)."""
        t, new = torch.from_numpy, TensorDict._new_unsafe
        p = self.n["pursuer"]
        groups: dict[str, Any] = {}
        for g, sl in (("pursuer", slice(None, p)), ("evader", slice(p, None))):
            shape = torch.Size([self.num_envs, self.n[g]])
            info = {
                "collided": t(ev["collided"][:, sl, None]),
                "unsafe": t(ev["unsafe"][:, sl, None]),
            }
            if g == "pursuer":
                info["in_attack_range"] = t(ev["in_range"][..., None])
            else:
                info["captured_by"] = t(ev["caught_by"][..., None])
            leaves: dict[str, Any] = {
                "observation": t(obs[g]),
                "info": new(info, batch_size=shape, nested=False),
            }
            if reward is not None:
                leaves["reward"] = t(np.ascontiguousarray(reward[:, sl, None]))
            groups[g] = new(leaves, batch_size=shape, nested=False)
        for k, v in zip(DONE_KEYS, (done, terminated, truncated)):
            groups[k] = t(v[:, None])
        td = new(groups, batch_size=self.batch_size, nested=False)
        return td if self.device.type == "cpu" else td.to(self.device)

    def __repr__(self) -> str:
        c = self.config
        return (
            f"PursuitEnv(num_envs={self.num_envs}, pursuers={c.num_pursuers}, "
            f"evaders={c.num_evaders}, obstacles={c.n_obstacles}, device={self.device})"
        )


def make_env(
    scenario: str | ScenarioConfig | dict[str, Any] = "paper",
    num_envs: int = 64,
    seed: int | None = 0,
    device: Any = "cpu",
    **overrides: Any,
) -> PursuitEnv:
    """A TorchRL env of ``num_envs`` games of a preset, TOML file, mapping or config.

    >>> env = make_env("paper", num_envs=1024, seed=0, num_pursuers=2, num_evaders=3)
    """
    return PursuitEnv(load_scenario(scenario, **overrides), num_envs, seed, device)
