"""`reproduce all --scale smoke` end to end, its resumption, and paired evaluation starts."""

from pathlib import Path

import numpy as np

from pursuit.cli import main
from pursuit.experiments.reproduce import reproduce

FILES = [
    "report.md",
    *(f"table{n}.{x}" for n in (3, 4, 6, 7) for x in ("md", "csv")),
    "exp3.md",
    "exp3.csv",
    *(f"fig{n}.{x}" for n in range(9, 14) for x in ("png", "pdf")),
]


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
    runs = sorted((out / "runs").iterdir())
    assert len([r for r in runs if r.is_dir()]) == 5  # MADDPG vs MADDPG trained once
    stamps = {
        p: p.stat().st_mtime_ns for r in runs if r.is_dir() for p in r.rglob("*") if p.is_file()
    }
    evals = {p: p.stat().st_mtime_ns for p in (out / "eval").rglob("*") if p.is_file()}
    res = reproduce(["all"], scale="smoke", seeds=1, out=out, log=lambda *_: None)
    assert res["failed"] == []
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # finished runs reused
    assert {p: p.stat().st_mtime_ns for p in evals} == evals  # and their evaluations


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
