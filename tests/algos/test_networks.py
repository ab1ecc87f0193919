"""Batched networks equal a per-agent loop of ordinary MLPs; soft updates; per-agent clipping."""

import copy

import torch
from torch import nn

from pursuit.algos.networks import BatchedMLP, clip_grad_norm_per_agent, soft_update


def _as_loop(net: BatchedMLP, k: int) -> nn.Sequential:
    """Agent k's slice of the batched net as an ordinary nn.Linear stack."""
    layers: list[nn.Module] = []
    for j, layer in enumerate(net.layers):
        lin = nn.Linear(layer.weight.shape[2], layer.weight.shape[1])
        with torch.no_grad():
            lin.weight.copy_(layer.weight[k])
            lin.bias.copy_(layer.bias[k])
        layers.append(lin)
        if j < len(net.layers) - 1:
            layers.append(nn.ReLU())
    if net.tanh_out:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def test_batched_equals_per_agent_loop() -> None:
    g = torch.Generator().manual_seed(0)
    net = BatchedMLP(3, 15, (64, 64), 2, tanh_out=True, generator=g)
    x = torch.randn(3, 32, 15, generator=g)
    y = net(x)
    assert y.shape == (3, 32, 2)
    for k in range(3):
        torch.testing.assert_close(y[k], _as_loop(net, k)(x[k]), rtol=1e-5, atol=1e-6)


def test_batched_gradients_equal_per_agent_loop() -> None:
    g = torch.Generator().manual_seed(1)
    net = BatchedMLP(2, 7, (16,), 1, generator=g)
    x = torch.randn(2, 10, 7, generator=g)
    net(x).pow(2).sum().backward()
    for k in range(2):
        ref = _as_loop(net, k)
        ref(x[k]).pow(2).sum().backward()
        torch.testing.assert_close(net.layers[0].weight.grad[k], ref[0].weight.grad)


def test_init_bounds_match_nn_linear() -> None:
    net = BatchedMLP(4, 100, (64,), 2, generator=torch.Generator().manual_seed(0))
    w = net.layers[0].weight
    assert w.abs().max() <= 0.1 + 1e-6 and w.abs().max() > 0.09  # U(±1/√100)


def test_soft_update_is_polyak() -> None:
    g = torch.Generator().manual_seed(2)
    src = BatchedMLP(2, 3, (4,), 1, generator=g)
    tgt = copy.deepcopy(src)
    with torch.no_grad():
        for p in src.parameters():
            p.add_(1.0)
    before = [p.clone() for p in tgt.parameters()]
    soft_update(tgt, src, 0.01)
    for b, t, s in zip(before, tgt.parameters(), src.parameters()):
        torch.testing.assert_close(t, 0.99 * b + 0.01 * s)


def test_clip_grad_norm_is_per_agent() -> None:
    w = torch.nn.Parameter(torch.zeros(2, 3))
    w.grad = torch.tensor([[3.0, 4.0, 0.0], [0.3, 0.0, 0.4]])
    norms = clip_grad_norm_per_agent([w], 0.5)
    torch.testing.assert_close(norms, torch.tensor([5.0, 0.5]), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(w.grad[0].norm(), torch.tensor(0.5), rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(w.grad[1], torch.tensor([0.3, 0.0, 0.4]), rtol=1e-4, atol=1e-5)
