"""The two additions that make A2-MADDPG (Section 3.2): a state attack and adversarial actions.

Both are plain functions of networks and tensors; MADDPG plus these two is A2-MADDPG.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal

import torch

Targets = Literal["all", "teammates", "opponents"]


def perturbation_eps(
    idx: torch.Tensor, team_of: torch.Tensor, eps_team: float, eps_opp: float, targets: Targets
) -> torch.Tensor:
    """(n, N) step size ε_kj for critic k (global agent idx[k]) perturbing agent j.

    Own action: 0 (a_i = μ_i(s_i) stays unperturbed). Teammates get ``eps_team`` unless
    ``targets == "opponents"``; opponents get ``eps_opp`` unless ``targets == "teammates"``.
    team_of (N,) team id of every agent.
    """
    same = team_of.unsqueeze(0) == team_of[idx].unsqueeze(1)  # (n, N)
    e_team = eps_team if targets in ("all", "teammates") else 0.0
    e_opp = eps_opp if targets in ("all", "opponents") else 0.0
    eps = torch.where(same, torch.tensor(e_team), torch.tensor(e_opp))
    eps[torch.arange(idx.shape[0]), idx] = 0.0
    return eps


def adversarial_step(a: torch.Tensor, g: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
    """Eq 30–32 with Eq 7's normalisation: a*_j = clip(a_j − ε_j g_j / ‖g_j‖₂, −1, 1).

    The one implementation of the adversarial step, used by both update rounds. ``a`` and
    ``g`` (…, 2): actions and ∇_a Q, each agent's (x, y) pair on the last axis, one per sample
    (so each sample's gradient is normalised on its own); ``eps`` broadcasts to ``a[..., 0]``
    (0 leaves a slot unchanged). ‖g_j‖ is an elementwise hypot: a norm over an axis of size 2
    is a slow reduction in torch.
    """
    norm = torch.hypot(g[..., 0], g[..., 1]).clamp_min(1e-12)
    unit = g / norm.unsqueeze(-1)
    return torch.addcmul(a, eps.unsqueeze(-1), unit, value=-1.0).clamp_(-1.0, 1.0)


def adversarial_actions(
    q_fn: Callable[[torch.Tensor], torch.Tensor], A: torch.Tensor, eps: torch.Tensor
) -> torch.Tensor:
    """:func:`adversarial_step` with g_j = ∇_{a_j} Q_k taken by autograd.

    q_fn maps joint actions A (n, B, N, 2) to Q (n, B, 1) — critic k scores A[k]; Q summed
    over samples separates each sample's gradient. eps (n, N) from :func:`perturbation_eps`.
    Returns a detached (n, B, N, 2) tensor.
    """
    a = A.detach().requires_grad_(True)
    with torch.enable_grad():
        (g,) = torch.autograd.grad(q_fn(a).sum(), a)
    return adversarial_step(a.detach(), g, eps[:, None, :])


def member_randn(
    shape: tuple[int, ...],
    generator: torch.Generator | Sequence[torch.Generator] | None,
    device: torch.device | str | None = None,
) -> torch.Tensor:
    """N(0, 1) draws of ``shape`` from one generator, or — given K generators — K equal
    blocks along the first axis, block k drawn from generator k exactly as a draw of the
    block's shape from it alone would be (how the members of a seed batch stay their seeds)."""
    if generator is None or isinstance(generator, torch.Generator):
        return torch.randn(shape, generator=generator, device=device)
    gens = list(generator)
    block = (shape[0] // len(gens), *shape[1:])
    return torch.cat([torch.randn(block, generator=g, device=device) for g in gens])


def state_attack(
    actor: Callable[[torch.Tensor], torch.Tensor],
    q_fn: Callable[[torch.Tensor, int], torch.Tensor],
    obs: torch.Tensor,
    num_candidates: int,
    sigma: float,
    generator: torch.Generator | Sequence[torch.Generator] | None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Algorithm 1 for every agent of a team at once.

    obs (n, E, D) true (scaled) observations. Candidates: the true observation and
    ``num_candidates`` copies s + N(0, σ²). ``actor`` maps (n, M, D) → (n, M, 2);
    ``q_fn(own_actions (n, C, E, 2), c)`` returns the target critic's Q (n, C, E) of the
    true joint observation with agent k's action replaced by its candidate action and all
    other actions at their unattacked values. Returns (chosen observation (n, E, D),
    its action μ(chosen) (n, E, 2)): the lowest-Q candidate, the true one on ties.
    With K generators the n rows are K members' teams, each member's noise drawn from its
    own generator (:func:`member_randn`).
    """
    n, e, d = obs.shape
    noise = member_randn((n, num_candidates, e, d), generator, obs.device)
    cand = torch.cat([obs.unsqueeze(1), obs.unsqueeze(1) + sigma * noise.to(obs.dtype)], dim=1)
    c = cand.shape[1]
    acts = actor(cand.reshape(n, c * e, d)).reshape(n, c, e, -1)
    q = q_fn(acts, c)  # (n, C, E)
    best = q.argmin(dim=1)  # first minimum: the true observation wins ties
    take = best[:, None, :, None]
    chosen = cand.gather(1, take.expand(n, 1, e, d)).squeeze(1)
    chosen_act = acts.gather(1, take.expand(n, 1, e, acts.shape[-1])).squeeze(1)
    return chosen, chosen_act
