"""A preallocated ring buffer of joint transitions, with its own sampling generator."""

from __future__ import annotations

from typing import Any

import numpy as np

from pursuit import memory
from pursuit.errors import UsageError


class ReplayBuffer:
    """Capacity C joint transitions ``(obs, action, reward, next_obs, terminated)``.

    Arrays are allocated once: obs_<team> (C, n_team, D_team) float32, act (C, N, 2),
    rew (C, N), next_obs_<team>, term (C,) bool. The oldest transitions are overwritten.
    ``next_obs`` is the true next observation (before any auto-reset) and ``term`` is
    True only for terminations, so time-limit truncations bootstrap.
    """

    def __init__(
        self, capacity: int, team_shapes: dict[str, tuple[int, int]], num_agents: int, seed: Any = 0
    ) -> None:
        self.capacity = int(capacity)
        self.team_shapes = dict(team_shapes)
        self.num_agents = num_agents
        need = self.estimate_bytes(capacity, team_shapes, num_agents)
        avail = memory.available_memory()
        if avail is not None and need > 0.8 * avail:
            raise UsageError(
                f"train.buffer_size: {capacity} transitions need {need / 2**20:,.0f} MiB, but only "
                f"{avail / 2**20:,.0f} MiB of memory is available (allowed: at most 80 %); "
                "use a smaller buffer_size"
            )
        c = self.capacity
        # One float32 record per transition, so that sampling a row is one random memory
        # access (then a prefetched stream) rather than one per array. ``data`` holds views.
        # Laid out [obs of every team | act | next_obs of every team | rew], so that
        # ``sample`` can also hand out the joint (observation, action) block as one view.
        shapes: dict[str, tuple[int, ...]] = {}
        for team, (n, d) in self.team_shapes.items():
            shapes[f"obs_{team}"] = (n, d)
        shapes["act"] = (num_agents, 2)
        for team, (n, d) in self.team_shapes.items():
            shapes[f"next_obs_{team}"] = (n, d)
        shapes["rew"] = (num_agents,)
        self._fields: list[tuple[str, int, int, tuple[int, ...]]] = []
        width = 0
        for k, shp in shapes.items():
            w = int(np.prod(shp))
            self._fields.append((k, width, w, shp))
            width += w
        self._records = np.zeros((c, width), np.float32)
        self._dx = sum(n * d for n, d in self.team_shapes.values())
        self._dz = self._dx + 2 * num_agents
        self.data: dict[str, np.ndarray] = self._views(self._records)
        self.data["term"] = np.zeros(c, np.bool_)
        self.ptr = 0
        self.size = 0
        self.rng = np.random.default_rng(seed)

    def _views(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        m = rows.shape[0]
        return {k: rows[:, o : o + w].reshape(m, *shp) for k, o, w, shp in self._fields}

    @staticmethod
    def estimate_bytes(
        capacity: int, team_shapes: dict[str, tuple[int, int]], num_agents: int
    ) -> int:
        per = sum(2 * n * d * 4 for n, d in team_shapes.values()) + num_agents * (2 * 4 + 4) + 1
        return int(capacity) * per

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in self.data.values())

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: dict[str, np.ndarray],
        act: np.ndarray,
        rew: np.ndarray,
        next_obs: dict[str, np.ndarray],
        term: np.ndarray,
    ) -> None:
        """Append a batch of E transitions (leading axis E on every argument)."""
        e = act.shape[0]
        if e > self.capacity:  # keep the newest
            sl = slice(e - self.capacity, e)
            obs = {k: v[sl] for k, v in obs.items()}
            next_obs = {k: v[sl] for k, v in next_obs.items()}
            act, rew, term, e = act[sl], rew[sl], term[sl], self.capacity
        idx = (self.ptr + np.arange(e)) % self.capacity
        for team in self.team_shapes:
            self.data[f"obs_{team}"][idx] = obs[team]
            self.data[f"next_obs_{team}"][idx] = next_obs[team]
        self.data["act"][idx] = act
        self.data["rew"][idx] = rew
        self.data["term"][idx] = term
        self.ptr = int((self.ptr + e) % self.capacity)
        self.size = int(min(self.size + e, self.capacity))

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        """A uniform minibatch (with replacement) as a dict of (B, …) arrays (views of one
        gathered block), plus ``joint`` (B, Dx + 2N): every team's observations in
        ``team_shapes`` order, then the joint action; and ``joint_next_obs`` (B, Dx)."""
        idx = self.rng.integers(0, self.size, size=batch_size)
        rows = self._records[idx]
        out = self._views(rows)
        out["term"] = self.data["term"][idx]
        out["joint"] = rows[:, : self._dz]
        out["joint_next_obs"] = rows[:, self._dz : self._dz + self._dx]
        return out

    # checkpointing ---------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Only the filled part of the arrays, the pointers and the generator state."""
        n = self.size
        return {
            "arrays": {k: v[:n].copy() for k, v in self.data.items()},
            "ptr": self.ptr,
            "size": self.size,
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        n = int(state["size"])
        if n > self.capacity:
            raise ValueError(f"buffer holds {n} transitions, capacity is {self.capacity}")
        for k, v in state["arrays"].items():
            if self.data[k].shape[1:] != v.shape[1:]:
                raise ValueError(
                    f"buffer array {k}: shape {v.shape[1:]} != {self.data[k].shape[1:]}"
                )
            self.data[k][:n] = v
        self.ptr, self.size = int(state["ptr"]), n
        self.rng.bit_generator.state = state["rng"]
