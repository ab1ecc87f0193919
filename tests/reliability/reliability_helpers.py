"""Shared pieces of the fault-injection suite: tiny runs, the CLI in a child process, hashes.

Every run here is the ``smoke`` preset shrunk to seconds (SMALL); each child process gets
its own process group (``start_new_session``) so a test can SIGKILL it and everything it
started, and :class:`Children` kills every group it started when the test ends.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pursuit.config.run import RunConfig, load_run
from pursuit.training import checkpoint
from testkit import SMALL_TRAIN

PY = sys.executable
SMALL: dict[str, Any] = {**SMALL_TRAIN, "log_every": 10}
CHILD_TIMEOUT = 120.0  # seconds: generous, the machine is shared


def run_config(
    pursuers: str = "a2maddpg",
    evaders: str = "maddpg",
    scenario: dict | None = None,
    learner: dict | None = None,
    **train: Any,
) -> RunConfig:
    """The SMALL smoke run, with overrides."""
    ov: dict[str, Any] = {"pursuers": pursuers, "evaders": evaders, "train": {**SMALL, **train}}
    if scenario:
        ov["scenario"] = scenario
    if learner:
        ov["learner"] = learner
    return load_run("smoke", overrides=ov)


def train_argv(
    run_dir: Path,
    pursuers: str = "a2maddpg",
    evaders: str = "maddpg",
    resume: str | None = None,
    sets: Sequence[str] = (),
    **train: Any,
) -> list[str]:
    """``pursuit train`` arguments for the SMALL run (without the program name). A resume
    repeats the flags (changes that change nothing) but not ``--preset``, which a resumed
    run refuses: its config comes from its own config.toml."""
    argv = [
        "train",
        *(["--preset", "smoke"] if resume is None else []),
        "--pursuers",
        pursuers,
        "--evaders",
        evaders,
        "--run-dir",
        str(run_dir),
        "--no-progress",
    ]
    for k, v in {**SMALL, **train}.items():
        argv += ["--set", f"train.{k}={v}"]
    for s in sets:
        argv += ["--set", s]
    if resume is not None:
        argv += ["--resume"] if resume == "yes" else ["--resume", resume]
    return argv


def pursuit_cmd(argv: Sequence[str]) -> list[str]:
    return [PY, "-m", "pursuit.cli", *argv]


def manifest(ckpt: Path) -> dict[str, Any]:
    return json.loads((ckpt / checkpoint.MANIFEST).read_text())


def newest(run_dir: Path) -> Path:
    path = checkpoint.latest(Path(run_dir) / "checkpoints")
    assert path is not None, f"{run_dir}: no checkpoint"
    return path


def final_hashes(run_dir: Path) -> dict[str, str]:
    """Content hashes of the newest checkpoint (every tensor: nets, targets, Adam, buffer,
    RNGs, counters)."""
    return manifest(newest(run_dir))["content_sha256"]


def metrics(run_dir: Path) -> bytes:
    return (Path(run_dir) / "metrics.csv").read_bytes()


def metric_rows(run_dir: Path) -> int:
    path = Path(run_dir) / "metrics.csv"
    return max(0, len(path.read_text().splitlines()) - 1) if path.is_file() else 0


def temporaries(run_dir: Path) -> list[Path]:
    root = Path(run_dir) / "checkpoints"
    return (
        sorted(p for p in root.iterdir() if p.name.startswith(checkpoint.TMP_PREFIX))
        if root.is_dir()
        else []
    )


def wait_for(
    pred: Callable[[], Any],
    timeout: float,
    what: str,
    child: Child | None = None,
    poll: float = 0.01,
) -> Any:
    """Poll ``pred`` until truthy; fail if ``timeout`` passes or ``child`` exits first."""
    end = time.monotonic() + timeout
    while True:
        got = pred()
        if got:
            return got
        if child is not None and child.exited():
            raise AssertionError(f"child exited ({child.wait()}) before {what}:\n{child.stderr()}")
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(poll)


def _terminal_signals() -> None:
    """In the child before exec: SIGINT and SIGTERM at their default, as under a terminal.
    A launcher may have left them ignored — a non-interactive shell's background job (`cmd
    &`, e.g. a CI script) ignores SIGINT — and an ignored SIGINT stays ignored by Python
    and by pursuit, which would make every Ctrl-C test wait for nothing."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class Child:
    """A child process in its own process group; stdout/stderr go to files (no pipe stalls)."""

    def __init__(self, cmd: Sequence[str], log_dir: Path, env: dict[str, str]) -> None:
        log_dir.mkdir(parents=True, exist_ok=True)
        stamp = f"{time.monotonic_ns()}"
        self.out_path, self.err_path = log_dir / f"{stamp}.out", log_dir / f"{stamp}.err"
        with open(self.out_path, "w") as out, open(self.err_path, "w") as err:
            self.popen = subprocess.Popen(
                list(cmd),
                stdout=out,
                stderr=err,
                stdin=subprocess.DEVNULL,
                env=env,
                start_new_session=True,
                preexec_fn=_terminal_signals,
            )
        self.pid = self.popen.pid

    def stdout(self) -> str:
        return self.out_path.read_text()

    def stderr(self) -> str:
        return self.err_path.read_text()

    def signal(self, sig: int) -> None:
        os.kill(self.pid, sig)

    def kill_group(self) -> None:
        """SIGKILL the whole group (the child and anything it started)."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pid, signal.SIGKILL)

    def exited(self) -> bool:
        """Whether the child has exited, without reaping it (its pid keeps naming its group)."""
        if self.popen.returncode is not None:
            return True
        return os.waitid(os.P_PID, self.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None

    def wait(self, timeout: float = CHILD_TIMEOUT) -> int:
        """The exit code; on timeout the group is killed and the test fails. Stragglers of
        the group (e.g. pool workers) are killed before the child is reaped."""
        end = time.monotonic() + timeout
        while not self.exited():
            if time.monotonic() > end:
                self.kill_group()
                self.popen.wait(10)
                raise AssertionError(
                    f"child ran past {timeout} s and was killed:\n{self.stderr()[-3000:]}"
                )
            time.sleep(0.02)
        if self.popen.returncode is None:
            self.kill_group()
        return self.popen.wait(10)


class Children:
    """Every child a test starts; ``kill_all`` at teardown leaves no process behind."""

    def __init__(self, log_dir: Path) -> None:
        self.kids: list[Child] = []
        self.log_dir = log_dir

    def start(self, cmd: Sequence[str], env: dict[str, str] | None = None) -> Child:
        full = {k: v for k, v in os.environ.items() if not k.startswith("PURSUIT_TEST_")}
        full.update({"OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"})
        full.update(env or {})
        kid = Child(cmd, self.log_dir, full)
        self.kids.append(kid)
        return kid

    def run(
        self, cmd: Sequence[str], env: dict[str, str] | None = None, timeout: float = CHILD_TIMEOUT
    ) -> tuple[int, str, str]:
        kid = self.start(cmd, env)
        rc = kid.wait(timeout)
        return rc, kid.stdout(), kid.stderr()

    def kill_all(self) -> None:
        for kid in self.kids:
            if kid.popen.returncode is None:  # not reaped yet: its pid still names its group
                kid.kill_group()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    kid.popen.wait(10)
