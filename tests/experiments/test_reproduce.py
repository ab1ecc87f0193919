"""`reproduce all --scale smoke` end to end, its resumption, and paired evaluation starts."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pursuit.cli import main
from pursuit.experiments import grid
from pursuit.experiments.reproduce import reproduce
from pursuit.policies.scripted import SCRIPTED

FILES = [
    "report.md",
    *(f"table{n}.{x}" for n in (3, 4, 6, 7) for x in ("md", "csv")),
    "exp3.md",
    "exp3.csv",
    *(f"fig{n}.{x}" for n in range(9, 14) for x in ("png", "pdf")),
    "claims.md",
    "claims.csv",
    "profiles.png",
    *(f"eval/robust/{side}.csv" for side in ("pursuers", "evaders")),
    *(f"robust/{side}.{x}" for side in ("pursuers", "evaders") for x in ("md", "png", "pdf")),
    "eval/crossplay/crossplay.csv",
    "crossplay/crossplay.md",
    "crossplay/crossplay.png",
]
SECTIONS = ("## Claims", "## Robustness", "## Cross-play", "## Ablation", "## Readings")


@pytest.mark.slow  # ~105 s: the whole grid at smoke scale, twice; CI runs it (make test-slow)
def test_reproduce_all_smoke_end_to_end_and_resume(tmp_path: Path) -> None:
    out = tmp_path / "repro"
    assert (
        main(
            [
                "reproduce",
                "all",
                "--scale",
                "smoke",
                "--seeds",
                "1",
                "--out",
                str(out),
                "--workers",
                "2",
            ]
        )
        == 0
    )
    for name in FILES:
        assert (out / name).is_file(), name
    text = (out / "report.md").read_text()
    assert all(s in text for s in SECTIONS) and text.index("## Claims") < text.index("## Table")
    assert "Partial" not in text and "finished)" not in text  # every run finished
    runs = sorted((out / "runs").iterdir())
    cells = {c.name(0) for x in ("exp1", "exp2", "ablation", "readings") for c in grid.cells(x)}
    assert {r.name for r in runs if r.is_dir()} == cells  # shared cells trained once
    assert len(list((out / "eval" / "ablation").glob("*.csv"))) == len(grid.cells("ablation"))
    assert len(list((out / "eval" / "readings").glob("*.csv"))) == 6
    for csv, cols in [
        ("eval/robust/pursuers.csv", ["run", "opponent"]),
        ("eval/robust/evaders.csv", ["run", "opponent"]),
        ("eval/crossplay/crossplay.csv", ["pursuers", "evaders"]),
    ]:  # players named inside the folder, not by this machine's paths
        names = set(pd.read_csv(out / csv)[cols].astype(str).to_numpy().ravel())
        assert names and all(n.startswith("runs/") or n in SCRIPTED for n in names), csv
        assert not any(str(tmp_path) in n for n in names), csv
    for md in ("robust/pursuers.md", "crossplay/crossplay.md"):
        assert str(tmp_path) not in (out / md).read_text(), md

    def stamped(root: Path, top: str) -> dict[Path, int]:  # files in the folders of ``top``
        return {
            p.relative_to(root): p.stat().st_mtime_ns
            for p in (root / top).glob("*/**/*")
            if p.is_file()
        }

    stamps, evals = stamped(out, "runs"), stamped(out, "eval")
    moved = out.rename(tmp_path / "moved")  # a reproduction folder can move, or be renamed
    res = reproduce(["all"], scale="smoke", seeds=1, out=moved, log=lambda *_: None)
    assert res["failed"] == []
    assert stamped(moved, "runs") == stamps  # finished runs reused
    assert stamped(moved, "eval") == evals  # and their evaluations
    out = moved
    sessions = json.loads((out / "reproduce.json").read_text())["sessions"]
    assert len(sessions) == 2 and sessions[0]["wall_s"] > sessions[1]["wall_s"]  # both calls


def test_paired_evaluation_uses_identical_starts(monkeypatch) -> None:
    from pursuit.config import load_scenario
    from pursuit.env.vector import VecEnv
    from pursuit.policies.evaluate import play
    from pursuit.policies.scripted import make_scripted

    starts = []
    real_reset = VecEnv.reset

    def spy(self, seed=None):
        obs = real_reset(self, seed)
        starts.append(self.state.pos.copy())
        return obs

    monkeypatch.setattr(VecEnv, "reset", spy)
    cfg = load_scenario("paper")
    for name in ("greedy", "random"):
        rng = np.random.default_rng(0)
        play(
            make_scripted(name, "pursuer", cfg, rng),
            make_scripted("flee", "evader", cfg, rng),
            cfg,
            episodes=30,
            seed=5,
            chunk=20,
        )
    assert len(starts) == 4  # two chunks per policy
    np.testing.assert_array_equal(starts[0], starts[2])
    np.testing.assert_array_equal(starts[1], starts[3])
    assert not np.array_equal(starts[0][:10], starts[1][:10])  # chunks continue the episode index


def test_one_overall_bar_over_training_runs_then_evaluations(tmp_path: Path, monkeypatch) -> None:
    """reproduce adds every training run and every evaluation to one bar (the demo's, here)."""
    from pursuit.experiments import reproduce as rep
    from pursuit.experiments.sweep import SweepResult

    def sweep(specs, runs_dir, progress=None, **kw):
        for s in specs:
            progress({"name": s.name, "status": "done"})
        return SweepResult()

    passed = {}

    def evaluate_all(out, exps, seeds, scale, log, tick=None, workers=None, part=None):
        passed["workers"] = workers  # the robustness/cross-play processes: reproduce's own
        for k in range(rep.evaluations.steps(exps, seeds)):
            if k == 0:  # a long step (robustness) reports its progress as it goes
                n0 = bar.n
                part(0.25)
                part(1.0)  # all its evaluations done, but the step has not ended yet
                passed["within"] = (bar.n - n0, bar.n < n0 + 1)
            tick()

    def build_report(out):
        passed["report_at"] = bar.n  # the report is the bar's last step: not done yet
        return out / "report.md"

    monkeypatch.setattr(rep, "run_sweep", sweep)
    monkeypatch.setattr(rep.evaluations, "evaluate_all", evaluate_all)
    monkeypatch.setattr("pursuit.experiments.report.build_report", build_report)

    class Bar:
        total, n, disable = 5, 0, False

        def __init__(self) -> None:
            self.parts: list[float] = []

        def update(self, k: float) -> None:  # tqdm's rate and ETA follow update() alone
            self.n += k
            if k != int(k):
                self.parts.append(k)

        def refresh(self) -> None: ...

        def write(self, text: str) -> None: ...

    bar = Bar()
    reproduce(["all"], scale="smoke", seeds=2, out=tmp_path, progress=bar, workers=3)
    assert passed["workers"] == 3
    cells = {c.name(0) for x in ("exp1", "exp2", "ablation", "readings") for c in grid.cells(x)}
    runs = len(cells) * 2
    # exp3-5 over 3 cells each, every ablation and readings cell, robust and crossplay once
    evals = (3 * 3 + len(grid.cells("ablation")) + len(grid.cells("readings"))) * 2 + 2
    assert rep.evaluations.steps(rep.EXPERIMENTS, [0, 1]) == evals
    # the evaluations and the report are part of the total: 100 % only once all are done
    assert bar.total == 5 + runs + evals + 1
    assert passed["report_at"] == runs + evals < bar.total - 5
    assert bar.n == runs + evals + 1
    assert passed["within"] == (pytest.approx(0.999), True)  # moved, never a whole step early
    assert bar.parts[:2] == pytest.approx([0.25, 0.749])  # by update(), so the ETA follows


def test_a_stopped_reproduction_never_shows_unfinished_runs_as_done(
    tmp_path: Path, monkeypatch
) -> None:
    """A stop reports the runs it interrupted (saved mid-way, or not started) to the bar:
    they are not finished work, and the bar stays where training got to (it once jumped
    to 3.0/3, 100 %, after a SIGTERM that no run had survived)."""
    from tqdm import tqdm

    from pursuit.errors import Interrupted
    from pursuit.experiments import reproduce as rep
    from pursuit.experiments.sweep import INTERRUPTED

    def sweep(specs, runs_dir, progress=None, **kw):
        progress({"name": specs[0].name, "status": "done"})
        for s in specs[1:]:
            progress({"name": s.name, "status": INTERRUPTED})
        raise Interrupted("sweep stopped")

    monkeypatch.setattr(rep, "run_sweep", sweep)
    bar = tqdm(total=0, disable=True)
    lines: list[str] = []
    with pytest.raises(Interrupted):
        reproduce(["exp1"], scale="smoke", seeds=1, out=tmp_path, progress=bar, log=lines.append)
    assert bar.n == 1  # the one finished run, of 3 runs + the report
    assert bar.total == 3 + 1
    counts = [line.split("]")[0].strip() for line in lines if line.startswith("  [")]
    assert counts == ["[1/3"] * 3, lines  # an interrupted run counts as no finished run


def test_the_bar_counts_the_episodes_of_runs_still_training(tmp_path: Path) -> None:
    """A running run counts the fraction of its episodes in metrics.csv (read as it grows,
    recounted when a resume cuts it), a finished one 1; the polling thread moves the bar."""
    import io
    import time

    from tqdm import tqdm

    from pursuit.experiments.reproduce import RunsProgress

    specs = grid.training_specs(["exp1"], "smoke", [0])[:2]  # 150 episodes each
    runs = tmp_path / "runs"
    a, b = (runs / s.name for s in specs)
    a.mkdir(parents=True)

    def rows(path: Path, n: int, mode: str = "a") -> None:
        with open(path, mode) as fh:
            fh.write("episode,env\n" if mode == "w" else "")
            fh.writelines(f"{k},0\n" for k in range(n))

    rows(a / "metrics.csv", 30, "w")
    bar = tqdm(total=10, disable=False, file=io.StringIO())
    bar.n = 2.0  # an earlier call's steps
    prog = RunsProgress(specs, runs, bar, every=0.05)

    def shows(n: float) -> bool:  # the polling thread gets there (a loaded machine: later)
        deadline = time.monotonic() + 20
        while bar.n != n and time.monotonic() < deadline:
            time.sleep(0.02)
        return bar.n == n

    with prog.polling():
        assert shows(2.2)  # 30 / 150 of run a; run b has no folder yet
        rows(a / "metrics.csv", 45)
        assert shows(2.5)
        rows(a / "metrics.csv", 15, "w")  # a resume truncated it
        assert shows(2.1)
        b.mkdir()
        rows(b / "metrics.csv", 60, "w")
        assert shows(2.5)
        assert prog.finished(specs[1].name) == 1  # b's rows no longer count: b counts 1
        assert bar.n == 3.1
    assert bar.n == 3.0  # after training: finished runs only
    bar.close()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scale", "huge"], "--scale: 'huge' is not one of smoke, quick, paper"),
        (["--seeds", "0"], "--seeds: 0 out of range; allowed [1, 100]"),
        (["--batch-seeds", "0"], "--batch-seeds: 0 out of range; allowed [1, 1024]"),
        (["--workers", "0"], "--workers: 0 out of range; allowed [1, 1024]"),
        (["--workers", "-3"], "--workers: -3 out of range; allowed [1, 1024]"),
        (["--no-train"], "--no-train: none of the 3 training runs of exp1 with --seeds 1"),
        (["--seeds", "101"], "--seeds: 101 out of range; allowed [1, 100]"),
        (["--seeds", "many"], "--seeds: 'many' is not a count of seeds; allowed [1, 100]"),
        (
            ["--seeds", "0-4"],
            "--seeds: '0-4' is a range of seeds, but reproduce takes a count of seeds K "
            "(allowed [1, 100]) and trains seeds 0 … K-1 (--seeds 5: seeds 0-4); it is "
            "`pursuit train --seeds 0-4` that takes ranges and lists",
        ),
        (["--seeds", "0,3,7"], "'0,3,7' is a list of seeds, but reproduce takes a count"),
        (["--device", "gpu"], "--device: 'gpu' is not a torch device; use cpu, cuda or cuda:N"),
        (["--device", "cuda"], "--device: 'cuda' but CUDA is not available here; use cpu"),
        (["--device", "cuda:1"], "--device: 'cuda:1' but CUDA is not available here"),
        (["--backend", "ray"], "--backend ray: Ray is not installed; pip install 'pursuit[ray]'"),
    ],
)
def test_bad_input_exits_2_naming_it_before_anything_is_written(
    tmp_path: Path, capsys, monkeypatch, args: list[str], message: str
) -> None:
    import sys

    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)  # whatever this machine has
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    out = tmp_path / "rep"
    code = main(["reproduce", "exp1", "--out", str(out), "--no-progress", *args])
    captured = capsys.readouterr()
    err = captured.err
    assert code == 2 and message in err and "Traceback" not in err, err
    assert err.count("\n") == 1 and not captured.out, captured  # one line, nothing else
    assert not out.exists()


def test_a_cuda_device_this_machine_lacks_is_refused_by_train_and_reproduce(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)  # one GPU, whatever is here
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    out = tmp_path / "rep"
    assert main(["reproduce", "exp1", "--out", str(out), "--device", "cuda:1"]) == 2
    err = capsys.readouterr().err
    assert "--device: 'cuda:1' but this machine has 1 CUDA device; allowed cuda:0 … cuda:0" in err
    assert not out.exists()
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    run = tmp_path / "run"
    argv = [
        "train",
        "--preset",
        "smoke",
        "--run-dir",
        str(run),
        "--device",
        "cuda",
        "--no-progress",
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "train.device: 'cuda' but CUDA is not available here; use cpu" in err
    assert "Traceback" not in err and not run.exists()


@pytest.mark.parametrize(
    "step, module, evaluator, csvs",
    [
        ("robust", "robustness", "evaluate_robustness", ["robust/pursuers", "robust/evaders"]),
        ("crossplay", "crossplay", "evaluate_crossplay", ["crossplay/crossplay"]),
    ],
)
def test_a_current_csv_with_full_run_paths_is_renamed_in_place(
    as_reproduction, tmp_path, monkeypatch, step, module, evaluator, csvs
) -> None:
    """A suite's CSV that an earlier version wrote, naming its runs by full path, and
    current otherwise, is rewritten naming them relative to the folder, as this version
    writes it: nothing evaluated again, its modification time kept."""
    import importlib
    import os

    from pursuit.experiments import evaluations

    root = as_reproduction(tmp_path / "r", {"p-maddpg_e-maddpg_s0": "maddpg_s0"})
    getattr(evaluations, step)(root, [0], episodes=3, log=lambda _: None)
    paths = [root / "eval" / f"{c}.csv" for c in csvs]
    relative = [p.read_bytes() for p in paths]
    stamps = [p.stat().st_mtime_ns for p in paths]
    for p, stamp in zip(paths, stamps):  # as the earlier version wrote it
        p.write_text(p.read_text().replace(",runs/", f",{root.resolve()}/runs/"))
        os.utime(p, ns=(stamp, stamp))
    assert all(str(root.resolve()) in p.read_text() for p in paths)

    def refuse(*args, **kwargs):
        raise AssertionError("evaluated again")

    monkeypatch.setattr(importlib.import_module(f"pursuit.experiments.{module}"), evaluator, refuse)
    said: list[str] = []
    getattr(evaluations, step)(root, [0], episodes=3, log=said.append)
    assert said == []
    assert [p.read_bytes() for p in paths] == relative
    assert [p.stat().st_mtime_ns for p in paths] == stamps


def test_no_train_evaluates_and_reports_the_finished_runs_only(
    as_reproduction, tmp_path: Path, capsys
) -> None:
    """``--no-train`` trains nothing, evaluates the runs that have finished, and its report
    says how many are missing; the call is recorded as one that trained nothing."""
    out = as_reproduction(
        tmp_path / "r", {"p-maddpg_e-maddpg_s0": "maddpg_s0", "p-imddpg_e-maddpg_s0": "imddpg_s0"}
    )
    half = out / "runs" / "p-a2maddpg_e-maddpg_s0"  # a run stopped half-way
    half.mkdir()
    args = ["reproduce", "exp1", "exp4", "--seeds", "2", "--out", str(out), "--no-progress"]
    assert main([*args, "--no-train"]) == 0
    said = capsys.readouterr().out
    assert "--no-train: 2 of 6 training runs" in said and str(out / "report.md") in said
    assert sorted(p.name for p in (out / "runs").iterdir()) == [
        "p-a2maddpg_e-maddpg_s0",
        "p-imddpg_e-maddpg_s0",
        "p-maddpg_e-maddpg_s0",
    ]
    assert list(half.iterdir()) == []  # nothing trained
    assert sorted(p.name for p in (out / "eval" / "exp4").glob("*.csv")) == [
        "p-imddpg_e-maddpg_s0.csv",
        "p-maddpg_e-maddpg_s0.csv",
    ]
    report = (out / "report.md").read_text()
    assert "**Partial: 2 of 6 training runs have finished** (exp1: 2 of 6)" in report
    assert "- 3 training runs (2 finished): " in report  # the CPU line counts folders
    assert "## Table 6" in report
    meta = json.loads((out / "reproduce.json").read_text())
    assert meta["seeds"] == [0, 1] and meta["sessions"][-1]["no_train"] is True


def test_a_stopped_call_is_recorded_and_hand_written_keys_are_kept(
    as_reproduction, tmp_path: Path, monkeypatch, capsys
) -> None:
    """A call stopped by a signal (training saved, resumable: exit 75) still records its
    wall-clock, marked ``stopped``; keys of ``reproduce.json`` that ``reproduce`` does not
    own (a hand-written ``note``) survive every later call."""
    from pursuit.errors import EXIT_INTERRUPTED, Interrupted
    from pursuit.experiments import reproduce as rep

    out = as_reproduction(tmp_path / "r", {"p-maddpg_e-maddpg_s0": "maddpg_s0"})
    args = ["reproduce", "exp4", "--seeds", "1", "--out", str(out), "--no-progress"]
    assert main([*args, "--no-train"]) == 0
    meta_path = out / "reproduce.json"
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, "note": "by hand"}))

    def stopped(*_a, **_k):
        raise Interrupted("stopped by SIGTERM after saving")

    monkeypatch.setattr(rep, "run_sweep", stopped)
    assert main([*args, "--seeds", "2"]) == EXIT_INTERRUPTED
    meta = json.loads(meta_path.read_text())
    assert meta["note"] == "by hand" and meta["seeds"] == [0, 1]
    last = meta["sessions"][-1]
    assert last["stopped"] is True and "evaluation_s" not in last and last["wall_s"] >= 0
    assert len(meta["sessions"]) == 2
    assert main([*args, "--no-train"]) == 0
    meta = json.loads(meta_path.read_text())
    assert meta["note"] == "by hand" and len(meta["sessions"]) == 3
    assert "stopped" not in meta["sessions"][-1]


def test_an_evaluation_that_cannot_load_its_run_leaves_no_folder(tmp_path: Path) -> None:
    """A run marked finished whose policy cannot load (here: no config.toml) fails the step
    with the loader's error, and the evaluation's output folder is not made first."""
    from pursuit.errors import UsageError
    from pursuit.experiments import evaluations

    run_dir = tmp_path / "runs" / "maddpg-vs-maddpg-s0"
    run_dir.mkdir(parents=True)
    (run_dir / "DONE").write_text("")
    cell = grid.Cell("maddpg", "maddpg")
    with pytest.raises(UsageError, match="not a pursuit run folder"):
        evaluations._paired(tmp_path / "eval" / "exp1", run_dir, 4, print)
    with pytest.raises(UsageError, match="not a pursuit run folder"):
        evaluations._exp3(tmp_path, cell, run_dir, print)
    assert not (tmp_path / "eval").exists()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"seeds": np.bool_(True)}, "--seeds: np.True_ out of range; allowed [1, 100]"),
        ({"seeds": "2"}, "--seeds: '2' out of range; allowed [1, 100]"),
        ({"batch": "2"}, "--batch-seeds: '2' out of range; allowed [1, 1024]"),
        ({"batch": np.int64(0)}, "--batch-seeds: np.int64(0) out of range; allowed [1, 1024]"),
    ],
)
def test_bad_counts_in_python_are_usage_errors(tmp_path: Path, kwargs, message: str) -> None:
    from pursuit.errors import UsageError

    out = tmp_path / "rep"
    with pytest.raises(UsageError) as info:
        reproduce(["exp1"], out=out, progress=False, **kwargs)
    assert str(info.value) == message and not out.exists()


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("{\n", "unreadable, not JSON (JSONDecodeError: "),
        ("[1, 2]\n", "holds a JSON array, not an object with experiments, scale, seeds"),
        ('{"scale": "smoke", "seeds": [0]}', "no 'experiments' key"),
        (
            '{"experiments": ["exp1"], "scale": "huge", "seeds": [0]}',
            "'scale' is \"huge\"; allowed: smoke, quick, paper",
        ),
        (
            '{"experiments": "exp1", "scale": "smoke", "seeds": [0]}',
            "'experiments' is \"exp1\"; allowed: a list of exp1, exp2",
        ),
        (
            '{"experiments": ["exp1"], "scale": "smoke", "seeds": [-1]}',
            "'seeds' is [-1]; allowed: a non-empty list of integers >= 0",
        ),
    ],
)
def test_report_on_a_damaged_reproduce_json_exits_2_naming_it(
    tmp_path: Path, capsys, text: str, says: str
) -> None:
    """A reproduce.json that is no JSON, or not of the shape `pursuit reproduce` writes, is
    a one-line error naming the file (exit 2), not a JSONDecodeError/KeyError traceback."""
    meta = tmp_path / "reproduce.json"
    meta.write_text(text)
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pursuit: error: {meta}: {says}"), err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "report.md").exists()
    # reproduce itself reads it before training anything (no runs/ folder made)
    argv = ["reproduce", "exp3", "--scale", "smoke", "--out", str(tmp_path), "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"{meta}: {says}" in err and "Traceback" not in err, err
    assert not (tmp_path / "runs").exists() and meta.read_text() == text


def test_report_on_a_damaged_stored_evaluation_exits_2_naming_it(tmp_path: Path, capsys) -> None:
    """The report's other stored inputs: an exp3 evaluation's JSON, an exp4 per-episode
    CSV, each damaged, is named with what is wrong (exit 2)."""
    (tmp_path / "reproduce.json").write_text(
        '{"experiments": ["exp3"], "scale": "smoke", "seeds": [0]}'
    )
    p, e = grid.exp_pairs("exp1")[0]
    exp3 = tmp_path / "eval" / "exp3" / f"{grid.run_name(p, e, 0)}.json"
    exp3.parent.mkdir(parents=True)
    for text, says in (
        ("not json", "unreadable, not JSON"),
        ('{"metrics": {}}', "no metrics.first_capture_step"),
        (
            '{"metrics": {"first_capture_step": "soon"}}',
            'metrics.first_capture_step is "soon"; allowed: a number >= 0',
        ),
    ):
        exp3.write_text(text)
        assert main(["report", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"pursuit: error: {exp3}: {says}"), err
    (tmp_path / "reproduce.json").write_text(
        '{"experiments": ["exp4"], "scale": "smoke", "seeds": [0]}'
    )
    ev = tmp_path / "eval" / "exp4" / f"{grid.run_name(p, e, 0)}.csv"
    ev.parent.mkdir(parents=True)
    for text, says in (
        (
            "success,first_capture_step\nTrue,3\nFalse,oops\n",
            "line 3: column 'first_capture_step': 'oops' is not a number",
        ),
        ("success\nTrue\n", "no column 'first_capture_step'"),
        ("", "unreadable, not a CSV"),
    ):
        ev.write_text(text)
        assert main(["report", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"pursuit: error: {ev}: {says}"), err
