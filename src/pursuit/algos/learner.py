"""Both teams' players in one game: learned teams (any of the three algorithms) or scripted.

``Learner.act`` selects every agent's action (with exploration and, for A2-MADDPG, the
state attack while training); ``Learner.update`` runs one update round — one gradient step
per agent of every learned team on a shared minibatch, then the soft target updates.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from torch import nn

from pursuit.algos.losses import TeamBatch, actor_loss, critic_loss, critic_target
from pursuit.algos.networks import BatchedMLP, clip_grad_norm_per_agent, soft_update
from pursuit.algos.perturbations import perturbation_eps, state_attack
from pursuit.algos.views import critic_input, critic_input_dim, with_own
from pursuit.config import ScenarioConfig
from pursuit.errors import NumericalError
from pursuit.runconfig import ALGOS, AlgoSpec, RunConfig

TEAMS = ("pursuer", "evader")


def seed63(ss: np.random.SeedSequence) -> int:
    """A non-negative 63-bit integer seed drawn from a SeedSequence."""
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def obs_scale(cfg: ScenarioConfig, team: str, enabled: bool = True) -> np.ndarray:
    """(D,) multipliers bringing an observation to O(1): velocities / v_max, positions and
    relative positions / arena half-size, readings / L (SPEC §2)."""
    dim = cfg.pursuer_obs_dim if team == "pursuer" else cfg.evader_obs_dim
    if not enabled:
        return np.ones(dim, np.float32)
    t = getattr(cfg, team)
    s = np.full(dim, 1.0 / cfg.half)
    s[:2] = 1.0 / t.max_speed
    s[dim - cfg.sensor_rays :] = 1.0 / t.detect_range
    return s.astype(np.float32)


def _check_finite(loss: torch.Tensor, name: str) -> None:
    """Stop before a non-finite loss reaches any weight (one host sync per loss)."""
    if not bool(torch.isfinite(loss).all()):
        raise NumericalError(name)


class TeamLearner(nn.Module):
    """Actors, critics and their targets for the n agents of one team, batched over agents."""

    idx: torch.Tensor  # (n,) global agent indices (a registered buffer)
    eps: torch.Tensor  # (n, N) adversarial step sizes (a registered buffer)

    def __init__(
        self,
        team: str,
        algo: str,
        spec: AlgoSpec,
        idx: np.ndarray,
        team_of: np.ndarray,
        obs_dim: int,
        obs_dim_all: int,
        run: RunConfig,
        gen: torch.Generator,
    ) -> None:
        super().__init__()
        lc = run.learner
        n, num = len(idx), len(team_of)
        self.team, self.algo, self.spec = team, algo, spec
        self.register_buffer("idx", torch.as_tensor(idx, dtype=torch.long))
        self.actor = BatchedMLP(n, obs_dim, lc.hidden, 2, tanh_out=True, generator=gen)
        d_c = critic_input_dim(spec.view, obs_dim, obs_dim_all, num)
        self.critic = BatchedMLP(n, d_c, lc.hidden, 1, generator=gen)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        eps = perturbation_eps(
            self.idx,
            torch.as_tensor(team_of),
            lc.adv_eps_teammates,
            lc.adv_eps_opponents,
            lc.adv_targets,
        )
        self.register_buffer("eps", eps)
        self.adversarial = spec.adversarial

    def make_optimizers(
        self, run: RunConfig
    ) -> tuple[torch.optim.Optimizer, torch.optim.Optimizer]:
        lc = run.learner
        # Adam is elementwise, so one optimizer over (N, …) tensors equals N separate ones.
        kw: dict[str, Any] = {"foreach": True}
        return (
            torch.optim.Adam(self.actor.parameters(), lr=lc.actor_lr, **kw),
            torch.optim.Adam(self.critic.parameters(), lr=lc.critic_lr, **kw),
        )


class Learner:
    """Every agent's policy in one game, and the update round of the learned teams."""

    def __init__(self, run: RunConfig, seed: int = 0) -> None:
        from pursuit.scripted import make_scripted

        self.run = run
        cfg = run.scenario
        self.device = torch.device(run.train.device)
        self.n = {"pursuer": cfg.num_pursuers, "evader": cfg.num_evaders}
        team_of = np.array([0] * cfg.num_pursuers + [1] * cfg.num_evaders)
        first = {"pursuer": 0, "evader": cfg.num_pursuers}
        self.idx = {t: np.arange(first[t], first[t] + self.n[t]) for t in TEAMS}
        dims = {"pursuer": cfg.pursuer_obs_dim, "evader": cfg.evader_obs_dim}
        d_all = sum(dims[t] * self.n[t] for t in TEAMS)
        self.scale = {
            t: torch.as_tensor(obs_scale(cfg, t, run.learner.scale_obs), device=self.device)
            for t in TEAMS
        }
        # One generator per consumer, from independent SeedSequence children of ``seed``.
        init_ss, noise_ss, scripted_ss = np.random.SeedSequence(int(seed)).spawn(3)
        init_gen = torch.Generator().manual_seed(seed63(init_ss))
        self.noise_gen = torch.Generator(device=self.device).manual_seed(seed63(noise_ss))
        self.scripted_rng = np.random.default_rng(scripted_ss)
        self.teams: dict[str, TeamLearner] = {}
        self.scripted: dict[str, Any] = {}
        self.optim: dict[str, tuple[torch.optim.Optimizer, torch.optim.Optimizer]] = {}
        for t in TEAMS:
            player = run.player(t)
            if player in ALGOS:
                team = TeamLearner(
                    t,
                    player,
                    run.learner.algo_spec(player),
                    self.idx[t],
                    team_of,
                    dims[t],
                    d_all,
                    run,
                    init_gen,
                ).to(self.device)
                self.teams[t] = team
                self.optim[t] = team.make_optimizers(run)
            else:
                self.scripted[t] = make_scripted(player, t, cfg, rng=self.scripted_rng)

    # ------------------------------------------------------------------ acting
    def _scaled(self, obs: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        return {t: torch.as_tensor(obs[t], device=self.device) * self.scale[t] for t in TEAMS}

    @torch.no_grad()
    def act(self, obs: dict[str, np.ndarray], explore: bool = False) -> np.ndarray:
        """(E, N, 2) force commands for observations {team: (E, n, D)} in the paper's units.

        ``explore``: training-time behaviour — Gaussian exploration noise and, for teams
        with the state attack, Algorithm 1's candidate that minimises Q'.
        """
        s = self._scaled(obs)
        acts: dict[str, torch.Tensor] = {}
        for t in TEAMS:
            if t in self.teams:
                acts[t] = self.teams[t].actor(s[t].transpose(0, 1)).transpose(0, 1)
            else:
                acts[t] = torch.as_tensor(
                    self.scripted[t].act(obs[t]), dtype=torch.float32, device=self.device
                )
        if explore:
            clean = torch.cat([acts["pursuer"], acts["evader"]], dim=1)
            x = torch.cat([s["pursuer"].flatten(1), s["evader"].flatten(1)], dim=1)
            for t, team in self.teams.items():
                if team.spec.state_attack:
                    acts[t] = self._attacked_actions(team, s[t], x, clean)
            sigma = self.run.learner.exploration_std
            for t in self.teams:
                noise = torch.randn(acts[t].shape, generator=self.noise_gen, device=self.device)
                acts[t] = (acts[t] + sigma * noise).clamp(-1.0, 1.0)
        return torch.cat([acts["pursuer"], acts["evader"]], dim=1).cpu().numpy()

    def _attacked_actions(
        self, team: TeamLearner, s_team: torch.Tensor, x: torch.Tensor, clean: torch.Tensor
    ) -> torch.Tensor:
        """Algorithm 1 for a team: (E, n, 2) actions of the lowest-Q' observation candidates."""
        lc = self.run.learner
        n, e = s_team.shape[1], s_team.shape[0]

        def q_fn(cand_act: torch.Tensor, c: int) -> torch.Tensor:
            A = clean.repeat(c, 1, 1).unsqueeze(0).expand(n, -1, -1, -1)
            A = with_own(A, cand_act.reshape(n, c * e, 2), team.idx)
            inp = critic_input(team.spec.view, s_team.repeat(c, 1, 1), x.repeat(c, 1), A, team.idx)
            return team.critic_target(inp).reshape(n, c, e)

        _, chosen = state_attack(
            team.actor,
            q_fn,
            s_team.transpose(0, 1),
            lc.attack_candidates,
            lc.attack_std,
            self.noise_gen,
        )
        return chosen.transpose(0, 1)

    # ------------------------------------------------------------------ learning
    def _batch_tensors(self, batch: dict[str, np.ndarray]) -> dict[str, Any]:
        dev = self.device
        obs = {t: torch.as_tensor(batch[f"obs_{t}"], device=dev) * self.scale[t] for t in TEAMS}
        nxt = {
            t: torch.as_tensor(batch[f"next_obs_{t}"], device=dev) * self.scale[t] for t in TEAMS
        }
        with torch.no_grad():
            next_act = []
            for t in TEAMS:
                if t in self.teams:
                    a = self.teams[t].actor_target(nxt[t].transpose(0, 1)).transpose(0, 1)
                else:
                    a = torch.as_tensor(
                        self.scripted[t].act(batch[f"next_obs_{t}"]),
                        dtype=torch.float32,
                        device=dev,
                    )
                next_act.append(a)
        return {
            "obs": obs,
            "next_obs": nxt,
            "x": torch.cat([obs[t].flatten(1) for t in TEAMS], dim=1),
            "x_next": torch.cat([nxt[t].flatten(1) for t in TEAMS], dim=1),
            "act": torch.as_tensor(batch["act"], device=dev),
            "next_act": torch.cat(next_act, dim=1),
            "rew": torch.as_tensor(batch["rew"], device=dev),
            "not_term": 1.0 - torch.as_tensor(batch["term"], device=dev).float(),
        }

    def team_batch(self, t: str, bt: dict[str, Any]) -> TeamBatch:
        return TeamBatch(
            obs=bt["obs"][t],
            next_obs=bt["next_obs"][t],
            x=bt["x"],
            x_next=bt["x_next"],
            act=bt["act"],
            next_act=bt["next_act"],
            rew=bt["rew"][:, self.idx[t]].T,
            not_term=bt["not_term"],
        )

    def update(self, batch: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """One round: for every learned team, a critic step then an actor step per agent
        (all agents at once), then soft target updates. Returns per-agent losses (n,)."""
        lc = self.run.learner
        bt = self._batch_tensors(batch)
        stats: dict[str, torch.Tensor] = {}
        for t, team in self.teams.items():
            b = self.team_batch(t, bt)
            eps = team.eps if team.adversarial else None
            opt_a, opt_c = self.optim[t]
            y = critic_target(team.critic_target, team.spec.view, b, team.idx, lc.gamma, eps)
            lc_k = critic_loss(team.critic, team.spec.view, b, team.idx, y)
            _check_finite(lc_k, f"{t}/critic_loss")
            opt_c.zero_grad(set_to_none=True)
            lc_k.sum().backward()
            clip_grad_norm_per_agent(list(team.critic.parameters()), lc.grad_clip)
            opt_c.step()
            la_k = actor_loss(
                team.actor, team.critic, team.spec.view, b, team.idx, eps, lc.action_reg
            )
            _check_finite(la_k, f"{t}/actor_loss")
            params = list(team.actor.parameters())
            for p, g in zip(params, torch.autograd.grad(la_k.sum(), params)):
                p.grad = g
            clip_grad_norm_per_agent(params, lc.grad_clip)
            opt_a.step()
            stats[f"{t}/critic_loss"] = lc_k.detach()
            stats[f"{t}/actor_loss"] = la_k.detach()
        for team in self.teams.values():
            soft_update(team.actor_target, team.actor, lc.tau)
            soft_update(team.critic_target, team.critic, lc.tau)
        return stats

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "noise_gen": self.noise_gen.get_state(),
            "scripted_rng": self.scripted_rng.bit_generator.state,
        }
        for t, team in self.teams.items():
            opt_a, opt_c = self.optim[t]
            out[t] = {
                "nets": team.state_dict(),
                "opt_actor": opt_a.state_dict(),
                "opt_critic": opt_c.state_dict(),
            }
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.noise_gen.set_state(state["noise_gen"])
        self.scripted_rng.bit_generator.state = state["scripted_rng"]
        for t, team in self.teams.items():
            team.load_state_dict(state[t]["nets"])
            opt_a, opt_c = self.optim[t]
            opt_a.load_state_dict(state[t]["opt_actor"])
            opt_c.load_state_dict(state[t]["opt_critic"])
