"""The losses of every algorithm, written readably for autograd: one critic target (Eq 15 /
Eq 28), one critic loss (Eq 14 / Eq 27) and one actor loss (Eq 16 / Algorithm 2 line 15).

The variant enters only through the critic's view (:mod:`.views`) and the optional
adversarial step sizes ``eps`` (:func:`.perturbations.adversarial_actions`). Shapes: a group
of G agents (global indices ``idx``) among N agents, a minibatch of B samples; networks are
callables on agent-major inputs, (G, B, in) → (G, B, out).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from pursuit.algos.perturbations import adversarial_actions
from pursuit.algos.views import View, critic_input, with_own

Net = Callable[[torch.Tensor], torch.Tensor]


@dataclass
class Batch:
    """A minibatch as the G agents of a group see it (scaled observations), one row per agent
    (the agents of different members read different minibatches).

    obs, next_obs (B, G, D): the group's observations; x, x_next (G, B, Dx): every agent's
    observations in its game, concatenated in agent order; act (G, B, N, 2) the stored joint
    action; next_act (G, B, N, 2) every agent's target action μ'_j(s'_j); rew (G, B);
    not_term (G, B).
    """

    obs: torch.Tensor
    next_obs: torch.Tensor
    x: torch.Tensor
    x_next: torch.Tensor
    act: torch.Tensor
    next_act: torch.Tensor
    rew: torch.Tensor
    not_term: torch.Tensor


def critic_target(
    critic_t: Net, view: View, b: Batch, idx: torch.Tensor, gamma: float, eps: torch.Tensor | None
) -> torch.Tensor:
    """(G, B) y_k = r_k + γ (1 − term) Q'_k(x', a*), Eq 15 / Eq 28.

    a* = the target actions, with the other agents' moved down Q'_k's gradient when ``eps``
    is given (adversarial learning, Eq 30–32).
    """
    A = b.next_act

    def q_next(a: torch.Tensor) -> torch.Tensor:
        return critic_t(critic_input(view, b.next_obs, b.x_next, a, idx))

    if eps is not None:
        A = adversarial_actions(q_next, A, eps)
    with torch.no_grad():
        return b.rew + gamma * b.not_term * q_next(A).squeeze(-1)


def critic_loss(
    critic: Net, view: View, b: Batch, idx: torch.Tensor, y: torch.Tensor
) -> torch.Tensor:
    """(G,) per-agent mean squared TD error, Eq 14 / Eq 27, at the stored actions."""
    q = critic(critic_input(view, b.obs, b.x, b.act, idx)).squeeze(-1)
    return (y - q).pow(2).mean(dim=1)


def actor_loss(
    actor_pre: Net,
    critic: Net,
    view: View,
    b: Batch,
    idx: torch.Tensor,
    eps: torch.Tensor | None,
    action_reg: float,
) -> torch.Tensor:
    """(G,) per-agent −Q_k(x, a) with a_k = μ_k(s_k) = tanh(actor_pre) and the others' stored
    actions.

    With ``eps``, the others' actions are first moved down ∇_{a_j} Q_k at (x, a) — the
    perturbation of Algorithm 2 line 15 — while a_k stays unperturbed and differentiable.
    ``action_reg`` penalises the pre-tanh output (openai/maddpg's regulariser).
    """
    pre = actor_pre(b.obs.transpose(0, 1))  # (G, B, 2)
    mu = torch.tanh(pre)
    A = b.act

    def q(a: torch.Tensor) -> torch.Tensor:
        return critic(critic_input(view, b.obs, b.x, a, idx))

    if eps is not None:
        A = adversarial_actions(q, with_own(A, mu.detach(), idx), eps)
    value = q(with_own(A, mu, idx)).squeeze(-1)
    return -value.mean(dim=1) + action_reg * pre.pow(2).mean(dim=(1, 2))
