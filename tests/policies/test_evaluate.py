"""Evaluation's summary: intervals inside what each quantity can be, JSON without NaN, a
progress bar of whole episodes, and Python-API errors that name the Python parameter."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import pursuit
from pursuit.cli import main
from pursuit.config import load_scenario
from pursuit.errors import ConfigError, UsageError
from pursuit.policies.evaluate import mean_ci, summarize, wilson_ci


def _no_nan(const: str) -> None:
    raise AssertionError(f"invalid JSON constant {const}")


# ------------------------------------------------------------------------- intervals
def test_a_count_or_step_interval_never_leaves_its_range() -> None:
    # Two first captures at steps 1 and 14: mean 7.5, SE 6.5, normal interval [-5.2, 20.2].
    ci = mean_ci(np.array([1.0, 14.0, np.nan]), lo=1, hi=50)
    assert ci["mean"] == 7.5 and ci["n"] == 2
    assert ci["lo"] == 1.0 and ci["hi"] == pytest.approx(7.5 + 1.959963984540054 * 6.5)
    # Rare capture events: 2 of 10 episodes with one each, normal interval [-0.06, 0.46].
    x = np.array([1, 1, 0, 0, 0, 0, 0, 0, 0, 0])
    ev = mean_ci(x, lo=0)
    assert ev["lo"] == 0.0
    assert ev["hi"] == pytest.approx(0.2 + 1.959963984540054 * x.std(ddof=1) / math.sqrt(10))
    # An upper bound clips too: steps near the episode length.
    top = mean_ci(np.array([49.0, 50.0]), lo=1, hi=50)
    assert top["hi"] == 50.0 and top["lo"] < 49.5


def test_clipping_leaves_a_large_sample_away_from_the_bounds_unchanged() -> None:
    x = np.random.default_rng(0).integers(10, 40, size=1000).astype(np.float64)
    free, clipped = mean_ci(x), mean_ci(x, lo=1, hi=50)
    assert clipped == free
    h = 1.959963984540054 * x.std(ddof=1) / math.sqrt(len(x))
    assert clipped["lo"] == pytest.approx(x.mean() - h) and clipped["hi"] == pytest.approx(
        x.mean() + h
    )


@pytest.mark.parametrize(("k", "n"), [(0, 3), (3, 3), (1, 10), (0, 1)])
def test_a_rate_interval_stays_in_0_1_and_holds_its_mean(k: int, n: int) -> None:
    ci = wilson_ci(k, n)
    assert 0.0 <= ci["lo"] <= ci["mean"] <= ci["hi"] <= 1.0
    assert (ci["lo"] == 0.0) == (k == 0) and (ci["hi"] == 1.0) == (k == n)


def test_the_summary_uses_the_bounds_of_the_scenario() -> None:
    cfg = load_scenario("paper", max_steps=20)
    rows = {
        "success": np.array([1, 1, 0, 0, 0, 0, 0, 0, 0, 0]),
        "first_capture_step": np.array([1, 20] + [np.nan] * 8),
        "capture_events": np.array([1, 1, 0, 0, 0, 0, 0, 0, 0, 0]),
        "return_pursuers": np.array([-1.0, -2.0] * 5),
        "return_evaders": np.array([1.0, 2.0] * 5),
        "collided_pursuers": np.zeros(10, np.int64),
        "collided_evaders": np.zeros(10, np.int64),
        "collision_steps_pursuers": np.array([0, 60] + [0] * 8),
        "collision_steps_evaders": np.array([0, 20] + [0] * 8),
    }
    s = summarize(rows, cfg)
    assert s["first_capture_step"]["lo"] == 1 and s["first_capture_step"]["hi"] == 20
    assert s["capture_events"]["lo"] == 0
    assert s["collision_steps_pursuers"]["lo"] == 0
    assert s["collision_steps_evaders"]["lo"] == 0
    assert s["return_pursuers"]["lo"] < -1.5 < s["return_pursuers"]["hi"]  # unbounded


def test_evaluate_prints_no_interval_below_zero(capsys) -> None:
    # Greedy pursuers catch a fleeing evader in a few of 10 short episodes.
    argv = ["evaluate", "--pursuers-from", "greedy", "--evaders-from", "flee", "--episodes"]
    assert main([*argv, "10", "--set", "max_steps=60", "--no-progress"]) == 0
    out = capsys.readouterr().out
    for line in out.splitlines()[1:]:
        name, lo = line.split()[0], float(re.search(r"\[(\S+),", line).group(1))
        if not name.startswith("return"):
            assert lo >= 0, line


# ------------------------------------------------------------------------- JSON
def test_evaluate_json_has_null_never_nan(tmp_path: Path, capsys) -> None:
    path = tmp_path / "e.json"
    argv = ["evaluate", "--pursuers-from", "still", "--evaders-from", "flee", "--episodes", "3"]
    assert main([*argv, "--set", "max_steps=20", "--no-progress", "--json", str(path)]) == 0
    s = json.loads(path.read_text(), parse_constant=_no_nan)
    assert s["success_rate"]["mean"] == 0.0  # no capture: the first-capture step is null
    assert s["first_capture_step"] == {"mean": None, "lo": None, "hi": None, "n": 0}


def test_rollout_metrics_json_has_null_never_nan(tmp_path: Path) -> None:
    argv = ["rollout", "--pursuers", "still", "--evaders", "flee", "--set", "max_steps=5"]
    assert main([*argv, "--out", str(tmp_path), "--no-progress"]) == 0
    record = json.loads((tmp_path / "metrics.json").read_text(), parse_constant=_no_nan)
    assert record["episodes"][0]["metrics"]["first_capture_step"] is None


# ------------------------------------------------------------------------- progress bar
def test_the_progress_bar_counts_whole_episodes(capsys) -> None:
    cfg = load_scenario("paper", max_steps=30)
    pursuit.evaluate("greedy", "flee", scenario=cfg, episodes=7, progress=True)
    err = capsys.readouterr().err
    counts = re.findall(r"\|\s*([\d.]+)/7\b", err)
    assert counts and counts[-1] == "7"
    assert all("." not in c for c in counts), sorted(set(counts))


# ------------------------------------------------------------------------- Python API errors
@pytest.mark.parametrize(
    ("episodes", "says"),
    [
        (-5, "-5 out of range; allowed [1, 1000000]"),
        (0, "0 out of range"),
        (np.int64(0), "0 out of range"),
        (10**11, "100000000000 out of range; allowed [1, 1000000]"),  # once ran for ever
        (2.5, "expected an integer in [1, 1000000], got 2.5"),
        (True, "expected an integer"),
        (np.bool_(True), "expected an integer"),
        ("3", "expected an integer in [1, 1000000], got '3'"),
    ],
)
def test_the_python_api_names_its_parameter(episodes, says: str) -> None:
    with pytest.raises(UsageError, match=r"^episodes: ") as info:
        pursuit.evaluate("greedy", "flee", episodes=episodes)
    assert says in str(info.value)
    assert "--episodes" not in str(info.value)


def test_a_numpy_episode_count_is_a_count() -> None:
    result = pursuit.evaluate("greedy", "flee", episodes=np.int64(2))
    assert result.summary["episodes"] == 2 and type(result.summary["episodes"]) is int
    assert len(result.rows["success"]) == 2


def test_the_cli_names_its_flag(capsys, tmp_path) -> None:
    argv = ["evaluate", "--pursuers-from", "greedy", "--evaders-from", "flee"]
    assert main([*argv, "--episodes", "-5"]) == 2
    assert "--episodes: -5 out of range" in capsys.readouterr().err
    for cmd, extra in (
        ("evaluate", argv[1:]),
        ("crossplay", ["--pursuers", "greedy", "--evaders", "flee"]),
        ("robustness", ["--runs", "greedy", "--side", "pursuers", "--opponent", "flee"]),
    ):
        out = [] if cmd == "evaluate" else ["--out", str(tmp_path / cmd)]
        assert main([cmd, *extra, *out, "--episodes", "100000000000"]) == 2, cmd
        assert "allowed [1, 1000000]" in capsys.readouterr().err, cmd


@pytest.mark.parametrize("num_envs", [0, -1, 2.0])
def test_a_bad_env_count_is_a_config_error(num_envs) -> None:
    with pytest.raises(ConfigError, match="num_envs") as info:
        pursuit.make_vec_env("paper", num_envs=num_envs)
    assert isinstance(info.value, ValueError) and info.value.path == "num_envs"


def test_evaluate_takes_integer_seeds_only_and_records_them_as_ints() -> None:
    """A float seed was truncated in play but recorded as given; NumPy integers are seeds."""
    with pytest.raises(ValueError, match=r"^seed: 1.7 is not an integer in \[0, "):
        pursuit.evaluate("greedy", "flee", episodes=2, seed=1.7)
    a = pursuit.evaluate("random", "random", episodes=3, seed=np.int64(5))
    b = pursuit.evaluate("random", "random", episodes=3, seed=5)
    assert type(a.summary["seed"]) is int and a.summary == b.summary


def test_a_rollout_episode_must_be_a_non_negative_integer() -> None:
    from pursuit.policies.rollout import rollout
    from pursuit.policies.scripted import make_scripted

    cfg = load_scenario("paper")
    p, e = make_scripted("greedy", "pursuer", cfg), make_scripted("flee", "evader", cfg)
    with pytest.raises(ValueError, match=r"^episode: -1 is not an integer in \[0, "):
        rollout("paper", p, e, seed=0, episode=-1)


def test_the_cli_prints_no_nan_for_a_metric_without_values(capsys) -> None:
    argv = ["evaluate", "--pursuers", "still", "--evaders", "flee", "--episodes", "3"]
    assert main([*argv, "--no-progress"]) == 0  # still pursuers never capture
    out = capsys.readouterr().out
    assert "first_capture_step" in out and "(n=0: no episode has a value)" in out
    assert "nan" not in out


@pytest.mark.parametrize(
    ("kind", "says"),
    [
        ("missing", "no such folder"),
        ("file", "is a file, not a run folder"),
        ("empty", "not a pursuit run folder (no config.toml)"),
    ],
)
def test_load_policy_says_what_the_path_is(tmp_path, kind: str, says: str) -> None:
    path = tmp_path / kind
    if kind == "file":
        path.write_text("x")
    elif kind == "empty":
        path.mkdir()
    with pytest.raises(UsageError, match=rf"^{re.escape(str(path))}: {re.escape(says)}"):
        pursuit.load_policy(path)
