"""The update round as explicit forward and backward passes over every agent of a group at once.

:mod:`pursuit.algos.losses` states the losses readably, for autograd; this module computes the
same round (critic step, actor step, soft updates; Eq 13–16 and, for A2-MADDPG, Eq 28–32)
with the backward passes written out, because on a CPU the cost of a round at the paper's
sizes is mostly per-op overhead and allocation, not arithmetic. Written out, a round is
about 200 tensor ops for all agents of both teams, against about 640 for autograd over
per-team modules; ``tests/algos/test_fused.py`` holds it to the autograd reference
(:mod:`pursuit.algos.autograd`) for every algorithm, view and team mix.

Layout: a group of G agents (of each of K members, member-major: K·G rows) shares one set of
tensors per network, ``net = [W_1, b_1, …, W_L, b_L]`` with W_l (K·G, out, in) and b_l (K·G,
out) (the :class:`BatchedLinear` storage). Activations are feature-major, (K·G, features, B),
so every matmul reads contiguous memory. The joint critics of a member all read the same
input z = [x; a] (Dz, B): their first layers run as one (G·H, Dz) × (Dz, B) matmul per member,
and a critic whose input differs from z in a few action slots (its own μ_k(s_k), or the
adversarial a*) gets a rank-2N correction W_1^a Δa instead of a second pass over z. Inputs
*shared* by a member's agents are (K, in, B); per-agent inputs (K·G, in, B).

Its assumptions — :data:`pursuit.algos.capabilities.FUSED_ASSUMPTIONS` checks them, and
``learner.round = "auto"`` picks this round exactly when they hold:

- ReLU hidden layers (activation = "relu")
- no LayerNorm (layer_norm = false)
- at least one hidden layer in the actor and in the critic
- (always true in this game) a tanh output on the actor, 2-D actions, a linear critic output,
  and critic inputs ordered as :mod:`pursuit.algos.views` builds them (z = [x; a])

Everything here is a pure function of tensors; the caller holds the state.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

from pursuit.algos.perturbations import adversarial_step
from pursuit.algos.rounds import GroupRound, RoundInputs


class Layers(list[torch.Tensor]):
    """A network's tensors ``[W_1, b_1, …, W_L, b_L]`` (a list, as optimisers take it) and
    the views the round reads, made once: the tensors are only ever updated in place."""

    def __init__(self, tensors: Sequence[torch.Tensor], members: int) -> None:
        super().__init__(tensors)
        self.w: list[torch.Tensor] = list(tensors[0::2])
        self.w_t = [w.transpose(1, 2) for w in self.w]
        self.b_col = [b.unsqueeze(2) for b in tensors[1::2]]
        kg, out, d_in = self.w[0].shape
        self.members = members
        # each member's agents' first layers, stacked: one matmul per member for a shared input
        self.w0_m = self.w[0].view(members, kg // members * out, d_in)
        self.b0_m = tensors[1].view(members, kg // members * out, 1)


Net = Layers


def first_layer(net: Net, x: torch.Tensor, shared: bool = False) -> torch.Tensor:
    """Pre-activation of layer 1: x (K·G, in, B) per agent, or (K, in, B) ``shared`` by each
    member's agents."""
    if shared:  # one input for all of a member's agents: one matmul per member
        kg, out, _ = net.w[0].shape
        return torch.baddbmm(net.b0_m, net.w0_m, x).view(kg, out, -1)
    return torch.baddbmm(net.b_col[0], net.w[0], x)


def tail(
    net: Net, pre1: torch.Tensor, keep: bool = False
) -> tuple[list[torch.Tensor], torch.Tensor]:
    """Layers 2…L from the first layer's pre-activation, which is overwritten by its ReLU
    unless ``keep``.

    Returns the hidden post-ReLU activations [h_1, …, h_{L−1}] and the output (G, out, B)
    before any output nonlinearity.
    """
    hs = [torch.relu(pre1) if keep else pre1.relu_()]
    last = len(net.w) - 1
    for i in range(1, last + 1):
        y = torch.baddbmm(net.b_col[i], net.w[i], hs[-1])
        if i < last:
            hs.append(y.relu_())
    return hs, y


def forward(
    net: Net, x: torch.Tensor, shared: bool = False
) -> tuple[list[torch.Tensor], torch.Tensor]:
    """The whole MLP: (hidden activations, output pre-activation (K·G, out, B))."""
    return tail(net, first_layer(net, x, shared))


def backward(
    net: Net,
    x: torch.Tensor | None,
    hs: Sequence[torch.Tensor],
    dy: torch.Tensor,
    shared: bool = False,
) -> tuple[list[torch.Tensor] | None, torch.Tensor]:
    """Back-propagate dL/d(output) ``dy`` (K·G, out, B) through an MLP run by :func:`forward`.

    ``x`` is the forward input (per agent, or ``shared`` per member): the parameter gradients
    are returned in ``net``'s order. With ``x=None`` only the input side is computed (a
    critic being differentiated for an actor). Also returns dL/d(pre-activation of layer 1)
    (K·G, H, B).
    """
    grads: list[torch.Tensor] = [dy] * len(net)
    d = dy
    for layer in reversed(range(len(net.w))):
        inp = hs[layer - 1] if layer else x
        if x is not None and inp is not None:
            grads[2 * layer + 1] = d.sum(2)
            if layer == 0 and shared:  # one matmul per member for all its agents' weights
                kg, out, b = d.shape
                dm = d.view(inp.shape[0], -1, b)
                grads[0] = torch.bmm(dm, inp.transpose(1, 2)).view(kg, out, -1)
            elif inp.shape[1] < d.shape[1]:  # a narrow input (observations): MKL is ~1.7x
                # faster at (in, B) x (B, out) than at (out, B) x (B, in) here
                grads[2 * layer] = torch.bmm(inp, d.transpose(1, 2)).transpose(1, 2).contiguous()
            else:
                grads[2 * layer] = torch.bmm(d, inp.transpose(1, 2))
        if layer:
            w_t = net.w_t[layer]
            # W^T d; from a single output (a critic's Q) an outer product, cheaper as a product
            back = w_t * d if w_t.shape[2] == 1 else torch.bmm(w_t, d)
            # the ReLU's backward, in place (h > 0 exactly where its input was)
            d = torch.ops.aten.threshold_backward.grad_input(
                back, hs[layer - 1], 0.0, grad_input=back
            )
    return (grads if x is not None else None), d


def value_grad(net: Net, hs: Sequence[torch.Tensor], b: int) -> torch.Tensor:
    """dQ/d(pre-activation of layer 1) (K·G, H, B) of a critic's outputs Q (K·G, 1, B), each
    sample separately (the gradient of Q summed over the batch)."""
    g = hs[0].shape[0]
    ones = torch.ones(g, 1, b, dtype=hs[0].dtype, device=hs[0].device)
    return backward(net, None, hs, ones)[1]


def adversarial_delta(
    grad_a: torch.Tensor, actions: torch.Tensor, eps: torch.Tensor
) -> torch.Tensor:
    """Eq 30–32 as a change of the joint action: a*_j − a_j, (K·G, 2N, B).

    grad_a (K·G, 2N, B): ∇_a Q_k per sample; actions (K, 2N, B) the joint actions it was
    taken at (shared by each member's agents); eps (K·G, N) the step sizes (0 on the own
    slot). The step itself is :func:`pursuit.algos.perturbations.adversarial_step`, on
    (…, 2)-last views.
    """
    kg, two_n, b = grad_a.shape
    k, n = actions.shape[0], two_n // 2
    a5 = actions.view(k, 1, n, 2, b).transpose(3, 4)  # (K, 1, N, B, 2) views
    g5 = grad_a.view(k, kg // k, n, 2, b).transpose(3, 4)
    moved = adversarial_step(a5, g5, eps.view(k, kg // k, n, 1))
    return (moved - a5).transpose(3, 4).reshape(kg, two_n, b)


# ---------------------------------------------------------------------------------- a round


class FusedRound(GroupRound):
    """The written-out round over one group (see the module docstring)."""

    name = "fused"
    actor: Layers
    critic: Layers
    actor_target: Layers
    critic_target: Layers

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        a, k = self._args, self.members
        self.actor, self.critic = Layers(a["actor"], k), Layers(a["critic"], k)
        self.actor_target = Layers(a["actor_target"], k)
        self.critic_target = Layers(a["critic_target"], k)

    def act_target(self, xnT: torch.Tensor) -> torch.Tensor:
        """(G, 2, B) target actions μ'_k(s'_k)."""
        return torch.tanh(forward(self.actor_target, self.obs(xnT))[1])

    def critic_in(self, xT: torch.Tensor, aT: torch.Tensor) -> torch.Tensor:
        """What the critics read at (x, a): z = [x; a] (K, Dz, B) shared by each member's agents
        (joint view), or each agent's [s_k; a_k] (K·G, D + 2, B) (local view)."""
        if self.view == "joint":
            return torch.cat([xT, aT], dim=1)
        return torch.cat([self.obs(xT), self.own(aT)], dim=1)

    def action_weights(self, net: Net) -> torch.Tensor:
        """(K·G, H, 2N) the first-layer columns that read the joint action (joint view)."""
        return net[0][:, :, net[0].shape[2] - self.two_n :]

    def own_weights(self, net: Net) -> torch.Tensor:
        """(K·G, H, 2) the first-layer columns that read each critic's own action."""
        w = net[0]
        if self.view == "joint":
            wa = self.action_weights(net)
            return wa.reshape(self.size, w.shape[1], -1, 2)[self.arange, :, self.idx]
        return w[:, :, self.obs_dim :]

    def critic_target_values(self, inp: RoundInputs, gamma: float) -> torch.Tensor:
        ct = self.critic_target
        joint = self.view == "joint"
        pre = first_layer(ct, self.critic_in(inp.xnT, inp.anT), shared=joint)
        if self.eps is not None and joint:  # Eq 28: a* for the target
            wa = self.action_weights(ct)
            d1 = value_grad(ct, tail(ct, pre, keep=True)[0], pre.shape[2])
            delta = adversarial_delta(torch.bmm(wa.transpose(1, 2), d1), inp.anT, self.eps)
            pre.baddbmm_(wa, delta)
        q_next = tail(ct, pre)[1][:, 0]  # (K·G, B)
        not_term = self.per_agent(inp.not_term)
        return torch.addcmul(self.rewards(inp), not_term, q_next, value=gamma)

    def critic_grads(
        self, inp: RoundInputs, gamma: float
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        y = self.critic_target_values(inp, gamma)
        joint = self.view == "joint"
        z = inp.zT if joint else self.critic_in(inp.xT, inp.aT)
        hs, q = forward(self.critic, z, shared=joint)
        diff = q[:, 0] - y
        loss = diff.square().mean(dim=1)
        dy = (diff * (2.0 / diff.shape[1])).unsqueeze(1)
        grads, _ = backward(self.critic, z, hs, dy, shared=joint)
        assert grads is not None
        return loss, grads

    def actor_grads(
        self, inp: RoundInputs, action_reg: float
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """(K·G,) actor losses −Q_k(x, a | a_k = μ_k(s_k)) + reg·mean(pre²), their gradients.

        With ``eps`` the other agents' stored actions are first moved down ∇_a Q_k at that
        joint action (Algorithm 2 line 15); the moved actions are constants for the gradient.
        """
        c = self.critic
        s = self.obs(inp.xT)
        hs_a, pre_mu = forward(self.actor, s)
        mu = torch.tanh(pre_mu)  # (K·G, 2, B)
        w_own = self.own_weights(c)
        b = s.shape[2]
        if self.view == "joint":
            pre = first_layer(c, inp.zT, shared=True).baddbmm_(w_own, mu - self.own(inp.aT))
            if self.eps is not None:
                wa = self.action_weights(c)
                d1 = value_grad(c, tail(c, pre, keep=True)[0], b)
                delta = adversarial_delta(torch.bmm(wa.transpose(1, 2), d1), inp.aT, self.eps)
                pre.baddbmm_(wa, delta)
        else:
            pre = first_layer(c, torch.cat([s, mu], dim=1))
        hs, q = tail(c, pre)
        loss = -q[:, 0].mean(dim=1) + action_reg * pre_mu.square().mean(dim=(1, 2))
        dq = torch.full_like(q, -1.0 / b)
        d1 = backward(c, None, hs, dq)[1]
        dmu = torch.bmm(w_own.transpose(1, 2), d1)
        dpre = torch.addcmul(pre_mu * (action_reg / b), dmu, 1.0 - mu * mu)
        grads, _ = backward(self.actor, s, hs_a, dpre)
        assert grads is not None
        return loss, grads
