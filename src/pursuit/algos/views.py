"""What a critic is fed: the only difference between IMDDPG and MADDPG.

Shapes: a team of n agents (global indices ``idx``) among N agents in all; a minibatch
of B samples. Each of the team's n critics may see its own joint action, so actions come
as ``A`` (n, B, N, 2) — the batch's actions expanded, with some slots replaced (the
actor's μ_i(s_i), or an adversarial perturbation).
"""

from __future__ import annotations

import torch

from pursuit.algos.variants import View


def local_input(obs_team: torch.Tensor, A: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """IMDDPG: critic k sees its own observation and action. → (n, B, D + 2).

    obs_team (B, n, D); A (n, B, N, 2); idx (n,) global index of each team agent.
    """
    n = idx.shape[0]
    own = A[torch.arange(n), :, idx]  # (n, B, 2)
    return torch.cat([obs_team.transpose(0, 1), own], dim=-1)


def joint_input(x: torch.Tensor, A: torch.Tensor) -> torch.Tensor:
    """MADDPG: every critic sees every agent's observation and action, both teams.

    x (B, Dx) all observations concatenated in agent order — or (n, B, Dx), one per critic
    (when the critics belong to different games); A (n, B, N, 2). → (n, B, Dx + 2N).
    """
    n, b = A.shape[0], A.shape[1]
    xs = x.unsqueeze(0).expand(n, -1, -1) if x.dim() == 2 else x
    return torch.cat([xs, A.reshape(n, b, -1)], dim=-1)


def critic_input(
    view: View, obs_team: torch.Tensor, x: torch.Tensor, A: torch.Tensor, idx: torch.Tensor
) -> torch.Tensor:
    return local_input(obs_team, A, idx) if view == "local" else joint_input(x, A)


def critic_input_dim(view: View, obs_dim_team: int, obs_dim_all: int, num_agents: int) -> int:
    """Input width of one critic: D + 2 (local, 17 for the paper's 3v1) or Dx + 2N (joint)."""
    return obs_dim_team + 2 if view == "local" else obs_dim_all + 2 * num_agents


def with_own(A: torch.Tensor, own: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """A (n, B, N, 2) with critic k's own slot idx[k] replaced by own[k] (n, B, 2).

    Differentiable in ``own``; the other slots are untouched.
    """
    n, _, num, _ = A.shape
    mask = torch.zeros(n, 1, num, 1, dtype=A.dtype, device=A.device)
    mask[torch.arange(n), 0, idx, 0] = 1.0
    return A * (1.0 - mask) + own.unsqueeze(2) * mask
