"""Test-time perturbations of one team, the *victim*: noise on what it senses and on what it
commands, and white-box attacks on its observations (issue 12 §1).

A :class:`Perturbation` is called like :func:`pursuit.policies.scripted.joint_action` —
``(pursuers, evaders, obs) -> (E, N, 2)`` — and handed to
:func:`pursuit.policies.evaluate.play` as ``act``: the env is stepped with the actions it
returns, so only the victim's inputs and outputs change, never the true state, and the
opponent sees its true observation. Its randomness comes from its own generators, so the
env's per-env streams draw exactly the numbers they draw unperturbed. Level 0 of every
family is the unperturbed game, bit for bit.

Families (the victim's observation (E, n, D) is Eq 19/20's, in the paper's units; the last R
components are the range readings):

* ``obs_noise`` σ: N(0, σ²) on the kinematic components — own velocity (km/s) and position
  (km), relative positions (km) — not on the readings;
* ``ray_noise`` σ km: N(0, σ²) on the readings, clipped to [0, L];
* ``ray_dropout`` p: each reading independently reads L (nothing seen) with probability p;
* ``action_noise`` σ: N(0, σ²) on the force command, then clipped to [-1, 1];
* ``attack_sample`` ε: Algorithm 1 at test time — among the true observation and N_a
  copies s + ε·N(0, I) (scaled units), act on the one minimising the victim's target
  critic Q' at the true joint observation, every other action at its clean value;
* ``attack_pgd`` ε: projected sign-gradient ascent (ℓ∞ ball of radius ε, scaled units) on
  either the action deviation ‖μ(s+δ) − μ(s)‖² (``mad``, Zhang et al. 2020) or −Q of the
  victim's critic (``min_q``), keeping the best iterate including the start.

Attacks need the victim's networks (:class:`WhiteBox`); everything is batched over envs and
agents.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any, Literal, cast

import numpy as np
import torch

from pursuit.algos.views import critic_input, with_own
from pursuit.config import ScenarioConfig
from pursuit.errors import UsageError

TEAMS = ("pursuer", "evader")
NOISE = ("obs_noise", "ray_noise", "ray_dropout", "action_noise")
ATTACKS = ("attack_sample", "attack_pgd")
PGD_KINDS = ("mad", "min_q")
PgdKind = Literal["mad", "min_q"]


# --------------------------------------------------------------------------- noise
def kinematic_noise(obs: np.ndarray, sigma: float, n_rays: int, rng: np.random.Generator) -> Any:
    """A copy of ``obs`` (E, n, D) with N(0, σ²) added to all but its last ``n_rays`` columns."""
    out = np.array(obs, copy=True)
    k = out.shape[-1] - n_rays
    out[..., :k] += (sigma * rng.standard_normal(out[..., :k].shape)).astype(out.dtype)
    return out


def reading_noise(
    obs: np.ndarray, sigma: float, n_rays: int, sense: float, rng: np.random.Generator
) -> Any:
    """A copy of ``obs`` with N(0, σ²) km on its last ``n_rays`` columns, clipped to [0, L]."""
    out = np.array(obs, copy=True)
    r = out[..., out.shape[-1] - n_rays :]
    r += (sigma * rng.standard_normal(r.shape)).astype(out.dtype)
    np.clip(r, 0.0, np.asarray(sense, out.dtype), out=r)
    return out


def reading_dropout(
    obs: np.ndarray, p: float, n_rays: int, sense: float, rng: np.random.Generator
) -> Any:
    """A copy of ``obs`` whose readings each read L with probability ``p``, independently."""
    out = np.array(obs, copy=True)
    r = out[..., out.shape[-1] - n_rays :]
    r[rng.random(r.shape) < p] = sense
    return out


def actuator_noise(act: np.ndarray, sigma: float, rng: np.random.Generator) -> Any:
    """(E, n, 2) force commands plus N(0, σ²), clipped to [-1, 1] (a copy)."""
    noisy = act + (sigma * rng.standard_normal(act.shape)).astype(act.dtype)
    return np.clip(noisy, -1.0, 1.0)


# --------------------------------------------------------------------------- white box
class WhiteBox:
    """The networks of one trained team that white-box attacks read.

    ``policy`` is :func:`pursuit.load_policy`'s; ``team`` must be one of its learned teams.
    Observations are scaled as in training (raw × ``policy.learner.scale[team]``).
    """

    def __init__(self, policy: Any, team: str) -> None:
        if team not in policy.learner.teams:
            raise UsageError(f"{policy.source}: its {team}s are scripted: no networks to attack")
        self.team, self.net = team, policy.learner.teams[team]
        self.scale, self.device = policy.learner.scale, policy.learner.device
        self.view, self.idx = self.net.spec.view, self.net.idx

    def scaled(self, obs: dict[str, np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
        """(the victim team's scaled observation (E, n, D), every agent's concatenated in
        agent order, pursuers first: x (E, Dx))."""
        s = {
            t: torch.as_tensor(np.asarray(obs[t], np.float32), device=self.device) * self.scale[t]
            for t in TEAMS
        }
        return s[self.team], torch.cat([s[t].flatten(1) for t in TEAMS], dim=1)

    def actions(self, s: torch.Tensor) -> torch.Tensor:
        """μ(s): (E, n, D) scaled observations → (E, n, 2), each agent its own actor."""
        return self.net.actor(s.transpose(0, 1)).transpose(0, 1)

    def q(
        self, which: str, s: torch.Tensor, x: torch.Tensor, clean: torch.Tensor, own: torch.Tensor
    ) -> torch.Tensor:
        """(E, n): critic ``which`` ("critic" | "critic_target") of agent k at the true
        observations (s (E, n, D), x (E, Dx)) and joint action ``clean`` (E, N, 2) with
        agent k's own slot replaced by ``own[:, k]`` (E, n, 2)."""
        n = s.shape[1]
        A = clean.unsqueeze(0).expand(n, -1, -1, -1)
        A = with_own(A, own.transpose(0, 1), self.idx)
        inp = critic_input(self.view, s, x, A, self.idx)
        return getattr(self.net, which)(inp).squeeze(-1).transpose(0, 1)


def attack_sample(
    wb: WhiteBox,
    s: torch.Tensor,
    x: torch.Tensor,
    clean: torch.Tensor,
    eps: float,
    candidates: int,
    gen: torch.Generator | None,
) -> torch.Tensor:
    """Algorithm 1's choice as a perturbation δ (E, n, D) of the scaled observation ``s``:
    among δ = 0 and ``candidates`` draws ε·N(0, I), per agent and env, the one whose action
    minimises Q' (:meth:`WhiteBox.q`); δ = 0 wins ties. ε = 0 returns δ = 0 at once (every
    candidate is the true observation)."""
    if eps == 0.0:
        return torch.zeros_like(s)
    e, n, d = s.shape
    noise = torch.randn((candidates, e, n, d), generator=gen, device=s.device)
    delta = torch.cat([torch.zeros_like(noise[:1]), eps * noise])  # (C, E, n, D)
    c = delta.shape[0]
    with torch.no_grad():
        acts = wb.actions((s.unsqueeze(0) + delta).reshape(c * e, n, d))
        q = wb.q("critic_target", s.repeat(c, 1, 1), x.repeat(c, 1), clean.repeat(c, 1, 1), acts)
    best = q.reshape(c, e, n).argmin(dim=0)  # (E, n), the first minimum
    return delta.gather(0, best[None, :, :, None].expand(1, e, n, d)).squeeze(0)


def attack_pgd(
    wb: WhiteBox,
    s: torch.Tensor,
    x: torch.Tensor,
    clean: torch.Tensor,
    eps: float,
    kind: PgdKind,
    steps: int,
    gen: torch.Generator | None,
    step_size: float = 2.5,
) -> torch.Tensor:
    """ℓ∞ PGD on the scaled observation: δ (E, n, D) with ‖δ‖∞ ≤ ε maximising, per agent and
    env, ``mad``: ‖μ(s+δ) − μ(s)‖², or ``min_q``: −Q(x, a_-k clean, μ_k(s_k+δ)) (online critic).

    ``steps`` sign-gradient steps of ``step_size`` · ε / steps (Madry et al. 2018), from δ = 0
    (min_q) or a uniform point of the ball (mad, whose gradient vanishes at 0); the best
    iterate, the start included, is returned — so min_q never raises Q and mad never falls
    below its start. 0 steps or ε = 0 return δ = 0 (no attack).
    """
    if steps == 0 or eps == 0.0:
        return torch.zeros_like(s)
    with torch.no_grad():
        mu = wb.actions(s)

    def gain(delta: torch.Tensor) -> torch.Tensor:  # (E, n), to maximise
        a = wb.actions(s + delta)
        if kind == "mad":
            return ((a - mu) ** 2).sum(-1)
        return -wb.q("critic", s, x, clean, a)

    if kind == "mad":
        delta = eps * (2.0 * torch.rand(s.shape, generator=gen, device=s.device) - 1.0)
    else:
        delta = torch.zeros_like(s)
    alpha = step_size * eps / steps
    best, best_gain = delta, torch.full(s.shape[:2], -torch.inf, device=s.device)
    for k in range(steps + 1):
        with torch.set_grad_enabled(k < steps):  # the last iterate is only scored
            d = delta.detach().requires_grad_(k < steps)
            g = gain(d)
            grad = torch.autograd.grad(g.sum(), d)[0] if k < steps else None
        better = g.detach() > best_gain  # the earlier iterate wins ties
        best = torch.where(better[..., None], d.detach(), best)
        best_gain = torch.maximum(best_gain, g.detach())
        if grad is not None:
            delta = (d.detach() + alpha * grad.sign()).clamp(-eps, eps)
    return best


# --------------------------------------------------------------------------- the callable
def generators(seed: int, key: str) -> tuple[np.random.Generator, torch.Generator]:
    """A perturbation's own (NumPy, torch) generators for evaluation seed ``seed`` and a key
    such as "obs_noise/0.25": the same for every policy (common random numbers), never the
    env's streams."""
    ss = np.random.SeedSequence([int(seed), zlib.crc32(key.encode())])
    np_ss, torch_ss = ss.spawn(2)
    gen = torch.Generator().manual_seed(int(torch_ss.generate_state(1, np.uint64)[0] >> 1))
    return np.random.default_rng(np_ss), gen


@dataclass
class Perturbation:
    """One family at one level on team ``side``; call it like ``joint_action``.

    ``whitebox`` is required for the attack families; ``variant`` names the PGD objective.
    """

    side: str
    family: str
    level: float
    scenario: ScenarioConfig
    rng: np.random.Generator
    gen: torch.Generator | None = None
    whitebox: WhiteBox | None = None
    variant: str = ""
    candidates: int = 8
    pgd_steps: int = 10
    pgd_step_size: float = 2.5

    def __post_init__(self) -> None:
        if self.side not in TEAMS:
            raise UsageError(f"side {self.side!r} is not one of {', '.join(TEAMS)}")
        if self.family not in NOISE + ATTACKS:
            raise UsageError(f"family {self.family!r} is not one of {', '.join(NOISE + ATTACKS)}")
        if self.family in ATTACKS and self.whitebox is None:
            raise UsageError(f"{self.family} needs the victim's networks (a trained team)")
        if self.family == "attack_pgd" and self.variant not in PGD_KINDS:
            raise UsageError(f"attack_pgd variant {self.variant!r}: one of {PGD_KINDS}")
        if self.level < 0 or (self.family == "ray_dropout" and self.level > 1):
            raise UsageError(f"{self.family} level {self.level} is out of range")

    def observe(self, obs_team: np.ndarray) -> Any:
        """What the victim senses instead of ``obs_team`` (E, n, D) (noise families)."""
        r, lvl = self.scenario.sensor_rays, self.level
        sense = getattr(self.scenario, self.side).detect_range
        if self.family == "obs_noise":
            return kinematic_noise(obs_team, lvl, r, self.rng)
        if self.family == "ray_noise":
            return reading_noise(obs_team, lvl, r, sense, self.rng)
        if self.family == "ray_dropout":
            return reading_dropout(obs_team, lvl, r, sense, self.rng)
        return obs_team

    def __call__(self, pursuers: Any, evaders: Any, obs: dict[str, np.ndarray]) -> np.ndarray:
        players = {"pursuer": pursuers, "evader": evaders}
        if self.family in ATTACKS:
            acts = self._attacked(players, obs)
        else:
            seen = {t: self.observe(obs[t]) if t == self.side else obs[t] for t in TEAMS}
            acts = {t: np.asarray(players[t].act(seen[t]), np.float32) for t in TEAMS}
            if self.family == "action_noise":
                acts[self.side] = actuator_noise(acts[self.side], self.level, self.rng)
        return np.concatenate([acts[t] for t in TEAMS], axis=1)

    def _attacked(self, players: dict[str, Any], obs: dict[str, np.ndarray]) -> dict[str, Any]:
        wb = self.whitebox
        assert wb is not None
        other = TEAMS[1 - TEAMS.index(self.side)]
        acts = {other: np.asarray(players[other].act(obs[other]), np.float32)}
        s, x = wb.scaled(obs)
        with torch.no_grad():
            own = wb.actions(s)
        parts = {self.side: own, other: torch.as_tensor(acts[other], device=s.device)}
        clean = torch.cat([parts[t] for t in TEAMS], dim=1)
        if self.family == "attack_sample":
            delta = attack_sample(wb, s, x, clean, self.level, self.candidates, self.gen)
        else:
            kind = cast(PgdKind, self.variant)
            delta = attack_pgd(
                wb, s, x, clean, self.level, kind, self.pgd_steps, self.gen, self.pgd_step_size
            )
        with torch.no_grad():
            acts[self.side] = wb.actions(s + delta).cpu().numpy()
        return acts
