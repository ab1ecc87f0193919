"""Networks batched over agents: one weight tensor (N, out, in) and one bias (N, out) per layer.

All N agents' MLPs run as one batched matmul (``torch.baddbmm``): no Python loop over
agents. Agent n's slice is exactly an ordinary ``nn.Linear`` stack (same layout, same init).
The update round (:mod:`pursuit.algos.fused`) reads these tensors directly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn


class BatchedLinear(nn.Module):
    """N independent affine maps: (N, B, in) → (N, B, out). Init as ``nn.Linear``.

    ``weight`` is (N, out, in) and ``bias`` (N, out), agent-major like ``nn.Linear``'s.
    """

    def __init__(
        self, n: int, d_in: int, d_out: int, generator: torch.Generator | None = None
    ) -> None:
        super().__init__()
        bound = 1.0 / math.sqrt(d_in)  # nn.Linear's kaiming_uniform(a=√5) = U(±1/√in)
        w = (torch.rand(n, d_in, d_out, generator=generator) * 2 - 1) * bound
        b = (torch.rand(n, 1, d_out, generator=generator) * 2 - 1) * bound
        self.weight = nn.Parameter(w.transpose(1, 2).contiguous())
        self.bias = nn.Parameter(b.reshape(n, d_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias.unsqueeze(1), x, self.weight.transpose(1, 2))


class BatchedMLP(nn.Module):
    """N MLPs in → hidden… → out with ReLU between layers and an optional tanh output."""

    def __init__(
        self,
        n: int,
        d_in: int,
        hidden: Sequence[int],
        d_out: int,
        tanh_out: bool = False,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        dims = [d_in, *hidden, d_out]
        self.layers = nn.ModuleList(
            BatchedLinear(n, a, b, generator) for a, b in zip(dims[:-1], dims[1:])
        )
        self.n, self.d_in, self.d_out, self.tanh_out = n, d_in, d_out, tanh_out

    def pre_activation(self, x: torch.Tensor) -> torch.Tensor:
        """(N, B, in) → (N, B, out), before the output nonlinearity."""
        for layer in self.layers[:-1]:
            x = torch.relu(layer(x))
        return self.layers[-1](x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.pre_activation(x)
        return torch.tanh(y) if self.tanh_out else y


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Eq 13: θ' ← τ θ + (1 − τ) θ', in place on every parameter."""
    with torch.no_grad():
        t_params: list[torch.Tensor] = list(target.parameters())
        s_params: list[torch.Tensor] = list(source.parameters())
        torch._foreach_lerp_(t_params, s_params, tau)


def clip_per_agent_(grads: Sequence[torch.Tensor], max_norm: float) -> torch.Tensor:
    """Scale each agent's gradient (over all its tensors) to norm ≤ ``max_norm``, in place
    (openai/maddpg clips per network). Every tensor has the agent axis first; returns the
    (N,) norms before clipping."""
    n = grads[0].shape[0]
    per = torch.stack([torch.linalg.vector_norm(t.reshape(n, -1), dim=1) for t in grads])
    norms = torch.linalg.vector_norm(per, dim=0)
    scale = (max_norm / (norms + 1e-6)).clamp_(max=1.0)
    torch._foreach_mul_(list(grads), [scale.view(n, *([1] * (t.dim() - 1))) for t in grads])
    return norms


def clip_grad_norm_per_agent(params: Sequence[torch.Tensor], max_norm: float) -> torch.Tensor:
    """:func:`clip_per_agent_` on the parameters' ``.grad``; returns the (N,) norms."""
    return clip_per_agent_([p.grad for p in params if p.grad is not None], max_norm)
