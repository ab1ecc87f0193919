"""Networks batched over agents, and the two in-place updates every round applies to them.

A network of N agents is one list of tensors with the agent axis first,
``[W_1, b_1, (γ_1, β_1), …, W_L, b_L]``: W_l (N, out, in) and b_l (N, out) as ``nn.Linear``
stores them, and, with ``layer_norm``, a LayerNorm gain and bias (N, out) after each hidden
affine map. :class:`NetSpec` applies such a list to (N, B, in) inputs; :class:`BatchedMLP` is
the module that owns one. All N agents run as batched matmuls (``torch.baddbmm``): no Python
loop over agents, and agent n's slice is exactly an ordinary MLP (same layout, same init).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

ACTIVATIONS: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
    "relu": torch.relu,
    "tanh": torch.tanh,
    "elu": F.elu,
    "leaky_relu": F.leaky_relu,
}


@dataclass(frozen=True)
class NetSpec:
    """The shape of an MLP: widths ``sizes`` = (in, hidden…, out), the hidden nonlinearity,
    and whether each hidden layer's affine map is followed by a LayerNorm (then the
    nonlinearity). The output layer is affine; a tanh on it is the caller's."""

    sizes: tuple[int, ...]
    activation: str = "relu"
    layer_norm: bool = False

    @property
    def num_layers(self) -> int:
        return len(self.sizes) - 1

    def apply(
        self, params: Sequence[torch.Tensor], x: torch.Tensor, affine_done: bool = False
    ) -> torch.Tensor:
        """(N, B, in) → (N, B, out), the output layer's pre-activation. With ``affine_done``,
        ``x`` (N, B, sizes[1]) is the first layer's affine output, computed by the caller."""
        act = ACTIVATIONS[self.activation]
        k = 0
        for layer in range(self.num_layers):
            if not (affine_done and layer == 0):
                x = affine(params[k], params[k + 1], x)
            k += 2
            if layer < self.num_layers - 1:
                if self.layer_norm:
                    g, beta = params[k], params[k + 1]
                    x = F.layer_norm(x, x.shape[-1:])
                    x = torch.addcmul(beta.unsqueeze(1), x, g.unsqueeze(1))
                    k += 2
                x = act(x)
        return x


def affine(w: torch.Tensor, b: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """N affine maps: x (N, B, in), w (N, out, in), b (N, out) → (N, B, out)."""
    if w.shape[1] == 1:  # one output (a critic's Q): a product and a sum per row.
        # As a (B, in) × (in, 1) matmul, torch's rounding of it and of its weight gradient
        # depends on how many agents are batched (a matrix-vector path); a member of a
        # stack must compute as it does alone.
        return (x * w).sum(-1, keepdim=True) + b.unsqueeze(1)
    return torch.baddbmm(b.unsqueeze(1), x, w.transpose(1, 2))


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


class BatchedLayerNorm(nn.Module):
    """N LayerNorms' affine parameters, gain (N, d) = 1 and bias (N, d) = 0 at init."""

    def __init__(self, n: int, d: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.ones(n, d))
        self.bias = nn.Parameter(torch.zeros(n, d))


class BatchedMLP(nn.Module):
    """N MLPs of one :class:`NetSpec`, with an optional tanh on the output."""

    def __init__(
        self,
        n: int,
        spec: NetSpec,
        tanh_out: bool = False,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        dims = spec.sizes
        self.layers = nn.ModuleList(
            BatchedLinear(n, a, b, generator) for a, b in zip(dims[:-1], dims[1:])
        )
        self.norms = nn.ModuleList(
            BatchedLayerNorm(n, d) for d in (dims[1:-1] if spec.layer_norm else ())
        )
        self.n, self.spec, self.tanh_out = n, spec, tanh_out
        self.d_in, self.d_out = dims[0], dims[-1]

    def slots(self) -> list[tuple[nn.Module, str]]:
        """(module, attribute) of every tensor, in the :class:`NetSpec` order."""
        out: list[tuple[nn.Module, str]] = []
        for i, layer in enumerate(self.layers):
            out += [(layer, "weight"), (layer, "bias")]
            if i < len(self.norms):
                out += [(self.norms[i], "weight"), (self.norms[i], "bias")]
        return out

    def tensors(self) -> list[torch.Tensor]:
        """The network's tensors in :class:`NetSpec` order."""
        return [getattr(m, name) for m, name in self.slots()]

    def pre_activation(self, x: torch.Tensor) -> torch.Tensor:
        """(N, B, in) → (N, B, out), before the output nonlinearity."""
        return self.spec.apply(self.tensors(), x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.pre_activation(x)
        return torch.tanh(y) if self.tanh_out else y


# ------------------------------------------------------------------ in-place updates
def soft_update_(
    targets: Sequence[torch.Tensor], sources: Sequence[torch.Tensor], tau: float
) -> None:
    """Eq 13: θ' ← τ θ + (1 − τ) θ', in place on every target tensor."""
    with torch.no_grad():
        torch._foreach_lerp_(list(targets), list(sources), tau)


def clip_grads_(grads: Sequence[torch.Tensor], max_norm: float, mode: str) -> torch.Tensor:
    """Clip each agent's gradients in place; returns each agent's total norm before (N,).

    Every tensor has the agent axis first. ``per_tensor`` scales each tensor of each agent to
    norm ≤ ``max_norm`` on its own, as TensorFlow's ``clip_by_norm`` (t · c / max(‖t‖, c)) in
    openai/maddpg, which clips every variable separately; ``global`` scales all of an agent's
    tensors together by one factor (torch's ``clip_grad_norm_`` per agent network).
    """
    n = grads[0].shape[0]
    per = torch.stack([torch.linalg.vector_norm(t.reshape(n, -1), dim=1) for t in grads])
    total = torch.linalg.vector_norm(per, dim=0)  # (N,)
    if mode == "per_tensor":
        scale = max_norm / per.clamp_min(max_norm)  # (T, N)
        factors = [scale[k].view(n, *([1] * (t.dim() - 1))) for k, t in enumerate(grads)]
    elif mode == "global":
        s = (max_norm / (total + 1e-6)).clamp_(max=1.0)
        factors = [s.view(n, *([1] * (t.dim() - 1))) for t in grads]
    else:
        raise ValueError(f"grad_clip mode {mode!r}: expected 'per_tensor' or 'global'")
    torch._foreach_mul_(list(grads), factors)
    return total
