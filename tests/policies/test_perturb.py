"""Test-time perturbations: each has the statistics it claims, touches only the evaluated
side and never the true state; the white-box attacks stay in their ball and do what they
say (min-Q never raises Q, MAD beats random points of its ball, 0 steps is no attack)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from pursuit.algos.learner import Learner
from pursuit.config import TEAMS, load_scenario
from pursuit.config.run import load_run
from pursuit.env.vector import VecEnv
from pursuit.errors import UsageError
from pursuit.experiments.players import one_torch_thread
from pursuit.policies import perturb
from pursuit.policies.evaluate import wilson_ci
from pursuit.policies.perturb import Perturbation, WhiteBox, attack_pgd, attack_sample
from pursuit.policies.policy import Policy
from pursuit.policies.scripted import joint_action, make_scripted

CFG = load_scenario("paper")


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """Tiny matmuls: torch's extra threads only spin against the env's (see players)."""
    with one_torch_thread():
        yield


R = CFG.sensor_rays
L = CFG.pursuer.detect_range


def _rel(a: float, b: float) -> float:
    return abs(a - b) / b


# --------------------------------------------------------------------------- noise statistics
@pytest.mark.parametrize("sigma", [0.1, 1.0])
def test_kinematic_noise_has_its_sigma_and_spares_the_readings(sigma: float) -> None:
    obs = np.random.default_rng(0).uniform(0.0, 1.5, (20_000, 3, 15)).astype(np.float32)
    before = obs.copy()
    out = perturb.kinematic_noise(obs, sigma, R, np.random.default_rng(1))
    np.testing.assert_array_equal(obs, before)  # a copy: the input is untouched
    noise = (out - obs).astype(np.float64)
    assert _rel(float(noise[..., :-R].std()), sigma) < 0.05
    assert abs(float(noise[..., :-R].mean())) < 0.05 * sigma
    np.testing.assert_array_equal(out[..., -R:], obs[..., -R:])
    # every kinematic column is perturbed, not only some
    per_col = noise[..., :-R].reshape(-1, 15 - R).std(axis=0)
    assert np.all(np.abs(per_col - sigma) < 0.05 * sigma)


def test_reading_noise_has_its_sigma_and_stays_in_range() -> None:
    obs = np.full((20_000, 3, 15), 0.75, np.float32)  # readings mid-range: no clipping at σ 0.05
    out = perturb.reading_noise(obs, 0.05, R, L, np.random.default_rng(2))
    noise = (out - obs).astype(np.float64)
    assert _rel(float(noise[..., -R:].std()), 0.05) < 0.05
    np.testing.assert_array_equal(out[..., :-R], obs[..., :-R])
    wide = perturb.reading_noise(obs, 2.0, R, L, np.random.default_rng(3))
    assert wide[..., -R:].min() == 0.0 and wide[..., -R:].max() == np.float32(L)
    assert (wide[..., -R:] > 0).any() and (wide[..., -R:] < L).any()


@pytest.mark.parametrize("p", [0.1, 0.5])
def test_dropout_rate_is_within_its_binomial_interval(p: float) -> None:
    obs = np.random.default_rng(4).uniform(0.0, 1.0, (4000, 3, 15)).astype(np.float32)
    out = perturb.reading_dropout(obs, p, R, L, np.random.default_rng(5))
    dropped = out[..., -R:] == np.float32(L)
    n, k = dropped.size, int(dropped.sum())
    ci = wilson_ci(k, n, z=3.29)  # 99.9 %
    assert ci["lo"] <= p <= ci["hi"], (k / n, p)
    kept = ~dropped
    np.testing.assert_array_equal(out[..., -R:][kept], obs[..., -R:][kept])
    np.testing.assert_array_equal(out[..., :-R], obs[..., :-R])


def test_action_noise_has_its_sigma_and_is_clipped() -> None:
    act = np.zeros((20_000, 3, 2), np.float32)
    out = perturb.actuator_noise(act, 0.1, np.random.default_rng(6))
    assert _rel(float(out.astype(np.float64).std()), 0.1) < 0.05
    big = perturb.actuator_noise(act + 0.9, 1.0, np.random.default_rng(7))
    assert big.max() == 1.0 and big.min() >= -1.0


# --------------------------------------------------------------------------- white-box set-up
def _policy(algo: str) -> Policy:
    """An untrained learner whose online critics have drifted from their targets (as in
    training), so an attack reading the wrong critic shows."""
    run = load_run("smoke", overrides={"pursuers": algo, "evaders": "maddpg"})
    learner = Learner(run, seed=3)
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for team in learner.teams.values():
            for w in team.critic.parameters():
                w.add_(0.3 * w.abs().mean() * torch.randn(w.shape, generator=gen))
    return Policy(run, learner, Path(f"untrained-{algo}"))


def _observations(n: int = 256, steps: int = 4) -> dict[str, np.ndarray]:
    """Real observations a few random steps into episodes (velocities non-zero)."""
    env = VecEnv(CFG, num_envs=n, seed=11)
    obs = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(steps):
        obs = env.step(rng.uniform(-1, 1, (n, CFG.num_agents, 2))).obs
    return obs


@pytest.fixture(scope="module", params=["maddpg", "imddpg"])
def setup(
    request: pytest.FixtureRequest,
) -> tuple[WhiteBox, torch.Tensor, torch.Tensor, torch.Tensor]:
    """A victim's white box (joint or local critic), scaled observations and clean actions."""
    pol = _policy(request.param)
    wb = WhiteBox(pol, "pursuer")
    obs = _observations()
    s, x = wb.scaled(obs)
    with torch.no_grad():
        own = wb.actions(s)
        a_e = pol.team("evader").act(obs["evader"])
    clean = torch.cat([own, torch.as_tensor(a_e)], dim=1)
    return wb, s, x, clean


def _q(wb: WhiteBox, s, x, clean, delta, which="critic"):
    with torch.no_grad():
        return wb.q(which, s, x, clean, wb.actions(s + delta))


def test_whitebox_q_reads_each_agents_own_slot(setup) -> None:
    wb, s, x, clean = setup
    own = clean[:, :3].clone()
    q0 = wb.q("critic", s, x, clean, own)
    own[:, 0] = -own[:, 0]
    q1 = wb.q("critic", s, x, clean, own)
    assert (q1[:, 0] != q0[:, 0]).any()  # agent 0's critic sees its own new action
    torch.testing.assert_close(q1[:, 1:], q0[:, 1:], rtol=0, atol=0)  # the others do not


@pytest.mark.parametrize("kind", ["mad", "min_q"])
def test_pgd_stays_in_its_ball_and_zero_steps_is_no_attack(setup, kind) -> None:
    wb, s, x, clean = setup
    for eps in (0.02, 0.2):
        d = attack_pgd(wb, s, x, clean, eps, kind, 10, torch.Generator().manual_seed(0))
        assert float(d.abs().max()) <= eps + 1e-7
        assert float(d.abs().max()) > 0.5 * eps  # it moved
    for steps, eps in ((0, 0.2), (10, 0.0)):
        d = attack_pgd(wb, s, x, clean, eps, kind, steps, torch.Generator().manual_seed(0))
        assert torch.count_nonzero(d) == 0


def test_min_q_never_raises_q_and_lowers_it(setup) -> None:
    wb, s, x, clean = setup
    q_clean = _q(wb, s, x, clean, torch.zeros_like(s))
    for eps in (0.02, 0.1, 0.2):
        d = attack_pgd(wb, s, x, clean, eps, "min_q", 10, None)
        q_att = _q(wb, s, x, clean, d)
        assert bool((q_att <= q_clean + 1e-6).all()), float((q_att - q_clean).max())
        assert float((q_clean - q_att).mean()) > 0


def test_mad_deviates_at_least_as_much_as_random_points_of_its_ball(setup) -> None:
    wb, s, x, clean = setup
    eps = 0.1
    with torch.no_grad():
        mu = wb.actions(s)

    def dev(delta: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return ((wb.actions(s + delta) - mu) ** 2).sum(-1)

    gen = torch.Generator().manual_seed(5)
    start_gen = torch.Generator().manual_seed(5)  # the same draw as the attack's start
    d = attack_pgd(wb, s, x, clean, eps, "mad", 10, gen)
    start = eps * (2.0 * torch.rand(s.shape, generator=start_gen) - 1.0)
    assert bool((dev(d) >= dev(start)).all())  # never below its own random start
    rnd = torch.Generator().manual_seed(9)
    best_random = (
        torch.stack(
            [dev(eps * (2.0 * torch.rand(s.shape, generator=rnd) - 1.0)) for _ in range(16)]
        )
        .max(0)
        .values
    )
    assert float(dev(d).mean()) >= float(best_random.mean())  # and beats 16 random points


def test_attack_sample_picks_the_lowest_target_q(setup) -> None:
    wb, s, x, clean = setup
    q_clean = _q(wb, s, x, clean, torch.zeros_like(s), "critic_target")
    d = attack_sample(wb, s, x, clean, 0.2, 8, torch.Generator().manual_seed(1))
    q_att = _q(wb, s, x, clean, d, "critic_target")
    assert bool((q_att <= q_clean + 1e-5).all())
    assert float((q_clean - q_att).mean()) > 0
    moved = d.flatten(2).abs().sum(-1) > 0  # per (env, agent): a noisy candidate was chosen
    assert 0 < float(moved.float().mean()) < 1
    zero = attack_sample(wb, s, x, clean, 0.0, 8, torch.Generator().manual_seed(1))
    assert torch.count_nonzero(zero) == 0


# --------------------------------------------------------------------------- only the victim
class Recorder:
    """A scripted player that records what it was shown."""

    def __init__(self, name: str, team: str) -> None:
        self.inner = make_scripted(name, team, CFG, rng=np.random.default_rng(0))
        self.seen: list[np.ndarray] = []

    def act(self, obs_team: np.ndarray) -> np.ndarray:
        self.seen.append(np.array(obs_team, copy=True))
        return self.inner.act(obs_team)


FAMILIES = [
    ("obs_noise", 0.5, ""),
    ("ray_noise", 0.2, ""),
    ("ray_dropout", 0.5, ""),
    ("action_noise", 0.4, ""),
    ("attack_sample", 0.2, ""),
    ("attack_pgd", 0.2, "mad"),
    ("attack_pgd", 0.2, "min_q"),
]


@pytest.mark.parametrize(("family", "level", "variant"), FAMILIES)
@pytest.mark.parametrize("side", ["pursuer", "evader"])
def test_only_the_evaluated_side_is_perturbed(family, level, variant, side) -> None:
    other = "evader" if side == "pursuer" else "pursuer"
    obs = _observations(64, 2)
    truth = {t: v.copy() for t, v in obs.items()}
    attack = family.startswith("attack")
    pol = _policy("maddpg")
    players = {t: Recorder("flee", t) for t in ("pursuer", "evader")}  # flee reads the rays
    if attack:  # the victim acts through its networks
        players[side] = pol.team(side)
    rng, gen = perturb.generators(0, family)
    pert = Perturbation(
        side, family, level, CFG, rng, gen, WhiteBox(pol, side) if attack else None, variant
    )
    out = pert(players["pursuer"], players["evader"], obs)
    for t in TEAMS:  # the true observations are untouched
        np.testing.assert_array_equal(obs[t], truth[t])
    np.testing.assert_array_equal(players[other].seen[-1], truth[other])  # it sees the truth
    if not attack:
        shown = players[side].seen[-1]
        if family == "action_noise":
            np.testing.assert_array_equal(shown, truth[side])
        else:
            assert not np.array_equal(shown, truth[side])  # the victim saw a perturbed obs
    clean = joint_action(players["pursuer"], players["evader"], truth)
    cols = slice(0, 3) if side == "pursuer" else slice(3, 4)
    ocols = slice(3, 4) if side == "pursuer" else slice(0, 3)
    np.testing.assert_array_equal(out[:, ocols], clean[:, ocols])  # its actions are its own
    if not family.startswith("ray"):  # (a scripted policy may ignore a reading's change)
        assert not np.array_equal(out[:, cols], clean[:, cols])  # the victim's changed


def test_env_streams_draw_the_same_numbers_under_perturbation() -> None:
    """With the env's own noise on, its per-env streams advance identically whether or not
    a perturbation acts (the perturbation draws from its own generator)."""
    cfg = load_scenario("paper", obs_noise_std=0.1, action_noise_std=0.1)
    p, e = make_scripted("greedy", "pursuer", cfg), make_scripted("flee", "evader", cfg)
    keys = []
    for act in (
        joint_action,
        Perturbation("pursuer", "obs_noise", 1.0, cfg, *perturb.generators(0, "x")),
    ):
        env = VecEnv(cfg, num_envs=32, seed=4)
        obs = env.reset()
        trace = []
        for _ in range(10):
            obs = env.step(act(p, e, obs)).obs
            trace.append(env.state.rng.copy())
        keys.append(np.stack(trace))
    np.testing.assert_array_equal(keys[0], keys[1])


def test_attacks_refuse_scripted_teams_and_bad_levels() -> None:
    pol = _policy("maddpg")
    run = load_run("smoke", overrides={"pursuers": "greedy", "evaders": "maddpg"})
    scripted = Policy(run, Learner(run, seed=0), Path("scripted"))
    with pytest.raises(UsageError, match="scripted"):
        WhiteBox(scripted, "pursuer")
    rng, gen = perturb.generators(0, "x")
    with pytest.raises(UsageError, match="networks"):
        Perturbation("pursuer", "attack_sample", 0.1, CFG, rng, gen)
    with pytest.raises(UsageError, match="out of range"):
        Perturbation("pursuer", "ray_dropout", 1.5, CFG, rng, gen)
    with pytest.raises(UsageError, match="variant"):
        Perturbation("pursuer", "attack_pgd", 0.1, CFG, rng, gen, WhiteBox(pol, "pursuer"), "fgsm")
