"""K learners of one configuration (K seeds) trained as one: each group's networks stacked,
member-major, on the agent axis, so that one update round and one forward pass serve every
member.

Each member stays an ordinary :class:`~pursuit.algos.learner.Learner` — its own generators,
scripted players, per-team modules, optimiser state and checkpoints — but its tensors become
views of the stack, so whatever the stack computes is the member's state, and a member's
``state_dict``/``load_state_dict`` read and write the stack. Every operation of the stacked
round is per agent, or per member (one matmul per member where a member's critics share
their input), so member k computes, bit for bit, what the single run of its seed computes
(``tests/training/test_batch.py`` holds it to that).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from pursuit.algos.learner import (
    NETS,
    ROUNDS,
    ActingTeam,
    Learner,
    _adam,
    adam_steps,
    explore_actions,
    round_inputs,
    update_groups,
)
from pursuit.algos.rounds import GroupRound, RoundInputs
from pursuit.config import TEAMS, to_dict


def _same_run_but_seed(learners: Sequence[Learner]) -> None:
    def key(lrn: Learner) -> dict[str, Any]:
        d = to_dict(lrn.run)
        d["train"] = {k: v for k, v in d["train"].items() if k != "seed"}
        return d

    first = key(learners[0])
    for lrn in learners[1:]:
        if key(lrn) != first:
            raise ValueError("a member stack needs one run configuration (seeds may differ)")


def _stacked(nets: list[list[torch.Tensor]]) -> list[torch.Tensor]:
    """The members' tensors of one network, concatenated tensor by tensor (member-major)."""
    return [torch.cat(ts).contiguous() for ts in zip(*nets)]


class MemberAdam:
    """The stack's optimiser for one network: a step of each member's own Adam on its rows.

    torch's fused Adam treats a tensor's last few elements (its vector width's remainder) on a
    scalar path that rounds differently, so a stacked tensor stepped whole would round some of
    a member's elements unlike the member alone (measured: 1 ulp in ``exp_avg_sq`` of the
    (G, 1) critic output bias). Each member's optimiser steps its views as tensors of their
    own, exactly as in a single run; the members' checkpoints hold those optimisers' state.
    """

    def __init__(
        self,
        stacked: list[torch.Tensor],
        per_member: list[torch.optim.Optimizer],
        rows: list[slice],
    ) -> None:
        self.stacked, self.per_member, self.rows = stacked, per_member, rows

    def step_with(self, stacked: list[torch.Tensor], grads: list[torch.Tensor]) -> None:
        """Step every member's optimiser with its rows of the stacked gradients ``grads``
        (one fused-Adam call for all of them: it steps each tensor on its own)."""
        adam_steps(
            [
                (opt, opt.param_groups[0]["params"], [g[rows] for g in grads])
                for opt, rows in zip(self.per_member, self.rows)
            ]
        )


CPU_CHUNK = 3
"""Members per update round on a CPU (see :class:`MemberStack`)."""


class MemberStack:
    """The members' groups stacked (:attr:`groups`, with ``members = K``), batched acting and
    the shared update round. ``members[k]`` is member k's Learner.

    ``chunk``: the update round runs over up to this many members at a time (views of the
    stack). Default (``None``): :data:`CPU_CHUNK` on a CPU, all K elsewhere. On a CPU a round
    at the paper's sizes is matmul-bound, and the activations of many members outgrow the
    cores' caches (measured on 2 cores: 10 members in one round took longer than 10 single
    rounds, 3 at a time less; ``benchmarks/train_throughput.py``), so a few members per
    round do best there; on a GPU, all of them. The chunking never changes a result.
    """

    def __init__(self, learners: Sequence[Learner], chunk: int | None = None) -> None:
        _same_run_but_seed(learners)
        self.members = list(learners)
        lead = self.members[0]
        self.run, self.device, self.k = lead.run, lead.device, len(self.members)
        self.groups = [self._stack(j) for j in range(len(lead.groups))]
        if chunk is None:
            chunk = CPU_CHUNK if self.device.type == "cpu" else self.k
        size = max(1, min(int(chunk), self.k))
        self.chunks = [
            (
                k0,
                min(k0 + size, self.k),
                [self._chunk(g, k0, min(k0 + size, self.k)) for g in self.groups],
            )
            for k0 in range(0, self.k, size)
        ]
        self.acting = self._acting_teams()

    def _acting_teams(self) -> dict[str, ActingTeam]:
        """Each learned team's actor and target critic over every member's rows of it (the
        stack's tensors, read at each call), for :func:`explore_actions`."""
        lead = self.members[0]
        by_team = {t: self._acting_team(g, t) for g in self.groups for t in g.teams}
        return {t: by_team[t] for t in lead.teams}  # the learner's team order

    def _acting_team(self, g: GroupRound, t: str) -> ActingTeam:
        k, sl = self.k, g.team_rows[t]

        def rows(ts: list[torch.Tensor]) -> list[torch.Tensor]:
            return [p.view(k, g.group_size, *p.shape[1:])[:, sl].flatten(0, 1) for p in ts]

        def actor(x: torch.Tensor) -> torch.Tensor:
            return torch.tanh(g.actor_spec.apply(rows(g.actor), x))

        team = self.members[0].teams[t]
        return ActingTeam(team.spec, team.idx, actor, g.critic_spec, lambda: rows(g.critic_target))

    def _chunk(self, sg: GroupRound, k0: int, k1: int) -> GroupRound:
        """Members k0 … k1 − 1 of the stacked group ``sg``, as a group of their own (views)."""
        if (k0, k1) == (0, self.k):
            return sg
        g = sg.group_size
        rows = slice(k0 * g, k1 * g)
        views = {name: [t[rows] for t in getattr(sg, name)] for name in NETS}
        c = sg.rebuilt(
            members=k1 - k0,
            eps=None if sg.eps is None else sg.eps[rows],
            actor=views["actor"],
            critic=views["critic"],
            actor_target=views["actor_target"],
            critic_target=views["critic_target"],
        )
        c.teams, c.team_rows = sg.teams, sg.team_rows
        member_rows = [slice(m * g, (m + 1) * g) for m in range(k1 - k0)]
        c.opt_actor = MemberAdam(c.actor, sg.opt_actor.per_member[k0:k1], member_rows)
        c.opt_critic = MemberAdam(c.critic, sg.opt_critic.per_member[k0:k1], member_rows)
        return c

    def _stack(self, j: int) -> GroupRound:
        k = self.k
        parts = [m.groups[j] for m in self.members]
        g0 = parts[0]
        nets = {name: _stacked([getattr(p, name) for p in parts]) for name in NETS}
        eps = None if g0.eps is None else torch.cat([p.eps for p in parts if p.eps is not None])
        sg = ROUNDS[g0.name](
            g0.view,
            g0.rows,
            g0.obs_rows,
            g0.obs_dim,
            eps=eps,
            num_agents=g0.two_n // 2,
            actor_spec=g0.actor_spec,
            critic_spec=g0.critic_spec,
            members=k,
            actor=nets["actor"],
            critic=nets["critic"],
            actor_target=nets["actor_target"],
            critic_target=nets["critic_target"],
        )
        sg.teams, sg.team_rows = list(g0.teams), dict(g0.team_rows)
        rows = [slice(m * g0.group_size, (m + 1) * g0.group_size) for m in range(k)]
        for member, r in zip(self.members, rows):
            self._repoint(member, j, sg, r)
        opts = [(m.groups[j].opt_actor, m.groups[j].opt_critic) for m in self.members]
        sg.opt_actor = MemberAdam(sg.actor, [o[0] for o in opts], rows)
        sg.opt_critic = MemberAdam(sg.critic, [o[1] for o in opts], rows)
        return sg

    @staticmethod
    def _repoint(member: Learner, j: int, sg: GroupRound, rows: slice) -> None:
        """Make member's group j, its teams' modules and its optimisers' tensors views of the
        stack's ``rows`` (carrying over their values and Adam moments)."""
        old = member.groups[j]
        views = {name: [t[rows] for t in getattr(sg, name)] for name in NETS}
        g = old.rebuilt(
            actor=views["actor"],
            critic=views["critic"],
            actor_target=views["actor_target"],
            critic_target=views["critic_target"],
        )
        g.teams, g.team_rows = old.teams, old.team_rows
        lc = member.run.learner
        for which, lr in (("actor", lc.actor_lr), ("critic", lc.critic_lr)):
            opt = _adam(views[which], lr)
            old_opt = getattr(old, f"opt_{which}")
            for v, p in zip(views[which], getattr(old, which)):
                for key, val in old_opt.state[p].items():
                    opt.state[v][key].copy_(val)
            setattr(g, f"opt_{which}", opt)
        member.groups[j] = g
        for t in g.teams:
            sl = g.team_rows[t]
            for name in NETS:
                module = getattr(member.teams[t], name)
                for (mod, attr), v in zip(module.slots(), views[name]):
                    req = getattr(mod, attr).requires_grad
                    setattr(mod, attr, nn.Parameter(v[sl], requires_grad=req))
            member.group_of[t] = g
            member.optim[t] = (g.opt_actor, g.opt_critic)

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, obs: dict[str, np.ndarray], explore: bool = False) -> np.ndarray:
        """(K·E, N, 2) force commands for the members' observations {team: (K·E, n, D)}
        (member k's envs are rows k·E … (k+1)·E − 1), as each member's ``Learner.act``."""
        lead, k = self.members[0], self.k
        e = obs[TEAMS[0]].shape[0] // k
        s = {t: torch.as_tensor(obs[t], device=self.device) * lead.scale[t] for t in TEAMS}
        acts: dict[str, torch.Tensor] = {}  # team → (K, E, n, 2)
        for g in self.groups:
            x = torch.cat([s[t].view(k, e, lead.n[t], -1) for t in g.teams], dim=2)
            x = x.transpose(1, 2).reshape(g.size, e, -1)  # (K·G, E, D)
            y = torch.tanh(g.actor_spec.apply(g.actor, x)).view(k, g.group_size, e, 2)
            for t in g.teams:
                acts[t] = y[:, g.team_rows[t]].transpose(1, 2)
        for t in TEAMS:
            if t not in lead.teams:
                per = [
                    m.scripted[t].act(obs[t][i * e : (i + 1) * e])
                    for i, m in enumerate(self.members)
                ]
                acts[t] = torch.as_tensor(np.stack(per), dtype=torch.float32, device=self.device)
        out = torch.cat([acts["pursuer"], acts["evader"]], dim=2)  # (K, E, N, 2)
        if explore:  # one batched pass; each member draws from its own generators
            out = explore_actions(
                self.run.learner,
                self.acting,
                out,
                {t: s[t].view(k, e, lead.n[t], -1) for t in TEAMS},
                [m.attack_gen for m in self.members],
                [m.noise_gen for m in self.members],
            )
        return out.reshape(k * e, -1, 2).cpu().numpy()

    # ------------------------------------------------------------------ learning
    @torch.no_grad()
    def update(self, batches: Sequence[dict[str, np.ndarray]]) -> list[dict[str, torch.Tensor]]:
        """One round for every member, member k on ``batches[k]``; each member's losses."""
        inp = round_inputs(self.members, batches, self.groups)
        losses: list[dict[str, torch.Tensor]] = []
        for k0, k1, groups in self.chunks:
            part = RoundInputs(*(getattr(inp, f.name)[k0:k1] for f in dataclasses.fields(inp)))
            losses += update_groups(groups, part, self.run.learner)
        return losses
