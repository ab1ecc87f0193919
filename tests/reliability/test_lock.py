"""Promise 11 — one writer per folder: while a process trains a run folder (or writes a
reproduction folder), a second writer is refused at once with exit 2, naming the folder and
the holder's PID; a lock left by a process killed with SIGKILL never blocks the next one."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest
from reliability_helpers import manifest, newest, pursuit_cmd, run_config, train_argv, wait_for

from pursuit.cli import main
from pursuit.errors import EXIT_USAGE, NumericalError, UsageError
from pursuit.training import checkpoint
from pursuit.training.runs import LOCK, FolderLock
from pursuit.training.train import Trainer, train

FOREVER = 10**6  # episodes: the first writer never finishes on its own


def _holds_lock(run_dir: Path, pid: int) -> bool:
    lock = run_dir / LOCK
    return lock.is_file() and lock.read_text().strip() == str(pid)


def _episodes(run_dir: Path) -> list[int]:
    lines = (run_dir / "metrics.csv").read_text().splitlines()[1:]
    return [int(line.split(",")[0]) for line in lines]


def test_a_second_writer_is_refused_and_a_killed_lock_never_blocks(
    tmp_path: Path, children
) -> None:
    run_dir = tmp_path / "run"
    first = children.start(pursuit_cmd(train_argv(run_dir, episodes=FOREVER)))
    wait_for(
        lambda: checkpoint.list_checkpoints(run_dir / "checkpoints"),
        120,
        "the first checkpoint",
        first,
    )
    assert _holds_lock(run_dir, first.pid)
    for argv in (
        train_argv(run_dir, episodes=FOREVER, resume="yes"),  # the same run, resumed
        train_argv(run_dir, episodes=FOREVER),  # a new run into the same folder
        ["train", "--run-dir", str(run_dir), "--resume", "--no-progress"],
    ):
        rc, _, err = children.run(pursuit_cmd(argv))
        assert rc == EXIT_USAGE, err
        assert str(run_dir) in err and f"PID {first.pid}" in err and "Traceback" not in err
        assert not first.exited(), "the refused writer stopped the first one"
    first.signal(signal.SIGKILL)
    first.wait()
    assert _holds_lock(run_dir, first.pid)  # the file stays; the kernel dropped the flock
    target = manifest(newest(run_dir))["meta"]["episodes"] + 20
    rc, _out, err = children.run(pursuit_cmd(train_argv(run_dir, episodes=target, resume="yes")))
    assert rc == 0, err
    episodes = _episodes(run_dir)
    assert episodes == list(range(len(episodes))) and len(episodes) >= target  # one writer


@pytest.mark.parametrize("batch", [True, False], ids=["batch", "run"])
def test_a_resume_while_the_writer_sets_the_folder_up_is_refused_as_busy(
    tmp_path: Path, batch: bool, capsys
) -> None:
    """Between taking its lock and writing its members' (or its own) config.toml, a writer
    holds a folder with no config yet: a resume then said "config file ... does not exist"
    (or "holds no pursuit run"), not that another process is writing it (seen in CI)."""
    import json

    folder = tmp_path / "b"
    with FolderLock(folder, "batch folder" if batch else "run folder"):
        if batch:
            (folder / "batch.json").write_text(json.dumps({"seeds": [0, 1]}))
        rc = main(["train", "--run-dir", str(folder), "--resume", "--no-progress"])
    assert rc == EXIT_USAGE
    err = capsys.readouterr().err
    assert f"{folder}: this {'batch' if batch else 'run'} folder is being written" in err, err
    assert f"(PID {os.getpid()})" in err


def test_the_lock_is_released_when_training_ends_or_fails(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    train(run_config(episodes=20), run_dir, progress=False)
    (run_dir / "DONE").unlink()
    t = Trainer(run_config(episodes=40), run_dir, resume=True, progress=False)
    with pytest.raises(
        UsageError, match=rf"being written by another pursuit process \(PID {os.getpid()}\)"
    ):
        Trainer(run_config(episodes=40), run_dir, resume=True, progress=False)

    def fail(n: int) -> None:
        raise NumericalError("injected")

    t.update = fail  # type: ignore[method-assign]
    with pytest.raises(NumericalError):
        t.run_loop()
    t2 = Trainer(run_config(episodes=40), run_dir, resume=True, progress=False)  # free again
    t2.run_loop()
    Trainer(run_config(episodes=40), run_dir, resume=True, progress=False).close()


def test_a_refused_start_releases_the_lock(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    train(run_config(episodes=20), run_dir, progress=False)
    with pytest.raises(UsageError, match="pass --resume"):
        Trainer(run_config(episodes=20), run_dir, progress=False)  # not --resume: refused
    with FolderLock(run_dir):  # nothing else holds it
        pass


def test_a_reproduction_folder_has_one_writer(tmp_path: Path, capsys) -> None:
    out = tmp_path / "repro"
    with FolderLock(out, "reproduction folder"):
        rc = main(["reproduce", "exp1", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == EXIT_USAGE, err
    assert f"{out}: this reproduction folder is being written" in err
    assert f"PID {os.getpid()}" in err
    assert not (out / "runs").exists()


def test_a_holder_on_its_way_out_is_told_from_a_live_one() -> None:
    """A killed writer keeps its lock until its exit finishes (a SIGKILL lands after an
    fsync returns): the next writer waits for such a holder, and only for such a one."""
    import subprocess
    import sys

    from pursuit.training.runs import _exiting

    assert not _exiting(os.getpid())
    kid = subprocess.Popen([sys.executable, "-c", "pass"])
    wait_for(lambda: _exiting(kid.pid), 30, "the child to become a zombie")  # not reaped yet
    kid.wait()
    assert _exiting(kid.pid)  # gone
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        assert not _exiting(sleeper.pid)
    finally:
        sleeper.kill()
        sleeper.wait()


def test_a_sweep_leaves_a_folder_another_process_holds_alone(tmp_path: Path) -> None:
    """A sweep that meets a run folder another process is writing reports that run as
    failed, naming the holder, and writes nothing into the folder (no FAILED file that
    would outlive the holder's finished run); alone again, the folder trains."""
    from pursuit.experiments.sweep import FAILED, RunSpec, run_sweep

    runs = tmp_path / "runs"
    spec = RunSpec("b0", run_config(episodes=20))
    lock = FolderLock(runs / "b0").acquire()  # another writer (its own open file)
    try:
        res = run_sweep([spec], runs, workers=1)
    finally:
        lock.release()
    assert res.status == {"b0": "failed"}
    assert f"being written by another pursuit process (PID {os.getpid()})" in res.errors["b0"]
    assert sorted(p.name for p in (runs / "b0").iterdir()) == [LOCK]
    assert not (runs / "b0" / FAILED).exists()
    assert run_sweep([spec], runs, workers=1).status == {"b0": "done"}
