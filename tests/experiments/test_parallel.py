"""``ordered_map``: results in submission order whatever order the jobs finish in, every job
reported once as it finishes, a job's error raised whole in the caller, bad ``workers``
values refused naming the flag."""

from __future__ import annotations

import time

import numpy as np
import pytest

from pursuit.errors import ConfigError, UsageError
from pursuit.experiments.parallel import check_workers, in_worker, ordered_map


def _slow(x: float) -> tuple[float, bool]:
    time.sleep(x)
    return x, in_worker()


def _fails(x: int) -> int:
    if x == 1:
        raise ConfigError("robustness.shift.x", "unknown field")
    return x


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_results_come_in_submission_order(workers: int) -> None:
    items = [0.6, 0.0, 0.3, 0.0, 0.1]  # later jobs finish first on several workers
    seen: list[float] = []
    got = ordered_map(_slow, items, workers, done=seen.append)
    assert [x for x, _ in got] == items
    assert all(w == (workers > 1) for _, w in got)  # one worker: no pool at all
    assert sorted(seen) == sorted(items)
    if workers > 1:
        assert seen != items  # completion order differed, so the order was restored


@pytest.mark.parametrize("workers", [1, 2])
def test_a_jobs_error_reaches_the_caller_whole(workers: int) -> None:
    with pytest.raises(ConfigError) as info:
        ordered_map(_fails, [0, 1, 2], workers)
    assert (info.value.path, info.value.message) == ("robustness.shift.x", "unknown field")


@pytest.mark.parametrize("bad", [0, -2, 1025, 1.5, True, "2", np.bool_(True), np.int64(0)])
def test_bad_workers_name_the_flag_value_and_range(bad: object) -> None:
    with pytest.raises(UsageError, match=r"--workers: .* out of range; allowed \[1, 1024\]"):
        check_workers(bad)
    with pytest.raises(UsageError, match="--workers"):
        ordered_map(_fails, [0], bad)  # type: ignore[arg-type]


def test_no_workers_means_every_core() -> None:
    assert check_workers(None) >= 1 and check_workers(4) == 4


def test_a_numpy_worker_count_is_a_plain_int() -> None:
    assert check_workers(np.int64(3)) == 3 and type(check_workers(np.int32(3))) is int


def test_a_reproduction_starts_a_pool_only_for_work_that_pays_for_it() -> None:
    from pursuit.experiments.evaluations import POOL_MIN_EPISODES, pool_size

    assert pool_size(2, 6 * 42 * 100) == 1  # the smoke suite: workers would cost more
    assert pool_size(2, 30 * 42 * 1000) == 2  # the quick / paper suite
    assert pool_size(8, 2 * POOL_MIN_EPISODES + 1) == 2  # never a worker with too little
    assert pool_size(1, 10**9) == 1
    with pytest.raises(UsageError, match="--workers: 0"):
        pool_size(0, 10**9)
