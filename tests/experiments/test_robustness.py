"""`pursuit robustness`: level 0 of every family is the unperturbed evaluation, runs group
into curves over seeds, the worst attack is the worst, outputs rebuild from the CSV alone,
and bad input exits 2 naming what is wrong."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pursuit.cli import main
from pursuit.errors import ConfigError, UsageError
from pursuit.experiments.players import one_torch_thread
from pursuit.experiments.robustness import (
    COLUMNS,
    FAMILIES,
    RobustnessConfig,
    evaluate_robustness,
    load_robustness,
    with_worst_case,
)
from pursuit.experiments.robustness_view import (
    aggregate,
    read_robustness,
    rebuild_robustness,
    robustness_table,
    write_robustness,
)
from pursuit.policies.evaluate import evaluate

SEED = 2021
#: Every family at its unperturbed level only (shift: the paper scenario's own values).
LEVEL_ZERO = {
    "families": list(FAMILIES),
    "obs_noise": [0.0],
    "ray_noise": [0.0],
    "ray_dropout": [0.0],
    "action_noise": [0.0],
    "attack_sample": [0.0],
    "attack_pgd": [0.0],
    "shift": {"obstacle_speed": [0.0], "num_obstacles": [2], "evader.max_speed": [1.3]},
}
REQUIRED = [
    *("family", "level", "algorithm", "seed", "run", "success_rate", "first_capture_step"),
    *("return_pursuers", "return_evaders", "collision_rate_pursuers", "collision_rate_evaders"),
]


def _expected(pursuers: str, evaders: str, episodes: int) -> dict[str, float]:
    with one_torch_thread():
        s = evaluate(pursuers, evaders, episodes=episodes, seed=SEED).summary
    return {
        "success_rate": s["success_rate"]["mean"],
        "first_capture_step": s["first_capture_step"]["mean"],
        "capture_events": s["capture_events"]["mean"],
        "return_pursuers": s["return_pursuers"]["mean"],
        "return_evaders": s["return_evaders"]["mean"],
        "collision_rate_pursuers": s["collision_rate_pursuers"]["mean"],
        "collision_rate_evaders": s["collision_rate_evaders"]["mean"],
    }


def _same(row: pd.Series, want: dict[str, float]) -> None:
    for k, v in want.items():
        got = float(row[k])
        assert (math.isnan(got) and math.isnan(v)) or got == pytest.approx(v, rel=1e-12), (
            k,
            got,
            v,
        )


@pytest.mark.parametrize("side", ["pursuers", "evaders"])
def test_every_family_at_level_zero_is_the_unperturbed_evaluation(trained_runs, side) -> None:
    run = str(trained_runs["maddpg_s0"])
    cfg = load_robustness(LEVEL_ZERO)
    df = evaluate_robustness([run], side, "own", episodes=40, seed=SEED, config=cfg)
    want = _expected(run, run, 40)
    assert set(df["family"]) == {"clean", "attack_worst", *FAMILIES}
    assert len(df) == 1 + 5 + 2 + 3 + 1  # clean, 5 one-level families, 2 PGD, 3 shifts, worst
    for _, row in df.iterrows():
        _same(row, want)


def test_level_zero_with_scripted_players_sharing_a_random_stream() -> None:
    """A scripted victim against a `random` opponent: the opponent's generator is made afresh
    for every level exactly as evaluate makes it, so level 0 matches bit for bit."""
    cfg = load_robustness({**LEVEL_ZERO, "families": ["obs_noise", "ray_dropout", "shift"]})
    df = evaluate_robustness(["greedy"], "pursuers", "random", episodes=50, seed=SEED, config=cfg)
    want = _expected("greedy", "random", 50)
    for _, row in df.iterrows():
        _same(row, want)
    ev = evaluate_robustness(["random"], "evaders", "greedy", episodes=50, seed=SEED, config=cfg)
    for _, row in ev.iterrows():
        _same(row, want)


def test_runs_group_by_algorithm_with_intervals_over_seeds(trained_runs, tmp_path: Path) -> None:
    runs = [str(trained_runs[k]) for k in ("maddpg_s0", "maddpg_s1", "imddpg_s0")]
    cfg = load_robustness({"families": ["obs_noise", "attack_pgd"], "obs_noise": [0, 1.0]})
    cfg = load_robustness(cfg, {"attack_pgd": [0.2], "pgd_attacks": ["min_q"]})
    df = evaluate_robustness(runs, "pursuers", "flee", episodes=30, seed=SEED, config=cfg)
    assert set(REQUIRED) <= set(df.columns)
    assert list(df["seed"][df["family"] == "clean"]) == [0, 1, 0]
    agg = aggregate(df)
    noisy = agg[(agg["family"] == "obs_noise") & (agg["level"] == 1.0)].set_index("algorithm")
    assert noisy.loc["maddpg", "seeds"] == 2 and noisy.loc["imddpg", "seeds"] == 1
    per_seed = df[(df["family"] == "obs_noise") & (df["level"] == 1.0)]
    mean = per_seed[per_seed["algorithm"] == "maddpg"]["success_rate"].mean()
    assert noisy.loc["maddpg", "success_rate"] == pytest.approx(mean)
    lo, hi = noisy.loc["maddpg", ["success_rate_lo", "success_rate_hi"]]
    assert lo <= mean <= hi
    assert math.isnan(noisy.loc["imddpg", "success_rate_lo"])  # one seed: no interval
    paths = write_robustness(df, tmp_path)
    assert [p.name for p in paths] == [
        "robustness.csv",
        "robustness.md",
        "robustness.png",
        "robustness.pdf",
    ]
    md = (tmp_path / "robustness.md").read_text()
    assert "## obs_noise" in md and "## attack_pgd: min_q" in md and "## attack_worst" in md
    assert "collision rate, pursuers" in md and "MADDPG | 2 |" in md
    back = read_robustness(tmp_path / "robustness.csv")
    pd.testing.assert_frame_equal(back, df[list(COLUMNS)], check_dtype=False)
    (tmp_path / "robustness.md").unlink()
    rebuild_robustness(tmp_path)  # the report path: from the CSV alone
    assert (tmp_path / "robustness.md").read_text() == md


def test_worst_case_is_the_lowest_for_pursuers_and_the_highest_for_evaders() -> None:
    rows = []
    for side in ("pursuers", "evaders"):
        for fam, var, rate in (
            ("attack_sample", "", 0.5),
            ("attack_pgd", "mad", 0.3),
            ("attack_pgd", "min_q", 0.7),
        ):
            rows.append(
                {c: "" for c in COLUMNS}
                | {"family": fam, "variant": var, "level": 0.1, "run": side, "side": side}
                | {"success_rate": rate, "algorithm": "maddpg", "seed": 0, "episodes": 10}
            )
    df = with_worst_case(pd.DataFrame(rows))
    worst = df[df["family"] == "attack_worst"].set_index("run")
    assert worst.loc["pursuers", "success_rate"] == 0.3
    assert worst.loc["pursuers", "worst_of"] == "attack_pgd:mad"
    assert worst.loc["evaders", "success_rate"] == 0.7
    assert worst.loc["evaders", "worst_of"] == "attack_pgd:min_q"
    pd.testing.assert_frame_equal(with_worst_case(df), df)  # idempotent


def _row(side: str, algo: str, seed: int, fam: str, var: str, level: float, rate: float) -> dict:
    """One hand-made robustness row: run ``{algo}-{seed}`` against its own opponent."""
    return (
        {c: 0.0 for c in COLUMNS}
        | {"family": fam, "variant": var, "level": level, "algorithm": algo}
        | {"seed": seed, "run": f"{algo}-{seed}", "side": side, "opponent": "own"}
        | {"success_rate": rate, "episodes": 100, "worst_of": ""}
    )


def _seeds_frame(side: str, rates: dict[str, list[float]]) -> pd.DataFrame:
    """Hand-made robustness rows: per algorithm, one seed per success rate, at the clean
    level, at obs_noise 0.5 (0.1 lower) and under the MAD attack at ε = 0.1 and 0.2."""
    rows = []
    levels = (
        ("clean", "", 0.0, 0.0),
        ("obs_noise", "", 0.5, 0.1),
        ("attack_pgd", "mad", 0.1, 0.15),
        ("attack_pgd", "mad", 0.2, 0.2),
    )
    for algo, vals in rates.items():
        for seed, rate in enumerate(vals):
            for fam, var, level, drop in levels:
                r = rate - drop
                rows.append(_row(side, algo, seed, fam, var, level, r))
    return pd.DataFrame(rows)[list(COLUMNS)]


@pytest.mark.parametrize(
    ("side", "verdict"), [("pursuers", "supported"), ("evaders", "contradicted")]
)
def test_the_table_compares_the_algorithms_seed_by_seed(side: str, verdict: str) -> None:
    """P(X > Y) per measure and pair, from the perturbed side's view: more captures are
    better for pursuers, worse for evaders; overlapping seeds stay inconclusive."""
    rates = {
        "maddpg": [0.80, 0.82, 0.84, 0.86, 0.88, 0.90],
        "imddpg": [0.40, 0.42, 0.44, 0.46, 0.48, 0.50],
        "a2maddpg": [0.79, 0.83, 0.85, 0.81, 0.87, 0.91],
    }
    md = robustness_table(_seeds_frame(side, rates))
    rows = {
        tuple(c.strip() for c in line.strip("|").split("|")[:2]): line
        for line in md.split("## Comparisons")[1].splitlines()
        if line.startswith("| ") and "Measure" not in line
    }
    assert list(rows)[:3] == [  # the paper's orderings first
        ("clean", "A2-MADDPG > MADDPG"),
        ("clean", "MADDPG > IMDDPG"),
        ("clean", "A2-MADDPG > IMDDPG"),
    ]
    for measure in ("clean", "obs_noise 0.5", "attack_pgd: mad 0.2"):
        assert rows[(measure, "MADDPG > IMDDPG")].endswith(f"| **{verdict}** |")
        assert rows[(measure, "A2-MADDPG > MADDPG")].endswith("| inconclusive |")
        assert "| 6 / 6 |" in rows[(measure, "A2-MADDPG > IMDDPG")]
    # each attack at its strongest ε (a critic-free one like MAD among them), not every ε
    assert {m for m, _ in rows} == {"clean", "obs_noise 0.5", "attack_pgd: mad 0.2"}
    one = robustness_table(_seeds_frame(side, {"maddpg": rates["maddpg"]}))
    assert "## Comparisons" not in one  # one algorithm: nothing to compare


def test_all_measures_compared_in_one_call_equal_one_call_per_measure() -> None:
    """robust_comparisons batches every measure's pairs into one bootstrap call: each
    comparison equals the one its measure alone gives, under its own measure."""
    from pursuit.experiments.report_robust import (
        _compare_all,
        _robust_measures,
        comparison_pairs,
        robust_comparisons,
        robust_values,
    )

    rates = {
        "maddpg": [0.80, 0.82, 0.84, 0.86, 0.88, 0.90],
        "imddpg": [0.40, 0.42, 0.44, 0.46, 0.48, 0.50, 0.52],
        "a2maddpg": [0.79, 0.83, 0.85, 0.81, 0.87],
    }
    for side in ("pursuers", "evaders"):
        df = _seeds_frame(side, rates)
        pairs = comparison_pairs(list(rates))
        alone = [
            (
                what,
                _compare_all(
                    [(what, x, y, robust_values(df, *key)) for x, y in pairs],
                    side == "pursuers",
                ),
            )
            for what, key in _robust_measures(df)
        ]
        assert robust_comparisons(df, pairs) == alone
        assert [len(got) for _, got in alone] == [3, 3, 3]


def test_grouped_comparisons_come_back_to_their_own_group() -> None:
    """_compare_groups (one bootstrap call for the readings' tables, the ablation, the
    cross-play sides) hands each group its own comparisons — a pair without seeds in one
    group dropped there alone — equal to a call per group."""
    from pursuit.experiments.report_robust import _compare_all, _compare_groups

    a = {"maddpg": [0.8, 0.82, 0.84, 0.86], "imddpg": [0.4, 0.45, 0.5], "a2maddpg": [0.9, 0.91]}
    b = {"maddpg": [0.3, 0.35, 0.4], "imddpg": [0.6, 0.65, 0.7, 0.75], "a2maddpg": []}
    c = {"maddpg": [0.5, 0.5, 0.6], "imddpg": [0.5, 0.55, 0.6]}
    pairs = (("a2maddpg", "maddpg"), ("maddpg", "imddpg"), ("a2maddpg", "imddpg"))
    groups = [[(f"m{i}", x, y, v) for x, y in pairs] for i, v in enumerate((a, b, c))]
    got = _compare_groups(groups)
    assert got == [_compare_all(g) for g in groups]
    assert [[(w, x, y) for w, x, y, _ in g] for g in got] == [
        [("m0", *pairs[0]), ("m0", *pairs[1]), ("m0", *pairs[2])],
        [("m1", *pairs[1])],
        [("m2", *pairs[1])],
    ]
    assert got[0][1][3].verdict == "supported" and got[1][0][3].verdict == "contradicted"


def _change_frame(side: str, clean: dict[str, list[float]], drop: dict[str, float]) -> pd.DataFrame:
    """Hand-made rows: per algorithm, one seed per clean success rate; obs_noise 0.5 moves
    each seed by the algorithm's ``drop`` (down for pursuers, up for evaders) plus a small
    per-seed wobble; a shift to the game as trained changes nothing."""
    sign = -1.0 if side == "pursuers" else 1.0
    rows = []
    for algo, vals in clean.items():
        for seed, rate in enumerate(vals):
            moved = rate + sign * (drop[algo] + 0.01 * (seed % 3))
            for fam, var, level, r in (
                ("clean", "", 0.0, rate),
                ("obs_noise", "", 0.5, moved),
                ("shift", "obstacle_speed", 0.0, rate),
            ):
                rows.append(_row(side, algo, seed, fam, var, level, r))
    return pd.DataFrame(rows)[list(COLUMNS)]


@pytest.mark.parametrize("side", ["pursuers", "evaders"])
def test_degrading_less_is_told_apart_from_doing_better(side: str) -> None:
    """A2-MADDPG starts lower and loses less: under noise its level loses to MADDPG's but
    its change from its own clean success wins — from each side's view (pursuers lose
    captures, evaders get caught more). The changes pair each perturbed row with its own
    run's clean row, whatever the row order."""
    from pursuit.experiments.report_robust import (
        robust_change_comparisons,
        robust_changes,
        robust_comparisons,
    )

    hi, lo = [0.86, 0.88, 0.9, 0.92, 0.94, 0.96], [0.56, 0.58, 0.6, 0.62, 0.64, 0.66]
    clean = {"maddpg": hi, "a2maddpg": lo} if side == "pursuers" else {"maddpg": lo, "a2maddpg": hi}
    drop = {"maddpg": 0.15, "a2maddpg": 0.02}
    df = _change_frame(side, clean, drop).sample(frac=1.0, random_state=3)  # rows shuffled
    pairs = [("a2maddpg", "maddpg")]
    sign = -1.0 if side == "pursuers" else 1.0
    got = robust_changes(df, "obs_noise", "", 0.5)
    for algo in clean:
        expect = sorted(sign * (drop[algo] + 0.01 * (s % 3)) for s in range(6))
        assert sorted(got[algo]) == pytest.approx(expect)
    levels = dict(robust_comparisons(df, pairs))
    assert levels["obs_noise 0.5"][0][3].verdict == "contradicted"  # lower under noise
    rows, same = robust_change_comparisons(df, pairs)
    assert [what for what, _, _ in rows] == ["obs_noise 0.5"]
    assert rows[0][2][0][3].verdict == "supported"  # but it degrades less
    assert same == ["shift obstacle_speed = 0"]
    md = robustness_table(df)
    block = md.split("## Degradation from the unperturbed policy")[1]
    assert "shift obstacle_speed = 0: no seed's success changed" in block
    line = next(x for x in block.splitlines() if x.startswith("| obs_noise 0.5 |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[1].startswith("-16.0 " if side == "pursuers" else "16.0 ")  # MADDPG, points
    assert cells[2].startswith("-3.0 " if side == "pursuers" else "3.0 ")  # A2-MADDPG
    assert cells[3].endswith("**supported**")


def test_a_run_without_its_clean_row_is_left_out_of_the_changes() -> None:
    from pursuit.experiments.report_robust import robust_changes

    df = _change_frame("pursuers", {"maddpg": [0.8, 0.9, 0.85]}, {"maddpg": 0.1})
    df = df[~((df["family"] == "clean") & (df["run"] == "maddpg-1"))]
    got = robust_changes(df, "obs_noise", "", 0.5)["maddpg"]
    assert math.isnan(got[1]) and got[0] == pytest.approx(-0.1) and got[2] == pytest.approx(-0.12)


def test_the_report_asks_whether_a_policy_degrades_less(tmp_path: Path) -> None:
    from pursuit.experiments.report_robust import robust_section

    clean = {"imddpg": [0.5, 0.52, 0.54], "maddpg": [0.9, 0.92, 0.94], "a2maddpg": [0.7, 0.72]}
    df = _change_frame("pursuers", clean, {"imddpg": 0.05, "maddpg": 0.3, "a2maddpg": 0.1})
    (tmp_path / "eval" / "robust").mkdir(parents=True)
    df.to_csv(tmp_path / "eval" / "robust" / "pursuers.csv", index=False)
    md = robust_section(tmp_path)
    block = md.split("**Does it degrade less?**")[1]
    head = next(x for x in block.splitlines() if x.startswith("| Measure"))
    assert head == (
        "| Measure | IMDDPG: change (points) | MADDPG: change (points) | "
        "A2-MADDPG: change (points) | A2-MADDPG > MADDPG | MADDPG > IMDDPG | "
        "A2-MADDPG > IMDDPG |"
    )
    line = next(x for x in block.splitlines() if x.startswith("| obs_noise 0.5 |"))
    assert line.endswith(
        "| 1.00 [1.00, 1.00] 2/3 **supported** | 0.00 [0.00, 0.00] 3/3 **contradicted** "
        "| 0.00 [0.00, 0.00] 2/3 **contradicted** |"
    )
    assert "(n=2)" in line and "(1 supported, 2 contradicted, 0 inconclusive)" in block


def test_report_rebuilds_a_robustness_folder_from_its_csv(tmp_path: Path, capsys) -> None:
    """`pursuit report DIR` on a `pursuit robustness --out DIR` folder rewrites its table and
    figure from the CSV alone (an upgrade's new sections appear; nothing is evaluated)."""
    df = _seeds_frame("pursuers", {"maddpg": [0.8, 0.9, 0.85], "imddpg": [0.4, 0.5, 0.45]})
    write_robustness(df, tmp_path)
    (tmp_path / "robustness.md").write_text("an older table\n")
    (tmp_path / "robustness.png").unlink()
    assert main(["report", str(tmp_path)]) == 0
    md = (tmp_path / "robustness.md").read_text()
    assert md == robustness_table(read_robustness(tmp_path / "robustness.csv"))
    assert "## Comparisons" in md and (tmp_path / "robustness.png").is_file()
    assert str(tmp_path / "robustness.md") in capsys.readouterr().out
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["report", str(empty)]) == 2
    assert "no robustness.csv or crossplay.csv" in capsys.readouterr().err


def test_scripted_victims_skip_the_attacks_with_a_note() -> None:
    notes: list[str] = []
    cfg = load_robustness({"families": ["obs_noise", "attack_sample"], "obs_noise": [0.5]})
    df = evaluate_robustness(
        ["greedy"], "pursuers", "flee", episodes=20, config=cfg, log=notes.append
    )
    assert set(df["family"]) == {"clean", "obs_noise"}
    assert any("attack_sample" in n and "greedy" in n for n in notes)


@pytest.mark.parametrize("workers", [1, 2])
def test_progress_is_reported_per_evaluation_up_to_all(workers: int) -> None:
    """``on_progress`` (a reproduction's bar) hears the fraction done after every
    evaluation, rising to 1 — robustness and cross-play alike."""
    from pursuit.experiments.crossplay import evaluate_crossplay

    cfg = load_robustness({"families": ["obs_noise"], "obs_noise": [0.2, 0.5]})
    seen: list[float] = []
    evaluate_robustness(
        ["greedy", "random"],
        "pursuers",
        "flee",
        2,
        config=cfg,
        on_progress=seen.append,
        workers=workers,
    )
    jobs = 2 * 3  # two victims × (clean, two noise levels)
    assert seen == pytest.approx([k / jobs for k in range(1, jobs + 1)])
    seen.clear()
    evaluate_crossplay(["greedy"], ["flee", "still"], 2, on_progress=seen.append)
    assert seen == [0.5, 1.0]


def test_perturbation_moves_the_numbers(trained_runs) -> None:
    """Not a no-op: strong noise changes what a trained policy achieves."""
    run = str(trained_runs["maddpg_s0"])
    cfg = load_robustness({"families": ["action_noise", "obs_noise"], "action_noise": [1.0]})
    cfg = load_robustness(cfg, {"obs_noise": [2.0]})
    df = evaluate_robustness([run], "pursuers", "flee", episodes=40, config=cfg)
    clean = df[df["family"] == "clean"].iloc[0]
    for fam in ("action_noise", "obs_noise"):
        row = df[df["family"] == fam].iloc[0]
        assert row["return_pursuers"] != clean["return_pursuers"]


# --------------------------------------------------------------------------- configuration
def test_config_validation_names_key_value_and_range(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"robustness\.obs_noise\[1\].*-0\.1.*\[0, inf\)"):
        load_robustness({"obs_noise": [0.0, -0.1]})
    with pytest.raises(ConfigError, match=r"robustness\.families\[0\].*obs_nosie.*obs_noise"):
        load_robustness({"families": ["obs_nosie"]})
    with pytest.raises(ConfigError, match=r"robustness\.pgd_stpes.*pgd_steps"):
        load_robustness({"pgd_stpes": 3})
    with pytest.raises(ConfigError, match=r"robustness\.ray_dropout\[0\].*\[0, 1\]"):
        load_robustness({"ray_dropout": [1.5]})
    with pytest.raises(ConfigError, match=r"robustness\.shift\.num_pursuers.*observation"):
        load_robustness({"shift": {"num_pursuers": [4]}})
    with pytest.raises(ConfigError, match=r"robustness\.obs_noise.*no levels"):
        load_robustness({"obs_noise": []})
    path = tmp_path / "r.toml"
    path.write_text("[robustness]\nobs_noise = [0.0, 0.3]\npgd_steps = 4\n")
    cfg = load_robustness(path, {"pgd_steps": 2})
    assert cfg.obs_noise == (0.0, 0.3) and cfg.pgd_steps == 2
    assert cfg.levels("attack_pgd")[0] == ("mad", 0.0)


@pytest.mark.parametrize(
    ("kwargs", "table"),
    [
        ({"families": ("obs_nois",)}, {"families": ["obs_nois"]}),
        ({"obs_noise": (-1.0,)}, {"obs_noise": [-1.0]}),
        ({"ray_dropout": (0.0, 1.5)}, {"ray_dropout": [0.0, 1.5]}),
        ({"pgd_attacks": ("mad", "max_q")}, {"pgd_attacks": ["mad", "max_q"]}),
        ({"pgd_steps": -1}, {"pgd_steps": -1}),
    ],
)
def test_a_config_built_directly_is_checked_as_a_table_is(kwargs, table) -> None:
    """evaluate_robustness refuses a bad RobustnessConfig(...) before evaluating anything,
    with the message load_robustness gives for the same [robustness] table."""
    with pytest.raises(ConfigError) as want:
        load_robustness(table)
    with pytest.raises(ConfigError) as got:
        cfg = RobustnessConfig(**kwargs)
        evaluate_robustness(["greedy"], "pursuers", "flee", episodes=2, config=cfg)
    assert str(got.value) == str(want.value) and str(got.value).startswith("robustness.")
    assert "allowed" in str(got.value) or "not one of" in str(got.value)


def test_a_good_config_built_directly_is_evaluated() -> None:
    cfg = RobustnessConfig(families=("obs_noise",), obs_noise=(0.5,))
    df = evaluate_robustness(["greedy"], "pursuers", "flee", episodes=2, config=cfg)
    assert list(df["family"]) == ["clean", "obs_noise"]


@pytest.mark.parametrize("workers", [1, 2])
def test_an_unknown_shift_field_fails_at_evaluation_naming_it(workers: int) -> None:
    """Also from a pool worker: the error reaches the caller whole (type, field, message)."""
    cfg = load_robustness({"families": ["shift"], "shift": {"obstacle_sped": [0.1]}})
    with pytest.raises(ConfigError, match=r"robustness\.shift\.obstacle_sped.*obstacle_speed"):
        evaluate_robustness(["greedy"], "pursuers", "flee", episodes=5, config=cfg, workers=workers)


def test_workers_give_the_same_rows_in_the_same_order(trained_runs) -> None:
    """Two processes evaluate the jobs (every attack, noise and a shift; own, run-folder and
    scripted opponents) and the DataFrame equals the one-process one exactly."""
    runs = [str(trained_runs[k]) for k in ("maddpg_s0", "imddpg_s0", "maddpg_s1")]
    cfg = load_robustness(
        {
            "families": ["obs_noise", "attack_sample", "attack_pgd", "shift"],
            "obs_noise": [0.0, 0.5],
            "attack_sample": [0.1],
            "attack_pgd": [0.1],
            "pgd_steps": 2,
            "shift": {"num_obstacles": [3]},
        }
    )
    for opponent in ("own", str(trained_runs["evaders_a2maddpg_s0"]), "random"):
        one = evaluate_robustness(runs, "pursuers", opponent, episodes=12, seed=7, config=cfg)
        two = evaluate_robustness(
            runs, "pursuers", opponent, episodes=12, seed=7, config=cfg, workers=2
        )
        pd.testing.assert_frame_equal(one, two, check_exact=True)
        assert one["success_rate"].nunique() > 1  # the rows differ: order matters


# --------------------------------------------------------------------------- the command
def _cli(capsys, *args: str) -> tuple[int, str, str]:
    try:
        code = main(["robustness", *args, "--no-progress"])
    except SystemExit as exc:  # argparse's own errors (exit 2 too)
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_writes_the_outputs_and_says_where(trained_runs, tmp_path: Path, capsys) -> None:
    runs = [str(trained_runs["maddpg_s0"]), str(trained_runs["maddpg_s1"])]
    out = tmp_path / "rb"
    code, stdout, _ = _cli(
        capsys, "--runs", *runs, "--side", "pursuers", "--episodes", "10",
        "--families", "obs_noise,ray_dropout", "--set", "obs_noise=[0, 0.5]",
        "--set", "ray_dropout=[0.5]", "--out", str(out),
    )  # fmt: skip
    assert code == 0
    for name in ("robustness.csv", "robustness.md", "robustness.png", "robustness.pdf"):
        assert (out / name).is_file() and str(out / name) in stdout
    df = pd.read_csv(out / "robustness.csv")
    assert sorted(set(df["family"])) == ["clean", "obs_noise", "ray_dropout"]
    assert list(df["run"].unique()) == runs  # names as given


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--families", "obs_noise,warp"], "robustness.families[1]: 'warp'"),
        (["--set", "obs_noise=[0, -0.5]"], "robustness.obs_noise[1]: -0.5 is out of range"),
        (["--set", "shift={num_obstacles=[-2]}"], "robustness.shift.num_obstacles[0]"),
        (["--opponent", "fleee"], "--opponent: 'fleee' is unknown; did you mean 'flee'?"),
        (["--workers", "0"], "--workers: 0 out of range; allowed [1, 1024]"),
        (["--set", "obs_nosie=[0]"], "obs_nosie: unknown key; did you mean 'obs_noise'?"),
        (["--set", "num_obstacels=3"], "did you mean 'num_obstacles'?"),
        (["--scenario", "paper", "--set", "scenario=exp3"], "name two scenarios"),
    ],
)
def test_cli_bad_input_exits_2_naming_it(trained_runs, tmp_path, capsys, args, message) -> None:
    run, out = str(trained_runs["maddpg_s0"]), str(tmp_path / "x")
    code, _, err = _cli(
        capsys, "--runs", run, "--side", "pursuers", "--episodes", "5", "--out", out, *args
    )
    assert code == 2, err
    assert message in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("given", "same_as"),
    [
        (["--set", "scenario=exp3"], ["--scenario", "exp3"]),
        (["--set", "scenario.num_obstacles=3"], ["--set", "num_obstacles=3"]),
    ],
)
def test_cli_set_takes_scenario_keys_too(given, same_as, tmp_path: Path, capsys) -> None:
    """``--set`` takes a scenario key (either spelling) or a preset beside the
    ``[robustness]`` table's keys, as in every command: the same rows as the other
    spelling, unlike the paper scenario's."""
    rows = {}
    for name, extra in (("given", given), ("same", same_as), ("paper", [])):
        out = tmp_path / name
        code, _, err = _cli(
            capsys, "--runs", "greedy", "--opponent", "flee", "--side", "pursuers",
            "--episodes", "6", "--families", "obs_noise", "--set", "obs_noise=[0.2]",
            *extra, "--out", str(out),
        )  # fmt: skip
        assert code == 0, err
        rows[name] = pd.read_csv(out / "robustness.csv")
    pd.testing.assert_frame_equal(rows["given"], rows["same"])
    cols = ["success_rate", "first_capture_step"]
    assert not rows["given"][cols].equals(rows["paper"][cols])


def test_cli_runs_of_different_scenarios_exit_2(trained_runs, tmp_path: Path, capsys) -> None:
    other = tmp_path / "moving"
    shutil.copytree(trained_runs["maddpg_s1"], other)
    cfg = (other / "config.toml").read_text()
    (other / "config.toml").write_text(cfg.replace("obstacle_speed = 0.0", "obstacle_speed = 0.05"))
    run, out = str(trained_runs["maddpg_s0"]), str(tmp_path / "x")
    code, _, err = _cli(
        capsys, "--runs", run, str(other), "--side", "pursuers", "--episodes", "5", "--out", out
    )
    assert code == 2 and "Traceback" not in err
    assert run in err and str(other) in err and "obstacle_speed: 0.0 vs 0.05" in err


def test_cli_empty_and_duplicate_seed_run_lists_exit_2(trained_runs, tmp_path, capsys) -> None:
    x = str(tmp_path / "x")
    code, _, err = _cli(capsys, "--runs", "--side", "pursuers", "--out", x)
    assert code == 2 and "--runs" in err
    with pytest.raises(UsageError, match="--runs: no players given"):
        evaluate_robustness([], "pursuers", "flee")
    twin = tmp_path / "twin"
    shutil.copytree(trained_runs["maddpg_s0"], twin)
    run = str(trained_runs["maddpg_s0"])
    code, _, err = _cli(
        capsys, "--runs", run, str(twin), "--side", "pursuers", "--episodes", "5", "--out", x
    )
    assert code == 2 and "training seed 0" in err and "Traceback" not in err
    code, _, err = _cli(capsys, "--runs", "greedy", "--side", "pursuers", "--out", x)
    assert code == 2 and "--opponent own" in err


def test_perturbation_streams_are_common_random_numbers() -> None:
    """Perturbation streams are common random numbers: the same for every policy."""
    from pursuit.policies.perturb import generators

    a, _ = generators(SEED, "obs_noise//0.5")
    b, _ = generators(SEED, "obs_noise//0.5")
    c, _ = generators(SEED, "obs_noise//1.0")
    x, y, z = (g.standard_normal(4) for g in (a, b, c))
    np.testing.assert_array_equal(x, y)
    assert not np.array_equal(x, z)


# --------------------------------------------------------------------------- in a reproduction
@pytest.mark.slow  # ~65 s of training and evaluation; CI runs it (make test-slow)
def test_a_reproduction_evaluates_only_its_new_and_retrained_runs(
    as_reproduction, tmp_path, monkeypatch
) -> None:
    """Adding seeds to a reproduction keeps the rows of the runs its suite already holds:
    the CSV is byte-for-byte the one a whole new suite writes; a retrained run (its DONE
    newer than the CSV) is evaluated again."""
    import os

    from pursuit.experiments import evaluations, robustness

    evaluated: list[str] = []

    def spy(runs, *args, **kwargs):
        evaluated.extend(Path(r).name for r in runs)
        return evaluate_robustness(runs, *args, **kwargs)

    monkeypatch.setattr(robustness, "evaluate_robustness", spy)

    runs = {"p-maddpg_e-maddpg_s0": "maddpg_s0", "p-imddpg_e-maddpg_s0": "imddpg_s0"}
    grown = as_reproduction(tmp_path / "grown", runs)
    said: list[str] = []
    evaluations.robust(grown, [0], episodes=3, log=said.append)
    assert said == [
        "  robust: pursuers of 2 runs under every perturbation family",
        "  robust: evaders of 1 run under every perturbation family",
    ]
    csv = grown / "eval" / "robust" / "pursuers.csv"
    first = read_robustness(csv)
    assert set(first["run"]) == {f"runs/{c}" for c in runs}

    as_reproduction(grown, {"p-maddpg_e-maddpg_s1": "maddpg_s1"})  # seed 1 is added
    said.clear()
    evaluated.clear()
    evaluations.robust(grown, [0, 1], episodes=3, log=said.append)
    assert said == [
        "  robust: pursuers of 1 run under every perturbation family, 2 kept from pursuers.csv",
        "  robust: evaders of 1 run under every perturbation family, 1 kept from evaders.csv",
    ]
    assert evaluated == ["p-maddpg_e-maddpg_s1"] * 2
    whole = as_reproduction(tmp_path / "whole", runs | {"p-maddpg_e-maddpg_s1": "maddpg_s1"})
    evaluations.robust(whole, [0, 1], episodes=3, log=lambda _: None)
    for side in ("pursuers", "evaders"):
        mine, new = (f / "eval" / "robust" / f"{side}.csv" for f in (grown, whole))
        assert mine.read_bytes() == new.read_bytes(), side

    said.clear()
    evaluated.clear()
    stamp = csv.stat().st_mtime_ns
    evaluations.robust(grown, [0, 1], episodes=3, log=said.append)
    assert said == evaluated == [] and csv.stat().st_mtime_ns == stamp  # nothing new
    done = grown / "runs" / "p-imddpg_e-maddpg_s0" / "DONE"
    later = stamp + 10**9
    os.utime(done, ns=(later, later))  # retrained after the suite
    evaluations.robust(grown, [0, 1], episodes=3, log=said.append)
    assert said == [
        "  robust: pursuers of 1 run under every perturbation family, 2 kept from pursuers.csv"
    ]
    assert evaluated == ["p-imddpg_e-maddpg_s0"]
    assert csv.read_bytes() == (whole / "eval" / "robust" / "pursuers.csv").read_bytes()

    # a damaged CSV that is not stale is refused naming it, not a pandas error (exit 1)
    stamp = csv.stat().st_mtime_ns
    csv.write_text(csv.read_text().replace("run,", "rnu,", 1))
    os.utime(csv, ns=(stamp, stamp))
    with pytest.raises(UsageError, match=r"pursuers\.csv"):
        evaluations.robust(grown, [0, 1], episodes=3, log=said.append)


GOOD_ROW = "clean,,0.0,maddpg,0,maddpg-0,pursuers,own,100,0.8,,0.0,0.0,0.0,0.0,0.0,"


@pytest.fixture(scope="module")
def good_csv(tmp_path_factory) -> str:
    """A robustness.csv as `pursuit robustness` writes it: the header and 24 rows."""
    out = tmp_path_factory.mktemp("good")
    df = _seeds_frame("pursuers", {"maddpg": [0.8, 0.9, 0.85], "imddpg": [0.4, 0.5, 0.45]})
    write_robustness(df, out)
    pd.testing.assert_frame_equal(
        read_robustness(out / "robustness.csv"), df.astype({"seed": "Int64"})
    )
    text = (out / "robustness.csv").read_text()
    assert len(text.splitlines()) == 25
    return text


@pytest.mark.parametrize(
    ("damage", "says"),
    [
        # the audit's case: once exit 0 with "Opponent: flee, ." and empty notes
        (lambda t: t + "garbage,1\n", "line 26: 2 fields, not the header's 17"),
        (
            lambda t: t + GOOD_ROW.replace("clean", "garbage") + "\n",
            "line 26: column 'family': 'garbage' is not one of clean, obs_noise",
        ),
        (
            lambda t: t + GOOD_ROW.replace(",0.8,", ",1.8,") + "\n",
            "line 26: column 'success_rate': '1.8' is not a rate in [0, 1]",
        ),
        (
            lambda t: t + GOOD_ROW.replace(",100,", ",many,") + "\n",
            "line 26: column 'episodes': 'many' is not an integer",
        ),
        (
            lambda t: t + GOOD_ROW.replace(",0,maddpg-0", ",x,maddpg-0") + "\n",
            "line 26: column 'seed': 'x' is not an integer or empty",
        ),
        (
            lambda t: t + GOOD_ROW.replace("pursuers,own", "nobody,own") + "\n",
            "line 26: column 'side': 'nobody' is not one of pursuers",
        ),
        (
            lambda t: t + GOOD_ROW.replace("clean,,", "attack_pgd,,") + "\n",
            "line 26: column 'variant': empty is not one of mad, min_q",
        ),
        (
            lambda t: t + GOOD_ROW.replace(",maddpg-0,", ",,") + "\n",
            "line 26: column 'run': empty is not a player's name",
        ),
        (
            lambda t: t + GOOD_ROW + "attack_sample\n",
            "line 26: column 'worst_of': 'attack_sample' is not empty",
        ),
        (lambda t: t.replace(",worst_of\n", ",worst\n", 1), "no column 'worst_of'"),
        (lambda t: "{\n", "its header ({) is not that of the table pursuit robustness writes"),
        (lambda t: "", "empty (no header"),
    ],
)
def test_report_refuses_a_damaged_robustness_csv_naming_file_line_and_column(
    good_csv: str, tmp_path: Path, capsys, damage, says: str
) -> None:
    """A robustness.csv that is not as `pursuit robustness` writes it (a garbage row, an
    unknown family, a rate out of range, ...) is refused when read back — `pursuit report`
    exits 2 naming the file, the line and the column — not built into a nonsense table."""
    csv = tmp_path / "robustness.csv"
    csv.write_text(damage(good_csv))
    (tmp_path / "robustness.md").write_text("the table before\n")
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pursuit: error: {csv}: {says}"), err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert (tmp_path / "robustness.md").read_text() == "the table before\n"  # not rewritten
    with pytest.raises(UsageError, match="pursuit robustness"):
        read_robustness(csv)


def test_a_robustness_csv_with_a_scripted_player_and_no_capture_reads_back(tmp_path) -> None:
    """Empty cells the writer writes (a scripted player's seed, the first capture step of an
    evaluation without capture) are read back, not refused."""
    df = _seeds_frame("evaders", {"greedy": [0.5]})
    df["seed"] = pd.array([pd.NA] * len(df), dtype="Int64")
    df["first_capture_step"] = np.nan
    df = with_worst_case(df)
    write_robustness(df, tmp_path)
    back = read_robustness(tmp_path / "robustness.csv")
    pd.testing.assert_frame_equal(
        back, df.astype({"seed": "Int64", "episodes": "int64"}), check_dtype=False
    )
    assert back["seed"].isna().all() and back["first_capture_step"].isna().all()
    assert set(back["worst_of"]) == {"", "attack_pgd:mad"}
