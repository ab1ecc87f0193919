"""Scripted policies: API, shapes, hand-computed cases, and oracles over many episodes."""

from __future__ import annotations

import numpy as np
import pytest

from pursuit import load_scenario, make_vec_env
from pursuit.env.metrics import episode_metrics
from pursuit.errors import UsageError
from pursuit.policies.scripted import SCRIPTED, ObsLayout, joint_action, make_scripted

PAPER = load_scenario("paper")


def test_names() -> None:
    assert SCRIPTED == ("greedy", "flee", "still", "random")


@pytest.mark.parametrize(
    ("name", "team", "needle"),
    [
        ("gredy", "pursuer", "did you mean 'greedy'"),
        ("greedy", "pursuers", "did you mean 'pursuer'"),
    ],
)
def test_bad_name_or_team(name: str, team: str, needle: str) -> None:
    with pytest.raises(UsageError, match=needle) as err:
        make_scripted(name, team, PAPER)
    assert repr(name if name != "greedy" else team) in str(err.value)
    assert "allowed:" in str(err.value)


@pytest.mark.parametrize("noise", [0.0, 0.5])
@pytest.mark.parametrize("name", SCRIPTED)
def test_shapes_and_range(name: str, noise: float) -> None:
    env = make_vec_env("paper", num_envs=7, seed=1, obs_noise_std=noise)
    obs = env.reset()
    for team in ("pursuer", "evader"):
        pol = make_scripted(name, team, env.config, np.random.default_rng(0))
        for _ in range(3):
            a = pol.act(obs[team])
            assert a.shape == (7, env.team_sizes[team], 2)
            assert a.dtype == np.float32
            assert np.isfinite(a).all() and (np.abs(a) <= 1.0).all()
    out = env.step(
        joint_action(
            make_scripted(name, "pursuer", env.config, np.random.default_rng(0)),
            make_scripted(name, "evader", env.config, np.random.default_rng(1)),
            obs,
        )
    )
    assert out.reward.shape == (7, 4)


def test_wrong_observation_shape() -> None:
    pol = make_scripted("greedy", "pursuer", PAPER)
    with pytest.raises(ValueError, match=r"expected \(envs, 3, 15\)"):
        pol.act(np.zeros((2, 1, 15)))


def _obs(
    lay: ObsLayout,
    pos: tuple[float, float],
    opp_rel: list[tuple[float, float]],
    vel: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """One agent's observation (1, 1, D) in a 1-vs-m game, nothing sensed."""
    o = np.zeros((1, 1, lay.dim))
    o[0, 0, :4] = [*vel, *pos]
    o[0, 0, 4 : 4 + 2 * len(opp_rel)] = np.ravel(opp_rel)
    o[0, 0, -lay.n_rays :] = lay.sense
    return o


def test_greedy_from_rest_pushes_straight_at_the_nearest() -> None:
    cfg = load_scenario("paper", num_pursuers=1, num_evaders=2)
    lay = ObsLayout.of(cfg, "pursuer")
    a = make_scripted("greedy", "pursuer", cfg).act(_obs(lay, (0, 0), [(-6.0, 8.0), (3.0, 4.0)]))
    np.testing.assert_allclose(a[0, 0], [0.6, 0.8], atol=1e-6)


def test_flee_slides_along_a_wall_instead_of_pushing_into_it() -> None:
    cfg = load_scenario("paper", num_pursuers=1, num_evaders=1)
    lay = ObsLayout.of(cfg, "evader")
    # Evader at rest 0.5 km from the east wall; the pursuer 2 km west of it.
    a = make_scripted("flee", "evader", cfg).act(_obs(lay, (9.5, 0.0), [(-2.0, 0.0)]))[0, 0]
    assert a[0] <= 0.1 and abs(a[1]) >= 0.9
    # From the centre it runs away from the pursuer (within a heading step of straight away).
    a = make_scripted("flee", "evader", cfg).act(_obs(lay, (0.0, 0.0), [(-2.0, 0.0)]))[0, 0]
    assert a[0] >= 0.9 and np.linalg.norm(a) == pytest.approx(1.0, abs=1e-6)


def test_still_is_zero_and_random_follows_its_generator() -> None:
    obs = make_vec_env("paper", num_envs=5, seed=0).reset()["pursuer"]
    assert not make_scripted("still", "pursuer", PAPER).act(obs).any()
    a1 = make_scripted("random", "pursuer", PAPER, np.random.default_rng(3)).act(obs)
    a2 = make_scripted("random", "pursuer", PAPER, np.random.default_rng(3)).act(obs)
    a3 = make_scripted("random", "pursuer", PAPER, np.random.default_rng(4)).act(obs)
    np.testing.assert_array_equal(a1, a2)
    assert not np.array_equal(a1, a3)


def _play(pursuers: str, evaders: str, episodes: int = 256, seed: int = 0) -> dict[str, np.ndarray]:
    """Metrics of one paper-scenario episode per env (all end together at T)."""
    env = make_vec_env("paper", num_envs=episodes, seed=seed)
    rng_p, rng_e = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    pol_p = make_scripted(pursuers, "pursuer", env.config, rng_p)
    pol_e = make_scripted(evaders, "evader", env.config, rng_e)
    obs = env.reset()
    for _ in range(env.config.max_steps):
        out = env.step(joint_action(pol_p, pol_e, obs))
        obs = out.obs
    assert out.done.all()
    return episode_metrics(out, env.config.num_pursuers)


def test_oracle_greedy_catches_a_still_evader_random_rarely_does() -> None:
    greedy, rand, still = (_play(p, "still") for p in ("greedy", "random", "still"))
    # Greedy pursuers should catch a still evader in (nearly) every episode; random ones
    # stumble into range in a minority. Margins are wide on purpose, not tuned.
    assert greedy["success"].mean() >= 0.9
    assert rand["success"].mean() <= 0.6
    assert greedy["success"].mean() - rand["success"].mean() >= 0.3
    assert greedy["capture_events"].mean() >= 10 * max(rand["capture_events"].mean(), 0.1)
    # Nobody moves: spawns keep every pursuer outside attack range, so no capture at all.
    assert still["success"].sum() == 0
    assert greedy["capture_events"].mean() > still["capture_events"].mean()


def test_oracle_fleeing_beats_standing_still() -> None:
    flee, still = _play("greedy", "flee"), _play("greedy", "still")
    assert flee["capture_events"].mean() < 0.5 * still["capture_events"].mean()
    assert flee["success"].mean() < still["success"].mean()


def test_the_evaluation_bar_moves_every_step(monkeypatch) -> None:
    """All episodes of a batch end together at T; the bar counts whole episodes, and the
    step the batch is at shows beside it, so the bar still moves step by step."""
    import tqdm.auto

    from pursuit.policies.evaluate import play

    updates: list[float] = []
    steps: list[str] = []

    class Bar:
        def __init__(self, *a, **kw) -> None: ...
        def update(self, n: float) -> None:
            updates.append(n)

        def set_postfix_str(self, text: str, **kw) -> None:
            steps.append(text)

        def close(self) -> None: ...

    monkeypatch.setattr(tqdm.auto, "tqdm", Bar)
    cfg = load_scenario("paper", max_steps=10)
    pol = make_scripted("still", "pursuer", cfg), make_scripted("still", "evader", cfg)
    play(*pol, cfg, episodes=6, seed=0, chunk=4, progress=True)
    assert sum(updates) == 6 and all(float(u).is_integer() for u in updates)
    assert len(steps) >= 18 and steps[:2] == ["step 1/10", "step 2/10"]  # both batches
