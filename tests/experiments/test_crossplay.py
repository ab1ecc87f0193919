"""`pursuit crossplay`: the expected order on scripted policies, each cell equals
`evaluate` on its pair, the per-algorithm matrix averages seeds with intervals, outputs
rebuild from the CSV, bad input exits 2."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from pursuit.cli import main
from pursuit.errors import UsageError
from pursuit.experiments.crossplay import (
    COLUMNS,
    crossplay_matrix,
    evaluate_crossplay,
    read_crossplay,
    rebuild_crossplay,
    write_crossplay,
)
from pursuit.experiments.players import one_torch_thread
from pursuit.policies.evaluate import evaluate

SEED = 2021
EVADERS = ["flee", "still", "random", "greedy"]


@pytest.fixture(scope="module")
def scripted() -> pd.DataFrame:
    return evaluate_crossplay(["greedy", "random"], EVADERS, episodes=200, seed=SEED)


def test_greedy_pursuers_beat_random_ones_against_every_scripted_evader(scripted) -> None:
    rate = scripted.set_index(["pursuers", "evaders"])["success_rate"]
    for e in EVADERS:
        assert rate["greedy", e] >= rate["random", e], e
        if rate["random", e] < 1.0:  # (greedy evaders run into any pursuers: both 1.0)
            assert rate["greedy", e] > rate["random", e], e


def test_each_cell_equals_evaluate_on_its_pair(scripted, trained_runs) -> None:
    run = str(trained_runs["maddpg_s0"])
    df = evaluate_crossplay([run, "random"], [run, "random"], episodes=60, seed=SEED)
    both = pd.concat([df, scripted.assign(episodes=200)])
    for _, r in both.iterrows():
        n = int(r["episodes"])
        with one_torch_thread():
            s = evaluate(r["pursuers"], r["evaders"], episodes=n, seed=SEED).summary
        assert r["success_rate"] == s["success_rate"]["mean"], (r["pursuers"], r["evaders"])
        assert (r["lo"], r["hi"]) == (s["success_rate"]["lo"], s["success_rate"]["hi"])
        for k in ("collision_rate_pursuers", "collision_rate_evaders"):
            assert r[k] == s[k]["mean"]


def test_workers_give_the_same_rows_in_the_same_order(trained_runs) -> None:
    pursuers = [str(trained_runs["maddpg_s0"]), str(trained_runs["imddpg_s0"]), "greedy"]
    evaders = [str(trained_runs["evaders_a2maddpg_s0"]), "random", "flee"]
    one = evaluate_crossplay(pursuers, evaders, episodes=15, seed=SEED)
    two = evaluate_crossplay(pursuers, evaders, episodes=15, seed=SEED, workers=3)
    pd.testing.assert_frame_equal(one, two, check_exact=True)
    assert one["success_rate"].nunique() > 1


def test_the_algorithm_matrix_averages_over_seeds(trained_runs) -> None:
    runs = [str(trained_runs[k]) for k in ("maddpg_s0", "maddpg_s1", "imddpg_s0")]
    df = evaluate_crossplay(runs, ["flee", "still"], episodes=30, seed=SEED)
    assert list(df["pursuers_seed"]) == [0, 0, 1, 1, 0, 0]
    mat = crossplay_matrix(df).set_index(["pursuers_algorithm", "evaders_algorithm"])
    cell = mat.loc[("maddpg", "flee")]
    pairs = df[(df["pursuers_algorithm"] == "maddpg") & (df["evaders"] == "flee")]
    assert cell["pairs"] == 2 and cell["success_rate"] == pytest.approx(
        pairs["success_rate"].mean()
    )
    assert cell["success_rate_lo"] <= cell["success_rate"] <= cell["success_rate_hi"]
    assert math.isnan(mat.loc[("imddpg", "flee"), "success_rate_lo"])  # one seed: no interval


def test_crossed_seeds_take_the_wider_one_way_interval() -> None:
    """Both sides with two runs: the interval is over seeds of one side, never over the
    four pairs as if they were independent."""
    rates = {("p0", "e0"): 0.1, ("p0", "e1"): 0.9, ("p1", "e0"): 0.2, ("p1", "e1"): 0.8}
    df = pd.DataFrame(
        [
            {"pursuers": p, "evaders": e, "success_rate": v, "pursuers_algorithm": "a"}
            | {"evaders_algorithm": "b", "collision_rate_pursuers": 0.0}
            | {"collision_rate_evaders": 0.0}
            for (p, e), v in rates.items()
        ]
    )
    cell = crossplay_matrix(df).iloc[0]
    assert cell["success_rate"] == pytest.approx(0.5)
    # per evader run: 0.15 and 0.85 (wide); per pursuer run: 0.5 and 0.5 (no spread)
    assert cell["success_rate_lo"] == pytest.approx(0.15)
    assert cell["success_rate_hi"] == pytest.approx(0.85)


def test_cli_writes_outputs_with_names_as_given(trained_runs, tmp_path: Path, capsys) -> None:
    run = str(trained_runs["maddpg_s0"])
    out = tmp_path / "cp"
    args = ["--pursuers", run, "greedy", "--evaders", run, "flee", "--episodes", "20"]
    code = main(["crossplay", *args, "--out", str(out), "--no-progress"])
    stdout = capsys.readouterr().out
    assert code == 0
    for name in ("crossplay.csv", "crossplay.md", "crossplay.png"):
        assert (out / name).is_file() and str(out / name) in stdout
    df = pd.read_csv(out / "crossplay.csv")
    assert list(df.columns[:6]) == ["pursuers", "evaders", "success_rate", "lo", "hi", "episodes"]
    assert list(zip(df["pursuers"], df["evaders"])) == [
        (run, run),
        (run, "flee"),
        ("greedy", run),
        ("greedy", "flee"),
    ]
    md = (out / "crossplay.md").read_text()
    assert "| MADDPG |" in md and "Collision rate of the pursuers" in md
    back = read_crossplay(out / "crossplay.csv")
    pd.testing.assert_frame_equal(back, df[list(COLUMNS)], check_dtype=False)
    (out / "crossplay.md").unlink()
    rebuild_crossplay(out)
    assert (out / "crossplay.md").read_text() == md
    (out / "crossplay.md").unlink()
    assert main(["report", str(out)]) == 0  # `pursuit report` rebuilds a crossplay folder too
    assert (out / "crossplay.md").read_text() == md
    assert str(out / "crossplay.md") in capsys.readouterr().out
    assert (
        write_crossplay(back, tmp_path / "again")[0].read_text()
        == (out / "crossplay.csv").read_text()
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--pursuers", "greedyy", "--evaders", "flee"], "--pursuers: 'greedyy' is unknown"),
        (["--pursuers", "greedy", "--evaders", "flee", "--episodes", "0"], "--episodes: 0"),
        (["--pursuers", "--evaders", "flee"], "--pursuers"),
        (["--pursuers", "greedy", "--evaders", "flee", "--set", "num_obstacles=-1"], "num_obst"),
        (["--pursuers", "greedy", "--evaders", "flee", "--workers", "-1"], "--workers: -1"),
    ],
)
def test_cli_bad_input_exits_2(tmp_path, capsys, args, message) -> None:
    try:
        code = main(["crossplay", *args, "--out", str(tmp_path / "x"), "--no-progress"])
    except SystemExit as exc:  # argparse's own errors
        code = int(exc.code or 0)
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err


def test_only_evaluates_just_the_pairs_it_names() -> None:
    df = evaluate_crossplay(
        ["greedy", "random"], ["flee", "still"], episodes=2, only=[("random", "still")]
    )
    assert list(zip(df.pursuers, df.evaders)) == [("random", "still")]


@pytest.mark.parametrize(
    ("only", "says"),
    [
        (
            [("greedy", "flee"), ("greedyx", "flee")],
            "only: the pair ('greedyx', 'flee') names pursuer 'greedyx', which is not one of the "
            "pursuers given (did you mean 'greedy'?); pairs are matched by the names as given in "
            "pursuers: 'greedy', 'random'",
        ),
        (
            [("greedy", "fle")],
            "only: the pair ('greedy', 'fle') names evader 'fle', which is not one of the "
            "evaders given (did you mean 'flee'?); pairs are matched by the names as given in "
            "evaders: 'flee', 'still'",
        ),
        ([("flee", "greedy")], "names pursuer 'flee', which is not one of the pursuers given"),
        (["greedy"], "only: 'greedy' is not a (pursuer, evader) pair of names"),
    ],
)
def test_an_only_pair_that_matches_nothing_is_refused(only, says: str) -> None:
    with pytest.raises(UsageError) as info:
        evaluate_crossplay(["greedy", "random"], ["flee", "still"], episodes=2, only=only)
    assert says in str(info.value), str(info.value)


# --------------------------------------------------------------------------- in a reproduction
def test_a_reproduction_evaluates_only_its_new_pairs(as_reproduction, tmp_path, monkeypatch):
    """A seed added to a reproduction adds its pairs; the pairs the CSV already holds keep
    their rows, and the CSV is byte-for-byte the one a whole new cross-play writes; a
    retrained run's pairs are evaluated again."""
    import os

    from pursuit.experiments import crossplay, evaluations

    asked: list[int] = []

    def spy(*args, only=None, **kwargs):
        asked.append(len(only))
        return evaluate_crossplay(*args, only=only, **kwargs)

    monkeypatch.setattr(crossplay, "evaluate_crossplay", spy)
    first = {
        "p-maddpg_e-maddpg_s0": "maddpg_s0",
        "p-imddpg_e-maddpg_s0": "imddpg_s0",
        "p-maddpg_e-a2maddpg_s0": "evaders_a2maddpg_s0",
    }
    grown = as_reproduction(tmp_path / "grown", first)
    said: list[str] = []
    evaluations.crossplay(grown, [0], episodes=3, log=said.append)
    assert said == ["  crossplay: 6 pursuer players × 6 evader players, 36 pairs to evaluate"]
    csv = grown / "eval" / "crossplay" / "crossplay.csv"
    assert {"runs/p-imddpg_e-maddpg_s0", "greedy"} <= set(read_crossplay(csv)["pursuers"])

    as_reproduction(grown, {"p-maddpg_e-maddpg_s1": "maddpg_s1"})  # a pursuer and an evader
    said.clear()
    evaluations.crossplay(grown, [0, 1], episodes=3, log=said.append)
    assert said == [
        "  crossplay: 7 pursuer players × 7 evader players, 13 pairs to evaluate, "
        "36 pairs kept from crossplay.csv"
    ]
    whole = as_reproduction(tmp_path / "whole", first | {"p-maddpg_e-maddpg_s1": "maddpg_s1"})
    evaluations.crossplay(whole, [0, 1], episodes=3, log=lambda _: None)
    assert csv.read_bytes() == (whole / "eval" / "crossplay" / "crossplay.csv").read_bytes()
    assert asked == [36, 13, 49]

    said.clear()
    asked.clear()
    stamp = csv.stat().st_mtime_ns
    evaluations.crossplay(grown, [0, 1], episodes=3, log=said.append)
    assert said == asked == [] and csv.stat().st_mtime_ns == stamp  # nothing new
    done = grown / "runs" / "p-imddpg_e-maddpg_s0" / "DONE"
    os.utime(done, ns=(stamp + 10**9, stamp + 10**9))  # retrained after the cross-play
    evaluations.crossplay(grown, [0, 1], episodes=3, log=lambda _: None)
    assert asked == [7]  # its row of pairs (it plays no evader)
    assert csv.read_bytes() == (whole / "eval" / "crossplay" / "crossplay.csv").read_bytes()

    # a damaged CSV that is not stale is refused naming it, not a pandas error (exit 1)
    stamp = csv.stat().st_mtime_ns
    csv.write_text(csv.read_text().replace("pursuers,", "pursuer,", 1))
    os.utime(csv, ns=(stamp, stamp))
    with pytest.raises(UsageError, match=r"crossplay\.csv"):
        evaluations.crossplay(grown, [0, 1], episodes=3, log=lambda _: None)


# --------------------------------------------------------------------------- what a group is
def _copy_with(src: Path, dst: Path, **train: object) -> Path:
    """A copy of run folder ``src`` whose config.toml differs in the ``train`` fields given."""
    import shutil

    from pursuit.config.run import load_run
    from pursuit.training.runs import write_config

    shutil.copytree(src, dst)
    write_config(dst, load_run(None, dst / "config.toml", overrides={"train": train}))
    return dst


def test_a_group_is_seeds_of_one_experiment(trained_runs, tmp_path: Path, capsys) -> None:
    """The runs of one algorithm on a side are pooled as seeds: the same seed twice, or
    runs trained differently (here: another episode count), are refused (exit 2, naming
    both runs and the field) before anything is evaluated; a run that differs only in
    how it was saved and logged (checkpoint_every, seed) is a seed of the same experiment."""
    from pursuit.errors import UsageError
    from pursuit.experiments.players import check_seeds, contenders

    s0, s1 = trained_runs["maddpg_s0"], trained_runs["maddpg_s1"]
    longer = _copy_with(s1, tmp_path / "longer", episodes=4000)
    saved_often = _copy_with(s1, tmp_path / "often", seed=5, checkpoint_every=1)
    evs = ["flee"]
    with pytest.raises(UsageError, match=r"train\.episodes"):
        evaluate_crossplay([s0, longer], evs, episodes=2)
    with pytest.raises(UsageError, match="with training seed 0"):  # as pursuers, both seed 0
        evaluate_crossplay([s0, trained_runs["evaders_a2maddpg_s0"]], evs, episodes=2)
    check_seeds(contenders([s0, s1, saved_often], "pursuer", "--pursuers"), "--pursuers")
    out = tmp_path / "cp"
    tail = ["--no-progress", "--episodes", "2", "--out"]
    code = main(
        ["crossplay", "--pursuers", str(s0), str(longer), "--evaders", "flee", *tail, str(out)]
    )
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert str(longer) in err and "train.episodes" in err and "separate calls" in err
    assert not (out / "crossplay.csv").exists()
    rb = tmp_path / "rb"
    code = main(
        ["robustness", "--runs", str(s0), str(longer), "--side", "pursuers", *tail, str(rb)]
    )
    assert code == 2 and "train.episodes" in capsys.readouterr().err


def test_one_player_given_alone_is_one_player_and_the_seed_is_checked() -> None:
    """A str where a list goes was walked letter by letter ("--pursuers: 'g' is unknown")."""
    df = evaluate_crossplay("greedy", Path("flee"), episodes=4)
    assert list(zip(df["pursuers"], df["evaders"])) == [("greedy", "flee")]
    with pytest.raises(UsageError, match=r"^seed: -1 is not an integer in \[0, "):
        evaluate_crossplay(["greedy"], ["flee"], episodes=4, seed=-1)


@pytest.mark.parametrize(
    ("given", "same_as"),
    [
        (["--set", "scenario=exp3"], ["--scenario", "exp3"]),
        (["--set", "scenario.num_obstacles=3"], ["--set", "num_obstacles=3"]),
    ],
)
def test_set_takes_scenario_keys_of_either_spelling(given, same_as, tmp_path, capsys) -> None:
    """``--set scenario=PRESET`` and ``scenario.KEY`` mean what they mean in every command
    (this once crashed with a TypeError): the same rows as the other spelling, and rows
    unlike the paper scenario's."""
    rows = {}
    for name, extra in (("given", given), ("same", same_as), ("paper", [])):
        out = tmp_path / name
        args = ["--pursuers", "greedy", "--evaders", "flee", "--episodes", "6", *extra]
        assert main(["crossplay", *args, "--out", str(out), "--no-progress"]) == 0
        rows[name] = pd.read_csv(out / "crossplay.csv")
    pd.testing.assert_frame_equal(rows["given"], rows["same"])
    assert not rows["given"].equals(rows["paper"])
    capsys.readouterr()


def test_report_refuses_a_damaged_crossplay_csv_naming_file_line_and_column(
    tmp_path: Path, capsys
) -> None:
    """A crossplay.csv not as `pursuit crossplay` writes it is refused on reading (exit 2,
    the file, the line and the column), not built into a table."""
    df = evaluate_crossplay(["greedy"], ["flee", "still"], episodes=3, seed=SEED)
    write_crossplay(df, tmp_path)
    csv = tmp_path / "crossplay.csv"
    good = csv.read_text()
    pd.testing.assert_frame_equal(read_crossplay(csv), df[list(COLUMNS)], check_dtype=False)
    row = good.splitlines()[1]
    capsys.readouterr()  # (the evaluation's notices)
    for text, says in (
        (good + "garbage,1\n", "line 4: 2 fields, not the header's 13"),
        (good + row.replace(",3,", ",three,", 1) + "\n", "line 4: column 'episodes': 'three'"),
        (good + row.replace("greedy,", ",", 1) + "\n", "line 4: column 'pursuers': empty"),
        ("{\n", "its header ({) is not that of the table pursuit crossplay writes"),
    ):
        csv.write_text(text)
        assert main(["report", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"pursuit: error: {csv}: {says}"), err
        assert len(err.strip().splitlines()) == 1
