"""What both update rounds share: the minibatch as every group reads it, and a group's layout.

A *group* is a set of G agents (contiguous global indices) whose networks have one layout —
the same observation width and critic view — so that each of its networks is one list of
(G, …) tensors (:class:`pursuit.algos.networks.NetSpec` order). A group may also hold the
same agents of K independent *members* (the runs of K seeds trained together,
:mod:`pursuit.algos.stack`): its tensors then have K·G rows, member-major, and every input has
a leading member axis, each member reading its own minibatch. A single run is K = 1. Both
rounds (:mod:`.fused`, :mod:`.autograd`) compute, for a group, the critics' and the actors'
losses and gradients (Eq 14–16; for A2-MADDPG Eq 28–32); the learner applies the same
clipping, Adam step and soft update to either.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch

from pursuit.algos.losses import Batch
from pursuit.algos.networks import NetSpec
from pursuit.algos.variants import View


@dataclass(frozen=True, slots=True)
class RoundInputs:
    """One minibatch per member (K members), feature-major and scaled, as every group reads it.

    zT (K, Dx + 2N, B): every agent's observation stacked in agent order, then the stored
    joint action — what joint critics read; xT (K, Dx, B) and aT (K, 2N, B) are views of its
    two parts. xnT (K, Dx, B) the next observations; anT (K, 2N, B) every agent's target
    action at them; rew (K, N, B); not_term (K, B).
    """

    zT: torch.Tensor
    xT: torch.Tensor
    xnT: torch.Tensor
    aT: torch.Tensor
    anT: torch.Tensor
    rew: torch.Tensor
    not_term: torch.Tensor


class GroupRound:
    """The tensors and layout of one group, and the interface of an update round over it.

    ``rows`` (first, stop) are the agents' global indices in their game, ``obs_rows`` their
    rows in xT; ``members`` K; ``eps`` (K·G, N) the adversarial step sizes, or None when no
    agent of the group perturbs; N agents in the game. Networks are tensor lists in
    :class:`NetSpec` order with K·G rows, updated in place only (rounds may hold views of
    them). The learner also attaches the group's teams, their row slices (within a member)
    and the optimisers.
    """

    name = "abstract"

    def __init__(
        self,
        view: View,
        rows: tuple[int, int],
        obs_rows: tuple[int, int],
        obs_dim: int,
        actor: Sequence[torch.Tensor],
        critic: Sequence[torch.Tensor],
        actor_target: Sequence[torch.Tensor],
        critic_target: Sequence[torch.Tensor],
        eps: torch.Tensor | None,
        num_agents: int,
        actor_spec: NetSpec,
        critic_spec: NetSpec,
        members: int = 1,
    ) -> None:
        self._args = {k: v for k, v in locals().items() if k not in ("self", "__class__")}
        self.view, self.rows, self.obs_rows, self.obs_dim = view, rows, obs_rows, obs_dim
        self.actor_spec, self.critic_spec = actor_spec, critic_spec
        self.actor, self.critic = list(actor), list(critic)
        self.actor_target, self.critic_target = list(actor_target), list(critic_target)
        self.eps = eps
        self.members = members
        self.group_size = rows[1] - rows[0]  # G: agents of one member
        self.size = members * self.group_size  # K·G: the rows of every tensor
        self.two_n = 2 * num_agents
        dev = actor[0].device
        self.idx = torch.arange(rows[0], rows[1], device=dev).repeat(members)  # in its game
        self.arange = torch.arange(self.size, device=dev)
        self.teams: list[str] = []
        self.team_rows: dict[str, slice] = {}
        self.opt_actor: Any = None
        self.opt_critic: Any = None

    def rebuilt(self, cls: type[GroupRound] | None = None, **changes: Any) -> GroupRound:
        """The same group (the same tensors, shared) under another round class, or with some
        constructor arguments changed (e.g. ``eps=None``)."""
        return (cls or type(self))(**{**self._args, **changes})

    # Every per-agent tensor below is made dense (a copy where it must be): with one member
    # a reshape would often be a strided view, with several a copy, and reductions over
    # differently laid-out memory round differently — a member must compute as it does alone.
    def obs(self, xT: torch.Tensor) -> torch.Tensor:
        """(K·G, D, B) the group's observations out of (K, Dx, B) stacks."""
        o0, o1 = self.obs_rows
        return xT[:, o0:o1].reshape(self.size, self.obs_dim, -1).contiguous()

    def own(self, aT: torch.Tensor) -> torch.Tensor:
        """(K·G, 2, B) each agent's own action out of (K, 2N, B) joint actions."""
        return aT[:, 2 * self.rows[0] : 2 * self.rows[1]].reshape(self.size, 2, -1).contiguous()

    def per_agent(self, t: torch.Tensor) -> torch.Tensor:
        """(K, …) per-member tensor → (K·G, …): each member's value for each of its agents."""
        k, rest = t.shape[0], t.shape[1:]
        return t.unsqueeze(1).expand(k, self.group_size, *rest).reshape(-1, *rest).contiguous()

    def rewards(self, inp: RoundInputs) -> torch.Tensor:
        """(K·G, B) the group's rewards."""
        return inp.rew[:, self.rows[0] : self.rows[1]].reshape(self.size, -1).contiguous()

    def batch(self, inp: RoundInputs) -> Batch:
        """The round's feature-major inputs as the readable losses read them (agent-major,
        one row per agent: :class:`pursuit.algos.losses.Batch`)."""
        b = inp.xT.shape[2]
        return Batch(
            obs=self.obs(inp.xT).permute(2, 0, 1),
            next_obs=self.obs(inp.xnT).permute(2, 0, 1),
            x=self.per_agent(inp.xT.transpose(1, 2)),
            x_next=self.per_agent(inp.xnT.transpose(1, 2)),
            act=self.per_agent(inp.aT.transpose(1, 2).reshape(-1, b, self.two_n // 2, 2)),
            next_act=self.per_agent(inp.anT.transpose(1, 2).reshape(-1, b, self.two_n // 2, 2)),
            rew=self.rewards(inp),
            not_term=self.per_agent(inp.not_term),
        )

    # the round --------------------------------------------------------------------
    def act_target(self, xnT: torch.Tensor) -> torch.Tensor:
        """(K·G, 2, B) target actions μ'_k(s'_k)."""
        raise NotImplementedError

    def critic_target_values(self, inp: RoundInputs, gamma: float) -> torch.Tensor:
        """(K·G, B) the critics' targets y_k = r_k + γ (1 − term) Q'_k(x', a'), Eq 15; with
        ``eps``, a' moved down Q'_k's gradient first (Eq 28–32)."""
        raise NotImplementedError

    def critic_grads(
        self, inp: RoundInputs, gamma: float
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """(K·G,) mean squared TD errors (Eq 14 / 27, target Eq 15 / 28) and the critics'
        gradients, in the critic's tensor order."""
        raise NotImplementedError

    def actor_grads(
        self, inp: RoundInputs, action_reg: float
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """(K·G,) actor losses −Q_k(x, a | a_k = μ_k(s_k)) + reg · mean(pre-tanh²) (Eq 16;
        with ``eps`` the other agents' stored actions first moved by Eq 30–32, as in
        Algorithm 2 line 15) and the actors' gradients."""
        raise NotImplementedError
