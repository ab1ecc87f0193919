"""The update round written with autograd over the readable losses of :mod:`losses`.

This is the specification the fast round (:mod:`pursuit.algos.fused`, used by
``Learner.update``) is tested against, as ``pursuit.env.reference`` is for the environment
kernels: team by team, a critic step then an actor step with ``torch.optim.Adam``, per-agent
gradient clipping, then the soft target updates. Slow (about 640 ops a round), never used for
training.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from pursuit.algos.learner import TEAMS, Learner
from pursuit.algos.losses import TeamBatch, actor_loss, critic_loss, critic_target
from pursuit.algos.networks import clip_grad_norm_per_agent, soft_update
from pursuit.errors import NumericalError


def batch_tensors(learner: Learner, batch: dict[str, np.ndarray]) -> dict[str, Any]:
    """A sampled minibatch as tensors: scaled observations, every agent's target action."""
    dev = learner.device
    obs = {t: torch.as_tensor(batch[f"obs_{t}"], device=dev) * learner.scale[t] for t in TEAMS}
    nxt = {t: torch.as_tensor(batch[f"next_obs_{t}"], device=dev) * learner.scale[t] for t in TEAMS}
    with torch.no_grad():
        next_act = []
        for t in TEAMS:
            if t in learner.teams:
                a = learner.teams[t].actor_target(nxt[t].transpose(0, 1)).transpose(0, 1)
            else:
                a = torch.as_tensor(
                    learner.scripted[t].act(batch[f"next_obs_{t}"]),
                    dtype=torch.float32,
                    device=dev,
                )
            next_act.append(a)
    return {
        "obs": obs,
        "next_obs": nxt,
        "x": torch.cat([obs[t].flatten(1) for t in TEAMS], dim=1),
        "x_next": torch.cat([nxt[t].flatten(1) for t in TEAMS], dim=1),
        "act": torch.as_tensor(batch["act"], device=dev),
        "next_act": torch.cat(next_act, dim=1),
        "rew": torch.as_tensor(batch["rew"], device=dev),
        "not_term": 1.0 - torch.as_tensor(batch["term"], device=dev).float(),
    }


def team_batch(learner: Learner, t: str, bt: dict[str, Any]) -> TeamBatch:
    """The part of :func:`batch_tensors`' output one team's losses read."""
    return TeamBatch(
        obs=bt["obs"][t],
        next_obs=bt["next_obs"][t],
        x=bt["x"],
        x_next=bt["x_next"],
        act=bt["act"],
        next_act=bt["next_act"],
        rew=bt["rew"][:, learner.idx[t]].T,
        not_term=bt["not_term"],
    )


class ReferenceUpdate:
    """Autograd update rounds on a learner's own networks, with their own Adam optimisers
    (created here with zero moments, as a fresh learner's)."""

    def __init__(self, learner: Learner) -> None:
        self.learner = learner
        lc = learner.run.learner
        self.optim = {
            t: (
                torch.optim.Adam(team.actor.parameters(), lr=lc.actor_lr, foreach=True),
                torch.optim.Adam(team.critic.parameters(), lr=lc.critic_lr, foreach=True),
            )
            for t, team in learner.teams.items()
        }

    def update(self, batch: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """One round; returns per-agent losses (n,) as ``Learner.update`` does."""
        learner = self.learner
        lc = learner.run.learner
        bt = batch_tensors(learner, batch)
        stats: dict[str, torch.Tensor] = {}
        for t, team in learner.teams.items():
            b = team_batch(learner, t, bt)
            eps = team.eps if team.adversarial else None
            opt_a, opt_c = self.optim[t]
            y = critic_target(team.critic_target, team.spec.view, b, team.idx, lc.gamma, eps)
            lc_k = critic_loss(team.critic, team.spec.view, b, team.idx, y)
            if not bool(torch.isfinite(lc_k).all()):
                raise NumericalError(f"{t}/critic_loss")
            opt_c.zero_grad(set_to_none=True)
            lc_k.sum().backward()
            clip_grad_norm_per_agent(list(team.critic.parameters()), lc.grad_clip)
            opt_c.step()
            la_k = actor_loss(
                team.actor, team.critic, team.spec.view, b, team.idx, eps, lc.action_reg
            )
            if not bool(torch.isfinite(la_k).all()):
                raise NumericalError(f"{t}/actor_loss")
            params = list(team.actor.parameters())
            for p, g in zip(params, torch.autograd.grad(la_k.sum(), params)):
                p.grad = g
            clip_grad_norm_per_agent(params, lc.grad_clip)
            opt_a.step()
            stats[f"{t}/critic_loss"] = lc_k.detach()
            stats[f"{t}/actor_loss"] = la_k.detach()
        for team in learner.teams.values():
            soft_update(team.actor_target, team.actor, lc.tau)
            soft_update(team.critic_target, team.critic, lc.tau)
        return stats
