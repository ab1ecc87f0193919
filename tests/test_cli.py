"""Smoke runs of ``pursuit rollout`` and ``pursuit demo``, and their bad-input exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pursuit.cli import main


def test_rollout(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r"
    code = main(
        [
            "rollout",
            "--scenario",
            "exp3",
            "--pursuers",
            "greedy",
            "--evaders",
            "flee",
            "--seed",
            "2",
            "--set",
            "max_steps=5",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    for name in ("trajectory.png", "trajectory.npz", "episode.gif", "metrics.json"):
        assert (out / name).is_file(), name
    assert json.loads((out / "metrics.json").read_text())["metrics"]["length"] == 5
    assert str(out) in capsys.readouterr().out


def test_rollout_without_animation(tmp_path: Path) -> None:
    args = ["rollout", "--set", "max_steps=3", "--no-animation", "--out", str(tmp_path)]
    assert main(args) == 0
    assert (tmp_path / "trajectory.png").is_file()
    assert not (tmp_path / "episode.gif").exists()


@pytest.mark.slow
def test_full_demo(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`make demo`'s job: the smoke reproduction (all experiments) plus the baselines."""
    assert main(["demo", "--out", str(tmp_path), "--seeds", "1"]) == 0
    assert (tmp_path / "reproduction" / "report.md").is_file()
    assert "reproduction/report.md" in capsys.readouterr().out


def test_demo(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--out", str(tmp_path), "--seed", "1", "--baselines-only"]) == 0
    for name in (
        "summary.md",
        "summary.json",
        "rollout-paper/trajectory.png",
        "rollout-paper/episode.gif",
        "rollout-exp3/trajectory.png",
    ):
        assert (tmp_path / name).is_file(), name
    summary = json.loads((tmp_path / "summary.json").read_text())
    rows = {r["pursuers"]: r for r in summary["rows"]}
    assert set(rows) == {"greedy", "random"} and summary["episodes"] == 200
    rate = rows["greedy"]["success_rate"]
    assert rate["lo"] <= rate["mean"] <= rate["hi"]
    assert "| greedy |" in (tmp_path / "summary.md").read_text()
    assert str(tmp_path) in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--scenario", "papr"], "unknown preset 'papr'; did you mean 'paper'?"),
        (["--set", "num_obstacle=3"], "num_obstacle: unknown key; did you mean 'num_obstacles'?"),
        (["--set", "pursuer.max_speed=-1"], "pursuer.max_speed"),
        (["--pursuers", "gredy"], "'gredy' is unknown; did you mean 'greedy'?"),
    ],
)
def test_bad_input_exit_2(
    args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["rollout", *args, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert "Traceback" not in err
    assert not (tmp_path / "x").exists()
