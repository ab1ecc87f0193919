"""Every reliability promise for a seed batch (``train --seeds``): signals (exit 75, every
member checkpointed, exact resume in a new process), one writer, corruption refused (exit 3)
or, with ``--resume auto``, the newest common valid point used, ``kill -9`` inside the
members' saves (slow)."""

from __future__ import annotations

import random
import signal
import time
from pathlib import Path

import pytest
from reliability_helpers import SMALL, final_hashes, metrics, pursuit_cmd

from pursuit.errors import EXIT_CHECKPOINT, EXIT_INTERRUPTED, EXIT_USAGE
from pursuit.training import checkpoint
from pursuit.training.batch import member_dir

SEEDS = "2,5"
EPISODES = 100
FOREVER = 10**6  # episodes: a first writer that never finishes on its own


def _argv(batch: Path, resume: str | None = None, episodes: int = EPISODES) -> list[str]:
    argv = ["train", "--run-dir", str(batch), "--no-progress"]
    if resume is None:
        argv += ["--preset", "smoke", "--seeds", SEEDS, "--pursuers", "a2maddpg"]
        for k, v in {**SMALL, "episodes": episodes}.items():
            argv += ["--set", f"train.{k}={v}"]
    else:
        argv += ["--resume"] if resume == "yes" else ["--resume", resume]
    return argv


def _members(batch: Path) -> list[Path]:
    return [member_dir(batch, int(s)) for s in SEEDS.split(",")]


@pytest.fixture(scope="module")
def straight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from pursuit.cli import main

    batch = tmp_path_factory.mktemp("straight") / "b"
    assert main(_argv(batch)) == 0
    return batch


def _started(batch: Path) -> bool:
    return all(checkpoint.list_checkpoints(d / "checkpoints") for d in _members(batch))


def _same(a: Path, b: Path) -> None:
    for x, y in zip(_members(a), _members(b)):
        assert final_hashes(x) == final_hashes(y), x
        assert metrics(x) == metrics(y), x


def test_sigterm_saves_every_member_exits_75_and_resumes_exactly(
    tmp_path: Path, children, straight: Path
) -> None:
    batch = tmp_path / "b"
    kid = children.start(pursuit_cmd(_argv(batch)))
    end = time.monotonic() + 120
    while not _started(batch):
        assert time.monotonic() < end and not kid.exited(), kid.stderr()
        time.sleep(0.01)
    time.sleep(random.uniform(0.0, 0.3))  # a random vec step
    kid.signal(signal.SIGTERM)
    assert kid.wait() == EXIT_INTERRUPTED, kid.stderr()
    err = kid.stderr()
    assert "checkpoints of 2 members verified" in err and f"--run-dir {batch} --resume" in err
    points = {checkpoint.latest(d / "checkpoints").name.split("-", 2)[2] for d in _members(batch)}
    assert len(points) == 1  # every member saved at the same point
    resumed = children.start(pursuit_cmd(_argv(batch, resume="yes")))
    assert resumed.wait() == 0, resumed.stderr()
    _same(batch, straight)


def test_a_second_writer_of_a_batch_is_refused(tmp_path: Path, children) -> None:
    batch = tmp_path / "b"
    # still training when the second arrives: a 100-episode batch could finish first on a
    # quiet machine, and the resume of a finished batch rightly exits 0
    first = children.start(pursuit_cmd(_argv(batch, episodes=FOREVER)))
    end = time.monotonic() + 120
    while not (batch / ".lock").is_file():
        assert time.monotonic() < end and not first.exited(), first.stderr()
        time.sleep(0.01)
    time.sleep(0.5)
    second = children.start(pursuit_cmd(_argv(batch, resume="yes")))
    assert second.wait() == EXIT_USAGE, second.stderr()
    assert "being written by another pursuit process" in second.stderr()
    first.kill_group()


def test_a_damaged_member_checkpoint_is_refused_or_skipped_with_auto(
    tmp_path: Path, straight: Path
) -> None:
    import shutil

    from pursuit.cli import main

    batch = tmp_path / "b"
    shutil.copytree(straight, batch)
    for d in _members(batch):
        (d / "DONE").unlink()
    newest = checkpoint.list_checkpoints(_members(batch)[1] / "checkpoints")[-1]
    state = newest / "state.pt"
    state.write_bytes(state.read_bytes()[:100])  # truncated
    assert main(_argv(batch, resume="yes")) == EXIT_CHECKPOINT
    assert main(_argv(batch, resume="auto")) == 0  # from the newest point both hold
    _same(batch, straight)


@pytest.mark.slow
def test_kill_9_inside_the_members_saves_never_loses_the_batch(
    tmp_path: Path, children, straight: Path
) -> None:
    batch = tmp_path / "b"
    env = {"PURSUIT_TEST_SAVE_DELAY": "0.05"}
    for k in range(6):
        kid = children.start(pursuit_cmd(_argv(batch, resume="auto" if k else None)), env=env)
        end = time.monotonic() + 120
        while not _started(batch):  # into the saves: the first checkpoints exist
            assert time.monotonic() < end and not kid.exited(), kid.stderr()
            time.sleep(0.01)
        time.sleep(random.uniform(0.0, 1.5))
        kid.kill_group()
        kid.wait()
    final = children.start(pursuit_cmd(_argv(batch, resume="auto")))
    assert final.wait() == 0, final.stderr()
    _same(batch, straight)
