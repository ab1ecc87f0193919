"""Promise 4 — crash-safe checkpoints: ``kill -9`` at 20 random moments inside a save (the
test-only ``PURSUIT_TEST_SAVE_DELAY`` makes each save pause after every write and after its
rename). 20 of 20 restarts find a checkpoint that verifies, every ``ckpt-*`` folder on disk
verifies, stale temporary folders are removed by the next start, and ``--resume`` ends
bit-identical to a run that was never killed."""

from __future__ import annotations

import random
import signal
import time
from collections import Counter
from pathlib import Path

import pytest
from reliability_helpers import (
    final_hashes,
    metrics,
    pursuit_cmd,
    run_config,
    temporaries,
    train_argv,
    wait_for,
)

from pursuit.training import checkpoint
from pursuit.training.train import train

DELAY = 0.25  # seconds after each write (state.pt, buffer.pt, manifest) and after the rename
EPISODES = 500  # a kill can cost at most one save (20 episodes): 20 kills never finish the run
KILLS = 20


def _phase(stale: list[Path]) -> str:
    """Where in the save the kill landed, from what it left on disk."""
    if not stale:
        return "after the rename"
    if any(p.name.startswith(f"{checkpoint.TMP_PREFIX}del-") for p in stale):
        return "pruning an old checkpoint"
    names = {p.name for p in stale[-1].iterdir()}
    if checkpoint.MANIFEST in names:
        return "manifest written"
    return {0: "nothing written", 1: "state.pt written"}.get(
        len(names), "state.pt + buffer.pt written"
    )


@pytest.mark.slow
def test_kill_9_at_20_random_moments_inside_saves(tmp_path: Path, children) -> None:
    run_dir, ckpts = tmp_path / "run", tmp_path / "run" / "checkpoints"
    rng = random.Random()
    phases: Counter[str] = Counter()
    stale: list[Path] = []
    for k in range(KILLS):
        argv = train_argv(run_dir, episodes=EPISODES, resume="yes" if k else None)
        kid = children.start(pursuit_cmd(argv), env={"PURSUIT_TEST_SAVE_DELAY": str(DELAY)})

        def saving(kid=kid) -> bool:  # a save of this process has begun (and one exists before it)
            return bool(checkpoint.list_checkpoints(ckpts)) and any(
                p.name.endswith(f"-{kid.pid}") for p in temporaries(run_dir)
            )

        wait_for(saving, 120, f"restart {k} to begin a save", kid)
        assert not any(p.exists() for p in stale), "stale temporaries survived a restart"
        time.sleep(rng.uniform(0.0, 4 * DELAY + 0.05))  # anywhere from mkdir to verify + prune
        kid.kill_group()
        assert kid.wait() == -signal.SIGKILL, kid.stderr()

        stale = temporaries(run_dir)
        phases[_phase(stale)] += 1
        found = checkpoint.latest(ckpts)  # what the next start will resume: must verify
        assert found is not None, f"kill {k}: no checkpoint"
        checkpoint.verify(found)
        for c in checkpoint.list_checkpoints(ckpts):  # never a half-written or half-deleted ckpt-*
            checkpoint.verify(c)

    print(f"kill -9 landed: {dict(phases)}")
    assert len(phases) >= 3, f"kills not spread over the save: {phases}"
    rc, _, err = children.run(
        pursuit_cmd(train_argv(run_dir, episodes=EPISODES, resume="yes")), timeout=300
    )
    assert rc == 0, err
    assert not temporaries(run_dir)
    straight = train(run_config(episodes=EPISODES), tmp_path / "straight", progress=False)
    assert final_hashes(run_dir) == final_hashes(straight.run_dir), dict(phases)
    assert metrics(run_dir) == metrics(straight.run_dir)


def test_a_crash_while_pruning_never_leaves_a_half_deleted_checkpoint(
    tmp_path: Path, monkeypatch
) -> None:
    """Old checkpoints are renamed to a temporary name before they are deleted: a crash in
    the middle of the deletion leaves a temporary (removed by the next start), never a
    ``ckpt-*`` folder with some of its files gone."""
    import shutil

    from pursuit.training.train import Trainer

    run_dir = tmp_path / "run"
    train(run_config(episodes=40), run_dir, progress=False)  # checkpoints at 20 and 40
    (run_dir / "DONE").unlink()
    real_rmtree = shutil.rmtree

    def crash_half_way(path, *a, **kw):  # delete one file, then the process "dies"
        files = sorted(Path(path).glob("*"))
        if files and any(f.name == checkpoint.MANIFEST for f in files):
            files[0].unlink()
            raise SystemExit("killed while pruning")
        return real_rmtree(path, *a, **kw)

    t = Trainer(run_config(episodes=60), run_dir, resume=True, progress=False)
    monkeypatch.setattr(checkpoint.shutil, "rmtree", crash_half_way)
    with pytest.raises(SystemExit):
        t.run_loop()  # the save at episode 60 prunes the one at 20
    monkeypatch.setattr(checkpoint.shutil, "rmtree", real_rmtree)
    for c in checkpoint.list_checkpoints(run_dir / "checkpoints"):
        checkpoint.verify(c)
    leftover = temporaries(run_dir)
    assert leftover and all(p.name.startswith(".tmp-del-") for p in leftover)
    Trainer(run_config(episodes=60), run_dir, resume=True, progress=False).run_loop()
    assert not temporaries(run_dir)


def test_saving_an_already_saved_state_never_rewrites_it(tmp_path: Path) -> None:
    """A stop right after a periodic save saves the same state again: the verified checkpoint
    is kept as it is (rewriting it meant deleting it first)."""
    from pursuit.training.train import Trainer

    run_dir = tmp_path / "run"
    train(run_config(episodes=20, keep_checkpoints=1), run_dir, progress=False)
    (run_dir / "DONE").unlink()
    t = Trainer(run_config(episodes=20, keep_checkpoints=1), run_dir, resume=True, progress=False)
    first = t.last_ckpt
    stamp = {p.name: p.stat().st_mtime_ns for p in first.iterdir()}
    assert t.save() == first
    assert {p.name: p.stat().st_mtime_ns for p in first.iterdir()} == stamp
