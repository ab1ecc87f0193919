"""A sweep in seed batches: runs of one configuration that differ in their seed train together,
with exactly the results of one run per job; batches form only of runs at the same point."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pursuit.config.run import load_run
from pursuit.errors import Interrupted
from pursuit.experiments import sweep
from pursuit.experiments.sweep import RunSpec, plan_jobs, run_sweep, schedule
from pursuit.training.train import train
from testkit import SMALL_TRAIN

SMALL = {k: v for k, v in SMALL_TRAIN.items() if k != "threads"} | {
    "episodes": 30,
    "checkpoint_every": 15,
}


def _spec(pursuers: str, seed: int, **train_kw: int) -> RunSpec:
    over = {"pursuers": pursuers, "train": {**SMALL, "seed": seed, **train_kw}}
    return RunSpec(f"{pursuers}-s{seed}", load_run("smoke", overrides=over))


def _hashes(run_dir: Path) -> tuple[dict, bytes]:
    (ckpt,) = sorted((run_dir / "checkpoints").glob("ckpt-*"))[-1:]
    return (
        json.loads((ckpt / "manifest.json").read_text())["content_sha256"],
        (run_dir / "metrics.csv").read_bytes(),
    )


def test_batched_sweep_equals_one_run_per_job(tmp_path: Path) -> None:
    specs = [_spec("maddpg", s) for s in (0, 1, 2)] + [_spec("a2maddpg", s) for s in (0, 1)]
    jobs = plan_jobs(specs, tmp_path / "b", batch=2)
    assert sorted(len(j) for j in jobs) == [1, 2, 2]  # maddpg 2 + 1, a2maddpg 2
    assert all(len({s.run.pursuers for s in j}) == 1 for j in jobs)
    one = run_sweep(specs, tmp_path / "one", workers=1, threads=1)
    two = run_sweep(specs, tmp_path / "b", workers=1, batch=2, threads=1)
    assert set(one.status.values()) == set(two.status.values()) == {"done"}
    for s in specs:
        assert _hashes(tmp_path / "one" / s.name) == _hashes(tmp_path / "b" / s.name), s.name
    again = run_sweep(specs, tmp_path / "b", workers=1, batch=2, threads=1)
    assert set(again.status.values()) == {"skipped"}  # finished runs are reused


def test_batches_form_only_of_runs_at_the_same_point(tmp_path: Path) -> None:
    specs = [_spec("maddpg", s) for s in (0, 1, 2, 3)]
    half = _spec("maddpg", 1, episodes=15)  # seed 1 half-way: a checkpoint at episode 15
    train(half.run, tmp_path / specs[1].name, progress=False)
    done = _spec("maddpg", 3)
    train(done.run, tmp_path / specs[3].name, progress=False)
    jobs = plan_jobs(specs, tmp_path, batch=4)
    names = sorted(sorted(s.name for s in j) for j in jobs)
    assert names == [["maddpg-s0", "maddpg-s2"], ["maddpg-s1"], ["maddpg-s3"]]


def test_the_longest_jobs_start_first_and_finished_ones_last(tmp_path: Path) -> None:
    """LPT: A2-MADDPG (perturbed acting + adversarial learning) before MADDPG before IMDDPG's
    shorter runs; a finished job last; outcomes still come back in the specs' order."""
    specs = [
        _spec("imddpg", 0, episodes=20),
        _spec("maddpg", 0),
        _spec("a2maddpg", 0),
        _spec("maddpg", 1),
    ]
    (tmp_path / "maddpg-s0").mkdir()
    (tmp_path / "maddpg-s0" / "DONE").write_text("done\n")
    order = [j[0].name for j in schedule(plan_jobs(specs, tmp_path, batch=1), tmp_path)]
    assert order == ["a2maddpg-s0", "maddpg-s1", "imddpg-s0", "maddpg-s0"]
    res = run_sweep(specs[:3], tmp_path, workers=1, threads=1)
    assert list(res.status) == ["imddpg-s0", "maddpg-s0", "a2maddpg-s0"]
    assert res.status["maddpg-s0"] == "skipped"


def test_a_stopped_sweep_reports_its_finished_runs_as_skipped(tmp_path: Path, monkeypatch) -> None:
    """Finished runs never reach a worker: a stop that ends the sweep before their turn (they
    are scheduled last) leaves them "skipped", never "interrupted"."""
    specs = [_spec("maddpg", s) for s in (0, 1, 2)]
    for s in specs[1:]:
        (tmp_path / s.name).mkdir()
        (tmp_path / s.name / "DONE").write_text("done\n")
    sent: list[str] = []

    def stopped(names: list[str], run_datas: list, runs_dir: str) -> list[dict]:
        sent.extend(names)
        return [{"name": n, "status": sweep.INTERRUPTED} for n in names]

    monkeypatch.setattr(sweep, "run_job", stopped)
    seen: list[dict] = []
    with pytest.raises(Interrupted, match=r"1 run saved mid-way or not started \(2 finished"):
        run_sweep(specs, tmp_path, workers=1, threads=1, progress=seen.append)
    assert sent == ["maddpg-s0"]
    status = json.loads((tmp_path / "sweep.json").read_text())["status"]
    assert status == {"maddpg-s0": "interrupted", "maddpg-s1": "skipped", "maddpg-s2": "skipped"}
    assert sorted(o["name"] for o in seen) == [s.name for s in specs]  # every run on the bar


def test_a_backend_or_device_this_machine_lacks_is_refused_before_the_runs_folder(
    tmp_path: Path, monkeypatch
) -> None:
    import sys

    import torch

    from pursuit.errors import UsageError

    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    runs = tmp_path / "runs"
    with pytest.raises(UsageError, match=r"^--backend ray: Ray is not installed"):
        run_sweep([_spec("maddpg", 0)], runs, backend="ray")
    cuda = RunSpec("gpu", load_run("smoke", overrides={"train": {**SMALL, "device": "cuda"}}))
    with pytest.raises(UsageError, match=r"^train.device: 'cuda' but CUDA is not available"):
        run_sweep([_spec("maddpg", 0), cuda], runs)
    assert not runs.exists()
