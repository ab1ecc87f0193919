"""examples/pool_robustness.py: two reproductions' robustness suites pooled over their seeds."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pursuit.experiments import stats

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"


def _example():
    spec = importlib.util.spec_from_file_location(
        "pool_example", ROOT / "examples" / "pool_robustness.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _seeds(folder: Path, algo: str, family: str, level: float) -> list[float]:
    """One learner's per-seed success rates at one level, read straight from the CSV."""
    df = pd.read_csv(folder / "eval" / "robust" / "pursuers.csv")
    df = df[df["run"].str.startswith(f"runs/p-{algo}_e-maddpg_s")]
    sub = df[(df["family"] == family) & df["variant"].isna() & np.isclose(df["level"], level)]
    return sub["success_rate"].tolist()


def test_pooled_comparisons_read_every_seed_of_both_folders(capsys) -> None:
    ex = _example()
    a, b = RESULTS / "paper", RESULTS / "paper-recheck"
    assert ex.main([str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "{'a2maddpg': 20, 'imddpg': 20, 'maddpg': 20}" in out
    levels = out.split("Does it degrade less?")[0].splitlines()
    rows = [r for r in levels if r.startswith("| ") and "> " in r and "measure" not in r]
    assert rows and all("| 20 / 20 |" in r for r in rows)
    # the pooled P(A2 > MADDPG) under the strongest observation noise is the bootstrap of both
    # folders' seeds together
    x = _seeds(a, "a2maddpg", "obs_noise", 1.0) + _seeds(b, "a2maddpg", "obs_noise", 1.0)
    y = _seeds(a, "maddpg", "obs_noise", 1.0) + _seeds(b, "maddpg", "obs_noise", 1.0)
    assert len(x) == len(y) == 20
    (imp,) = stats.improvements([(np.asarray(x), np.asarray(y))])
    want = f"| obs_noise 1 | a2maddpg > maddpg | {stats.fmt_ci(imp.p, imp.lo, imp.hi, 2)} |"
    assert want in out
    # and whether a learner degrades less: each pooled seed's change from its own clean row
    block = out.split("Does it degrade less?")[1]
    line = next(r for r in block.splitlines() if r.startswith("| obs_noise 1 |"))
    assert line.count(" 20/20") == 3 and "(n=20)" in line


def test_one_folder_twice_or_no_reproduction_is_refused(tmp_path) -> None:
    ex = _example()
    paper = str(RESULTS / "paper")
    with pytest.raises(SystemExit, match="same folder twice"):
        ex.main([paper, paper])
    with pytest.raises(SystemExit, match=r"no reproduce\.json"):
        ex.main([paper, str(tmp_path)])
    with pytest.raises(SystemExit, match=r"different scales \['paper', 'quick'\]"):
        ex.main([paper, str(RESULTS / "recheck")])
    (tmp_path / "reproduce.json").write_text('{"scale": "paper"}')
    with pytest.raises(SystemExit, match=r"no eval/robust/pursuers\.csv"):
        ex.main([paper, str(tmp_path)])


def test_ablation_pools_the_variants_and_asks_their_questions(tmp_path, capsys) -> None:
    ex = _example()
    a, b = RESULTS / "paper", tmp_path / "b"
    # a second folder: the recheck's learners, plus one sensitivity run of the state attack
    # (tagged "_sig0.1_"), which is not the variant at its default strength
    (b / "eval" / "robust").mkdir(parents=True)
    (b / "reproduce.json").write_text('{"scale": "paper"}')
    df = pd.read_csv(RESULTS / "paper-recheck" / "eval" / "robust" / "pursuers.csv")
    sa = pd.read_csv(a / "eval" / "robust" / "pursuers.csv")
    sa = sa[sa["run"] == "runs/p-a2maddpg-sa_e-maddpg_s0"].copy()
    sa["run"] = "runs/p-a2maddpg-sa_e-maddpg_sig0.1_s0"
    pd.concat([df, sa]).to_csv(b / "eval" / "robust" / "pursuers.csv", index=False)
    assert ex.main([str(a), str(b), "--ablation"]) == 0
    out = capsys.readouterr().out
    seeds = (
        "{'a2maddpg': 20, 'a2maddpg-al': 10, 'a2maddpg-sa': 10, 'maddpg': 20, 'maddpg-noise': 10}"
    )
    assert seeds in out
    assert "imddpg" not in out
    for x, y in ex.ABLATION_PAIRS:
        assert f"| clean | {x} > {y} |" in out
    # the state attack against plain noise: the committed folder's ten seeds of each
    x = _seeds(a, "a2maddpg-sa", "obs_noise", 1.0)
    y = _seeds(a, "maddpg-noise", "obs_noise", 1.0)
    assert len(x) == len(y) == 10
    (imp,) = stats.improvements([(np.asarray(x), np.asarray(y))])
    want = (
        f"| obs_noise 1 | a2maddpg-sa > maddpg-noise | {stats.fmt_ci(imp.p, imp.lo, imp.hi, 2)} |"
    )
    assert want in out
    with pytest.raises(SystemExit, match="ablation trains pursuers only"):
        ex.main([str(a), str(b), "--ablation", "--side", "evaders"])
