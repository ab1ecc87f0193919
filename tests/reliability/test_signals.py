"""Promise 3 — signals: SIGTERM or SIGINT mid-run writes a verified checkpoint and flushes
the metrics, exits 75 (resumable), and resuming reproduces the uninterrupted run's hashes.
A second SIGINT exits at once (130) and the previous checkpoint still verifies."""

from __future__ import annotations

import random
import signal
import time
from pathlib import Path

import pytest
from reliability_helpers import (
    PY,
    final_hashes,
    manifest,
    metric_rows,
    metrics,
    newest,
    pursuit_cmd,
    run_config,
    temporaries,
    train_argv,
    wait_for,
)

from pursuit.errors import EXIT_INTERRUPTED
from pursuit.training import checkpoint
from pursuit.training.train import Trainer, train

EPISODES = 100


@pytest.fixture(scope="module")
def straight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run_dir = tmp_path_factory.mktemp("straight") / "run"
    train(run_config(episodes=EPISODES), run_dir, progress=False)
    return run_dir


def _has_checkpoint(run_dir: Path) -> bool:
    return bool(checkpoint.list_checkpoints(run_dir / "checkpoints"))


def test_sigterm_and_sigint_save_exit_75_and_resume_is_exact(
    tmp_path: Path, children, straight: Path
) -> None:
    sigs = {"SIGTERM": signal.SIGTERM, "SIGINT": signal.SIGINT}
    kids = {
        n: children.start(pursuit_cmd(train_argv(tmp_path / n, episodes=EPISODES))) for n in sigs
    }
    due: dict[str, float] = {}  # both runs at once (two cores); each signalled on its own clock
    end = time.monotonic() + 120
    while len(due) < len(sigs) or any(t > 0 for t in due.values()):
        assert time.monotonic() < end, "timed out waiting for the first checkpoints"
        for name, sig in sigs.items():
            if name not in due and _has_checkpoint(tmp_path / name):
                due[name] = time.monotonic() + random.uniform(0.0, 0.3)  # a random vec step
            if 0 < due.get(name, 0) <= time.monotonic():
                kids[name].signal(sig)
                due[name] = 0
            assert due.get(name) == 0 or not kids[name].exited(), kids[name].stderr()
        time.sleep(0.005)
    stopped_at = {}
    for name in sigs:
        run_dir, kid = tmp_path / name, kids[name]
        rc = kid.wait()
        err = kid.stderr()
        assert rc == EXIT_INTERRUPTED, err
        assert f"stopped by {name}" in err and "verified" in err and "--resume" in err
        assert "Traceback" not in err
        ckpt = newest(run_dir)
        checkpoint.verify(ckpt)
        meta = manifest(ckpt)["meta"]
        assert 0 < meta["episodes"] < EPISODES
        assert metric_rows(run_dir) == meta["metrics_rows"]  # flushed up to the checkpoint
        assert not temporaries(run_dir)
        stopped_at[name] = ckpt.name
    resumed = {
        n: children.start(pursuit_cmd(train_argv(tmp_path / n, episodes=EPISODES, resume="yes")))
        for n in sigs
    }
    for name, kid in resumed.items():
        assert kid.wait() == 0, kid.stderr()
        assert final_hashes(tmp_path / name) == final_hashes(straight), (
            f"stopped at {stopped_at[name]}"
        )
        assert metrics(tmp_path / name) == metrics(straight)


def test_second_sigint_exits_at_once_and_previous_checkpoint_verifies(
    tmp_path: Path, children, straight: Path
) -> None:
    run_dir = tmp_path / "run"
    # Saves sleep 1 s after each write, so the second SIGINT lands inside a save.
    kid = children.start(
        pursuit_cmd(train_argv(run_dir, episodes=2 * EPISODES, checkpoint_every=50)),
        env={"PURSUIT_TEST_SAVE_DELAY": "1.0"},
    )
    wait_for(lambda: _has_checkpoint(run_dir), 90, "the first checkpoint", kid)
    time.sleep(1.3)  # past the first save's last pause
    kid.signal(signal.SIGINT)
    # Two signals that arrive while the main thread is inside one C call (torch.save) reach
    # Python's handler once, so the second is sent only after the first was handled. On a
    # fast machine the first can land inside the next periodic save (50 episodes take
    # ~0.3 s); then that save is the one the second SIGINT interrupts.
    wait_for(lambda: "saving a checkpoint" in kid.stderr(), 30, "the first SIGINT's handler", kid)
    wait_for(lambda: temporaries(run_dir), 30, "a save to be under way", kid)
    first = newest(run_dir)
    t0 = time.monotonic()
    kid.signal(signal.SIGINT)
    rc = kid.wait(30)
    took = time.monotonic() - t0
    assert rc == 130, kid.stderr()
    assert took < 2.0, f"the second SIGINT did not exit at once ({took:.2f} s):\n{kid.stderr()}"
    assert "second interrupt" in kid.stderr() and "Traceback" not in kid.stderr()
    assert newest(run_dir) == first  # the half-written save never replaced it
    checkpoint.verify(first)
    stale = temporaries(run_dir)
    assert stale  # the interrupted save's temporary folder ...

    t = Trainer(run_config(episodes=EPISODES), run_dir, resume=True, progress=False)
    assert not any(p.exists() for p in stale)  # ... is removed by the next start
    t.run_loop()
    assert final_hashes(run_dir) == final_hashes(straight)
    assert metrics(run_dir) == metrics(straight)


# Two SIGINTs 20 ms apart while the main thread is inside one long C call (a sort of 3·10⁷
# numbers, ~2 s; a torch.save of a big replay buffer is the real case): Python runs the
# handler once, after the call. The first interrupt's message must never appear: both
# deliveries were counted, so the handler exits at once (130) instead of starting a save.
_TWO_IN_ONE_CALL = """
import os, signal, sys, threading, time
import numpy as np
from pursuit.training.train import StopFlag

big = np.random.default_rng(0).random(30_000_000)
started = threading.Event()

def interrupt_twice():
    started.wait()
    time.sleep(0.2)
    for _ in range(2):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.02)

threading.Thread(target=interrupt_twice, daemon=True).start()
with StopFlag() as stop:
    started.set()
    big.sort()
    print("went on", stop.signum, flush=True)
    time.sleep(5)
"""


def test_two_sigints_inside_one_c_call_still_exit_at_once(children) -> None:
    rc, out, err = children.run([PY, "-c", _TWO_IN_ONE_CALL], timeout=60)
    assert rc == 130, (out, err)
    assert "second interrupt" in err and "saving a checkpoint" not in err, err
    assert "went on" not in out


def test_the_stop_flag_leaves_another_wakeup_fd_alone_and_restores_none() -> None:
    """An event loop's wakeup fd stays set (and counting is off); without one, the flag's
    pipe is removed on exit."""
    import os

    from pursuit.training.train import StopFlag

    r, w = os.pipe()
    os.set_blocking(w, False)
    try:
        signal.set_wakeup_fd(w)
        with StopFlag() as stop:
            assert stop._pipe is None
            assert signal.set_wakeup_fd(w) == w  # still the loop's
        assert signal.set_wakeup_fd(-1) == w
        with StopFlag() as stop:
            assert stop._pipe is not None
            assert signal.set_wakeup_fd(stop._pipe[1]) == stop._pipe[1]
        assert signal.set_wakeup_fd(-1) == -1
    finally:
        signal.set_wakeup_fd(-1)
        os.close(r)
        os.close(w)
