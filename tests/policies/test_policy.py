"""Trained policies on every kind of observation, with clear refusals; user players (the
``act(obs_team) -> (E, n, 2)`` protocol) wherever a game takes players."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pursuit
from pursuit.config.run import load_run
from pursuit.errors import ActionError, UsageError
from pursuit.pettingzoo import parallel_env
from pursuit.policies.render import record_players, render_players
from pursuit.policies.rollout import rollout
from pursuit.training.train import train

SMALL = {"episodes": 20, "num_envs": 10, "batch_size": 32, "buffer_size": 2000, "warmup": 200}


@pytest.fixture(scope="module")
def policy(tmp_path_factory: pytest.TempPathFactory) -> pursuit.Policy:
    run_dir = tmp_path_factory.mktemp("policy") / "run"
    run = load_run("smoke", overrides={"pursuers": "maddpg", "evaders": "flee", "train": SMALL})
    train(run, run_dir, progress=False)
    return pursuit.load_policy(run_dir)


class Straight:
    """A user's own team player: full force along +x."""

    name = "straight"

    def act(self, obs_team: np.ndarray) -> np.ndarray:
        return np.tile(np.array([1.0, 0.0], np.float32), (*obs_team.shape[:2], 1))


def test_policy_acts_on_vecenv_and_pettingzoo_observations(policy: pursuit.Policy) -> None:
    env = pursuit.make_vec_env("paper", num_envs=3, seed=0)
    obs = env.reset()
    a = policy.act(obs)
    assert a.shape == (3, 4, 2) and np.abs(a).max() <= 1
    pz = parallel_env("paper")
    pobs, _ = pz.reset(seed=0)
    acts = policy.act(pobs)
    assert set(acts) == set(pz.agents) and all(v.shape == (2,) for v in acts.values())
    pz.step(acts)


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda o, p: {"pursuer_0": p["pursuer_0"]}, "no observation for pursuer_1"),
        (lambda o, p: {**p, "pursuer_9": p["pursuer_0"]}, "unknown agent 'pursuer_9'"),
        (lambda o, p: {**p, "pursuer_1": p["pursuer_1"][:14]}, "obs['pursuer_1']: shape (14,)"),
        (lambda o, p: {"pursuer": o["pursuer"]}, "missing team 'evader'"),
        (lambda o, p: {"pursuer": o["pursuer"][..., :14], "evader": o["evader"]}, "(envs, 3, 15)"),
        (lambda o, p: {"pursuer": o["pursuer"][:, :2], "evader": o["evader"]}, "shape (2, 2, 15)"),
        (lambda o, p: [1, 2], "expected a VecEnv observation mapping"),
    ],
    ids=["partial", "unknown", "width", "no-team", "team-width", "team-agents", "list"],
)
def test_bad_observations_are_refused_naming_what_is_wrong(
    policy: pursuit.Policy, make, needle: str
) -> None:
    obs = pursuit.make_vec_env("paper", num_envs=2, seed=0).reset()
    pobs, _ = parallel_env("paper").reset(seed=0)
    with pytest.raises(UsageError) as info:
        policy.act(make(obs, pobs))
    assert needle in str(info.value)


def test_a_team_player_refuses_the_wrong_width(policy: pursuit.Policy) -> None:
    with pytest.raises(UsageError, match=r"pursuer observations: shape \(2, 3, 14\)"):
        policy.team("pursuer").act(np.zeros((2, 3, 14), np.float32))


def test_evaluate_accepts_a_users_player_and_a_whole_policy(policy: pursuit.Policy) -> None:
    res = pursuit.evaluate(Straight(), "flee", scenario="paper", episodes=5)
    assert res.summary["pursuers"] == "straight" and res.summary["episodes"] == 5
    res = pursuit.evaluate(policy, "flee", episodes=5)  # its own training scenario
    assert res.summary["episodes"] == 5 and "@run" in res.summary["pursuers"]
    same = pursuit.evaluate(policy.team("pursuer"), "flee", scenario="paper", episodes=5)
    assert np.array_equal(same.rows["capture_events"], res.rows["capture_events"])


def test_render_and_rollout_accept_a_users_player(tmp_path: Path) -> None:
    drawn = render_players(Straight(), "still", "exp3", {"max_steps": 3}, 0, tmp_path, False)
    assert drawn["figure"].is_file()
    rec = record_players("greedy", Straight(), "exp3", {"max_steps": 3}, 0, 1, tmp_path, False)
    assert rec["metrics"].is_file()


def test_rollout_takes_every_kind_of_player_evaluate_takes(policy: pursuit.Policy) -> None:
    """Scripted names, a run folder, a whole Policy and a team player, as evaluate does."""
    named = rollout("paper", "greedy", "flee", seed=5, episode=2)
    rows = pursuit.evaluate("greedy", "flee", "paper", episodes=3, seed=5).rows
    assert named.info["pursuers"] == "greedy" and named.info["evaders"] == "flee"
    assert named.metrics["capture_events"] == int(rows["capture_events"][2])
    assert named.metrics["return_pursuers"] == pytest.approx(float(rows["return_pursuers"][2]))
    games = [
        rollout("paper", p, "flee", seed=0, max_steps=5)
        for p in (policy.source, str(policy.source), policy, policy.team("pursuer"))
    ]
    for traj in games[1:]:
        np.testing.assert_array_equal(traj.positions, games[0].positions)
    assert games[0].info["pursuers"] == policy.team("pursuer").name
    both = rollout("paper", policy, policy, seed=0, max_steps=5)
    np.testing.assert_array_equal(both.positions, games[0].positions)  # its evaders: flee
    with pytest.raises(UsageError, match="is not a player"):
        rollout("paper", 42, "flee", seed=0)


def test_a_player_returning_the_wrong_shape_is_named() -> None:
    class Bad:
        name = "bad"

        def act(self, obs_team: np.ndarray) -> np.ndarray:
            return np.zeros((obs_team.shape[0], 2))

    with pytest.raises(ActionError, match=r"pursuer player bad: act\(\) returned shape"):
        pursuit.evaluate(Bad(), "flee", scenario="paper", episodes=2)
    with pytest.raises(UsageError, match="is not a player"):
        pursuit.evaluate(42, "flee", scenario="paper", episodes=2)


def test_load_policy_refuses_a_wrong_run_dir_or_device_by_name(
    policy: pursuit.Policy, monkeypatch: pytest.MonkeyPatch
) -> None:
    with pytest.raises(UsageError, match=r"run_dir: 5 \(int\) is not a path; give a run folder"):
        pursuit.load_policy(5)  # type: ignore[arg-type]
    with pytest.raises(UsageError, match=r"device: 'gpu' is not a torch device; use cpu"):
        pursuit.load_policy(policy.source, device="gpu")
    monkeypatch.setattr("torch.cuda.is_available", lambda: False)
    with pytest.raises(UsageError, match=r"device: 'cuda' but CUDA is not available here"):
        pursuit.load_policy(policy.source, device="cuda")
    assert pursuit.load_policy(str(policy.source), device="cpu").name == policy.name
