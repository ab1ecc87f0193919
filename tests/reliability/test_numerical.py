"""Promise 8 — numerical faults: NaN/inf injected into a reward, an observation, a critic
weight (online or target), the Adam moments, or an absurd learning rate: detected within one
update round, the error says where it came from, exit code 4, and the last good checkpoint
is never overwritten. (tests/training/test_train.py has the basic NaN-weight and NaN-reward
cases.)"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from reliability_helpers import newest, run_config, temporaries, train_argv

from pursuit.cli import main
from pursuit.env.vector import VecEnv
from pursuit.errors import EXIT_NUMERIC, NumericalError
from pursuit.training import checkpoint
from pursuit.training.train import Trainer, train


@pytest.fixture
def half_run(tmp_path: Path) -> Path:
    """A run stopped at its first checkpoint (episode 20), to be resumed into a fault."""
    run_dir = tmp_path / "run"
    train(run_config(episodes=20), run_dir, progress=False)
    (run_dir / "DONE").unlink()
    return run_dir


def _assert_last_good_kept(run_dir: Path, good: Path) -> None:
    assert newest(run_dir) == good
    checkpoint.verify(good)
    assert not temporaries(run_dir)


ENV_FAULTS = [
    (
        "reward-nan",
        "reward",
        (3, 2),
        np.nan,
        "non-finite reward nan from the environment (env 3, pursuer_2)",
    ),
    (
        "reward-inf",
        "reward",
        (0, 3),
        np.inf,
        "non-finite reward inf from the environment (env 0, evader_0)",
    ),
    (
        "obs-nan",
        "pursuer",
        (1, 0, 4),
        np.nan,
        "non-finite observation from the environment (env 1, pursuer_0, component 4)",
    ),
    (
        "obs-inf",
        "evader",
        (7, 0, 14),
        -np.inf,
        "non-finite observation from the environment (env 7, evader_0, component 14)",
    ),
]


@pytest.mark.parametrize(
    ("where", "index", "value", "message"),
    [f[1:] for f in ENV_FAULTS],
    ids=[f[0] for f in ENV_FAULTS],
)
def test_non_finite_env_output_exits_4_and_keeps_the_checkpoint(
    half_run: Path, capsys, monkeypatch, where, index, value, message
) -> None:
    good = newest(half_run)
    real_step = VecEnv.step
    calls = {"n": 0}

    def faulty_step(self: VecEnv, actions: Any) -> Any:
        out = real_step(self, actions)
        calls["n"] += 1
        if calls["n"] == 37:  # mid-episode, after the resume
            target = out.reward if where == "reward" else out.next_obs[where]
            target[index] = value
        return out

    monkeypatch.setattr(VecEnv, "step", faulty_step)
    rc = main(train_argv(half_run, resume="yes"))
    err = capsys.readouterr().err
    assert rc == EXIT_NUMERIC, err
    assert message in err and "Traceback" not in err
    assert calls["n"] == 37  # caught at the very step it appeared, before it reached the buffer
    _assert_last_good_kept(half_run, good)


def test_non_finite_env_output_never_reaches_the_buffer(tmp_path: Path, monkeypatch) -> None:
    t = Trainer(run_config(), tmp_path / "run", progress=False)
    real_step = t.env.step

    def faulty_step(actions: Any) -> Any:
        out = real_step(actions)
        out.next_obs["pursuer"][2, 1, 0] = np.nan
        return out

    for _ in range(5):
        t.collect()
    monkeypatch.setattr(t.env, "step", faulty_step)
    with pytest.raises(NumericalError, match="env 2, pursuer_1, component 0"):
        t.collect()
    assert all(
        np.isfinite(v[: len(t.buffer)]).all() for v in t.buffer.data.values() if v.dtype.kind == "f"
    )


def _poison(t: Trainer, what: str) -> str:
    """Inject a NaN/inf into the learner; returns the name the error must give."""
    team = t.learner.teams["pursuer"]
    with torch.no_grad():
        if what == "critic":
            team.critic.layers[0].weight[1, 2, 3] = float("nan")
            return "'critic.layers.0.weight'"
        if what == "critic_target":
            team.critic_target.layers[1].weight[0, 0, 0] = float("inf")
            return "'critic_target.layers.1.weight'"
    if what == "adam":
        opt_c = t.learner.optim["pursuer"][1]
        next(iter(opt_c.state.values()))["exp_avg_sq"].fill_(float("nan"))
        return "critic"
    raise ValueError(what)


@pytest.mark.parametrize("what", ["critic", "critic_target", "adam"])
def test_poisoned_learner_is_caught_within_one_update_round(half_run: Path, what: str) -> None:
    good = newest(half_run)
    t = Trainer(run_config(), half_run, resume=True, progress=False)
    name = _poison(t, what)
    rounds = t.c.updates
    with pytest.raises(NumericalError) as info:
        t.run_loop()
    msg = str(info.value)
    assert "pursuer" in msg and name in msg, msg
    assert f"the last good checkpoint {good} is kept" in msg
    assert t.c.updates - rounds <= 1, "more than one update round with a poisoned learner"
    _assert_last_good_kept(half_run, good)


def test_poison_just_before_a_checkpoint_is_never_saved(half_run: Path) -> None:
    """A NaN weight appearing right before a checkpoint is due (e.g. an overflowing backward
    pass with a finite loss) must not become the newest checkpoint."""
    good = newest(half_run)
    t = Trainer(run_config(), half_run, resume=True, progress=False)
    real_update = t.update

    def update_then_poison(n: int) -> None:
        real_update(n)
        if n and t.c.episodes == 40:  # the update round right before the episode-40 save
            _poison(t, "critic")

    t.update = update_then_poison  # type: ignore[method-assign]
    with pytest.raises(
        NumericalError, match=r"'critic\.layers\.0\.weight' at checkpoint time: not saved"
    ):
        t.run_loop()
    _assert_last_good_kept(half_run, good)


def test_absurd_learning_rate_diverges_and_is_caught_within_one_update_round(
    half_run: Path,
) -> None:
    good = newest(half_run)
    t = Trainer(run_config(), half_run, resume=True, progress=False)
    for opt in t.learner.optim["pursuer"]:  # beyond what the config allows (at most 10)
        for group in opt.param_groups:
            group["lr"] = 1e30
    rounds = t.c.updates
    with pytest.raises(NumericalError, match=r"training diverged \(learning rate too high\?"):
        t.run_loop()
    assert t.c.updates - rounds <= 1
    _assert_last_good_kept(half_run, good)


def test_absurd_learning_rate_exits_4_via_the_cli(half_run: Path, capsys, monkeypatch) -> None:
    from pursuit.algos.learner import Learner

    good = newest(half_run)
    real = Learner.load_state_dict

    def absurd(self: Learner, state: Any) -> None:  # resume, then the learning rate explodes
        real(self, state)
        for opts in self.optim.values():
            for opt in opts:
                for group in opt.param_groups:
                    group["lr"] = 1e30

    monkeypatch.setattr(Learner, "load_state_dict", absurd)
    rc = main(train_argv(half_run, resume="yes"))
    err = capsys.readouterr().err
    assert rc == EXIT_NUMERIC, err
    assert "training diverged" in err and str(good) in err and "Traceback" not in err
    _assert_last_good_kept(half_run, good)


def test_absurd_learning_rate_in_the_config_is_refused(tmp_path: Path, capsys) -> None:
    rc = main(train_argv(tmp_path / "run", sets=["learner.actor_lr=1e6"]))
    err = capsys.readouterr().err
    assert rc == 2 and "learner.actor_lr: 1000000.0 is out of range; allowed (0, 10]" in err
