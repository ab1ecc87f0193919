"""Promise 10 — sweeps survive: kill a local multi-seed sweep when some runs are done, some
half-way and some pending; rerunning leaves the finished runs untouched, resumes the
half-way ones, and every run ends bit-identical to an uninterrupted sweep. A run that raises
is reported as failed while the others finish, and a retry resumes only it. The same on a
local Ray instance (Ray's own retry after a worker is killed), with the same hashes."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from reliability_helpers import PY, final_hashes, metrics, run_config, wait_for

from pursuit.env.vector import VecEnv
from pursuit.experiments.sweep import FAILED, RunSpec, run_sweep
from pursuit.training import checkpoint
from pursuit.training.runs import DONE
from pursuit.training.train import Trainer

# Different lengths so that, with two workers, one run is done while another is half-way.
EPISODES = {"s0": 40, "s1": 160, "s2": 60, "s3": 60, "s4": 40}


def _specs(episodes: dict[str, int] = EPISODES) -> list[RunSpec]:
    """Run ``sK`` / ``fK`` has seed K."""
    return [
        RunSpec(name, run_config(seed=int(name[1:]), episodes=n)) for name, n in episodes.items()
    ]


def _fingerprint(run_dir: Path) -> dict[str, tuple[int, str]]:
    """(mtime_ns, sha256) of every file of a run folder."""
    return {
        str(p.relative_to(run_dir)): (
            p.stat().st_mtime_ns,
            hashlib.sha256(p.read_bytes()).hexdigest(),
        )
        for p in sorted(run_dir.rglob("*"))
        if p.is_file()
    }


def _state(runs: Path, name: str) -> str:
    d = runs / name
    if (d / DONE).is_file():
        return "done"
    if checkpoint.list_checkpoints(d / "checkpoints"):
        return "half-way"
    return "pending"


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The uninterrupted sweep (in this process, one run after another), trained on demand:
    ``reference(names)`` returns its folder with those runs finished."""
    runs = tmp_path_factory.mktemp("reference")

    def get(names: dict[str, int]) -> Path:
        res = run_sweep(_specs(names), runs, workers=1)  # finished runs are skipped
        assert set(res.status.values()) <= {"done", "skipped"}, res
        return runs

    return get


@pytest.fixture
def restored(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The run folders that resumed from a checkpoint in this process."""
    seen: list[str] = []
    real = Trainer._restore

    def spy(self: Trainer, path: Path) -> None:
        seen.append(self.run_dir.name)
        real(self, path)

    monkeypatch.setattr(Trainer, "_restore", spy)
    return seen


def _assert_equal_to_reference(runs: Path, reference: Path, names: Any = EPISODES) -> None:
    for name in names:
        assert final_hashes(runs / name) == final_hashes(reference / name), name
        assert metrics(runs / name) == metrics(reference / name), name


SWEEP_SCRIPT = """
import json, sys
from pursuit.experiments.sweep import RunSpec, run_sweep
from pursuit.config.run import load_run
specs = [RunSpec(n, load_run("smoke", overrides=o)) for n, o in json.loads(sys.argv[2])]
res = run_sweep(specs, sys.argv[1], backend=sys.argv[3], workers=2)
print(json.dumps(res.status))
"""


def _overrides(spec: RunSpec) -> dict[str, Any]:
    from pursuit.config import to_dict

    return {
        "pursuers": spec.run.pursuers,
        "evaders": spec.run.evaders,
        "train": to_dict(spec.run.train),
    }


@pytest.mark.slow
def test_killed_local_sweep_resumes_exactly(
    tmp_path: Path, children, reference: Any, restored: list[str]
) -> None:
    runs = tmp_path / "runs"
    specs = [(s.name, _overrides(s)) for s in _specs()]
    kid = children.start([PY, "-c", SWEEP_SCRIPT, str(runs), json.dumps(specs), "local"])

    def mixed() -> dict[str, str] | None:
        states = {n: _state(runs, n) for n in EPISODES}
        got = set(states.values())
        return states if {"done", "half-way", "pending"} <= got else None

    states = wait_for(mixed, 300, "done, half-way and pending runs at once", kid, poll=0.005)
    kid.kill_group()  # kill -9 the sweep and its pool workers, all at once
    assert kid.wait() == -signal.SIGKILL
    done = [n for n, s in states.items() if s == "done"]
    half = [n for n, s in states.items() if s == "half-way"]
    before = {n: _fingerprint(runs / n) for n in done}

    res = run_sweep(_specs(), runs, workers=1)
    assert all(res.status[n] == "skipped" for n in done), res.status
    assert all(res.status[n] == "done" for n in EPISODES if n not in done), res.status
    assert {n: _fingerprint(runs / n) for n in done} == before  # not a byte, not an mtime changed
    assert set(half) <= set(restored), f"half-way runs {half} did not resume ({restored})"
    _assert_equal_to_reference(runs, reference(EPISODES))


def test_a_failing_run_is_reported_and_a_retry_resumes_only_it(
    tmp_path: Path, reference: Any, restored: list[str], monkeypatch
) -> None:
    runs = tmp_path / "runs"
    names = {"f0": 20, "f1": 60, "f2": 20}
    # An injected failure at the start of f2 (PURSUIT_TEST_FAIL_RUN), and a crash half-way
    # through f1: its env raises at vec step 150 (episode 30; a checkpoint at 20).
    monkeypatch.setenv("PURSUIT_TEST_FAIL_RUN", "f2")
    current, calls = [""], {"n": 0}
    real_init, real_step = Trainer.__init__, VecEnv.step

    def init(self: Trainer, run: Any, run_dir: Any, *a: Any, **kw: Any) -> None:
        current[0] = Path(run_dir).name
        real_init(self, run, run_dir, *a, **kw)

    def step(self: VecEnv, actions: Any) -> Any:
        if current[0] == "f1":
            calls["n"] += 1
            if calls["n"] == 150:
                raise RuntimeError("simulated crash in f1")
        return real_step(self, actions)

    monkeypatch.setattr(Trainer, "__init__", init)
    monkeypatch.setattr(VecEnv, "step", step)
    res = run_sweep(_specs(names), runs, workers=1)
    assert res.status == {"f0": "done", "f1": "failed", "f2": "failed"}
    assert (
        "simulated crash in f1" in res.errors["f1"] and "injected failure in f2" in res.errors["f2"]
    )
    assert (runs / "f1" / FAILED).is_file() and (runs / "f2" / FAILED).is_file()
    assert json.loads((runs / "sweep.json").read_text())["status"] == res.status
    assert _state(runs, "f1") == "half-way"
    before = _fingerprint(runs / "f0")

    monkeypatch.delenv("PURSUIT_TEST_FAIL_RUN")
    monkeypatch.setattr(VecEnv, "step", real_step)
    restored.clear()
    res = run_sweep(_specs(names), runs, workers=1)
    assert res.status == {"f0": "skipped", "f1": "done", "f2": "done"}
    assert restored == ["f1"]  # only the half-way run resumed; f2 started; f0 untouched
    assert _fingerprint(runs / "f0") == before
    assert not (runs / "f1" / FAILED).exists() and not (runs / "f2" / FAILED).exists()
    _assert_equal_to_reference(runs, reference(names), names)


def test_a_full_disk_stops_the_sweep_resumably_and_fails_no_run(
    tmp_path: Path, reference: Any, restored: list[str], monkeypatch
) -> None:
    """The disk fills half-way through f1, the longest run and so the first (a metrics row
    after its episode-20 checkpoint): the sweep starts nothing more and raises DiskFull
    (exit 3) naming the file; no run is marked failed (no FAILED file: nothing is wrong with
    them). With space freed, the same sweep resumes f1 from its checkpoint, trains the
    others, and every run matches the reference."""
    from pursuit.errors import DiskFull
    from pursuit.training.runs import MetricsWriter

    runs = tmp_path / "runs"
    names = {"f0": 20, "f1": 60, "f2": 20}
    real_write = MetricsWriter.write

    class Full:
        def writerow(self, row: Any) -> None:
            raise OSError(28, os.strerror(28))

    def write(self: MetricsWriter, first: int, *a: Any, **kw: Any) -> None:
        if self.path.parent.name == "f1" and first >= 30:
            self.writer = Full()  # the disk is full from here on
        real_write(self, first, *a, **kw)

    monkeypatch.setattr(MetricsWriter, "write", write)
    with pytest.raises(DiskFull, match="sweep stopped: no space left on device writing") as e:
        run_sweep(_specs(names), runs, workers=1)
    assert str(runs / "f1" / "metrics.csv") in str(e.value) and "3 runs saved" in str(e.value)
    status = json.loads((runs / "sweep.json").read_text())["status"]
    assert status == {"f0": "interrupted", "f1": "interrupted", "f2": "interrupted"}
    assert not list(runs.glob(f"*/{FAILED}"))
    assert _state(runs, "f1") == "half-way" and not (runs / "f0").exists()

    monkeypatch.setattr(MetricsWriter, "write", real_write)
    res = run_sweep(_specs(names), runs, workers=1)
    assert res.status == {"f0": "done", "f1": "done", "f2": "done"}
    assert restored == ["f1"]
    _assert_equal_to_reference(runs, reference(names), names)


@pytest.mark.slow
def test_a_full_disk_in_a_pool_worker_stops_the_sweep(tmp_path: Path, monkeypatch) -> None:
    """The same in a local pool: a worker's job meets the full disk (fault injection,
    ``PURSUIT_TEST_FULL_DISK_RUN``): the parent starts nothing more, raises DiskFull, and
    writes no FAILED file; the rerun finishes every run."""
    from pursuit.errors import DiskFull

    runs = tmp_path / "runs"
    names = {"p0": 20, "p1": 20, "p2": 20}
    monkeypatch.setenv("PURSUIT_TEST_FULL_DISK_RUN", "p0")
    with pytest.raises(DiskFull, match="sweep stopped: no space left on device"):
        run_sweep(_specs(names), runs, workers=2)
    status = json.loads((runs / "sweep.json").read_text())["status"]
    assert status["p0"] == "interrupted" and not list(runs.glob(f"*/{FAILED}"))
    monkeypatch.delenv("PURSUIT_TEST_FULL_DISK_RUN")
    res = run_sweep(_specs(names), runs, workers=2)
    assert set(res.status.values()) <= {"done", "skipped"} and res.status["p0"] == "done"


# ------------------------------------------------------------------------ Ray
def _cmdline(pid: int) -> str:
    try:
        return (
            Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        )
    except OSError:
        return ""


def _descendants(root: int) -> set[int]:
    parent = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parent[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
    out, frontier = set(), {root}
    while frontier:
        frontier = {p for p, pp in parent.items() if pp in frontier} - out
        out |= frontier
    return out


def _worker_of(run_dir: Path) -> int | None:
    """The pid of the Ray worker (a descendant of this process) that has ``run_dir``'s
    metrics file open."""
    target = str(run_dir / "metrics.csv")
    for pid in _descendants(os.getpid()):
        if "ray::" not in _cmdline(pid):
            continue
        try:
            if any(
                os.readlink(f"/proc/{pid}/fd/{fd}") == target
                for fd in os.listdir(f"/proc/{pid}/fd")
            ):
                return pid
        except OSError:
            continue
    return None


@pytest.mark.slow
def test_ray_sweep_retries_a_killed_worker_and_matches_the_local_hashes(
    tmp_path: Path, reference: Any
) -> None:
    ray = pytest.importorskip(
        "ray", reason="Ray is an optional extra: pip install 'pursuit[ray]'", exc_type=ImportError
    )
    import tempfile

    ray_tmp = tempfile.mkdtemp(prefix="pray", dir="/tmp")  # short: Ray's socket paths
    runs = tmp_path / "runs"
    killed: dict[str, Any] = {}

    def killer() -> None:  # kill -9 the worker of the long run once it is half-way
        end = time.monotonic() + 300
        while time.monotonic() < end:
            if _state(runs, "s1") == "half-way":
                pid = _worker_of(runs / "s1")
                if pid is not None:
                    killed["ckpt"] = checkpoint.list_checkpoints(runs / "s1" / "checkpoints")[
                        -1
                    ].name
                    os.kill(pid, signal.SIGKILL)
                    killed["pid"] = pid
                    return
            time.sleep(0.01)

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, _temp_dir=ray_tmp)
    ours: set[int] = set()
    try:
        thread = threading.Thread(target=killer, daemon=True)
        thread.start()
        res = run_sweep(_specs(), runs, backend="ray", retries=2)
        thread.join(5)
    finally:
        ours = {
            p for p in _descendants(os.getpid()) if "ray" in _cmdline(p) or ray_tmp in _cmdline(p)
        }
        ray.shutdown()
        time.sleep(1.0)
        for pid in ours | {
            p for p in _descendants(os.getpid())
        }:  # nothing of this test's Ray outlives it
            if "ray" in _cmdline(pid) or ray_tmp in _cmdline(pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
    assert killed.get("pid"), "never saw s1 half-way in a Ray worker"
    assert set(res.status.values()) == {"done"}, res
    assert (runs / "s1" / DONE).is_file()
    _assert_equal_to_reference(runs, reference(EPISODES))
