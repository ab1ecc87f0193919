"""The CLI's generic plumbing: outputs that cannot be created are refused before any work,
an unknown option is reported by its subcommand (with a "did you mean"), options are never
abbreviated, a clean stop is not an error, ``--config`` reads a pipe."""

from __future__ import annotations

import errno
import os
import threading
from pathlib import Path

import pytest

from pursuit.cli import main
from pursuit.errors import Interrupted
from pursuit.outputs import clash_message

PLAY = ["--pursuers-from", "greedy", "--evaders-from", "flee"]
QUICK = ["--episodes", "2", "--no-progress", "--out"]

#: Every command that writes, with its output argument; OUT is replaced by the path.
WRITERS = {
    "evaluate": ["evaluate", *PLAY, "--episodes", "4", "--no-progress", "--json", "OUT/x.json"],
    "rollout": ["rollout", "--no-progress", "--out", "OUT"],
    "rollout-sub": ["rollout", "--no-progress", "--out", "OUT/sub"],
    "render": ["render", "--no-animation", "--out", "OUT"],
    "replay": ["replay", *PLAY, "--no-progress", "--out", "OUT/r.html"],
    "reproduce": ["reproduce", "exp1", "--no-progress", "--out", "OUT"],
    "robustness": ["robustness", "--runs", "greedy", "--side", "pursuers", *QUICK, "OUT"],
    "crossplay": ["crossplay", "--pursuers", "greedy", "--evaders", "flee", *QUICK, "OUT"],
    "demo": ["demo", "--baselines-only", "--out", "OUT"],
    "train": ["train", "--preset", "smoke", "--no-progress", "--run-dir", "OUT/run"],
}


def _refused_before_any_work(
    name: str, out: Path, blocked: Path, why: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """WRITERS[name] with its output at ``out`` exits 2, saying ``blocked`` ``why``, and
    does nothing else."""
    argv = [a.replace("OUT", str(out)) for a in WRITERS[name]]
    assert main(argv) == 2
    printed, err = capsys.readouterr()
    target = next(a for a in argv if a.startswith(str(out)))
    assert f"cannot write {target}: {blocked} {why}" in err
    assert "Traceback" not in err and "internal error" not in err
    assert printed == ""  # refused before it evaluated, trained or printed anything


@pytest.mark.parametrize("name", list(WRITERS))
def test_an_output_at_or_under_a_file_is_refused_before_any_work(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("mine\n")
    _refused_before_any_work(name, afile, afile, "is a file, not a folder", capsys)
    assert afile.read_text() == "mine\n"


@pytest.mark.parametrize("name", list(WRITERS))
def test_an_output_in_a_folder_that_is_not_writable_is_refused_before_any_work(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """No permission there, or a read-only file system: as root no mode bit denies a write,
    so ``os.access`` is told to deny this one folder (and the folder's mode too, for a user
    who is not root)."""
    locked = tmp_path / "locked"
    locked.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: Path(p) != locked and real(p, mode))
    locked.chmod(0o555)
    try:
        _refused_before_any_work(name, locked / "new", locked, "is not writable", capsys)
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)


@pytest.mark.parametrize(
    "exc",
    [
        PermissionError(errno.EACCES, "Permission denied"),
        OSError(errno.EROFS, "Read-only file system"),
    ],
)
def test_a_write_denied_while_writing_an_output_is_bad_input_not_a_bug(
    exc: OSError, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """Denied where ``os.access`` had allowed it (a mount turned read-only meanwhile, a
    file system that refuses its root): named with its reason, exit 2."""
    target = tmp_path / "x.json"
    exc.filename = str(target)

    def denied(self: Path, *args: object, **kw: object) -> None:
        raise exc

    monkeypatch.setattr(Path, "write_text", denied)
    argv = ["evaluate", *PLAY, "--episodes", "2", "--no-progress", "--json", str(target)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"--json: cannot write {target}: {exc.strerror.lower()}" in err
    assert "Traceback" not in err and "internal error" not in err
    # about a path that is no output of the command: a bug, as before
    assert clash_message(exc, {"--json": str(tmp_path / "other.json")}) is None


def test_a_file_output_that_is_a_folder_is_refused(tmp_path: Path, capsys) -> None:
    argv = ["evaluate", *PLAY, "--episodes", "4", "--no-progress", "--json", str(tmp_path)]
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert f"cannot write {tmp_path}: {tmp_path} is a folder, not a file" in err and out == ""


def test_a_file_met_while_creating_an_output_is_bad_input_not_a_bug(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A file where a command creates a folder inside its output (here the reproduction's
    runs/): named, exit 2, not "internal error"."""
    out = tmp_path / "repro"
    out.mkdir()
    (out / "runs").write_text("")
    assert main(["reproduce", "exp1", "--no-progress", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--out: cannot write {out / 'runs'}: {out / 'runs'} is a file, not a folder" in err
    assert "Traceback" not in err and "internal error" not in err


def _fake_run(folder: Path) -> dict[Path, str]:
    """A run folder's files as training leaves them (their content does not matter here)."""
    (folder / "checkpoints").mkdir(parents=True)
    files = {folder / name: f"{name} of the run\n" for name in ("config.toml", "metrics.csv")}
    for path, text in files.items():
        path.write_text(text)
    return files


#: Every writer aimed at a run's own file (file outputs) or its checkpoints/ (folders).
INTO_RUN = {
    **{k: [a.replace("OUT", "OUT/checkpoints") for a in v] for k, v in WRITERS.items()},
    "evaluate": [a.replace("OUT/x.json", "OUT/metrics.csv") for a in WRITERS["evaluate"]],
    "replay": [a.replace("OUT/r.html", "OUT/config.toml") for a in WRITERS["replay"]],
}


@pytest.mark.parametrize("name", list(INTO_RUN))
def test_an_output_onto_a_runs_own_files_is_refused(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`evaluate --json run/metrics.csv` would have replaced the training record with a
    summary; render/rollout/… into run/checkpoints/ would have mixed files into it."""
    run = tmp_path / "run"
    files = _fake_run(run)
    argv = [a.replace("OUT", str(run)) for a in INTO_RUN[name]]
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert "which training keeps; writing there would destroy the run's record" in err, err
    assert "Traceback" not in err and out == ""
    assert all(path.read_text() == text for path, text in files.items())
    assert list((run / "checkpoints").iterdir()) == []


def test_an_output_beside_a_runs_files_is_written(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    _fake_run(run)
    argv = ["evaluate", *PLAY, "--episodes", "2", "--no-progress", "--json", str(run / "s.json")]
    assert main(argv) == 0
    assert (run / "s.json").is_file()


# ------------------------------------------------------------------------- unknown options
@pytest.mark.parametrize(
    ("argv", "usage", "hint"),
    [
        (["train", "--preset", "smoke", "--sedes", "0-2", "--run-dir", "x"], "train", "--seeds"),
        (["evaluate", *PLAY, "--episode", "1", "--no-progress"], "evaluate", "--episodes"),
        (["evaluate", *PLAY, "--jsn=a.json"], "evaluate", "--json"),
        (["config", "show", "--presett", "smoke"], "config show", "--preset"),
        (["rollout", "--out", "x", "--zzz"], "rollout", None),
    ],
    ids=["misspelt", "abbreviated", "with-value", "nested", "nothing-close"],
)
def test_an_unknown_option_is_reported_by_its_subcommand(
    argv: list[str], usage: str, hint: str | None, tmp_path: Path, capsys, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"usage: pursuit {usage} [-h]"), err
    assert "unrecognized arguments:" in err
    if hint is None:
        assert "did you mean" not in err
    else:
        assert f"did you mean {hint}?" in err
    assert not any(tmp_path.iterdir())  # nothing ran


# ------------------------------------------------------------------------- stops
def test_a_clean_stop_is_not_printed_as_an_error(monkeypatch, capsys) -> None:
    def stopped(args: object) -> int:
        raise Interrupted("stopped by SIGINT at episode 3; checkpoint c verified")

    monkeypatch.setattr("pursuit.cli._cmd_rollout", stopped)
    assert main(["rollout", "--out", "unused"]) == 75
    err = capsys.readouterr().err
    assert err == "pursuit: stopped by SIGINT at episode 3; checkpoint c verified\n"


def test_an_error_under_a_progress_bar_starts_its_own_line(monkeypatch, capsys) -> None:
    import sys

    from tqdm.auto import tqdm

    from pursuit.errors import UsageError

    def failing(args: object) -> int:
        bar = tqdm(total=10, desc="crossplay", file=sys.stderr)
        bar.update(3)
        raise UsageError("--runs r: damaged")

    monkeypatch.setattr("pursuit.cli._cmd_rollout", failing)
    assert main(["rollout", "--out", "unused"]) == 2
    err = capsys.readouterr().err
    assert "crossplay" in err and err.endswith("\npursuit: error: --runs r: damaged\n"), err


# ------------------------------------------------------------------------- --config
def test_config_reads_a_pipe(tmp_path: Path, capsys) -> None:
    """``--config <(…)``: bash hands over /dev/fd/N, a pipe, not a regular file."""
    fifo = tmp_path / "config.fifo"
    os.mkfifo(fifo)

    def write() -> None:
        with open(fifo, "w") as fh:
            fh.write("[train]\nepisodes = 60\n")

    writer = threading.Thread(target=write)
    writer.start()
    try:
        assert main(["config", "show", "--preset", "smoke", "--config", str(fifo)]) == 0
    finally:
        if writer.is_alive():  # main failed before opening it: unblock the writer
            with open(fifo):
                pass
        writer.join()
    assert "episodes = 60" in capsys.readouterr().out


def test_config_that_is_missing_or_a_folder_is_named(tmp_path: Path, capsys) -> None:
    assert main(["config", "show", "--config", str(tmp_path / "none.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["config", "show", "--config", str(tmp_path)]) == 2
    assert "is a folder, not a TOML file" in capsys.readouterr().err


def test_the_guarded_names_are_those_training_writes() -> None:
    """outputs.py imports nothing of pursuit but its errors, so it names a run's files
    itself: they must stay those of pursuit.training.runs."""
    from pursuit.outputs import RUN_FILES, RUN_SUBFOLDERS
    from pursuit.training import runs

    ours = {runs.CONFIG, runs.METRICS, runs.TIMING, runs.DONE, runs.LOCK, runs.BATCH}
    assert ours | {"reproduce.json"} == RUN_FILES
    assert {runs.CHECKPOINTS, runs.TB} == set(RUN_SUBFOLDERS)
