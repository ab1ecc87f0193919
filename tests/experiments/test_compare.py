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
    assert len(cells) == 51 and (cells["verdict"] == "same").all()
    claims = compare_claims(folder, folder)
    assert len(claims) == 51 and claims["agree"].all()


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
    with pytest.raises(UsageError, match=None) as info:
        compare(a, b, out=tmp_path / "cmp", reps=REPS)
    assert says.format(a=a) in str(info.value), str(info.value)
    assert main(["compare", str(a), str(b), "--out", str(tmp_path / "cmp")]) == 2
    err = capsys.readouterr().err
    assert says.format(a=a) in err and "Traceback" not in err
    assert not (tmp_path / "cmp").exists()
