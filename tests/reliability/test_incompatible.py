"""Promise 6 — incompatible checkpoints (other agent counts, observation sizes, algorithm,
network shape) are refused, listing the differing fields (``num_pursuers: 3 → 4``), with
exit code 3: on ``train --resume`` with a changed config, for a checkpoint that another
run wrote, and for ``evaluate --pursuers-from`` on another scenario."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from reliability_helpers import metrics, run_config, train_argv

from pursuit.cli import main
from pursuit.errors import EXIT_CHECKPOINT
from pursuit.training import checkpoint
from pursuit.training.train import train

CHANGES = [
    (["--set", "scenario.num_pursuers=4"], "scenario.num_pursuers: 3 → 4"),
    (["--set", "scenario.num_evaders=2"], "scenario.num_evaders: 1 → 2"),
    (["--set", "scenario.sensor_rays=7"], "scenario.sensor_rays: 5 → 7"),  # observation size
    (["--pursuers", "imddpg"], "pursuers: a2maddpg → imddpg"),
    (["--evaders", "greedy"], "evaders: maddpg → greedy"),
    (["--set", "learner.critic_hidden=[32, 32]"], "learner.critic_hidden: [64, 64] → [32, 32]"),
    (["--set", 'learner.activation="tanh"'], "learner.activation: relu → tanh"),
    (["--set", "learner.layer_norm=true"], "learner.layer_norm: False → True"),
    (["--set", "train.buffer_size=3000"], "train.buffer_size: 2000 → 3000"),
]


@pytest.mark.parametrize(("extra", "listed"), CHANGES, ids=[c[1].split(":")[0] for c in CHANGES])
def test_resume_with_a_changed_config_is_refused_listing_the_fields(
    run_dir: Path, capsys, extra, listed: str
) -> None:
    before = metrics(run_dir), (run_dir / "config.toml").read_text()
    rc = main(train_argv(run_dir, resume="yes") + extra)
    err = capsys.readouterr().err
    assert rc == EXIT_CHECKPOINT, err
    assert "cannot resume with a different configuration" in err and listed in err
    assert "Traceback" not in err
    assert (metrics(run_dir), (run_dir / "config.toml").read_text()) == before


def test_resume_may_change_only_what_does_not_change_the_computation(run_dir: Path, capsys) -> None:
    assert (
        main(train_argv(run_dir, resume="yes", episodes=60, checkpoint_every=30, log_every=5)) == 0
    )


@pytest.mark.parametrize("with_meta", [True, False], ids=["manifest-config", "shapes-only"])
def test_a_checkpoint_written_by_another_run_is_refused(
    run_dir: Path, tmp_path: Path, capsys, with_meta: bool
) -> None:
    other = tmp_path / "other"
    train(run_config(scenario={"num_pursuers": 4}, episodes=20), other, progress=False)
    src = checkpoint.list_checkpoints(other / "checkpoints")[-1]
    dst = run_dir / "checkpoints" / "ckpt-0000009999-0000009999-000000099999"  # now the newest
    shutil.copytree(src, dst)
    if not with_meta:  # as from an older pursuit: only the tensors can tell
        m = json.loads((dst / checkpoint.MANIFEST).read_text())
        del m["meta"]["config"]
        (dst / checkpoint.MANIFEST).write_text(json.dumps(m))
    rc = main(train_argv(run_dir, resume="yes"))
    err = capsys.readouterr().err
    assert rc == EXIT_CHECKPOINT, err
    assert str(dst) in err and "Traceback" not in err
    if with_meta:
        assert "written by a different configuration: scenario.num_pursuers: 4 → 3" in err
    else:
        assert "does not fit this run" in err and "size mismatch" in err


@pytest.mark.parametrize(
    ("extra", "listed"),
    [
        (["--set", "num_pursuers=4"], "num_pursuers: 3 → 4"),
        (["--set", "sensor_rays=9"], "sensor_rays: 5 → 9"),
        (["--scenario", "chase1v1"], "num_pursuers: 3 → 1"),
    ],
)
def test_evaluate_on_another_scenario_is_refused(base: Path, capsys, extra, listed: str) -> None:
    rc = main(
        [
            "evaluate",
            "--pursuers-from",
            str(base),
            "--evaders-from",
            "flee",
            "--episodes",
            "4",
            "--no-progress",
            *extra,
        ]
    )
    err = capsys.readouterr().err
    assert rc == EXIT_CHECKPOINT, err
    assert "trained for another scenario" in err and listed in err and "obs_dim" in err
    assert "Traceback" not in err
