"""The benchmark scripts' own arithmetic: what the README's figures are computed from.

``benchmarks/_seed_batch.py`` bounds a seed batch's per-seed cost below by timing the matrix
products of one update round on their own (its matmul floor). The floor is only a bound if
the recorder sees every product of the round: these tests hold the recorded FLOPs to the hand
counts of ``benchmarks/train_throughput.py`` (torch's FLOP counter, and the hand count of the
autograd round, which does more) and a batch's to K times one run's.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


@pytest.fixture(scope="module")
def seed_batch():
    sys.path.insert(0, str(BENCH))
    try:
        import _seed_batch
        import train_throughput

        yield _seed_batch, train_throughput
    finally:
        sys.path.remove(str(BENCH))


def test_the_recorder_sees_every_matmul_of_a_maddpg_round(seed_batch, tmp_path: Path) -> None:
    sb, tt = seed_batch
    c = sb.Contender("maddpg", 1, threads=1, root=tmp_path)
    try:
        rec = c.matmuls()
        flop_counter, _ = tt.count_flops(lambda: c.update(1))
        cfg = sb._run("maddpg", 1).scenario
    finally:
        c.close()
    counted = sum(map(rec.flops, rec.calls))
    # torch's counter has no rule for the in-place baddbmm_ (the fused round's rank-2
    # corrections of a critic's first layer by its own or the adversarial action)
    in_place = [c for c in rec.calls if c[0].__name__ == "baddbmm_.default"]
    assert in_place
    assert counted == flop_counter + sum(map(rec.flops, in_place))
    # the hand count is of the autograd round, which back-propagates the critics' whole first
    # layer for the actor step (the fused round only its action columns): an upper bound
    hand = tt.analytic_maddpg_flops(cfg.pursuer_obs_dim, cfg.num_agents)["total"]
    assert 0.9 * hand < counted < hand
    assert rec.ops > len(rec.calls) > 20  # products are a small part of a round's ops


def test_a_batch_round_multiplies_one_run_s_matmuls_by_its_members(
    seed_batch, tmp_path: Path
) -> None:
    sb, _ = seed_batch
    got = {}
    for k in (1, 3):
        c = sb.Contender("a2maddpg", k, threads=1, root=tmp_path / str(k))
        try:
            rec = c.matmuls()
        finally:
            c.close()
        got[k] = sum(map(rec.flops, rec.calls))
    assert got[3] == 3 * got[1]


def test_matmuls_are_timed_on_inputs_of_the_recorded_layout(seed_batch) -> None:
    import torch

    sb, _ = seed_batch
    a, b = torch.randn(3, 8, 5), torch.randn(3, 4, 5).transpose(1, 2)  # b strided
    with sb.MatmulRecorder() as rec:
        torch.bmm(a, b).relu_()
        torch.baddbmm(torch.zeros(3, 8, 1), a, b)
    assert [c[0].__name__ for c in rec.calls] == ["bmm.default", "baddbmm.default"]
    assert rec.calls[0][1][1] == ((3, 5, 4), (20, 1, 5), torch.float32)
    assert rec.flops(rec.calls[0]) == rec.flops(rec.calls[1]) == 2 * 3 * 8 * 5 * 4
    assert rec.ops == 4  # bmm, relu_, zeros, baddbmm
    assert rec.time_alone(reps=2) > 0
