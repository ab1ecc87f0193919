"""`pursuit compare A B`: cell by cell, do two reproductions' seeds come from one
distribution? Known answers on hand-made folders, the committed results against themselves,
and bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pursuit.cli import main
from pursuit.errors import UsageError
from pursuit.experiments.compare import compare, compare_cells, compare_claims

REPS = 2000  # bootstrap resamples: enough for these clear-cut cases, and fast
RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"


def _folder(path: Path, cells: dict[tuple[str, str, str], list[float]], claims=None) -> Path:
    """A reproduction folder holding only what compare reads: reproduce.json, the tables'
    per-seed values and, if given, claims.csv."""
    path.mkdir(parents=True)
    (path / "reproduce.json").write_text(json.dumps({"scale": "quick", "seeds": [0, 1]}))
    tables: dict[str, list[dict]] = {}
    for (table, row, algo), vals in cells.items():
        tables.setdefault(table, []).append(
            {
                "row": row,
                "algo": algo,
                "mean": float(np.nanmean(vals)) if np.isfinite(vals).any() else math.nan,
                "n_seeds": int(np.isfinite(vals).sum()),
                "seeds": json.dumps(list(range(len(vals)))),
                "per_seed": json.dumps([None if math.isnan(v) else v for v in vals]),
            }
        )
    for table, recs in tables.items():
        pd.DataFrame.from_records(recs).to_csv(path / f"{table}.csv", index=False)
    if claims is not None:
        pd.DataFrame.from_records(claims).to_csv(path / "claims.csv", index=False)
    return path


def _claim(verdict: str, p: float) -> dict:
    return dict(
        table="table6", row="success_rate_pct", better="a2maddpg", worse="maddpg",
        p_improvement=p, lo=p - 0.2, hi=p + 0.2, verdict=verdict,
    )  # fmt: skip


SPREAD = [float(v) for v in np.linspace(60.0, 90.0, 10)]
BASE = {
    ("table6", "success_rate_pct", "maddpg"): SPREAD,
    ("table6", "success_rate_pct", "a2maddpg"): [v + 1.0 for v in SPREAD],
    ("table6", "first_capture_mean", "maddpg"): [20.0 + k for k in range(10)],
}


def test_the_same_seeds_are_the_same_everywhere(tmp_path: Path) -> None:
    a = _folder(tmp_path / "a", BASE, [_claim("inconclusive", 0.55)])
    b = _folder(tmp_path / "b", BASE, [_claim("inconclusive", 0.55)])
    cells = compare_cells(a, b, reps=REPS)
    assert list(cells["verdict"]) == ["same"] * 3
    assert np.allclose(cells["p_a_higher"], 0.5)
    assert (cells["null_rate"] > 0).all() and (cells["null_rate"] < 0.1).all()
    assert compare_claims(a, b)["agree"].all()


def test_a_shifted_cell_is_found_and_only_it(tmp_path: Path) -> None:
    higher = dict(BASE)
    higher[("table6", "success_rate_pct", "maddpg")] = [v + 50.0 for v in SPREAD]
    a = _folder(tmp_path / "a", BASE, [_claim("inconclusive", 0.55)])
    b = _folder(tmp_path / "b", higher, [_claim("contradicted", 0.02)])
    cells = compare_cells(a, b, reps=REPS).set_index(["row", "algo"])
    assert cells.loc[("success_rate_pct", "maddpg"), "verdict"] == "B higher"
    assert cells.loc[("success_rate_pct", "maddpg"), "p_a_higher"] == 0.0
    assert cells.loc[("success_rate_pct", "a2maddpg"), "verdict"] == "same"
    back = compare_cells(b, a, reps=REPS).set_index(["row", "algo"])
    assert back.loc[("success_rate_pct", "maddpg"), "verdict"] == "A higher"
    claims = compare_claims(a, b)
    assert list(claims["verdict_a"]) == ["inconclusive"]
    assert list(claims["verdict_b"]) == ["contradicted"] and not claims["agree"].any()


def test_a_seed_that_never_captured_counts_as_the_slowest(tmp_path: Path) -> None:
    """As in the claims: dropping the seeds without a capture would compare the one seed
    left, which is as fast as B's fastest, and hide that A failed to capture on most seeds."""
    never = dict(BASE)
    never[("table6", "first_capture_mean", "maddpg")] = [math.nan] * 9 + [20.0]
    a = _folder(tmp_path / "a", never)
    b = _folder(tmp_path / "b", BASE)
    cell = compare_cells(a, b, reps=REPS).set_index("row").loc["first_capture_mean"]
    assert cell["verdict"] == "A higher" and (cell["n_a"], cell["n_b"]) == (10, 10)
    assert cell["mean_a"] == 20.0  # the mean of the seeds that captured


def test_the_committed_quick_results_reproduce_themselves() -> None:
    folder = RESULTS / "quick"
    cells = compare_cells(folder, folder, reps=REPS)
    # 51 table cells; 6 pursuer and 3 evader algorithms at 36 perturbation levels each (47
    # rows a side less 11 that evaluate the clean policy again); 3 + 3 cross-play seeds' means
    assert cells.groupby("table").size().to_dict() == {
        "table3": 18, "table4": 18, "table6": 6, "table7": 6, "exp3": 3,
        "robust/pursuers": 216, "robust/evaders": 108, "crossplay": 6,
    }  # fmt: skip
    assert (cells["verdict"] == "same").all()
    claims = compare_claims(folder, folder)
    assert claims["agree"].all()
    # the Claims table's 51, the report's 60 robustness comparisons a side, 6 in cross-play
    assert claims.groupby("table").size().to_dict() == {
        "table3": 18, "table4": 18, "table6": 6, "table7": 6, "exp3": 3,
        "robust/pursuers": 60, "robust/evaders": 60, "crossplay": 6,
        # each seed's change from its clean success: 16 measures a side (the 19 perturbed
        # ones less the 3 shifts to the game as trained) × 3 pairs
        "robust/pursuers, change from clean": 48, "robust/evaders, change from clean": 48,
    }  # fmt: skip


def _robust_rows(side: str, rates: dict[str, list[float]], lower: dict | None = None) -> list:
    """Hand-made robustness rows of one side: per algorithm one seed per success rate,
    clean, obs_noise at 0 (the clean policy again) and 0.5, and MAD at ε = 0.2; ``lower``
    {(algorithm, family): by how much that level's rates are lower}."""
    from pursuit.experiments.robustness import COLUMNS

    rows = []
    levels = (("clean", "", 0.0, 0.0), ("obs_noise", "", 0.0, 0.0))
    levels += (("obs_noise", "", 0.5, 0.1), ("attack_pgd", "mad", 0.2, 0.2))
    for algo, vals in rates.items():
        for seed, rate in enumerate(vals):
            for fam, var, level, drop in levels:
                r = rate - drop - (lower or {}).get((algo, fam), 0.0) * (level > 0)
                rows.append(
                    dict.fromkeys(COLUMNS, 0.0)
                    | {"family": fam, "variant": var, "level": level, "algorithm": algo}
                    | {"seed": seed, "run": f"runs/{algo}-{seed}", "side": side}
                    | {"opponent": "own", "success_rate": round(r, 3), "episodes": 100}
                    | {"first_capture_step": 20.0 + level, "worst_of": ""}
                )
    return rows


def _with_robust(folder: Path, side: str, rows: list) -> Path:
    from pursuit.experiments.robustness import COLUMNS

    (folder / "eval" / "robust").mkdir(parents=True, exist_ok=True)
    df = pd.DataFrame(rows)[list(COLUMNS)]
    df.to_csv(folder / "eval" / "robust" / f"{side}.csv", index=False)
    return folder


RATES = {
    "maddpg": [0.80, 0.82, 0.84, 0.86, 0.88, 0.90],
    "a2maddpg": [0.79, 0.83, 0.85, 0.81, 0.87, 0.91],
}


@pytest.mark.parametrize("side", ["pursuers", "evaders"])
def test_a_weaker_robustness_level_is_found_and_the_clean_policy_counts_once(
    side: str, tmp_path: Path
) -> None:
    """A's A2-MADDPG seeds lose 0.3 more captures under obs_noise 0.5: that cell, and only it,
    differs (success rates compared as they are), and the report's claim at that level moves
    from inconclusive to a verdict from the side's own view (fewer captures: the pursuers
    worse, the evaders better)."""
    lower = {("a2maddpg", "obs_noise"): 0.3}
    a = _with_robust(_folder(tmp_path / "a", BASE), side, _robust_rows(side, RATES, lower))
    b = _with_robust(_folder(tmp_path / "b", BASE), side, _robust_rows(side, RATES))
    cells = compare_cells(a, b, reps=REPS)
    robust = cells[cells["table"] == f"robust/{side}"].set_index(["row", "algo"])
    # obs_noise 0 evaluates the clean policy again: left out, the clean cell counts once
    assert sorted(set(robust.index.get_level_values("row"))) == [
        "attack_pgd: mad 0.2", "clean", "obs_noise 0.5",
    ]  # fmt: skip
    differ = robust[robust["verdict"] != "same"]
    assert list(differ.index) == [("obs_noise 0.5", "a2maddpg")]
    assert differ["verdict"].iloc[0] == "B higher" and differ["p_a_higher"].iloc[0] == 0.0
    assert differ["mean_a"].iloc[0] == pytest.approx(np.mean(RATES["a2maddpg"]) - 0.4)
    claims = compare_claims(a, b)
    change = f"robust/{side}, change from clean"  # does a policy degrade less?
    assert set(claims["table"]) == {f"robust/{side}", change}  # no claims.csv in either
    claims = claims.set_index(["table", "row", "better", "worse"])
    for table in (f"robust/{side}", change):  # the level moved, and so did its change
        moved = claims.loc[(table, "obs_noise 0.5", "a2maddpg", "maddpg")]
        assert moved["verdict_b"] == "inconclusive" and not moved["agree"]
        assert moved["verdict_a"] == ("contradicted" if side == "pursuers" else "supported")
    moved = [(t, "obs_noise 0.5", "a2maddpg", "maddpg") for t in (f"robust/{side}", change)]
    assert claims.drop(index=moved)["agree"].all()
    assert "attack_pgd: mad 0.2" in claims.loc[change].index.get_level_values("row")


def _crossplay_rows(evaders_lower: float = 0.0) -> list:
    """Two pursuer algorithms of 3 seeds and a scripted one against two evader seeds and a
    scripted evader; every success rate of a pair with a learned evader lowered by
    ``evaders_lower``."""
    from pursuit.experiments.crossplay import COLUMNS

    pursuers = [(f"runs/p-{a}_s{k}", a, k) for a in ("maddpg", "a2maddpg") for k in range(3)]
    evaders = [(f"runs/e-maddpg_s{k}", "maddpg", k) for k in range(2)]
    rows = []
    for p, pa, ps in [*pursuers, ("greedy", "greedy", None)]:
        for e, ea, es in [*evaders, ("flee", "flee", None)]:
            rate = 0.5 + 0.05 * (ps or 0) + 0.1 * (es or 0) - evaders_lower * (es is not None)
            rows.append(
                dict.fromkeys(COLUMNS, 0.0)
                | {"pursuers": p, "evaders": e, "success_rate": round(rate, 3)}
                | {"lo": 0.0, "hi": 1.0, "episodes": 100, "first_capture_step": 20.0}
                | {"pursuers_algorithm": pa, "pursuers_seed": ps}
                | {"evaders_algorithm": ea, "evaders_seed": es}
            )
    return rows


def _with_crossplay(folder: Path, rows: list) -> Path:
    from pursuit.experiments.crossplay import COLUMNS

    (folder / "eval" / "crossplay").mkdir(parents=True, exist_ok=True)
    df = pd.DataFrame(rows)[list(COLUMNS)]
    df["pursuers_seed"] = df["pursuers_seed"].astype("Int64")
    df["evaders_seed"] = df["evaders_seed"].astype("Int64")
    df.to_csv(folder / "eval" / "crossplay" / "crossplay.csv", index=False)
    return folder


def test_crossplay_cells_are_each_trained_seeds_mean_over_all_opponents(tmp_path: Path) -> None:
    """Per algorithm with trained seeds (not the scripted greedy and flee), each seed's mean
    over every opponent: the pursuers' success rate, the evaders' escape rate."""
    a = _with_crossplay(_folder(tmp_path / "a", BASE), _crossplay_rows(0.3))
    b = _with_crossplay(_folder(tmp_path / "b", BASE), _crossplay_rows())
    cells = compare_cells(a, b, reps=REPS)
    xp = cells[cells["table"] == "crossplay"].set_index(["row", "algo"])
    assert sorted(xp.index) == [
        ("evaders' escape, all opponents", "maddpg"),
        ("pursuers' success, all opponents", "a2maddpg"),
        ("pursuers' success, all opponents", "maddpg"),
    ]
    # B's seed 0 evaders: escape 1 - mean(0.5 + 0.05 k for 6 learned seeds k, and greedy)
    escape_b = 1 - np.mean([0.5 + 0.05 * k for k in (0, 1, 2, 0, 1, 2, 0)])
    assert xp.loc[("evaders' escape, all opponents", "maddpg"), "mean_b"] == pytest.approx(
        np.mean([escape_b, escape_b - 0.1])
    )
    # A's evaders escape 0.3 more from the 7 pursuers: their cell is higher; the pursuers'
    # success falls by 0.3 on 2 of their 3 opponents, also found
    assert xp.loc[("evaders' escape, all opponents", "maddpg"), "verdict"] == "A higher"
    assert (xp.loc["pursuers' success, all opponents", "verdict"] == "B higher").all()
    assert xp.loc[("pursuers' success, all opponents", "maddpg"), "mean_a"] == pytest.approx(
        xp.loc[("pursuers' success, all opponents", "maddpg"), "mean_b"] - 0.2
    )
    claims = compare_claims(a, b)
    assert list(claims["row"]) == ["pursuers' success, all opponents"]  # one evader algorithm
    assert claims["agree"].all()  # both algorithms' pursuers lost alike


def test_the_command_prints_the_counts_and_where_it_wrote(tmp_path: Path, capsys) -> None:
    higher = dict(BASE)
    higher[("table6", "success_rate_pct", "maddpg")] = [v + 50.0 for v in SPREAD]
    a = _folder(tmp_path / "a", BASE, [_claim("inconclusive", 0.55)])
    b = _folder(tmp_path / "b", higher, [_claim("contradicted", 0.02)])
    out = tmp_path / "cmp"
    assert main(["compare", str(a), str(b), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "3 cells in both: 2 the same, 1 differs (expected by chance alone: 0." in printed
    assert "1 claim in both: 0 with the same verdict" in printed
    assert f"written: {out / 'compare.md'}, {out / 'compare.csv'}" in printed
    md = (out / "compare.md").read_text()
    assert "| table6 | success_rate_pct | maddpg |" in md and "**B higher**" in md
    assert len(pd.read_csv(out / "compare.csv")) == 3


def test_compare_writes_into_a_by_default(tmp_path: Path) -> None:
    a = _folder(tmp_path / "a", BASE)
    b = _folder(tmp_path / "b", BASE)
    res = compare(a, b, reps=REPS)
    assert res["paths"] == [a / "compare.md", a / "compare.csv"]


@pytest.mark.parametrize(
    ("damage", "says"),
    [
        ("missing", "A: {a}: no such folder"),
        ("file", "A: {a}: is a file, not a folder"),
        ("not-a-reproduction", "A: {a}: no reproduce.json — not a reproduction folder"),
        ("short-per-seed", "table6.csv: line 2: column 'per_seed'"),
        ("text-per-seed", "is not a JSON list of numbers or null"),
        ("nothing-in-common", "hold no table in common"),
        ("robust-rate", "pursuers.csv: line 2: column 'success_rate'"),
        ("crossplay-seed", "crossplay.csv: line 2: column 'pursuers_seed'"),
    ],
)
def test_bad_folders_exit_2_naming_what_is_wrong(
    damage: str, says: str, tmp_path: Path, capsys
) -> None:
    a, b = tmp_path / "a", _folder(tmp_path / "b", BASE)
    if damage == "file":
        a.write_text("")
    elif damage != "missing":
        _folder(a, BASE)
    csv = a / "table6.csv"
    if damage == "not-a-reproduction":
        (a / "reproduce.json").unlink()
    elif damage == "short-per-seed":
        csv.write_text(csv.read_text().replace("[60.0, ", "[", 1))
    elif damage == "text-per-seed":
        csv.write_text(csv.read_text().replace("[60.0, ", "[sixty, ", 1))
    elif damage == "nothing-in-common":
        csv.rename(a / "table7.csv")
    elif damage == "robust-rate":
        robust = _with_robust(a, "pursuers", _robust_rows("pursuers", RATES)) / "eval/robust"
        text = (robust / "pursuers.csv").read_text()
        (robust / "pursuers.csv").write_text(text.replace(",0.8,", ",1.8,", 1))
    elif damage == "crossplay-seed":
        xp = _with_crossplay(a, _crossplay_rows()) / "eval/crossplay/crossplay.csv"
        xp.write_text(xp.read_text().replace(",maddpg,0,", ",maddpg,-1,", 1))
    with pytest.raises(UsageError, match=None) as info:
        compare(a, b, out=tmp_path / "cmp", reps=REPS)
    assert says.format(a=a) in str(info.value), str(info.value)
    assert main(["compare", str(a), str(b), "--out", str(tmp_path / "cmp")]) == 2
    err = capsys.readouterr().err
    assert says.format(a=a) in err and "Traceback" not in err
    assert not (tmp_path / "cmp").exists()
