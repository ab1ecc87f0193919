"""Promise 5 — corruption is caught before loading: truncation, a flipped bit, a missing or
edited manifest, a newer format, a full disk during a save. Each is found by the manifest
and hash check before any deserialisation, reported with the path and the reason (no
traceback), refused with exit code 3 or — with ``--resume auto`` — skipped for the newest
valid checkpoint with a warning; never a silent fresh start. A file carrying a pickle
payload is never executed (``torch.load(weights_only=True)``)."""

from __future__ import annotations

import errno
import json
import os
import pathlib
import pickle
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import torch
from reliability_helpers import (
    final_hashes,
    metrics,
    newest,
    pursuit_cmd,
    run_config,
    temporaries,
    train_argv,
)

import pursuit
from pursuit.cli import main
from pursuit.errors import EXIT_CHECKPOINT, CheckpointError
from pursuit.training import checkpoint
from pursuit.training.train import train


@pytest.fixture
def no_unpickling(monkeypatch: pytest.MonkeyPatch) -> list[Path]:
    """torch.load fails the test if it is ever called on a file of a damaged checkpoint
    (the folders listed in the returned list)."""
    damaged: list[Path] = []
    real = torch.load

    def guarded(f: Any, *a: Any, **kw: Any) -> Any:
        for d in damaged:
            if Path(f).resolve().is_relative_to(d.resolve()):
                raise AssertionError(
                    f"torch.load called on damaged {f} before the check refused it"
                )
        assert kw.get("weights_only") is True, "checkpoints must load with weights_only=True"
        return real(f, *a, **kw)

    monkeypatch.setattr(torch, "load", guarded)
    return damaged


# ------------------------------------------------------------------------ damage
def _truncate(frac: float, fname: str = "state.pt") -> Callable[[Path], None]:
    def f(ckpt: Path) -> None:
        p = ckpt / fname
        data = p.read_bytes()
        p.write_bytes(data[: int(len(data) * frac)])

    return f


def _flip_bit(fname: str, where: float) -> Callable[[Path], None]:
    def f(ckpt: Path) -> None:
        p = ckpt / fname
        data = bytearray(p.read_bytes())
        data[min(int(len(data) * where), len(data) - 1)] ^= 0x10
        p.write_bytes(bytes(data))

    return f


def _edit_manifest(edit: Callable[[dict], Any]) -> Callable[[Path], None]:
    def f(ckpt: Path) -> None:
        p = ckpt / checkpoint.MANIFEST
        m = json.loads(p.read_text())
        out = edit(m)
        p.write_text(json.dumps(m if out is None else out))

    return f


def _write_manifest(text: bytes) -> Callable[[Path], None]:
    return lambda ckpt: (ckpt / checkpoint.MANIFEST).write_bytes(text)


def _set(*keys: str, value: Any) -> Callable[[dict], None]:
    def f(m: dict) -> None:
        node = m
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value

    return f


def _delete(name: str) -> Callable[[Path], None]:
    return lambda ckpt: (ckpt / name).unlink()


# (id, damage, file the message names, reason fragment)
DAMAGE = [
    ("truncated-0%", _truncate(0.0), "state.pt", "truncated"),
    ("truncated-50%", _truncate(0.5), "state.pt", "truncated"),
    ("truncated-99%", _truncate(0.99), "state.pt", "truncated"),
    ("buffer-truncated-50%", _truncate(0.5, "buffer.pt"), "buffer.pt", "truncated"),
    ("bit-flip-state-header", _flip_bit("state.pt", 0.01), "state.pt", "SHA-256 does not match"),
    ("bit-flip-state-middle", _flip_bit("state.pt", 0.5), "state.pt", "SHA-256 does not match"),
    (
        "bit-flip-buffer-last-byte",
        _flip_bit("buffer.pt", 1.0),
        "buffer.pt",
        "SHA-256 does not match",
    ),
    ("state-missing", _delete("state.pt"), "state.pt", "missing"),
    ("manifest-missing", _delete(checkpoint.MANIFEST), "", "no manifest.json"),
    ("manifest-garbage", _write_manifest(b"{not json"), "manifest.json", "unreadable manifest"),
    (
        "manifest-binary",
        _write_manifest(os.urandom(64) + b"\xff"),
        "manifest.json",
        "unreadable manifest",
    ),
    ("manifest-empty", _write_manifest(b""), "manifest.json", "unreadable manifest"),
    ("manifest-a-list", _edit_manifest(lambda m: [m]), "manifest.json", "unreadable manifest"),
    (
        "manifest-no-version",
        _edit_manifest(lambda m: m.pop("format_version") and None),
        "manifest.json",
        "unreadable manifest",
    ),
    (
        "manifest-version-text",
        _edit_manifest(_set("format_version", value="one")),
        "manifest.json",
        "unreadable manifest",
    ),
    (
        "manifest-files-text",
        _edit_manifest(_set("files", value="state.pt")),
        "manifest.json",
        "unreadable manifest",
    ),
    (
        "manifest-entry-text",
        _edit_manifest(_set("files", "state.pt", value="abc")),
        "manifest.json",
        "unreadable manifest",
    ),
    (
        "manifest-lists-no-buffer",
        _edit_manifest(lambda m: m["files"].pop("buffer.pt") and None),
        "manifest.json",
        "lists no buffer.pt",
    ),
    (
        "manifest-size-edited",
        _edit_manifest(_set("files", "state.pt", "bytes", value=12)),
        "state.pt",
        "manifest says 12",
    ),
    (
        "manifest-hash-edited",
        _edit_manifest(_set("files", "buffer.pt", "sha256", value="0" * 64)),
        "buffer.pt",
        "SHA-256 does not match",
    ),
    (
        "older-format-version",
        _edit_manifest(_set("format_version", value=checkpoint.OLDEST_FORMAT_VERSION - 1)),
        "",
        "written by an older pursuit",
    ),
    (
        "newer-format-version",
        _edit_manifest(_set("format_version", value=checkpoint.FORMAT_VERSION + 1)),
        "",
        "newer than this pursuit understands",
    ),
]


def _damage_newest(run_dir: Path, damage: Callable[[Path], None], damaged: list[Path]) -> Path:
    ckpts = checkpoint.list_checkpoints(run_dir / "checkpoints")
    damage(ckpts[-1])
    damaged.append(ckpts[-1])
    return ckpts[-1]


@pytest.mark.parametrize(
    ("damage", "fname", "reason"), [d[1:] for d in DAMAGE], ids=[d[0] for d in DAMAGE]
)
def test_damage_is_caught_before_unpickling_and_resume_exits_3(
    run_dir: Path, no_unpickling: list[Path], capsys, damage, fname, reason
) -> None:
    bad = _damage_newest(run_dir, damage, no_unpickling)
    where = str(bad / fname) if fname else str(bad)
    with pytest.raises(CheckpointError) as info:
        checkpoint.load(bad)
    assert where in str(info.value) and reason in str(info.value)
    before = metrics(run_dir)

    rc = main(train_argv(run_dir, resume="yes"))
    err = capsys.readouterr().err
    assert rc == EXIT_CHECKPOINT, err
    assert where in err and reason in err and "--resume auto" in err
    assert "Traceback" not in err
    assert metrics(run_dir) == before  # refused before anything was touched


@pytest.mark.parametrize(
    "which", ["truncated-50%", "bit-flip-state-middle", "manifest-garbage", "newer-format-version"]
)
def test_resume_auto_uses_the_newest_valid_checkpoint_with_a_warning(
    run_dir: Path, base: Path, no_unpickling: list[Path], capsys, which: str
) -> None:
    damage, _, reason = next(d[1:] for d in DAMAGE if d[0] == which)
    older, bad = checkpoint.list_checkpoints(run_dir / "checkpoints")
    _damage_newest(run_dir, damage, no_unpickling)
    with pytest.warns(UserWarning, match=f"resuming from {older.name} instead") as rec:
        rc = main(train_argv(run_dir, resume="auto"))
    assert rc == 0, capsys.readouterr().err
    msg = str(rec[0].message)
    assert str(bad) in msg and reason in msg
    # The fallback resumed the older checkpoint exactly: the same run as never damaged.
    assert final_hashes(run_dir) == final_hashes(base)
    assert metrics(run_dir) == metrics(base)


def test_no_valid_checkpoint_is_refused_never_a_silent_fresh_start(
    run_dir: Path, no_unpickling: list[Path], capsys
) -> None:
    for ckpt in checkpoint.list_checkpoints(run_dir / "checkpoints"):
        _truncate(0.5)(ckpt)
        no_unpickling.append(ckpt)
    before = metrics(run_dir)
    for mode in ("yes", "auto"):
        rc = main(train_argv(run_dir, resume=mode))
        err = capsys.readouterr().err
        assert rc == EXIT_CHECKPOINT and "Traceback" not in err
        assert ("no checkpoint verifies" in err) if mode == "auto" else ("--resume auto" in err)
        assert metrics(run_dir) == before


def test_resume_without_any_checkpoint_says_it_starts_again(
    run_dir: Path, base: Path, capsys
) -> None:
    shutil.rmtree(run_dir / "checkpoints")
    with pytest.warns(UserWarning, match="no checkpoint yet; training .* from the start"):
        assert main(train_argv(run_dir, resume="yes")) == 0
    assert final_hashes(run_dir) == final_hashes(base)  # a full run again, from the start


# ------------------------------------------------------------------------ pickle payloads
class _System:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> Any:
        return (os.system, (f"touch {self.marker}",))


class _Touch:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> Any:
        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


def _torch_file(obj: Any, path: Path) -> None:
    torch.save({"counters": obj}, path)


def _raw_pickle(obj: Any, path: Path) -> None:
    path.write_bytes(pickle.dumps({"counters": obj}, protocol=2))


@pytest.mark.parametrize("payload", [_System, _Touch], ids=["os.system", "Path.touch"])
@pytest.mark.parametrize("writer", [_torch_file, _raw_pickle], ids=["torch-zip", "raw-pickle"])
def test_pickle_payload_with_a_valid_manifest_is_never_executed(
    run_dir: Path, tmp_path: Path, capsys, payload, writer
) -> None:
    marker = tmp_path / "PWNED"
    ckpt = checkpoint.list_checkpoints(run_dir / "checkpoints")[-1]
    state = ckpt / "state.pt"
    writer(payload(marker), state)
    # Forge the manifest so the size and hash checks pass: only weights_only stands between.
    m = json.loads((ckpt / checkpoint.MANIFEST).read_text())
    m["files"]["state.pt"] = {
        "bytes": state.stat().st_size,
        "sha256": checkpoint.sha256_file(state),
    }
    (ckpt / checkpoint.MANIFEST).write_text(json.dumps(m))
    checkpoint.verify(ckpt)  # the forgery is consistent

    with pytest.raises(
        CheckpointError, match=r"refused to load .*weights-only unpickler refused it"
    ):
        checkpoint.load(ckpt)
    assert not marker.exists()
    rc = main(train_argv(run_dir, resume="yes"))
    err = capsys.readouterr().err
    assert rc == EXIT_CHECKPOINT and str(state) in err and "Traceback" not in err
    assert "weights_only` set to `False`" not in err  # no advice to switch the protection off
    assert not marker.exists()


# ------------------------------------------------------------------------ disk full
class _FullFile:
    """A file whose writes fail with ENOSPC once ``budget`` bytes are written."""

    def __init__(self, fh: Any, budget: int) -> None:
        self.fh, self.budget = fh, budget

    def write(self, data: Any) -> int:
        n = memoryview(data).nbytes
        if n > self.budget:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.budget -= n
        return self.fh.write(data)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.fh, name)

    def __enter__(self) -> _FullFile:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.fh.close()


def _disk_full_at(monkeypatch: pytest.MonkeyPatch, fname: str, budget: int) -> None:
    """The checkpoint writer's ``open`` of ``fname`` gets a disk with ``budget`` bytes free."""

    def fake_open(path: Any, mode: str = "r", *a: Any, **kw: Any) -> Any:
        fh = open(path, mode, *a, **kw)  # noqa: SIM115 (returned to the caller)
        return _FullFile(fh, budget) if "w" in mode and Path(path).name == fname else fh

    monkeypatch.setattr(checkpoint, "open", fake_open, raising=False)


def _fsync_full(monkeypatch: pytest.MonkeyPatch, fname: str) -> None:
    """os.fsync fails with ENOSPC for files named ``fname`` (delayed allocation: a full disk
    often shows only at fsync)."""
    real = os.fsync

    def fake(fd: int) -> None:
        target = os.readlink(f"/proc/self/fd/{fd}")
        if target.endswith(f"/{fname}"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fd)

    monkeypatch.setattr(os, "fsync", fake)


FULL = [
    ("state.pt-at-first-byte", lambda mp: _disk_full_at(mp, "state.pt", 0)),
    ("state.pt-half-way", lambda mp: _disk_full_at(mp, "state.pt", 450_000)),
    ("buffer.pt-half-way", lambda mp: _disk_full_at(mp, "buffer.pt", 500_000)),
    ("manifest", lambda mp: _disk_full_at(mp, checkpoint.MANIFEST, 10)),
    ("fsync-buffer.pt", lambda mp: _fsync_full(mp, "buffer.pt")),
    ("fsync-metrics", lambda mp: _fsync_full(mp, "metrics.csv")),
]


@pytest.mark.parametrize("fault", [f[1] for f in FULL], ids=[f[0] for f in FULL])
def test_disk_full_during_a_save_keeps_the_previous_checkpoint(
    tmp_path: Path, base: Path, capsys, monkeypatch: pytest.MonkeyPatch, fault
) -> None:
    run_dir = tmp_path / "run"
    train(run_config(episodes=20), run_dir, progress=False)
    (run_dir / "DONE").unlink()
    good = newest(run_dir)
    with monkeypatch.context() as mp:
        fault(mp)
        rc = main(train_argv(run_dir, resume="yes"))  # the save at episode 40 hits the full disk
    err = capsys.readouterr().err
    assert rc == EXIT_CHECKPOINT, err
    assert "No space left on device" in err and "previous checkpoints are kept" in err
    assert str(run_dir) in err and "Traceback" not in err
    assert newest(run_dir) == good  # still the newest, and it verifies
    checkpoint.verify(good)
    assert not temporaries(run_dir)  # nothing half-written left behind
    # Space freed: the run resumes from the kept checkpoint and ends as if nothing happened.
    assert main(train_argv(run_dir, resume="yes")) == 0
    assert final_hashes(run_dir) == final_hashes(base)
    assert metrics(run_dir) == metrics(base)


def test_end_to_end_refusal_and_fallback_in_child_processes(
    base: Path, tmp_path: Path, children
) -> None:
    dirs = {}
    for mode in ("yes", "auto"):
        d = dirs[mode] = tmp_path / mode
        shutil.copytree(base, d)
        (d / "DONE").unlink()
        _truncate(0.5)(checkpoint.list_checkpoints(d / "checkpoints")[-1])
    kids = {m: children.start(pursuit_cmd(train_argv(d, resume=m))) for m, d in dirs.items()}
    refused, fallback = kids["yes"], kids["auto"]
    assert refused.wait() == EXIT_CHECKPOINT
    assert "truncated" in refused.stderr() and "Traceback" not in refused.stderr()
    assert fallback.wait() == 0, fallback.stderr()
    err = fallback.stderr()
    assert "pursuit: warning: " in err and "resuming from ckpt-" in err
    assert "Traceback" not in err and "warnings.warn" not in err
    assert final_hashes(dirs["auto"]) == final_hashes(base)


def test_disk_full_between_saves_exits_3_and_the_run_resumes(
    tmp_path: Path, base: Path, capsys, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The disk fills while a metrics row is written between two checkpoints (a row torn
    half-way): exit 3 naming the file and what to do, no traceback; once space is freed the
    run resumes from its last checkpoint — the torn row dropped in place, without writing
    the file again — and ends as if nothing happened."""
    from pursuit.training import runs

    run_dir = tmp_path / "run"
    train(run_config(episodes=20), run_dir, progress=False)
    (run_dir / "DONE").unlink()
    good = newest(run_dir)
    real_open = open
    left = [600]  # bytes of metrics rows the disk still takes: a few rows, then one torn

    class Torn:
        def __init__(self, fh: Any) -> None:
            self.fh = fh

        def write(self, data: str) -> int:
            if len(data) > left[0]:
                self.fh.write(data[: left[0] // 2])
                self.fh.flush()
                left[0] = 0
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            left[0] -= len(data)
            return self.fh.write(data)

        def __getattr__(self, name: str) -> Any:
            return getattr(self.fh, name)

    def full_open(path: Any, mode: str = "r", *a: Any, **kw: Any) -> Any:
        fh = real_open(path, mode, *a, **kw)
        return Torn(fh) if mode == "a" and Path(path).name == "metrics.csv" else fh

    with monkeypatch.context() as mp:
        mp.setattr(runs, "open", full_open, raising=False)
        rc = main(train_argv(run_dir, resume="yes"))
    err = capsys.readouterr().err
    assert rc == EXIT_CHECKPOINT, err
    assert f"no space left on device writing {run_dir / 'metrics.csv'}" in err
    assert "free space, then run the same command again" in err and "--resume auto" in err
    assert "Traceback" not in err
    assert not (run_dir / "metrics.csv").read_bytes().endswith(b"\n")  # a torn row
    assert newest(run_dir) == good

    def no_rewrite(path: Any, mode: str = "r", *a: Any, **kw: Any) -> Any:
        assert not ("w" in mode and Path(path).name == "metrics.csv"), "metrics rewritten"
        return real_open(path, mode, *a, **kw)

    with monkeypatch.context() as mp:  # a resume on a still-full disk keeps what it keeps
        mp.setattr(runs, "open", no_rewrite, raising=False)
        assert main(train_argv(run_dir, resume="yes")) == 0
    assert final_hashes(run_dir) == final_hashes(base)
    assert metrics(run_dir) == metrics(base)


def test_any_write_on_a_full_disk_exits_3_saying_what_to_do(
    tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Whatever write meets the full disk (an evaluation CSV, a report, a sweep's records),
    and even when a close fails again while the first error is handled: exit 3, the file
    named where the OS names it, what to do, no traceback."""
    from pursuit.training import train as train_module

    target = tmp_path / "results.csv"

    def full(*_a: Any, **_k: Any) -> None:
        try:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(target))
        finally:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # the close, again

    monkeypatch.setattr(train_module, "train", full)
    rc = main(train_argv(tmp_path / "run"))
    err = capsys.readouterr().err
    assert rc == EXIT_CHECKPOINT, err
    assert f"no space left on device writing {target}: free space, then run the same" in err
    assert "Traceback" not in err and "internal error" not in err


def test_a_metrics_file_cut_below_the_checkpoint_is_refused(run_dir: Path, capsys) -> None:
    """Fewer metrics rows than the checkpoint recorded (the file cut by hand, or lost): the
    resume is refused with exit 3 saying how many rows there are, and nothing is cut."""
    path = run_dir / "metrics.csv"
    lines = path.read_bytes().split(b"\n")
    path.write_bytes(b"\n".join(lines[:11]) + b"\n")  # the header and 10 rows
    before = path.read_bytes()
    rc = main(train_argv(run_dir, resume="yes"))
    err = capsys.readouterr().err
    assert rc == EXIT_CHECKPOINT, err
    assert "has 10 rows, the checkpoint expects 40; the metrics file was cut" in err
    assert path.read_bytes() == before and "Traceback" not in err


# ------------------------------------------------------------------------ using a policy
#: Every command that loads run folders as players, at its smallest.
PLAY_ARGV = {
    "evaluate": ["evaluate", "--pursuers-from", "RUN", "--evaders-from", "flee", "--episodes", "2"],
    "rollout": ["rollout", "--pursuers-from", "RUN", "--evaders-from", "RUN", "--out", "OUT"],
    "render": ["render", "--pursuers-from", "RUN", "--no-animation", "--out", "OUT"],
    "replay": ["replay", "--evaders-from", "RUN", "--out", "OUT/r.html"],
    "crossplay": ["crossplay", "--pursuers", "RUN", "--evaders", "flee", "--out", "OUT"],
    "robustness": ["robustness", "--runs", "RUN", "--side", "pursuers", "--out", "OUT"],
}
PLAY_SMALL = {
    "crossplay": ["--episodes", "2"],
    "robustness": ["--episodes", "2", "--families", "obs_noise", "--set", "obs_noise=[0]"],
}


def _play_argv(cmd: str, run_dir: Path, out: Path, *extra: str) -> list[str]:
    argv = [a.replace("RUN", str(run_dir)).replace("OUT", str(out)) for a in PLAY_ARGV[cmd]]
    progress = [] if cmd == "render" else ["--no-progress"]
    return [*argv, *PLAY_SMALL.get(cmd, []), *progress, *extra]


def _actions(policy: Any) -> Any:
    """What a policy does on fixed observations: which checkpoint it holds."""
    from pursuit.env.vector import VecEnv

    return policy.act(VecEnv(policy.scenario, num_envs=4, seed=3).reset())


def _only_older(run_dir: Path, tmp_path: Path) -> Path:
    """A copy of ``run_dir`` without its newest checkpoint: what the fallback must load."""
    dst = tmp_path / "older-only"
    shutil.copytree(run_dir, dst)
    shutil.rmtree(checkpoint.list_checkpoints(dst / "checkpoints")[-1])
    return dst


@pytest.mark.parametrize("cmd", list(PLAY_ARGV))
def test_a_damaged_newest_checkpoint_is_refused_for_play_with_exit_3(
    run_dir: Path, no_unpickling: list[Path], tmp_path: Path, capsys, cmd: str
) -> None:
    older, _ = checkpoint.list_checkpoints(run_dir / "checkpoints")
    bad = _damage_newest(run_dir, _flip_bit("state.pt", 0.5), no_unpickling)
    out = tmp_path / "out"
    rc = main(_play_argv(cmd, run_dir, out))
    err = capsys.readouterr().err
    assert rc == EXIT_CHECKPOINT, err
    assert str(bad / "state.pt") in err and "SHA-256 does not match" in err
    assert "--checkpoint auto" in err and older.name in err  # how to opt in, and to what
    assert "Traceback" not in err and "resuming" not in err
    assert not out.exists() or not any(out.rglob("*"))  # nothing written


def test_load_policy_refuses_a_damaged_newest_checkpoint(
    run_dir: Path, no_unpickling: list[Path]
) -> None:
    bad = _damage_newest(run_dir, _truncate(0.5), no_unpickling)
    with pytest.raises(CheckpointError, match="checkpoint='auto'") as info:
        pursuit.load_policy(run_dir)
    assert str(bad / "state.pt") in str(info.value) and "truncated" in str(info.value)


def test_checkpoint_auto_loads_the_newest_intact_one_naming_it(
    run_dir: Path, no_unpickling: list[Path], tmp_path: Path, capsys
) -> None:
    older, _ = checkpoint.list_checkpoints(run_dir / "checkpoints")
    expected = _actions(pursuit.load_policy(_only_older(run_dir, tmp_path)))
    bad = _damage_newest(run_dir, _flip_bit("state.pt", 0.5), no_unpickling)
    with pytest.warns(UserWarning, match=f"loading the older .*{older.name} instead") as rec:
        policy = pursuit.load_policy(run_dir, checkpoint="auto")
    assert str(bad / "state.pt") in str(rec[0].message)
    assert (_actions(policy) == expected).all()  # the older checkpoint's policy
    # The CLI's opt-in: the same older policy, the same warning, exit 0.
    argv = _play_argv("evaluate", run_dir, tmp_path, "--checkpoint", "auto", "--json")
    with pytest.warns(UserWarning, match=f"loading the older .*{older.name} instead"):
        assert main([*argv, str(tmp_path / "auto.json")]) == 0, capsys.readouterr().err
    ref = _play_argv("evaluate", _only_older(run_dir, tmp_path / "2"), tmp_path, "--json")
    assert main([*ref, str(tmp_path / "ref.json")]) == 0
    auto, want = (json.loads((tmp_path / f).read_text()) for f in ("auto.json", "ref.json"))
    assert {k: v for k, v in auto.items() if k != "pursuers"} == {
        k: v for k, v in want.items() if k != "pursuers"
    }


def test_an_intact_run_loads_its_newest_checkpoint(base: Path, tmp_path: Path) -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no fallback, no warning
        newest_policy = pursuit.load_policy(base)
        auto = pursuit.load_policy(base, checkpoint="auto")
    older = _actions(pursuit.load_policy(_only_older(base, tmp_path)))
    assert (_actions(newest_policy) == _actions(auto)).all()
    assert not (_actions(newest_policy) == older).all()  # the newest, not the older one


def test_no_intact_checkpoint_is_refused_even_with_checkpoint_auto(
    run_dir: Path, no_unpickling: list[Path]
) -> None:
    for ckpt in checkpoint.list_checkpoints(run_dir / "checkpoints"):
        _truncate(0.5)(ckpt)
        no_unpickling.append(ckpt)
    for mode in ("newest", "auto"):
        with pytest.raises(CheckpointError, match=r"no older checkpoint .* verifies either"):
            pursuit.load_policy(run_dir, checkpoint=mode)
