"""Report builders on small hand-made run folders: the paper's rows, our numbers by hand."""

import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pursuit.env.metrics import EPISODE_COLUMNS
from pursuit.experiments import paper, stats, tables
from pursuit.experiments.grid import exp_pairs, run_name
from pursuit.experiments.report import build_report
from pursuit.experiments.stats import bootstrap_ci, fmt_ci


@pytest.fixture(autouse=True)
def _fewer_resamples(monkeypatch: pytest.MonkeyPatch) -> None:
    """The report's statistics with 1,000 bootstrap resamples (not 10,000): these tests
    check which numbers land where, not Monte Carlo precision."""
    monkeypatch.setattr(stats, "REPS", 1_000)


def test_bootstrap_on_a_hand_example() -> None:
    # Two seeds 0 and 10: resampled means are 0, 5, 10 w.p. 1/4, 1/2, 1/4.
    m, lo, hi = bootstrap_ci([0.0, 10.0])
    assert (m, lo, hi) == (5.0, 0.0, 10.0)
    m, lo, hi = bootstrap_ci([3.0])
    assert m == 3.0 and math.isnan(lo) and math.isnan(hi)
    m, lo, hi = bootstrap_ci([1.0, float("nan"), 3.0])
    assert m == 2.0 and 1.0 <= lo <= hi <= 3.0
    assert fmt_ci(2.0, 1.0, 3.0) == "2.00 [1.00, 3.00]"
    assert fmt_ci(float("nan"), float("nan"), float("nan")) == "—"


def _metrics(n: int, ret_p: float, first: float | None, events: int) -> pd.DataFrame:
    rows = {c: np.zeros(n) for c in EPISODE_COLUMNS}
    rows["return_pursuers"] = np.full(n, ret_p)
    rows["return_evaders"] = np.full(n, -ret_p / 2)
    rows["first_capture_step"] = np.full(n, np.nan if first is None else first)
    rows["capture_events"] = np.full(n, events)
    rows["success"] = np.full(n, 0 if first is None else 1)
    rows["length"] = np.full(n, 50)
    df = pd.DataFrame(rows)
    df.insert(0, "env", 0)
    df.insert(0, "episode", np.arange(n))
    return df


def _make_reproduction(out: Path) -> None:
    """exp1 runs for 2 seeds: pursuers' return = 10·(algo index + 1) + seed, constant."""
    for k, (p, e) in enumerate(exp_pairs("exp1")):
        for s in (0, 1):
            d = out / "runs" / run_name(p, e, s)
            d.mkdir(parents=True)
            m = _metrics(100, 10.0 * (k + 1) + s, 20.0 + k, 3 + k)
            m.loc[:79, "return_pursuers"] = -999.0  # outside the last-20 % window
            m.to_csv(d / "metrics.csv", index=False)
            (d / "DONE").write_text("done")
            ev = _metrics(10, 0.0, 25.0 if s == 0 else None, 1)
            ev["success"] = [1] * (5 + k) + [0] * (5 - k)
            (out / "eval" / "exp4").mkdir(parents=True, exist_ok=True)
            ev.drop(columns=["episode", "env"]).to_csv(
                out / "eval" / "exp4" / f"{run_name(p, e, s)}.csv", index=False
            )
            (out / "eval" / "exp3").mkdir(parents=True, exist_ok=True)
            (out / "eval" / "exp3" / f"{run_name(p, e, s)}.json").write_text(
                json.dumps({"metrics": {"first_capture_step": 30 - 10 * k + s}})
            )
    (out / "reproduce.json").write_text(
        json.dumps(
            {
                "experiments": ["exp1", "exp3", "exp4"],
                "scale": "smoke",
                "seeds": [0, 1],
                "version": "x",
            }
        )
    )


def test_training_table_has_the_papers_rows_and_right_numbers(tmp_path: Path) -> None:
    _make_reproduction(tmp_path)
    df = tables.training_table(tmp_path, "exp1", [0, 1], window=0.2, smooth=10)
    assert list(dict.fromkeys(df["row"])) == [k for k, _ in paper.TRAINING_ROWS]
    r = df.set_index(["row", "algo"])
    # imddpg seeds give 10 and 11 → mean 10.5; bootstrap over 2 seeds spans [10, 11].
    assert r.loc[("return_pursuers", "imddpg"), "mean"] == pytest.approx(10.5)
    assert r.loc[("return_pursuers", "imddpg"), "mean_lo"] == pytest.approx(10.0)
    assert r.loc[("return_pursuers", "a2maddpg"), "mean_hi"] == pytest.approx(31.0)
    # Two seeds: the IQM trims ⌊2/4⌋ = 0 seeds, so it is the mean, with the same interval.
    assert r.loc[("return_pursuers", "a2maddpg"), "iqm"] == pytest.approx(30.5)
    assert r.loc[("return_pursuers", "a2maddpg"), "iqm_lo"] == pytest.approx(30.0)
    assert json.loads(r.loc[("return_pursuers", "maddpg"), "seeds"]) == [0, 1]
    assert json.loads(r.loc[("return_pursuers", "maddpg"), "per_seed"]) == [20.0, 21.0]
    assert r.loc[("first_capture_mean", "maddpg"), "mean"] == pytest.approx(21.0)
    assert r.loc[("capture_events_mean", "a2maddpg"), "mean"] == pytest.approx(5.0)
    assert r.loc[("return_pursuers", "a2maddpg"), "paper"] == 103.20
    md = tables.to_markdown(df)
    assert "Average return value of pursuers: mean" in md and "| 103.2 |" in md
    assert "Average return value of pursuers: IQM | 10.50 [10.00, 11.00] (n=2) |" in md


def test_a_run_still_training_is_left_out_of_the_training_table_and_curves(
    tmp_path: Path,
) -> None:
    """A ``--no-train`` look at a reproduction under way: seed 2's runs have the metrics of
    their first 30 episodes but no DONE. Table 3 and the training curves read the finished
    seeds alone — the half-way run neither enters a cell nor cuts the curves short."""
    from pursuit.experiments.figures import _curves

    _make_reproduction(tmp_path)
    for p, e in exp_pairs("exp1"):
        d = tmp_path / "runs" / run_name(p, e, 2)
        d.mkdir()
        _metrics(30, -500.0, 40.0, 0).to_csv(d / "metrics.csv", index=False)
    r = tables.training_table(tmp_path, "exp1", [0, 1, 2], 0.2, 10).set_index(["row", "algo"])
    assert json.loads(r.loc[("return_pursuers", "maddpg"), "seeds"]) == [0, 1]
    assert r.loc[("return_pursuers", "maddpg"), "mean"] == pytest.approx(20.5)
    curves = _curves(tmp_path, "exp1", [0, 1, 2], ("return_pursuers",), 10)["return_pursuers"]
    assert {a: c.shape for a, c in curves.items()} == {a: (2, 100) for a in curves}


def test_a_figure_reads_each_run_once_for_all_its_curves(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Figures 9-12 read each finished run's metrics once per figure (a paper-scale report
    read 100 runs of 50,000 rows ten times), and each curve is what its column gives alone;
    "all agents" is the 3v1 mean, (3·pursuers + evader) / 4."""
    from pursuit.experiments import figures

    _make_reproduction(tmp_path)
    reads: list[str] = []
    real = figures.read_metrics

    def counting(run: Path, columns: Sequence[str] | None = None) -> pd.DataFrame | None:
        reads.append(Path(run).name)
        return real(run, columns)

    monkeypatch.setattr(figures, "read_metrics", counting)
    cols = ("return_all", "return_pursuers", "return_evaders")
    together = figures._curves(tmp_path, "exp1", [0, 1], cols, 10)
    assert len(reads) == 6 and len(set(reads)) == 6  # 3 learners x 2 seeds, once each
    for col in cols:
        alone = figures._curves(tmp_path, "exp1", [0, 1], (col,), 10)[col]
        assert alone.keys() == together[col].keys() == {"imddpg", "maddpg", "a2maddpg"}
        for algo, ys in alone.items():
            np.testing.assert_array_equal(ys, together[col][algo])
    # imddpg (k = 0): pursuers' return 10 + seed over the last 20 episodes, the evader's -v/2.
    last = together["return_all"]["imddpg"][:, -1]
    np.testing.assert_allclose(last, [0.625 * 10.0, 0.625 * 11.0])


def test_eval_and_exp3_tables(tmp_path: Path) -> None:
    _make_reproduction(tmp_path)
    t6 = tables.eval_table(tmp_path, "exp4", [0, 1]).set_index(["row", "algo"])
    assert t6.loc[("success_rate_pct", "imddpg"), "mean"] == pytest.approx(50.0)
    assert t6.loc[("success_rate_pct", "a2maddpg"), "mean"] == pytest.approx(70.0)
    assert t6.loc[("success_rate_pct", "a2maddpg"), "paper"] == 88.9
    # Seed 1 had no capture at all: its first-capture mean is NaN and is not counted.
    assert t6.loc[("first_capture_mean", "maddpg"), "n_seeds"] == 1
    e3 = tables.exp3_table(tmp_path, [0, 1]).set_index(["row", "algo"])
    assert e3.loc[("first_capture_step", "imddpg"), "mean"] == pytest.approx(30.5)
    assert e3.loc[("first_capture_step", "a2maddpg"), "paper"] == 13


def test_ordering_sentence_says_when_we_differ(tmp_path: Path) -> None:
    _make_reproduction(tmp_path)
    df = tables.eval_table(tmp_path, "exp4", [0, 1])
    assert "agrees" in tables.ordering_sentence(df, "success_rate_pct", "x")
    df.loc[df["algo"] == "imddpg", "mean"] = 99.0
    assert "differs" in tables.ordering_sentence(df, "success_rate_pct", "x")


def test_report_is_a_pure_function_of_the_folders(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import pursuit.policies.evaluate
    import pursuit.training.train

    _make_reproduction(tmp_path)
    fail = lambda *a, **k: pytest.fail("report trained or evaluated")  # noqa: E731
    monkeypatch.setattr(pursuit.training.train, "train", fail)
    monkeypatch.setattr(pursuit.policies.evaluate, "play", fail)
    monkeypatch.setattr(pursuit.policies.evaluate, "evaluate", fail)
    np.random.seed(123)  # noqa: NPY002 — rliable resamples with the legacy global generator
    before = np.random.random()  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    report = build_report(tmp_path)
    assert np.random.random() == before  # noqa: NPY002 — and the report restores it
    text = report.read_text()
    for name in (
        "table3.md",
        "table3.csv",
        "table6.md",
        "exp3.md",
        "claims.csv",
        "claims.md",
        "fig9.png",
        "fig10.png",
        "fig13.png",
        "profiles.png",
        "profiles.pdf",
    ):
        assert (tmp_path / name).is_file(), name
    assert "scale **smoke**" in text and "seeds: [0, 1]" in text and "pursuit" in text
    # The Claims table comes first, before any of the paper's tables.
    sections = [line for line in text.splitlines() if line.startswith("## ")]
    assert sections[0] == "## Claims", sections
    assert text.index("| # | Table | Row |") < text.index("## Table 3")
    assert "![profiles](profiles.png)" in text
    claims_csv = pd.read_csv(tmp_path / "claims.csv")
    assert set(claims_csv["table"]) == {"table3", "table6", "exp3"}  # exp2/exp5 not run
    assert len(claims_csv) == 3 * (6 + 2 + 1)
    first = {n: (tmp_path / n).read_bytes() for n in ("table3.csv", "claims.csv", "report.md")}
    build_report(tmp_path)
    for n, data in first.items():
        assert (tmp_path / n).read_bytes() == data, n


def test_report_refuses_results_copied_without_their_runs(tmp_path: Path, capsys) -> None:
    """`pursuit report docs/results/quick` rebuilt its tables from the runs that folder does
    not hold and replaced every table, claim and figure with empty ones."""
    import shutil

    from pursuit.cli import main

    results = tmp_path / "quick"
    shutil.copytree(Path(__file__).resolve().parents[2] / "docs" / "results" / "quick", results)
    before = {p: p.read_bytes() for p in results.rglob("*") if p.is_file()}
    assert main(["report", str(results)]) == 2
    err = capsys.readouterr().err
    assert f"{results}: holds results (report.md, claims.csv, table3.csv" in err, err
    assert "nothing was written" in err and "Traceback" not in err
    assert {p: p.read_bytes() for p in results.rglob("*") if p.is_file()} == before
    _make_reproduction(tmp_path / "whole")  # with its runs, the same files rebuild
    (tmp_path / "whole" / "report.md").write_text("old\n")
    assert main(["report", str(tmp_path / "whole")]) == 0
    assert (tmp_path / "whole" / "report.md").read_text() != "old\n"


def _readings_csvs(out: Path, cells_seeds: dict[str, list[float]]) -> None:
    """Evaluation CSVs as a reproduction writes them: per run, one row per episode."""
    for name, successes in cells_seeds.items():
        folder = out / "eval" / ("readings" if "_r-" in name else "exp4")
        folder.mkdir(parents=True, exist_ok=True)
        for seed, rate in enumerate(successes):
            eps = 20
            hits = round(rate * eps)
            pd.DataFrame(
                {
                    "success": [1] * hits + [0] * (eps - hits),
                    "first_capture_step": [10.0] * eps,
                    "collided_pursuers": [0] * eps,
                    "collided_evaders": [0] * eps,
                }
            ).to_csv(folder / f"{name}_s{seed}.csv", index=False)


def test_a_readings_block_orders_only_the_algorithms_with_results(tmp_path: Path) -> None:
    """Under a reading where only A2-MADDPG has finished, its block neither ranks the
    algorithms without data nor prints an empty comparison table; with every algorithm in,
    the ordering follows the means and the comparisons are there."""
    from pursuit.experiments.report_robust import CLAIM_HEAD, readings_section

    three = {"imddpg": [0.9, 0.8, 0.85], "maddpg": [0.5, 0.6, 0.55], "a2maddpg": [0.7] * 3}
    _readings_csvs(tmp_path, {f"p-{a}_e-maddpg": v for a, v in three.items()})
    _readings_csvs(tmp_path, {"p-a2maddpg_e-maddpg_r-beta3": [0.8, 0.7, 0.9]})
    text = readings_section(tmp_path, [0, 1, 2])
    full, beta = text.split("### β3 = 0.1")
    assert "Ordering of the means: IMDDPG > A2-MADDPG > MADDPG (the paper:" in full
    assert CLAIM_HEAD in full and "| success rate | MADDPG > IMDDPG |" in full
    assert "Ordering of the means: not every algorithm has results yet (those with: " in beta
    assert "(those with: A2-MADDPG) (the paper: A2-MADDPG > MADDPG > IMDDPG)." in beta
    assert CLAIM_HEAD not in beta and "IMDDPG >" not in beta
    # each block shows its own reading's numbers (the cells of all blocks are estimated
    # in one bootstrap call and read back in order)
    assert "| A2-MADDPG | 70.0 [70.0, 70.0] (n=3) |" in full
    assert "| IMDDPG | 85.0 [" in full and "| MADDPG | 55.0 [" in full
    assert "| A2-MADDPG | 80.0 [" in beta and "| IMDDPG | — |" in beta


def test_the_ablation_section_shows_each_variant_and_strength_its_own_numbers(
    tmp_path: Path,
) -> None:
    """Every variant's row, every comparison and every strength of the sensitivity lines
    come from their own cell's seeds (all cells of a table estimated in one bootstrap call
    and read back in order): each cell is given its own success rates here."""
    from pursuit.experiments.grid import cells
    from pursuit.experiments.report_robust import LABEL, ablation_section

    base = {"maddpg": 0.3, "a2maddpg-sa": 0.6, "a2maddpg-al": 0.5, "maddpg-noise": 0.4}
    base["a2maddpg"] = 0.7
    tagged = {"eps0.001": 0.1, "eps0.05": 0.15, "eps0.1": 0.2, "sig0.01": 0.25, "sig0.1": 0.35}
    folder = tmp_path / "eval" / "ablation"
    folder.mkdir(parents=True)
    for cell in cells("ablation"):
        b = tagged[cell.tag] if cell.tag else base[cell.pursuers]
        for seed in range(3):
            hits = round(20 * (b + 0.05 * seed))  # seeds b, b + 0.05, b + 0.1: mean b + 0.05
            pd.DataFrame(
                {
                    "success": [1] * hits + [0] * (20 - hits),
                    "first_capture_step": [10.0 + seed] * 20,
                    "collided_pursuers": [0] * 20,
                    "collided_evaders": [0] * 20,
                }
            ).to_csv(folder / f"{cell.name(seed)}.csv", index=False)
    text = ablation_section(tmp_path, [0, 1, 2])

    def pct(b: float) -> str:
        return f"{100 * b + 5:.1f} ["

    for algo, b in base.items():
        row = next(ln for ln in text.splitlines() if ln.startswith(f"| {LABEL[algo]} |"))
        assert row.split(" | ")[2].startswith(pct(b)), row
        assert row.split(" | ")[3].startswith("11.0 ["), row  # first capture: 10, 11, 12
        assert row.endswith("| — |"), row  # no robustness suite in this folder
    al = f"- {LABEL['a2maddpg-al']}, ε (adversarial step): "
    al += f"0.001: {pct(0.1)}"
    assert al in text and f"; 0.01: {pct(0.5)}" in text and f"; 0.1: {pct(0.2)}" in text
    sa = f"- {LABEL['a2maddpg-sa']}, σ_s (state attack noise): 0.01: {pct(0.25)}"
    assert sa in text and f"; 0.05: {pct(0.6)}" in text and f"; 0.1: {pct(0.35)}" in text
    clean = [ln for ln in text.splitlines() if ln.startswith("| clean success |")]
    assert len(clean) == 5 and all("**supported**" in ln for ln in clean[:4]), clean
    assert f"{LABEL['a2maddpg-sa']} > {LABEL['maddpg-noise']}" in clean[4]
    assert "**supported**" in clean[4]  # 0.6 against 0.4, all seeds apart
