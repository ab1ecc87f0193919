"""The Claims verdicts on hand-made seed sets with known answers, and the statistics under them
(IQM, probability of improvement, null calibration, performance profiles) checked by hand."""

import itertools
import math

import numpy as np
import pandas as pd
import pytest
from rliable import metrics as rlm

from pursuit.experiments import claims, paper, stats, tables


# ------------------------------------------------------------------------- estimators
def test_iqm_by_hand() -> None:
    # 8 seeds: ⌊8/4⌋ = 2 dropped at each end → mean of 3, 4, 5, 6 = 4.5 (the outlier is cut).
    assert stats.iqm([7.0, 1.0, 100.0, 3.0, 5.0, 2.0, 6.0, 4.0]) == pytest.approx(4.5)
    # 5 seeds: 1 dropped at each end → mean of 2, 3, 4.
    assert stats.iqm([1.0, 2.0, 3.0, 4.0, 50.0]) == pytest.approx(3.0)
    # Fewer than 4 seeds: nothing is trimmed, the IQM is the mean. NaN seeds are dropped.
    assert stats.iqm([1.0, 2.0, 9.0, float("nan")]) == pytest.approx(4.0)
    assert math.isnan(stats.iqm([float("nan")]))
    e = stats.estimates([[7.0, 1.0, 100.0, 3.0, 5.0, 2.0, 6.0, 4.0]])[0]
    assert (e.mean, e.iqm, e.n) == (pytest.approx(16.0), pytest.approx(4.5), 8)
    assert e.iqm_lo <= e.iqm <= e.iqm_hi and e.mean_lo <= e.mean <= e.mean_hi


def test_vectorised_statistics_equal_rliables() -> None:
    """The per-resample forms (used for speed) are rliable's estimators, ties included."""
    rng = np.random.default_rng(1)
    for n in (2, 3, 4, 7, 10):
        s = rng.integers(0, 4, size=(n, 5)).astype(float)  # many ties
        got = stats._mean_iqm(s)
        for j in range(5):
            assert got[j] == pytest.approx(rlm.aggregate_mean(s[:, [j]]))
            assert got[5 + j] == pytest.approx(rlm.aggregate_iqm(s[:, [j]]))
        y = rng.integers(0, 4, size=(n + 1, 5)).astype(float)
        poi = stats._poi(s, y)
        for j in range(5):
            assert poi[j] == pytest.approx(rlm.probability_of_improvement(s[:, [j]], y[:, [j]]))


def test_an_interval_depends_on_its_own_seeds_only() -> None:
    """A cell's (or a claim's) interval is the same alone, first or last among others, and
    whatever the others hold: one report's cells are batched into shared rliable calls."""
    rng = np.random.default_rng(3)
    cell = rng.normal(size=10)
    others = [rng.normal(size=10) for _ in range(7)]
    alone = stats.estimates([cell])[0]
    assert stats.estimates([cell, *others])[0] == alone
    assert stats.estimates([*others, cell])[-1] == alone
    assert stats.estimates([*others[:2], cell, rng.normal(size=4)])[2] == alone
    assert alone.mean_lo < alone.mean < alone.mean_hi  # a real interval, not a degenerate one
    y = rng.normal(size=8)
    pair = stats.improvements([(cell, y)])[0]
    crowd = [(o, rng.normal(size=8)) for o in others]
    assert stats.improvements([*crowd, (cell, y)])[-1] == pair
    assert stats.improvements([(cell, y), *crowd[:3]])[0] == pair
    assert pair.lo < pair.p < pair.hi
    # Past the memory chunk, too: the pair in a later chunk of one call.
    lo, hi = stats._poi_interval(
        np.tile(cell[:, None], (1, 5)), np.tile(y[:, None], (1, 5)), None, 0.95, 0, chunk=2
    )
    assert np.all(lo == pair.lo) and np.all(hi == pair.hi)


def test_probability_of_improvement_by_hand() -> None:
    # x = 1, 2, 3 against y = 2, 2.5: of the 6 pairs, x wins (3,2), (3,2.5), ties (2,2).
    imp = stats.improvements([([1.0, 2.0, 3.0], [2.0, 2.5])])[0]
    assert imp.p == pytest.approx(2.5 / 6)
    assert (imp.n_x, imp.n_y) == (3, 2)
    assert imp.lo <= imp.p <= imp.hi
    # The same scores on both sides: exactly one half.
    assert stats.improvements([([1.0, 5.0], [1.0, 5.0])])[0].p == 0.5
    # One seed on a side: a point value, no interval, no verdict.
    one = stats.improvements([([3.0], [1.0, 2.0])])[0]
    assert one.p == 1.0 and math.isnan(one.lo) and one.verdict == "inconclusive"


# ----------------------------------------------------------------- verdicts, known answers
def test_verdicts_on_seed_sets_with_known_answers() -> None:
    rng = np.random.default_rng(0)
    better = np.arange(10.0, 20.0)  # 10 seeds, every one above every seed of `worse`
    worse = np.arange(0.0, 10.0)
    same_a, same_b = rng.normal(size=10), rng.normal(size=10)  # one distribution
    res = stats.improvements(
        [
            (better, worse),
            (worse, better),
            (same_a, same_b),
            (np.arange(0.0, 20.0, 2), np.arange(1.0, 21.0, 2)),  # interleaved: P = 0.45
            (better, better),
        ]
    )
    assert [r.verdict for r in res] == [
        "supported",
        "contradicted",
        "inconclusive",
        "inconclusive",
        "inconclusive",
    ]
    assert res[0].p == 1.0 and res[1].p == 0.0
    assert res[3].p == pytest.approx(0.45)
    assert res[2].lo < 0.5 < res[2].hi


def test_verdict_thresholds() -> None:
    assert stats.verdict(0.51, 0.9) == "supported"
    assert stats.verdict(0.1, 0.49) == "contradicted"
    assert stats.verdict(0.5, 0.9) == "inconclusive"  # touching 0.5 is not "above"
    assert stats.verdict(math.nan, math.nan) == "inconclusive"


# ------------------------------------------------------------------------ claims from tables
def _table(row: str, per_algo: dict[str, list[float]]) -> pd.DataFrame:
    """A hand-made table with one row: per-seed values of each algorithm."""
    cells = [(row, a, dict(enumerate(per_algo.get(a, []))), None) for a in paper.ALGOS]
    return tables._long(cells)


def _claim(df: pd.DataFrame, table: str, row: str, better: str, worse: str) -> pd.Series:
    hit = df[(df["table"] == table) & (df["row"] == row)]
    hit = hit[(hit["better"] == better) & (hit["worse"] == worse)]
    assert len(hit) == 1
    return hit.iloc[0]


def test_claims_orientation_on_higher_and_lower_is_better_rows() -> None:
    ten = np.arange(10.0)
    t6 = pd.concat(
        [
            # Success rate (higher is better): A2-MADDPG clearly above MADDPG, MADDPG = IMDDPG.
            _table(
                "success_rate_pct",
                {"a2maddpg": list(90 + ten), "maddpg": list(50 + ten), "imddpg": list(50 + ten)},
            ),
            # First capture (lower is better): A2-MADDPG clearly slower (higher) than MADDPG.
            _table(
                "first_capture_mean",
                {"a2maddpg": list(40 + ten), "maddpg": list(20 + ten), "imddpg": list(20 + ten)},
            ),
        ]
    )
    df = claims.evaluate({"table6": t6}, reps=2000)
    assert len(df) == 6 and set(df["table"]) == {"table6"}
    up = _claim(df, "table6", "success_rate_pct", "a2maddpg", "maddpg")
    assert up["verdict"] == "supported" and up["p_improvement"] == 1.0
    assert (up["n_better"], up["n_worse"]) == (10, 10)
    tie = _claim(df, "table6", "success_rate_pct", "maddpg", "imddpg")
    assert tie["verdict"] == "inconclusive" and tie["p_improvement"] == 0.5
    down = _claim(df, "table6", "first_capture_mean", "a2maddpg", "maddpg")
    assert down["verdict"] == "contradicted" and down["p_improvement"] == 0.0
    md = claims.to_markdown(df)
    assert "| Table 6 | Success rate of pursuers (%) (higher is better) | A2-MADDPG > MADDPG" in md
    assert "(lower is better)" in md and "**contradicted**" in md and "**supported**" in md


def test_seeds_without_a_capture_count_as_slowest() -> None:
    nan = float("nan")
    ten = list(np.arange(20.0, 30.0))
    # Table 6 (pursuers, lower is better): MADDPG captured in 1 seed only, and faster; its 9
    # other seeds never captured, so A2-MADDPG does better in 90 of the 100 seed pairs.
    t6 = _table("first_capture_mean", {"a2maddpg": ten, "maddpg": [5.0] + [nan] * 9})
    # Table 7 (evaders, higher is better): IMDDPG evaders never caught in 9 seeds: best.
    t7 = _table("first_capture_mean", {"imddpg": [5.0] + [nan] * 9, "a2maddpg": ten})
    df = claims.evaluate({"table6": t6, "table7": t7}, reps=2000)
    pursuers = _claim(df, "table6", "first_capture_mean", "a2maddpg", "maddpg")
    assert pursuers["p_improvement"] == pytest.approx(0.9)
    assert (pursuers["n_better"], pursuers["n_worse"]) == (10, 10)
    assert (pursuers["no_capture_better"], pursuers["no_capture_worse"]) == (0, 9)
    assert pursuers["verdict"] == "supported"
    evaders = _claim(df, "table7", "first_capture_mean", "imddpg", "a2maddpg")
    assert evaders["p_improvement"] == pytest.approx(0.9)
    assert evaders["verdict"] == "supported"
    # The cells themselves average the seeds that captured (n counts them).
    cell = t6[t6["algo"] == "maddpg"].iloc[0]
    assert cell["n_seeds"] == 1 and cell["mean"] == 5.0
    assert "MADDPG 9" in claims.explain(df, [])


def test_claims_data_match_the_papers_tables() -> None:
    """Every row of Tables 3, 4, 6, 7 and Exp 3 gives its three pairwise orderings, in the
    direction in which the varied side (pursuers in exp1, evaders in exp2) does better."""
    up, down = True, False
    direction = {
        ("table3", "return_pursuers"): up,
        ("table3", "return_evaders"): down,
        ("table3", "first_capture_mean"): down,
        ("table3", "first_capture_max"): down,
        ("table3", "capture_events_mean"): up,
        ("table3", "capture_events_max"): up,
        ("table4", "return_pursuers"): down,
        ("table4", "return_evaders"): up,
        ("table4", "first_capture_mean"): up,
        ("table4", "first_capture_max"): up,
        ("table4", "capture_events_mean"): down,
        ("table4", "capture_events_max"): down,
        ("table6", "success_rate_pct"): up,
        ("table6", "first_capture_mean"): down,
        ("table7", "escape_rate_pct"): up,
        ("table7", "first_capture_mean"): up,
        ("exp3", "first_capture_step"): down,
    }
    source = {
        "table3": paper.TABLE3,
        "table4": paper.TABLE4,
        "table6": paper.TABLE6,
        "table7": paper.TABLE7,
        "exp3": {"first_capture_step": paper.EXP3_STEPS},
    }
    seen: dict[tuple[str, str], set[frozenset[str]]] = {}
    for c in paper.CLAIMS:
        assert c.higher_is_better == direction[(c.table, c.row)], c
        ref = source[c.table][c.row]
        assert (c.paper_better, c.paper_worse) == (ref[c.better], ref[c.worse]), c
        assert (c.paper_better > c.paper_worse) == c.higher_is_better, c
        seen.setdefault((c.table, c.row), set()).add(frozenset((c.better, c.worse)))
    assert set(seen) == set(direction)
    for pairs in seen.values():
        assert pairs == {frozenset(p) for p in itertools.combinations(paper.ALGOS, 2)}


# ------------------------------------------------------------------------ null calibration
def _exact_verdict_rate(n: int) -> tuple[float, float]:
    """By brute force, no Monte Carlo: for every ordering of n + n distinct scores, the exact
    bootstrap distribution of P(X > Y) (all n^n resamples of each side); the verdict's
    interval excludes 0.5 when less than 2.5 % of it lies at or beyond 0.5."""
    decided, sup_p = 0, []
    orders = list(itertools.combinations(range(2 * n), n))
    for xr in orders:
        yr = [r for r in range(2 * n) if r not in xr]
        xs = np.array(list(itertools.product(xr, repeat=n)), float)
        ys = np.array(list(itertools.product(yr, repeat=n)), float)
        d = xs[:, None, :, None] - ys[None, :, None, :]
        p = (d > 0).mean(axis=(2, 3)) + 0.5 * (d == 0).mean(axis=(2, 3))
        if (p <= 0.5).mean() < 0.025:
            decided += 1
            sup_p.append(np.mean([a > b for a in xr for b in yr]))
        elif (p >= 0.5).mean() < 0.025:
            decided += 1
    return decided / len(orders), min(sup_p)


def test_null_calibration_with_three_seeds_matches_brute_force() -> None:
    rate, supported_from = _exact_verdict_rate(3)
    assert (rate, supported_from) == (0.2, pytest.approx(8 / 9))  # computed by hand above
    cal = stats.null_calibration(3, 3)
    assert cal.exact and cal.orderings == 20
    assert cal.rate == pytest.approx(rate)
    assert cal.supported_from == pytest.approx(supported_from)
    assert cal.always_above < cal.supported_from  # a sharp threshold: P ≥ 8/9
    df = pd.DataFrame({"n_better": [3] * 4, "n_worse": [3] * 4})
    text = claims._calibration_sentence(cal, df)
    assert "exactly when P(X > Y) ≥ 0.89" in text and "at most 1 of the 9 seed pairs" in text
    assert "20.0 %" in text and "0.8 of these 4 claims" in text


def test_null_calibration_with_two_seeds_all_or_nothing() -> None:
    cal = stats.null_calibration(2, 2)
    # 6 orderings; only complete separation (either way) gets a verdict: [1, 1] or [0, 0].
    assert cal.rate == pytest.approx(2 / 6) and cal.supported_from == 1.0
    text = claims._calibration_sentence(cal, pd.DataFrame({"n_better": [2], "n_worse": [2]}))
    assert "every seed of X better than every seed of Y" in text


# ------------------------------------------------------------------- performance profiles
def test_performance_profile_counts_at_least_tau() -> None:
    taus = np.array([0.0, 25.0, 50.0, 99.0, 100.0])
    res = stats.performance_profiles({"a": [0.0, 50.0, 100.0], "b": [80.0], "c": []}, taus)
    prof, lo, hi = res["a"]
    np.testing.assert_allclose(prof, [1.0, 2 / 3, 2 / 3, 1 / 3, 1 / 3])  # ≥ τ, not > τ
    assert np.all(lo <= prof) and np.all(prof <= hi)
    assert lo[0] == hi[0] == 1.0  # every resample has every seed ≥ 0
    np.testing.assert_allclose(res["b"][0], [1, 1, 1, 0, 0])
    assert np.isnan(res["b"][1]).all()  # one seed: no band
    assert "c" not in res


def test_calibration_sentences_for_other_shapes() -> None:
    df = pd.DataFrame({"n_better": [10, 10], "n_worse": [10, 10]})
    loose = stats.NullCalibration(10, 10, 0.06, 0.74, 0.78, exact=False, orderings=300)
    text = claims._calibration_sentence(loose, df)
    assert "from P(X > Y) = about 0.74" in text and "always is above 0.78" in text
    assert "estimated from 300 random orderings" in text and "about 0.1 of these 2" in text
    never = stats.NullCalibration(2, 2, 0.0, math.nan, math.nan, exact=True, orderings=6)
    assert "no ordering of the seeds gives a *supported*" in claims._calibration_sentence(never, df)
