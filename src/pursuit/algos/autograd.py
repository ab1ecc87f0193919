"""The update round with autograd over the readable losses of :mod:`.losses`.

It computes exactly what the written-out round (:mod:`.fused`) computes, for any network
the learner can build (any hidden sizes, activation, LayerNorm): ``learner.round =
"autograd"`` trains with it, ``"auto"`` chooses it whenever the written-out round's
assumptions do not hold, and the tests hold the written-out round to it. It reads the group's
tensors directly (as autograd leaves sharing their storage), so the learner's clipping, Adam
step and soft updates are the same for both rounds.
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial
from typing import Any

import torch

from pursuit.algos.losses import Batch, actor_loss, critic_loss, critic_target
from pursuit.algos.networks import NetSpec
from pursuit.algos.rounds import GroupRound, RoundInputs


def _leaves(tensors: list[torch.Tensor]) -> list[torch.Tensor]:
    """Autograd leaves that share the tensors' storage (the weights themselves)."""
    return [t.detach().requires_grad_(True) for t in tensors]


def _dense(grads: tuple[torch.Tensor, ...]) -> list[torch.Tensor]:
    """Gradients laid out like their weights: autograd hands back transposed strides for
    some, and the fused Adam step reads its tensors as dense arrays of the same layout."""
    return [g.contiguous() for g in grads]


def _net(spec: NetSpec, params: list[torch.Tensor]) -> partial[torch.Tensor]:
    return partial(spec.apply, params)


def team_batch(learner: Any, team: str, batch: dict[str, Any]) -> Batch:
    """A sampled minibatch as team ``team``'s losses read it (its rows of its group's
    :meth:`GroupRound.batch`), for tests and inspection. Scripted teams act on the next
    observations, drawing from the learner's generators."""
    g = learner.group_of[team]
    full = g.batch(learner.round_inputs(batch))
    sl = g.team_rows[team]
    return replace(
        full,
        obs=full.obs[:, sl],
        next_obs=full.next_obs[:, sl],
        **{k: getattr(full, k)[sl] for k in ("x", "x_next", "act", "next_act", "rew", "not_term")},
    )


class AutogradRound(GroupRound):
    """The autograd round over one group (see the module docstring)."""

    name = "autograd"

    def act_target(self, xnT: torch.Tensor) -> torch.Tensor:
        s = self.obs(xnT).transpose(1, 2)  # (K·G, B, D)
        return torch.tanh(self.actor_spec.apply(self.actor_target, s)).transpose(1, 2)

    def critic_target_values(self, inp: RoundInputs, gamma: float) -> torch.Tensor:
        target = _net(self.critic_spec, self.critic_target)
        with torch.enable_grad():
            return critic_target(target, self.view, self.batch(inp), self.idx, gamma, self.eps)

    def critic_grads(
        self, inp: RoundInputs, gamma: float
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        b = self.batch(inp)
        y = self.critic_target_values(inp, gamma)
        with torch.enable_grad():
            params = _leaves(self.critic)
            loss = critic_loss(_net(self.critic_spec, params), self.view, b, self.idx, y)
            grads = torch.autograd.grad(loss.sum(), params)
        return loss.detach(), _dense(grads)

    def actor_grads(
        self, inp: RoundInputs, action_reg: float
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        b = self.batch(inp)
        critic = _net(self.critic_spec, self.critic)  # a constant: only ∂/∂a flows through it
        with torch.enable_grad():
            params = _leaves(self.actor)
            loss = actor_loss(
                _net(self.actor_spec, params),
                critic,
                self.view,
                b,
                self.idx,
                self.eps,
                action_reg,
            )
            grads = torch.autograd.grad(loss.sum(), params)
        return loss.detach(), _dense(grads)
