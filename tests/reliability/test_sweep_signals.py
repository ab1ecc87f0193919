"""Promise 10, stopping — a local sweep stopped by a signal saves what runs, starts nothing
more and leaves no process behind: SIGTERM to the parent alone, SIGTERM or SIGINT to its
whole process group (``kill -TERM -pgid``, a terminal's Ctrl-C), or ``kill -9`` of the parent
alone (its workers notice, save and exit). A stopped job is *interrupted*, not *failed*: no
FAILED file, a verified checkpoint, its folder free for the rerun."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest
from reliability_helpers import PY, metric_rows, pursuit_cmd, run_config, wait_for

from pursuit.config import to_dict
from pursuit.errors import EXIT_INTERRUPTED
from pursuit.experiments.sweep import FAILED
from pursuit.training import checkpoint
from pursuit.training.runs import FolderLock

# A sweep that cannot finish during the test: every run is far longer than the test waits.
SCRIPT = """
import json, sys
from pursuit.config.run import load_run
from pursuit.errors import Interrupted
from pursuit.experiments.sweep import RunSpec, run_sweep
specs = [RunSpec(n, load_run(None, overrides=o)) for n, o in json.loads(sys.argv[2])]
try:
    res = run_sweep(specs, sys.argv[1], workers=2, batch=int(sys.argv[3]))
except Interrupted as exc:
    print(f"pursuit: {exc}", file=sys.stderr)
    sys.exit(75)
print(json.dumps(res.status))
"""


def _specs(n: int) -> list[tuple[str, dict]]:
    """``n`` runs s0… that cannot finish during a test, then ``done``, finished already."""
    runs = [(f"s{k}", to_dict(run_config(seed=k, episodes=100_000))) for k in range(n)]
    return [*runs, ("done", to_dict(run_config(seed=n, episodes=10)))]


def _holder(run_dir: Path) -> int | None:
    """The PID a live writer recorded in the folder's lock file, once it trains (a metrics
    row written)."""
    try:
        pid = int((run_dir / ".lock").read_text().strip() or 0)
    except (OSError, ValueError):
        return None
    return pid if pid and metric_rows(run_dir) > 0 else None


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _lock_is_free(run_dir: Path) -> bool:
    try:
        with FolderLock(run_dir, what="run folder"):
            return True
    except Exception:
        return False


@pytest.mark.parametrize(
    ("how", "runs", "batch", "started"),
    [
        ("sigterm-parent", 3, 1, ["s0", "s1"]),
        ("sigkill-parent", 3, 1, ["s0", "s1"]),
        # the parent's SIGUSR1 (10) reaches a worker before the group's SIGTERM (15) — the
        # kernel delivers pending signals lowest first — and after the group's SIGINT (2)
        ("sigterm-group", 3, 1, ["s0", "s1"]),
        pytest.param("sigint-group", 5, 2, ["s0", "s1", "s2", "s3"], marks=pytest.mark.slow),
    ],
)
def test_a_stopped_sweep_saves_its_running_jobs_and_starts_no_more(
    tmp_path: Path, children, how: str, runs: int, batch: int, started: list[str]
) -> None:
    root = tmp_path / "runs"
    (root / "done").mkdir(parents=True)
    (root / "done" / "DONE").write_text("done\n")
    kid = children.start([PY, "-c", SCRIPT, str(root), json.dumps(_specs(runs)), str(batch)])
    holders = wait_for(
        lambda: (lambda p: p if all(p) else None)([_holder(root / n) for n in started]),
        300,
        f"{started} training",
        kid,
        poll=0.05,
    )
    if how == "sigterm-parent":
        kid.signal(signal.SIGTERM)
    elif how.endswith("-group"):
        os.killpg(kid.pid, signal.SIGINT if how == "sigint-group" else signal.SIGTERM)
    else:
        kid.signal(signal.SIGKILL)
    # every worker exits (kill -9 of the parent: on their own) — checked before the child is
    # reaped, since reaping it SIGKILLs whatever is left of its group
    wait_for(kid.exited, 120, "the sweep to exit")
    wait_for(lambda: not any(_alive(p) for p in set(holders)), 120, "the workers to exit")
    code = kid.wait()
    if how == "sigkill-parent":
        assert code == -signal.SIGKILL
    else:
        assert code == EXIT_INTERRUPTED, kid.stderr()
        assert "rerun the same command to continue" in kid.stderr()
        assert "second interrupt" not in kid.stderr()  # the group's signal + the parent's ask
        # one line on what the stop does, naming the user's signal — not one per worker,
        # naming the SIGUSR1 the parent sends them
        sent = "SIGINT" if how == "sigint-group" else "SIGTERM"
        assert kid.stderr().count(f"pursuit: {sent}: the running jobs save") == 1, kid.stderr()
        assert "SIGUSR1" not in kid.stderr() and "saving a checkpoint" not in kid.stderr()
    for name in started:
        d = root / name
        assert not (d / FAILED).exists(), (d / FAILED).read_text()
        ckpt = checkpoint.latest(d / "checkpoints")
        assert ckpt is not None, f"{name}: no checkpoint saved at the stop"
        checkpoint.verify(ckpt)
        assert _lock_is_free(d)
    for name in [f"s{k}" for k in range(runs) if f"s{k}" not in started]:
        assert metric_rows(root / name) == 0, f"{name} started after the stop"
    if how != "sigkill-parent":
        status = json.loads((root / "sweep.json").read_text())["status"]
        # a finished run stays "skipped": the stop cannot un-finish it
        assert status.pop("done") == "skipped", status
        assert set(status.values()) == {"interrupted"}, status


def test_sigterm_outside_training_ends_a_command_like_ctrl_c(tmp_path: Path, children) -> None:
    """A long evaluation (no training loop to save): SIGTERM prints one line and exits 130,
    as Ctrl-C does — not a silent death by signal."""
    out = tmp_path / "eval.json"
    argv = ["evaluate", "--pursuers-from", "greedy", "--evaders-from", "flee"]
    kid = children.start(pursuit_cmd([*argv, "--episodes", "100000", "--json", str(out)]))
    wait_for(lambda: "evaluate" in kid.stderr(), 120, "the evaluation's progress bar", kid)
    kid.signal(signal.SIGTERM)
    assert kid.wait(60) == 130, kid.stderr()
    assert "pursuit: interrupted" in kid.stderr() and "Traceback" not in kid.stderr()


# A stop signal (KeyboardInterrupt: Ctrl-C, or SIGTERM in the CLI) raised inside the env's
# thread pool's submit(), after it started a worker thread and before it registered that
# thread for interpreter exit: the thread was left waiting for work and exit joined it
# forever (seen as `pursuit evaluate` hanging after "pursuit: interrupted"). The interrupt
# is raised right after the real Thread.start, where the signal handler's would land.
RACE = """
import sys, threading
from pursuit.env import core
from pursuit.env.vector import make_vec_env

real = threading.Thread.start

def start(self):
    real(self)
    if self.name.startswith("pursuit-env"):
        raise KeyboardInterrupt

threading.Thread.start = start
env = make_vec_env("paper", num_envs=2 * core.PARALLEL_MIN_ENVS, seed=0)
try:
    env.reset()
except KeyboardInterrupt:
    print("interrupted", flush=True)
if sys.argv[1:] == ["again"]:  # the env still works: a fresh pool serves the next call
    threading.Thread.start = real
    env.reset()
    print("reset again", flush=True)
"""


@pytest.mark.parametrize("again", [[], ["again"]], ids=["once", "then-again"])
def test_an_interrupt_while_the_env_pool_starts_lets_the_process_exit(
    children, again: list[str]
) -> None:
    kid = children.start([PY, "-c", RACE, *again], env={"PURSUIT_NUM_THREADS": "2"})
    assert kid.wait(60) == 0, kid.stderr()
    assert kid.stdout().split() == ["interrupted"] + (["reset", "again"] if again else [])


def _pool_workers(parent: int) -> list[int]:
    """The live spawned pool workers of ``parent`` (not its resource tracker)."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (d / "cmdline").read_bytes()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == parent and b"spawn_main" in cmd and _alive(int(d.name)):
            found.append(int(d.name))
    return found


def _resource_tracker(parent: int) -> int:
    """The pid of ``parent``'s multiprocessing resource tracker (started with its pool)."""
    for d in Path("/proc").iterdir():
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (d / "cmdline").read_bytes()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == parent and b"resource_tracker" in cmd:
            return int(d.name)
    raise AssertionError(f"{parent} has no resource tracker")


def _two_pool_workers(kid) -> list[int]:
    """Once ``kid`` has started both of its pool workers: their pids."""
    return wait_for(
        lambda: (lambda w: w if len(w) == 2 else None)(_pool_workers(kid.pid)),
        120,
        "two pool workers",
        kid,
        poll=0.05,
    )


def _exits_or_dumps(kid, timeout: float) -> None:
    """Wait for ``kid`` to exit; if it does not, fail with every thread's stack (the child
    runs with faulthandler on, which dumps them on SIGABRT)."""
    try:
        wait_for(kid.exited, timeout, "the evaluation to exit")
    except AssertionError:
        kid.signal(signal.SIGABRT)
        time.sleep(3)
        raise AssertionError(f"still running after {timeout} s:\n{kid.stderr()[-6000:]}") from None


@pytest.mark.parametrize("how", ["sigterm-parent", "sigint-group", "sigkill-parent"])
def test_a_stopped_parallel_evaluation_exits_130_and_leaves_no_worker(
    tmp_path: Path, children, how: str
) -> None:
    """`crossplay --workers 2` (robustness shares the pool): a stop signal ends it like a
    one-process evaluation — one line, exit 130 — and every worker is gone, also when the
    parent is killed outright and nobody is left to stop them."""
    argv = ["crossplay", "--pursuers", "greedy", "random", "--evaders", "flee", "still"]
    kid = children.start(
        pursuit_cmd([*argv, "--episodes", "100000", "--workers", "2", "--out", str(tmp_path)]),
        env={"PYTHONFAULTHANDLER": "1"},
    )
    workers = _two_pool_workers(kid)
    tracker = _resource_tracker(kid.pid)
    if how == "sigterm-parent":
        kid.signal(signal.SIGTERM)
    elif how == "sigint-group":
        os.killpg(kid.pid, signal.SIGINT)
    else:
        kid.signal(signal.SIGKILL)
    _exits_or_dumps(kid, 60)
    wait_for(lambda: not any(_alive(p) for p in workers), 60, "the workers to exit")
    # multiprocessing's resource tracker outlives the parent; as it exits it reports to the
    # same stderr what the killed workers left behind (their tqdm locks' semaphores, once)
    wait_for(lambda: not _alive(tracker), 60, "the resource tracker to exit")
    code = kid.wait()
    if how == "sigkill-parent":
        assert code == -signal.SIGKILL
    else:
        assert code == 130, kid.stderr()
        assert "pursuit: interrupted" in kid.stderr() and "Traceback" not in kid.stderr()
        assert "leaked" not in kid.stderr(), kid.stderr()
    assert not (tmp_path / "crossplay.csv").exists()


def _bar_lock_kinds(_: int) -> list[str]:
    """In a pool worker: the modules of the locks a tqdm bar (a disabled one) writes under."""
    from tqdm.auto import tqdm

    with tqdm(total=1, disable=True):
        pass
    return [type(lock).__module__ for lock in tqdm.get_lock().locks]


def test_pool_workers_bars_make_no_process_shared_lock() -> None:
    """A tqdm bar's default lock includes a multiprocessing one, a named semaphore that a
    worker killed at a stop never releases: the resource tracker then warned "There appear
    to be 2 leaked semaphore objects" after `crossplay --workers 2` was stopped. (The test
    above sees it only when the workers were evaluating when stopped.)"""
    from pursuit.experiments.parallel import ordered_map

    kinds = ordered_map(_bar_lock_kinds, [0, 1], workers=2)
    assert kinds and all(k and not any(m.startswith("multiprocessing") for m in k) for k in kinds)


SLEEPING_MAP = """
import time
from pursuit.experiments.parallel import ordered_map
ordered_map(time.sleep, [600.0] * 3, 2)
"""


def test_sigterm_with_its_default_action_still_kills_the_pool_first(children) -> None:
    """From the API, outside the CLI: SIGTERM keeps its default action (the process dies
    by it) — after the pool's workers are killed, not leaving them sleeping on."""
    kid = children.start([PY, "-c", SLEEPING_MAP])
    workers = _two_pool_workers(kid)
    kid.signal(signal.SIGTERM)
    wait_for(kid.exited, 60, "the process to exit")
    wait_for(lambda: not any(_alive(p) for p in workers), 60, "the workers to exit")
    assert kid.wait() == -signal.SIGTERM, kid.stderr()
