"""Both teams' players in one game: learned teams (any of the three algorithms) or scripted.

``Learner.act`` selects every agent's action (with exploration and, for A2-MADDPG, the
state attack while training); ``Learner.update`` runs one update round — one gradient step
per agent of every learned team on a shared minibatch, then the soft target updates.

Storage: the teams whose agents share a layout (observation width and critic view — both
teams of the paper's games, whatever their algorithms, except IMDDPG against a joint
critic) form one *group*, whose networks are single (G, …) tensors; each team's modules
hold views of its rows, so acting, checkpoints and tests see per-team networks while the
round (:mod:`pursuit.algos.fused`) runs over all G agents at once.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from torch import nn

from pursuit.algos.fused import GroupNets, RoundInputs
from pursuit.algos.networks import BatchedMLP, clip_per_agent_
from pursuit.algos.perturbations import perturbation_eps, state_attack
from pursuit.algos.views import critic_input, critic_input_dim, with_own
from pursuit.config import ScenarioConfig
from pursuit.config.run import ALGOS, AlgoSpec, RunConfig
from pursuit.errors import NumericalError
from pursuit.training.allocator import retain_freed_memory

TEAMS = ("pursuer", "evader")


def seed63(ss: np.random.SeedSequence) -> int:
    """A non-negative 63-bit integer seed drawn from a SeedSequence."""
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def obs_scale(cfg: ScenarioConfig, team: str, enabled: bool = True) -> np.ndarray:
    """(D,) multipliers bringing an observation to O(1): velocities / v_max, positions and
    relative positions / arena half-size, readings / L (docs/spec.md §2)."""
    dim = cfg.pursuer_obs_dim if team == "pursuer" else cfg.evader_obs_dim
    if not enabled:
        return np.ones(dim, np.float32)
    t = getattr(cfg, team)
    s = np.full(dim, 1.0 / cfg.half)
    s[:2] = 1.0 / t.max_speed
    s[dim - cfg.sensor_rays :] = 1.0 / t.detect_range
    return s.astype(np.float32)


NETS = ("actor", "critic", "actor_target", "critic_target")


def _share(mods: list[BatchedMLP]) -> list[torch.Tensor]:
    """Stack the same-shaped networks of several teams into one (G, …) tensor per parameter,
    and make each team's parameters views of its rows. Returns the stacked tensors in
    :data:`pursuit.algos.fused.Net` order."""
    out: list[torch.Tensor] = []
    for i in range(len(mods[0].layers)):
        for name in ("weight", "bias"):
            ps = [getattr(m.layers[i], name) for m in mods]
            stacked = torch.cat([p.detach() for p in ps]).contiguous()
            start = 0
            for m, p in zip(mods, ps):
                rows = stacked[start : start + p.shape[0]]
                setattr(m.layers[i], name, nn.Parameter(rows, requires_grad=p.requires_grad))
                start += p.shape[0]
            out.append(stacked)
    return out


def _adam(params: list[torch.Tensor], lr: float) -> torch.optim.Optimizer:
    """Adam over (G, …) tensors (elementwise, so it equals G separate ones), its state made
    up front so that checkpoints always hold it."""
    dev = params[0].device
    opt = torch.optim.Adam(params, lr=lr, fused=dev.type in ("cpu", "cuda"))
    for p in params:
        opt.state[p] = {
            "step": torch.zeros((), dtype=torch.float32, device=dev),
            "exp_avg": torch.zeros_like(p),
            "exp_avg_sq": torch.zeros_like(p),
        }
    return opt


def _step(
    opt: torch.optim.Optimizer, params: list[torch.Tensor], grads: list[torch.Tensor]
) -> None:
    for p, g in zip(params, grads):
        p.grad = g
    opt.step()
    for p in params:
        p.grad = None


class Group(GroupNets):
    """A :class:`GroupNets` with the teams it holds and their optimisers."""

    teams: list[str]
    team_rows: dict[str, slice]
    opt_actor: torch.optim.Optimizer
    opt_critic: torch.optim.Optimizer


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


class Learner:
    """Every agent's policy in one game, and the update round of the learned teams."""

    def __init__(self, run: RunConfig, seed: int = 0) -> None:
        from pursuit.policies.scripted import make_scripted

        retain_freed_memory()  # process-wide: see pursuit.training.allocator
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
            else:
                self.scripted[t] = make_scripted(player, t, cfg, rng=self.scripted_rng)
        # What a joint critic's input is multiplied by: observation scales, then 1 for actions.
        self.z_scale = torch.cat(
            [self.scale[t].repeat(self.n[t]) for t in TEAMS]
            + [torch.ones(2 * sum(self.n.values()), device=self.device)]
        )
        self.groups = self._make_groups(dims)
        self.group_of = {t: g for g in self.groups for t in g.teams}
        # Each team's (actor, critic) optimisers: those of its group.
        self.optim = {t: (g.opt_actor, g.opt_critic) for t, g in self.group_of.items()}

    def _make_groups(self, dims: dict[str, int]) -> list[Group]:
        lc, num = self.run.learner, sum(self.n.values())
        by_layout: dict[tuple[str, int], list[str]] = {}
        for t, team in self.teams.items():  # in TEAMS order: a group's rows are contiguous
            by_layout.setdefault((team.spec.view, dims[t]), []).append(t)
        obs_start = {"pursuer": 0, "evader": dims["pursuer"] * self.n["pursuer"]}
        groups: list[Group] = []
        for (view, d), teams in by_layout.items():
            members = [self.teams[t] for t in teams]
            nets = {k: _share([getattr(m, k) for m in members]) for k in NETS}
            eps: torch.Tensor | None = None
            if any(m.adversarial for m in members):
                eps = torch.cat(
                    [m.eps if m.adversarial else torch.zeros_like(m.eps) for m in members]
                )
            first, last = teams[0], teams[-1]
            rows = (int(self.idx[first][0]), int(self.idx[last][-1]) + 1)
            obs_rows = (obs_start[first], obs_start[last] + d * self.n[last])
            g = Group(view, rows, obs_rows, d, eps=eps, num_agents=num, **nets)
            g.teams = teams
            g.team_rows = {
                t: slice(int(self.idx[t][0]) - rows[0], int(self.idx[t][-1]) + 1 - rows[0])
                for t in teams
            }
            g.opt_actor = _adam(g.actor, lc.actor_lr)
            g.opt_critic = _adam(g.critic, lc.critic_lr)
            groups.append(g)
        return groups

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
    def round_inputs(self, batch: dict[str, np.ndarray]) -> RoundInputs:
        """A sampled minibatch as the groups read it: feature-major, scaled, with every
        agent's target action at the next observation (scripted teams act on it)."""
        dev = self.device
        b = batch["act"].shape[0]

        def stacked(parts: list[str], scale: torch.Tensor) -> torch.Tensor:
            """The batch's arrays side by side, scaled, transposed: (width, B)."""
            blocks = [torch.as_tensor(batch[k], device=dev).reshape(b, -1) for k in parts]
            raw = torch.cat(blocks, dim=1) if len(blocks) > 1 else blocks[0]
            out = torch.empty(raw.shape[1], b, device=dev)
            return torch.mul(raw.t(), scale.unsqueeze(1), out=out)

        obs = [f"obs_{t}" for t in TEAMS]
        dz = self.z_scale.shape[0]
        dx = dz - 2 * sum(self.n.values())
        # ReplayBuffer.sample hands these blocks out whole (teams in TEAMS order).
        fast = "joint" in batch and batch["joint"].shape[1] == dz
        zT = stacked(["joint"] if fast else [*obs, "act"], self.z_scale)
        xnT = stacked(["joint_next_obs"] if fast else [f"next_{k}" for k in obs], self.z_scale[:dx])
        pieces: list[torch.Tensor] = []
        done: set[int] = set()
        for t in TEAMS:
            if t in self.teams:
                g = self.group_of[t]
                if id(g) not in done:  # a group's teams are consecutive in TEAMS order
                    done.add(id(g))
                    pieces.append(g.act_target(xnT).reshape(-1, b))
            else:
                a = self.scripted[t].act(batch[f"next_obs_{t}"])
                pieces.append(
                    torch.as_tensor(a, dtype=torch.float32, device=dev).reshape(b, -1).t()
                )
        return RoundInputs(
            zT=zT,
            xT=zT[:dx],
            aT=zT[dx:],
            xnT=xnT,
            anT=torch.cat(pieces, dim=0) if len(pieces) > 1 else pieces[0],
            rew=torch.as_tensor(batch["rew"], device=dev).t(),
            not_term=1.0 - torch.as_tensor(batch["term"], device=dev).float(),
        )

    @staticmethod
    def _check(g: Group, loss: torch.Tensor, norms: torch.Tensor, what: str) -> None:
        """Stop before a non-finite loss or gradient reaches any weight (one host sync)."""
        if not bool(torch.isfinite(loss.sum() + norms.sum())):
            for t, sl in g.team_rows.items():
                if not bool(torch.isfinite(loss[sl].sum() + norms[sl].sum())):
                    raise NumericalError(f"{t}/{what}")
            raise NumericalError(f"{g.teams[0]}/{what}")

    @torch.no_grad()
    def update(self, batch: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """One round: for every learned agent, a critic step then an actor step (all agents
        of a group at once), then soft target updates. Returns per-agent losses (n,)."""
        lc = self.run.learner
        inp = self.round_inputs(batch)
        losses: dict[str, torch.Tensor] = {}
        for g in self.groups:
            loss_c, grads = g.critic_grads(inp, lc.gamma)
            self._check(g, loss_c, clip_per_agent_(grads, lc.grad_clip), "critic_loss")
            _step(g.opt_critic, g.critic, grads)
            loss_a, grads = g.actor_grads(inp, lc.action_reg)
            self._check(g, loss_a, clip_per_agent_(grads, lc.grad_clip), "actor_loss")
            _step(g.opt_actor, g.actor, grads)
            for t, sl in g.team_rows.items():
                losses[f"{t}/critic_loss"] = loss_c[sl]
                losses[f"{t}/actor_loss"] = loss_a[sl]
        for g in self.groups:
            torch._foreach_lerp_(g.actor_target, g.actor, lc.tau)
            torch._foreach_lerp_(g.critic_target, g.critic, lc.tau)
        return {
            f"{t}/{k}": losses[f"{t}/{k}"]
            for t in self.teams
            for k in ("critic_loss", "actor_loss")
        }

    def optimizer_state(self, t: str) -> dict[str, dict[str, Any]]:
        """Team ``t``'s rows of its group's Adam state: {"actor"|"critic": {"step": float,
        "exp_avg": [tensor, …], "exp_avg_sq": [tensor, …]}} (views, in parameter order)."""
        g = self.group_of[t]
        sl = g.team_rows[t]
        out: dict[str, dict[str, Any]] = {}
        for which, opt, params in (
            ("actor", g.opt_actor, g.actor),
            ("critic", g.opt_critic, g.critic),
        ):
            st = [opt.state[p] for p in params]
            out[which] = {
                "step": float(st[0]["step"]),
                "exp_avg": [s["exp_avg"][sl] for s in st],
                "exp_avg_sq": [s["exp_avg_sq"][sl] for s in st],
            }
        return out

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Every tensor and generator of the learner, per team (copies, not views)."""
        out: dict[str, Any] = {
            "noise_gen": self.noise_gen.get_state(),
            "scripted_rng": self.scripted_rng.bit_generator.state,
        }
        for t, team in self.teams.items():
            adam = self.optimizer_state(t)
            for st in adam.values():
                for k in ("exp_avg", "exp_avg_sq"):
                    st[k] = [v.clone() for v in st[k]]
            out[t] = {"nets": {k: v.clone() for k, v in team.state_dict().items()}, "adam": adam}
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.noise_gen.set_state(state["noise_gen"])
        self.scripted_rng.bit_generator.state = state["scripted_rng"]
        for t, team in self.teams.items():
            team.load_state_dict(state[t]["nets"])
            g = self.group_of[t]
            for which, opt, params in (
                ("actor", g.opt_actor, g.actor),
                ("critic", g.opt_critic, g.critic),
            ):
                saved = state[t]["adam"][which]
                for i, p in enumerate(params):
                    st = opt.state[p]
                    st["step"].fill_(saved["step"])
                    for k in ("exp_avg", "exp_avg_sq"):
                        st[k][g.team_rows[t]].copy_(saved[k][i])
