"""Batched networks equal a per-agent loop of ordinary torch modules, for every network option;
soft updates; gradient clipping per tensor (openai/maddpg) and per network."""

import copy

import pytest
import torch
from torch import nn

from pursuit.algos.networks import BatchedMLP, NetSpec, clip_grads_, soft_update_

TORCH_ACT = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}


def _mlp(n: int, sizes: tuple[int, ...], seed: int, tanh_out: bool = False, **kw) -> BatchedMLP:
    return BatchedMLP(n, NetSpec(sizes, **kw), tanh_out, torch.Generator().manual_seed(seed))


def _as_loop(net: BatchedMLP, k: int) -> nn.Sequential:
    """Agent k's slice of the batched net as an ordinary torch module stack."""
    layers: list[nn.Module] = []
    for j, layer in enumerate(net.layers):
        lin = nn.Linear(layer.weight.shape[2], layer.weight.shape[1])
        with torch.no_grad():
            lin.weight.copy_(layer.weight[k])
            lin.bias.copy_(layer.bias[k])
        layers.append(lin)
        if j < len(net.layers) - 1:
            if net.spec.layer_norm:
                ln = nn.LayerNorm(lin.out_features)
                with torch.no_grad():
                    ln.weight.copy_(net.norms[j].weight[k])
                    ln.bias.copy_(net.norms[j].bias[k])
                layers.append(ln)
            layers.append(TORCH_ACT[net.spec.activation]())
    if net.tanh_out:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


@pytest.mark.parametrize("activation", ["relu", "tanh", "elu", "leaky_relu"])
@pytest.mark.parametrize("layer_norm", [False, True], ids=["plain", "layernorm"])
def test_batched_equals_per_agent_loop(activation: str, layer_norm: bool) -> None:
    net = _mlp(3, (15, 64, 32, 2), 0, True, activation=activation, layer_norm=layer_norm)
    if layer_norm:  # move the LayerNorm parameters off their init so they matter
        with torch.no_grad():
            for norm in net.norms:
                norm.weight.uniform_(0.5, 1.5)
                norm.bias.uniform_(-0.5, 0.5)
    x = torch.randn(3, 32, 15, generator=torch.Generator().manual_seed(1))
    y = net(x)
    assert y.shape == (3, 32, 2)
    for k in range(3):
        torch.testing.assert_close(y[k], _as_loop(net, k)(x[k]), rtol=1e-5, atol=1e-6)


def test_tensors_are_in_netspec_order() -> None:
    net = _mlp(2, (5, 4, 3, 1), 0, layer_norm=True)
    shapes = [tuple(t.shape) for t in net.tensors()]
    ln = [(2, 4), (2, 4)], [(2, 3), (2, 3)]  # LayerNorm gain and bias after each hidden map
    assert shapes == [(2, 4, 5), (2, 4), *ln[0], (2, 3, 4), (2, 3), *ln[1], (2, 1, 3), (2, 1)]
    plain = [tuple(t.shape) for t in _mlp(2, (5, 4, 3, 1), 0).tensors()]
    assert plain == [(2, 4, 5), (2, 4), (2, 3, 4), (2, 3), (2, 1, 3), (2, 1)]


def test_batched_gradients_equal_per_agent_loop() -> None:
    net = _mlp(2, (7, 16, 1), 1)
    x = torch.randn(2, 10, 7, generator=torch.Generator().manual_seed(2))
    net(x).pow(2).sum().backward()
    for k in range(2):
        ref = _as_loop(net, k)
        ref(x[k]).pow(2).sum().backward()
        torch.testing.assert_close(net.layers[0].weight.grad[k], ref[0].weight.grad)


def test_init_bounds_match_nn_linear() -> None:
    net = _mlp(4, (100, 64, 2), 0)
    w = net.layers[0].weight
    assert w.abs().max() <= 0.1 + 1e-6 and w.abs().max() > 0.09  # U(±1/√100)


def test_soft_update_is_polyak() -> None:
    src = _mlp(2, (3, 4, 1), 2)
    tgt = copy.deepcopy(src)
    with torch.no_grad():
        for p in src.parameters():
            p.add_(1.0)
    before = [p.clone() for p in tgt.parameters()]
    soft_update_(list(tgt.parameters()), list(src.parameters()), 0.01)
    for b, t, s in zip(before, tgt.parameters(), src.parameters()):
        torch.testing.assert_close(t, 0.99 * b + 0.01 * s)


def _grads() -> list[torch.Tensor]:
    """Two agents' gradients of two tensors: agent 0 large in both, agent 1 small in one."""
    w = torch.tensor([[[3.0, 4.0]], [[0.3, 0.0]]])  # norms 5, 0.3
    b = torch.tensor([[0.0, 12.0], [0.0, 0.4]])  # norms 12, 0.4
    return [w, b]


def test_per_tensor_clip_is_tensorflow_clip_by_norm_per_agent() -> None:
    """openai/maddpg clips each variable: t · c / max(‖t‖, c), per tensor and per agent."""
    g = _grads()
    total = clip_grads_(g, 0.5, "per_tensor")
    torch.testing.assert_close(total, torch.tensor([13.0, 0.5]))
    torch.testing.assert_close(g[0][0], torch.tensor([[0.3, 0.4]]))  # 5 → 0.5
    torch.testing.assert_close(g[1][0], torch.tensor([0.0, 0.5]))  # 12 → 0.5
    torch.testing.assert_close(g[0][1], torch.tensor([[0.3, 0.0]]))  # below: untouched
    torch.testing.assert_close(g[1][1], torch.tensor([0.0, 0.4]))


def test_global_clip_scales_each_agents_network_together() -> None:
    g = _grads()
    total = clip_grads_(g, 0.5, "global")
    torch.testing.assert_close(total, torch.tensor([13.0, 0.5]))
    scale = 0.5 / (13.0 + 1e-6)
    torch.testing.assert_close(g[0][0], torch.tensor([[3.0, 4.0]]) * scale)
    torch.testing.assert_close(g[1][0], torch.tensor([0.0, 12.0]) * scale)
    torch.testing.assert_close(g[0][1], torch.tensor([[0.3, 0.0]]), rtol=1e-5, atol=1e-6)
    # The same as torch's own clip_grad_norm_ on agent 0's network alone.
    p = [nn.Parameter(torch.zeros(1, 2)), nn.Parameter(torch.zeros(2))]
    p[0].grad, p[1].grad = torch.tensor([[3.0, 4.0]]), torch.tensor([0.0, 12.0])
    nn.utils.clip_grad_norm_(p, 0.5)
    torch.testing.assert_close(g[0][0], p[0].grad)
    torch.testing.assert_close(g[1][0], p[1].grad)
