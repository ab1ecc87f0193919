"""Both teams' players in one game: learned teams (any algorithm of :mod:`.variants`) or scripted.

``Learner.act`` selects every agent's action (with exploration and, for variants that act on
a perturbed observation, the state attack or the noise while training); ``Learner.update``
runs one update round — one gradient step per agent of every learned team on a shared
minibatch, then the soft target updates.

Storage: the teams whose agents share a layout (observation width and critic view — both
teams of the paper's games, whatever their algorithms, except IMDDPG against a joint
critic) form one *group*, whose networks are single (G, …) tensors; each team's modules
hold views of its rows, so acting, checkpoints and tests see per-team networks while the
round (:mod:`.fused` or :mod:`.autograd`, see :func:`.rounds.choose_round`) runs over all G
agents at once.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from pursuit.algos.autograd import AutogradRound
from pursuit.algos.capabilities import choose_round
from pursuit.algos.fused import FusedRound
from pursuit.algos.networks import BatchedMLP, NetSpec, affine, clip_grads_, soft_update_
from pursuit.algos.perturbations import member_randn, perturbation_eps, state_attack
from pursuit.algos.rounds import GroupRound, RoundInputs
from pursuit.algos.variants import VARIANTS, AlgoSpec
from pursuit.algos.views import critic_input_dim, joint_input, local_input, with_own
from pursuit.config import TEAMS, ScenarioConfig
from pursuit.config.run import LearnerConfig, RunConfig
from pursuit.errors import NumericalError
from pursuit.seeding import learner_seeds

ROUNDS: dict[str, type[GroupRound]] = {"fused": FusedRound, "autograd": AutogradRound}


def obs_scale(cfg: ScenarioConfig, team: str, enabled: bool = True) -> np.ndarray:
    """(D,) multipliers bringing an observation to O(1): velocities / v_max, positions and
    relative positions / arena half-size, readings / L (docs/spec.md §2)."""
    dim = cfg.obs_dim(team)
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
    :class:`pursuit.algos.networks.NetSpec` order."""
    out: list[torch.Tensor] = []
    for k in range(len(mods[0].slots())):
        slots = [m.slots()[k] for m in mods]
        ps = [getattr(mod, name) for mod, name in slots]
        stacked = torch.cat([p.detach() for p in ps]).contiguous()
        start = 0
        for (mod, name), p in zip(slots, ps):
            rows = stacked[start : start + p.shape[0]]
            setattr(mod, name, nn.Parameter(rows, requires_grad=p.requires_grad))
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


def adam_steps(steps: Sequence[tuple[Any, Sequence[torch.Tensor], Sequence[torch.Tensor]]]) -> None:
    """Adam steps of several optimisers at once: (optimiser, its tensors, their gradients).

    Fused optimisers (CPU, CUDA) are stepped by one call of torch's fused Adam kernel over all
    their tensors — the kernel treats each tensor on its own, exactly as ``opt.step()`` would
    (the same kernel and arguments; ``tests/algos/test_learner.py`` holds them equal), without
    ``step()``'s per-call wrapper, which costs ~0.2 ms each. Other optimisers ``step()``.
    """
    fused: list[tuple[torch.optim.Optimizer, Sequence[torch.Tensor], Sequence[torch.Tensor]]] = []
    for opt, params, grads in steps:
        group = opt.param_groups[0]
        if group.get("fused") and not group["amsgrad"] and group["weight_decay"] == 0:
            fused.append((opt, params, grads))
            continue
        for p, g in zip(params, grads):
            p.grad = g
        opt.step()
        for p in params:
            p.grad = None
    by_hyper: dict[tuple[float, float, float, float], list[Any]] = {}
    for opt, params, grads in fused:
        hp = opt.param_groups[0]
        key = (float(hp["lr"]), float(hp["betas"][0]), float(hp["betas"][1]), float(hp["eps"]))
        by_hyper.setdefault(key, []).append((opt, params, grads))
    for (lr, beta1, beta2, eps), entries in by_hyper.items():
        ps = [p for _, params, _ in entries for p in params]
        gs = [g for _, _, grads in entries for g in grads]
        sts = [opt.state[p] for opt, params, _ in entries for p in params]
        steps_t = [st["step"] for st in sts]
        torch._foreach_add_(steps_t, 1)
        torch._fused_adam_(
            ps,
            gs,
            [st["exp_avg"] for st in sts],
            [st["exp_avg_sq"] for st in sts],
            [],
            steps_t,
            amsgrad=False,
            lr=lr,
            beta1=beta1,
            beta2=beta2,
            weight_decay=0.0,
            eps=eps,
            maximize=False,
            grad_scale=None,
            found_inf=None,
        )


def _step(opt: Any, params: list[torch.Tensor], grads: list[torch.Tensor]) -> None:
    """One optimiser's step (a member stack's optimiser steps all its members)."""
    if hasattr(opt, "step_with"):
        opt.step_with(params, grads)
    else:
        adam_steps([(opt, params, grads)])


@dataclass(frozen=True)
class ActingTeam:
    """What training-time acting reads of one learned team, over K members: its variant,
    its agents' global indices ``idx`` (n,), its actor as a function of (K·n, M, ·) inputs,
    and its target critics' network ``critic_net`` with a function returning their tensors
    (read at each call), member-major (member k's agents are rows k·n … (k+1)·n − 1)."""

    spec: AlgoSpec
    idx: torch.Tensor
    actor: Callable[[torch.Tensor], torch.Tensor]  # → (K·n, M, 2) actions
    critic_net: NetSpec
    critic_target: Callable[[], Sequence[torch.Tensor]]  # [W_1 (K·n, H, in), b_1 (K·n, H), …]


def _candidate_q(
    team: ActingTeam, s_team: torch.Tensor, x: torch.Tensor, clean: torch.Tensor
) -> Callable[[torch.Tensor, int], torch.Tensor]:
    """Algorithm 1's scoring for K members' copies of a team: ``q_fn(cand_act (K·n, C, E, 2),
    C)`` → the target critics' Q (K·n, C, E) of each member's true joint observation with
    agent i's action replaced by its candidate's and every other action at its clean value.
    s_team (K, E, n, D), x (K, E, Dx) and clean (K, E, N, 2) as :func:`explore_actions`.

    The candidates differ only in critic i's own action, so its first layer is computed once
    per game on the input with that slot at 0, and each candidate adds its two columns'
    share (two elementwise multiply-adds): C times fewer first-layer products and no
    C-fold copy of the joint observation."""
    k, e, n = s_team.shape[0], s_team.shape[1], s_team.shape[2]
    idx = team.idx.repeat(k)
    A = clean.unsqueeze(1).expand(-1, n, -1, -1, -1).reshape(k * n, e, -1, 2)
    A = with_own(A, torch.zeros(k * n, e, 2, dtype=clean.dtype, device=clean.device), idx)
    if team.spec.view == "joint":  # every critic reads its member's whole x
        xs = x.unsqueeze(1).expand(-1, n, -1, -1).reshape(k * n, e, -1)
        inp, col = joint_input(xs, A), x.shape[-1] + 2 * idx  # own action's first column
    else:  # (E, K·n, D): each critic its own observation
        own = s_team.transpose(0, 1).reshape(e, k * n, -1)
        inp, col = local_input(own, A, idx), torch.full_like(idx, s_team.shape[-1])

    def q_fn(cand_act: torch.Tensor, c: int) -> torch.Tensor:
        params = team.critic_target()
        w, b = params[0], params[1]  # (K·n, H, in), (K·n, H)
        base = affine(w, b, inp).unsqueeze(1)  # (K·n, 1, E, H)
        cols = w.gather(2, torch.stack([col, col + 1], 1)[:, None].expand(-1, w.shape[1], -1))
        wx, wy = cols[:, None, None, :, 0], cols[:, None, None, :, 1]  # (K·n, 1, 1, H)
        h = torch.addcmul(base, cand_act[..., 0:1], wx).addcmul_(cand_act[..., 1:2], wy)
        q = team.critic_net.apply(params, h.reshape(k * n, c * e, -1), affine_done=True)
        return q.reshape(k * n, c, e)

    return q_fn


def explore_actions(
    lc: LearnerConfig,
    teams: Mapping[str, ActingTeam],
    clean: torch.Tensor,
    s: Mapping[str, torch.Tensor],
    attack_gens: Sequence[torch.Generator],
    noise_gens: Sequence[torch.Generator],
) -> torch.Tensor:
    """Training-time actions (K, E, N, 2) of K members at once, from their clean actions
    ``clean`` (K, E, N, 2) at the scaled observations ``s`` {team: (K, E, n, D)}: each learned
    team's acting perturbation (Algorithm 1's lowest-Q' candidate, scored with every other
    agent's action at its clean value, or one noisy copy of the observation;
    σ_s = ``lc.attack_std``, 0 leaves observations as they are), then Gaussian exploration
    noise, clipped to [-1, 1].

    Member k draws from its own ``attack_gens[k]`` and ``noise_gens[k]``, in the order and
    shapes of a single learner (K = 1), and every other operation is per row, so each member
    acts exactly as it would alone — one batched pass for all of them.
    """
    k, e = clean.shape[0], clean.shape[1]
    n_p = s["pursuer"].shape[2]
    acts = {"pursuer": clean[:, :, :n_p], "evader": clean[:, :, n_p:]}
    x = torch.cat([s["pursuer"].flatten(2), s["evader"].flatten(2)], dim=2)  # (K, E, Dx)
    for t, team in teams.items():
        if lc.attack_std <= 0 or team.spec.acting not in ("state_attack", "obs_noise"):
            continue
        n, d = s[t].shape[2], s[t].shape[3]
        obs = s[t].transpose(1, 2).reshape(k * n, e, d)  # (K·n, E, D)
        if team.spec.acting == "state_attack":
            q_fn = _candidate_q(team, s[t], x, clean)
            _, chosen = state_attack(
                team.actor, q_fn, obs, lc.attack_candidates, lc.attack_std, attack_gens
            )
        else:
            noise = member_randn((k * e, n, d), attack_gens, clean.device).view(k, e, n, d)
            noisy = (s[t] + lc.attack_std * noise).transpose(1, 2).reshape(k * n, e, d)
            chosen = team.actor(noisy)
        acts[t] = chosen.view(k, n, e, 2).transpose(1, 2)
    for t in teams:
        shape = acts[t].shape
        noise = member_randn((k * shape[1], *shape[2:]), noise_gens, clean.device).view(shape)
        acts[t] = (acts[t] + lc.exploration_std * noise).clamp(-1.0, 1.0)
    return torch.cat([acts["pursuer"], acts["evader"]], dim=2)


class TeamLearner(nn.Module):
    """Actors, critics and their targets for the n agents of one team, batched over agents."""

    idx: torch.Tensor  # (n,) global agent indices (a registered buffer)
    eps: torch.Tensor  # (n, N) adversarial step sizes, 0 unless adversarial (a buffer)

    def __init__(
        self,
        team: str,
        algo: str,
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
        self.team, self.algo = team, algo
        self.spec: AlgoSpec = VARIANTS[algo]
        self.register_buffer("idx", torch.as_tensor(idx, dtype=torch.long))
        a_spec = NetSpec((obs_dim, *lc.actor_hidden, 2), lc.activation, lc.layer_norm)
        self.actor = BatchedMLP(n, a_spec, tanh_out=True, generator=gen)
        d_c = critic_input_dim(self.spec.view, obs_dim, obs_dim_all, num)
        c_spec = NetSpec((d_c, *lc.critic_hidden, 1), lc.activation, lc.layer_norm)
        self.critic = BatchedMLP(n, c_spec, generator=gen)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        eps = perturbation_eps(
            self.idx,
            torch.as_tensor(team_of),
            lc.adv_eps_teammates,
            lc.adv_eps_opponents,
            lc.adv_targets,
        )
        self.register_buffer("eps", eps if self.spec.adversarial else torch.zeros_like(eps))
        # ε = 0 everywhere perturbs nothing: the round then skips the adversarial step.
        self.adversarial = bool(self.eps.abs().sum() > 0)


class Learner:
    """Every agent's policy in one game, and the update round of the learned teams."""

    def __init__(self, run: RunConfig, seed: int = 0) -> None:
        from pursuit.policies.scripted import make_scripted

        self.run = run
        cfg = run.scenario
        self.device = torch.device(run.train.device)
        self.round, self.round_reason = choose_round(run.learner)
        self.n = {"pursuer": cfg.num_pursuers, "evader": cfg.num_evaders}
        team_of = np.array([0] * cfg.num_pursuers + [1] * cfg.num_evaders)
        first = {"pursuer": 0, "evader": cfg.num_pursuers}
        self.idx = {t: np.arange(first[t], first[t] + self.n[t]) for t in TEAMS}
        dims = {t: cfg.obs_dim(t) for t in TEAMS}
        d_all = sum(dims[t] * self.n[t] for t in TEAMS)
        self.scale = {
            t: torch.as_tensor(obs_scale(cfg, t, run.learner.scale_obs), device=self.device)
            for t in TEAMS
        }
        # One generator per consumer (pursuit.seeding).
        seeds = learner_seeds(seed)
        init_gen = torch.Generator().manual_seed(seeds.init)
        self.noise_gen = torch.Generator(device=self.device).manual_seed(seeds.noise)
        self.attack_gen = torch.Generator(device=self.device).manual_seed(seeds.attack)
        self.scripted_rng = np.random.default_rng(seeds.scripted)
        self.teams: dict[str, TeamLearner] = {}
        self.scripted: dict[str, Any] = {}
        for t in TEAMS:
            player = run.player(t)
            if player in VARIANTS:
                self.teams[t] = TeamLearner(
                    t, player, self.idx[t], team_of, dims[t], d_all, run, init_gen
                ).to(self.device)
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

    def _make_groups(self, dims: dict[str, int]) -> list[GroupRound]:
        lc, num = self.run.learner, sum(self.n.values())
        by_layout: dict[tuple[str, int], list[str]] = {}
        for t, team in self.teams.items():  # in TEAMS order: a group's rows are contiguous
            by_layout.setdefault((team.spec.view, dims[t]), []).append(t)
        obs_start = {"pursuer": 0, "evader": dims["pursuer"] * self.n["pursuer"]}
        groups: list[GroupRound] = []
        for (_, d), teams in by_layout.items():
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
            g = ROUNDS[self.round](
                members[0].spec.view,
                rows,
                obs_rows,
                d,
                eps=eps,
                num_agents=num,
                actor_spec=members[0].actor.spec,
                critic_spec=members[0].critic.spec,
                actor=nets["actor"],
                critic=nets["critic"],
                actor_target=nets["actor_target"],
                critic_target=nets["critic_target"],
            )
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

        ``explore``: training-time behaviour — Gaussian exploration noise and, for variants
        that act on a perturbed observation, Algorithm 1's lowest-Q' candidate or one noisy
        copy (σ_s = ``learner.attack_std``; σ_s = 0 leaves the observation as it is).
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
        clean = torch.cat([acts["pursuer"], acts["evader"]], dim=1)
        return (self.explore(clean, s) if explore else clean).cpu().numpy()

    def explore(self, clean: torch.Tensor, s: dict[str, torch.Tensor]) -> torch.Tensor:
        """Training-time actions (E, N, 2) from the clean ones ``clean`` (E, N, 2) at the scaled
        observations ``s`` {team: (E, n, D)}: :func:`explore_actions` for this one learner."""
        teams = {
            t: ActingTeam(
                team.spec, team.idx, team.actor, team.critic_target.spec, team.critic_target.tensors
            )
            for t, team in self.teams.items()
        }
        out = explore_actions(
            self.run.learner,
            teams,
            clean.unsqueeze(0),
            {t: v.unsqueeze(0) for t, v in s.items()},
            [self.attack_gen],
            [self.noise_gen],
        )
        return out[0]

    # ------------------------------------------------------------------ learning
    def round_inputs(self, batch: dict[str, np.ndarray]) -> RoundInputs:
        """A sampled minibatch as this learner's groups read it (one member)."""
        return round_inputs([self], [batch], self.groups)

    @torch.no_grad()
    def update(self, batch: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """One round: for every learned agent, a critic step then an actor step (all agents
        of a group at once), then soft target updates. Returns per-agent losses (n,)."""
        return update_groups(self.groups, self.round_inputs(batch), self.run.learner)[0]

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
            "attack_gen": self.attack_gen.get_state(),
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
        self.attack_gen.set_state(state["attack_gen"])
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


# ------------------------------------------------------------------ rounds of K members
def round_inputs(
    learners: Sequence[Learner],
    batches: Sequence[dict[str, np.ndarray]],
    groups: Sequence[GroupRound],
) -> RoundInputs:
    """One sampled minibatch per member as ``groups`` read them: feature-major, scaled, with
    every agent's target action at the next observation (learned teams through ``groups``,
    scripted teams acting on it with their member's generator). ``learners`` are the K
    members (one config, different seeds); ``batches`` their minibatches."""
    lrn = learners[0]
    dev = lrn.device
    k, b = len(batches), batches[0]["act"].shape[0]
    n_all = sum(lrn.n.values())

    def stacked(parts: list[str], scale: torch.Tensor) -> torch.Tensor:
        """The members' arrays side by side, scaled, transposed: (K, width, B)."""
        raw = np.stack(
            [np.concatenate([bt[p].reshape(b, -1) for p in parts], axis=1) for bt in batches]
            if len(parts) > 1
            else [bt[parts[0]].reshape(b, -1) for bt in batches]
        )
        t = torch.as_tensor(raw, device=dev)
        out = torch.empty(k, t.shape[2], b, device=dev)
        return torch.mul(t.transpose(1, 2), scale.view(1, -1, 1), out=out)

    obs = [f"obs_{t}" for t in TEAMS]
    dz = lrn.z_scale.shape[0]
    dx = dz - 2 * n_all
    # ReplayBuffer.sample hands these blocks out whole (teams in TEAMS order).
    fast = "joint" in batches[0] and batches[0]["joint"].shape[1] == dz
    zT = stacked(["joint"] if fast else [*obs, "act"], lrn.z_scale)
    xnT = stacked(["joint_next_obs"] if fast else [f"next_{o}" for o in obs], lrn.z_scale[:dx])
    group_of = {t: g for g in groups for t in g.teams}
    pieces: list[torch.Tensor] = []
    done: set[int] = set()
    for t in TEAMS:
        if t in group_of:
            g = group_of[t]
            if id(g) not in done:  # a group's teams are consecutive in TEAMS order
                done.add(id(g))
                pieces.append(g.act_target(xnT).reshape(k, -1, b))
        else:
            acts = [m.scripted[t].act(bt[f"next_obs_{t}"]) for m, bt in zip(learners, batches)]
            a = torch.as_tensor(np.stack(acts), dtype=torch.float32, device=dev)
            pieces.append(a.reshape(k, b, -1).transpose(1, 2))
    rew = torch.as_tensor(np.stack([bt["rew"] for bt in batches]), device=dev)
    term = torch.as_tensor(np.stack([bt["term"] for bt in batches]), device=dev)
    return RoundInputs(
        zT=zT,
        xT=zT[:, :dx],
        aT=zT[:, dx:],
        xnT=xnT,
        anT=torch.cat(pieces, dim=1) if len(pieces) > 1 else pieces[0],
        rew=rew.transpose(1, 2).contiguous(),
        not_term=1.0 - term.float(),
    )


def _check(g: GroupRound, loss: torch.Tensor, norms: torch.Tensor, what: str) -> None:
    """Stop before a non-finite loss or gradient reaches any weight (one host sync); the
    message names the team (and the member, in a batch of several)."""
    if bool(torch.isfinite(loss.sum() + norms.sum())):
        return
    bad = (~torch.isfinite(loss + norms)).view(g.members, g.group_size)
    member, row = (int(v) for v in torch.nonzero(bad)[0])
    team = next((t for t, sl in g.team_rows.items() if sl.start <= row < sl.stop), g.teams[0])
    where = f"member {member} " if g.members > 1 else ""
    raise NumericalError(f"{where}{team}/{what}")


def update_groups(
    groups: Sequence[GroupRound], inp: RoundInputs, lc: Any
) -> list[dict[str, torch.Tensor]]:
    """One update round of every group (a critic step, then an actor step, then the soft
    target updates): the round both a single learner and a batch of members run. Returns
    each member's per-agent losses {team/critic_loss|actor_loss: (n,)}."""
    k = groups[0].members if groups else 1
    losses: list[dict[str, torch.Tensor]] = [{} for _ in range(k)]
    for g in groups:
        loss_c, grads = g.critic_grads(inp, lc.gamma)
        _check(g, loss_c, clip_grads_(grads, lc.grad_clip_norm, lc.grad_clip), "critic_loss")
        _step(g.opt_critic, g.critic, grads)
        loss_a, grads = g.actor_grads(inp, lc.action_reg)
        _check(g, loss_a, clip_grads_(grads, lc.grad_clip_norm, lc.grad_clip), "actor_loss")
        _step(g.opt_actor, g.actor, grads)
        for m in range(k):
            for t, sl in g.team_rows.items():
                rows = slice(m * g.group_size + sl.start, m * g.group_size + sl.stop)
                losses[m][f"{t}/critic_loss"] = loss_c[rows]
                losses[m][f"{t}/actor_loss"] = loss_a[rows]
    for g in groups:
        soft_update_(g.actor_target, g.actor, lc.tau)
        soft_update_(g.critic_target, g.critic, lc.tau)
    order = [t for t in TEAMS if any(t in g.teams for g in groups)]
    return [
        {f"{t}/{w}": m[f"{t}/{w}"] for t in order for w in ("critic_loss", "actor_loss")}
        for m in losses
    ]
