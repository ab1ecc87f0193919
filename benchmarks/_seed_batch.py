"""Seed batches against single runs, side by side in one process (used by train_throughput.py).

Per algorithm pair (pursuers vs MADDPG evaders) at the paper's schedule (50 envs, batch 1024,
buffer 100,000, one round per 100 env steps, 50,000 episodes of 50 steps): a single run's
``Trainer`` and a ``BatchTrainer`` of K members, both past the warm-up, each timed on

* ``t_collect``: one vectorised collection step (act, env step, store, metrics) — per single
  run of 50 envs, per batch of K × 50 envs;
* ``t_round``: one update round (sampling every member's minibatch included).

A paper-scale run is S = 50,000 vec steps and U = 25,000 rounds, so
``T = S · t_collect + U · t_round`` (checkpoints and TensorBoard excluded; a full run measured
with ``pursuit train`` checks the estimate). The per-seed cost of a batch is T_batch / K; the
ratio printed is T_single / (T_batch / K), medians of interleaved repetitions.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

S_VEC, U_ROUNDS = 50_000, 25_000


def _run(pursuers: str, threads: int, seed: int = 0, **train: Any) -> Any:
    from pursuit.config.run import load_run

    over = {"pursuers": pursuers, "evaders": "maddpg", "train": {"threads": threads, **train}}
    return load_run("paper", overrides={**over, "train": {**over["train"], "seed": seed}})


def _warm(step: Any, update: Any, buffer_len: Any, warmup: int) -> None:
    while buffer_len() < warmup:
        step()
    update(2)


class Contender:
    """One trainer (single or batch) past its warm-up, with ``collect()`` and ``round()``."""

    def __init__(self, pursuers: str, k: int, threads: int, root: Path) -> None:
        from pursuit.training.batch import BatchTrainer
        from pursuit.training.train import Trainer

        self.k = k
        run = _run(pursuers, threads)
        if k == 1:
            t = Trainer(run, root / f"single-{pursuers}", progress=False)
            self.collect, self.update = t.collect, t.update
            self.buffer_len = lambda: len(t.buffer)
            self._close = t.close
        else:
            b = BatchTrainer(
                run, [(s, root / f"b{k}-{pursuers}-{s}") for s in range(k)], progress=False
            )
            self.collect, self.update = b.collect, b.update
            self.buffer_len = lambda: len(b.members[0].trainer.buffer)
            self._close = b.close
        _warm(self.collect, self.update, self.buffer_len, run.warmup)

    def time_collect(self, n: int) -> float:
        t0 = time.perf_counter()
        for _ in range(n):
            self.collect()
        return (time.perf_counter() - t0) / n

    def time_round(self, n: int) -> float:
        t0 = time.perf_counter()
        self.update(n)
        return (time.perf_counter() - t0) / n

    def close(self) -> None:
        self._close()


def measure(
    pairs: tuple[str, ...] = ("maddpg", "a2maddpg"),
    k: int = 10,
    threads: int = 2,
    reps: int = 5,
    steps: int = 40,
    rounds: int = 10,
) -> dict[str, Any]:
    """Per pursuer algorithm: medians of t_collect and t_round, single vs batch of ``k``,
    interleaved; the paper-scale estimates and the per-seed ratio."""
    import torch

    torch.set_flush_denormal(True)
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for p in pairs:
            single, batch = Contender(p, 1, threads, Path(tmp)), Contender(p, k, threads, Path(tmp))
            rows: dict[str, list[float]] = {
                "single_collect": [],
                "single_round": [],
                "batch_collect": [],
                "batch_round": [],
                "ratio": [],
            }
            for rep in range(reps):
                order = [("single", single), ("batch", batch)][:: 1 if rep % 2 == 0 else -1]
                got: dict[str, float] = {}
                for name, c in order:
                    got[f"{name}_collect"] = c.time_collect(steps)
                    got[f"{name}_round"] = c.time_round(rounds)
                t_single = S_VEC * got["single_collect"] + U_ROUNDS * got["single_round"]
                t_batch = S_VEC * got["batch_collect"] + U_ROUNDS * got["batch_round"]
                for key, v in got.items():
                    rows[key].append(v)
                rows["ratio"].append(t_single / (t_batch / k))
            single.close()
            batch.close()
            med = {key: float(np.median(v)) for key, v in rows.items()}
            med["single_s_per_seed"] = (
                S_VEC * med["single_collect"] + U_ROUNDS * med["single_round"]
            )
            med["batch_s_per_seed"] = (
                S_VEC * med["batch_collect"] + U_ROUNDS * med["batch_round"]
            ) / k
            med["ratio_spread"] = (float(min(rows["ratio"])), float(max(rows["ratio"])))
            out[p] = med
    torch.set_flush_denormal(False)
    return out


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--pairs", default="maddpg,a2maddpg")
    a = ap.parse_args()
    res = measure(tuple(a.pairs.split(",")), a.k, a.threads, a.reps)
    print(json.dumps(res, indent=1))
    for p, r in res.items():
        print(
            f"{p}: single {r['single_s_per_seed']:.0f} s/seed, batch K={a.k} "
            f"{r['batch_s_per_seed']:.0f} s/seed, ratio {r['ratio']:.2f}"
        )
