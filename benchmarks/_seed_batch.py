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

**Matmul floor.** Every matrix product of one round (``torch.mm``/``bmm``/``baddbmm`` and their
in-place forms, recorded at the ATen level by :class:`MatmulRecorder` with their shapes and
strides) is then timed *on its own*, repeated on the same inputs (warm caches, no other op in
between): the sum, ``t_mm``, is what the round's arithmetic costs at this machine's BLAS speed
for these shapes, with every other op free. ``floor_s_per_seed = (S · t_collect + U · t_mm) / K``
is then a lower bound on the per-seed cost any implementation of the same round (same FLOPs,
fp32, this BLAS) can reach, collection included as measured.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

S_VEC, U_ROUNDS = 50_000, 25_000


class MatmulRecorder:
    """A dispatch mode recording every matrix product run under it: ``calls`` holds, per
    product, the ATen op, each argument (a tensor as (shape, stride, dtype), anything else as
    is) and the keyword arguments; ``ops`` counts every ATen op seen."""

    def __init__(self) -> None:
        import torch
        from torch.utils._python_dispatch import TorchDispatchMode

        aten = torch.ops.aten
        products = {
            aten.mm.default, aten.addmm.default, aten.addmm_.default,
            aten.bmm.default, aten.baddbmm.default, aten.baddbmm_.default,
        }  # fmt: skip
        rec = self

        class _Mode(TorchDispatchMode):
            def __torch_dispatch__(self, func: Any, types: Any, args: Any = (), kwargs: Any = None) -> Any:  # fmt: skip  # noqa: E501
                kwargs = kwargs or {}
                rec.ops += 1
                if func in products:
                    spec = [
                        (tuple(a.shape), a.stride(), a.dtype) if isinstance(a, torch.Tensor) else a
                        for a in args
                    ]
                    rec.calls.append((func, spec, dict(kwargs)))
                return func(*args, **kwargs)

        self.calls: list[tuple[Any, list[Any], dict[str, Any]]] = []
        self.ops = 0
        self.mode = _Mode()

    def __enter__(self) -> MatmulRecorder:
        self.mode.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.mode.__exit__(*exc)

    @staticmethod
    def flops(call: tuple[Any, list[Any], dict[str, Any]]) -> int:
        """2 · m · k · n (times the batch of matrices) of one recorded product."""
        _, spec, _ = call
        shapes = [a[0] for a in spec if isinstance(a, tuple)]
        a, b = shapes[-2:]  # (…, m, k) x (…, k, n); addmm/baddbmm lead with the added term
        batch = a[0] if len(a) == 3 else 1
        return 2 * batch * a[-2] * a[-1] * b[-1]

    def time_alone(self, reps: int = 30) -> float:
        """Seconds the recorded products take, each timed on its own: the median of ``reps``
        back-to-back runs on one set of random inputs of the recorded shapes and strides,
        summed over the products."""
        import torch

        total = 0.0
        for func, spec, kw in self.calls:
            args = [
                torch.empty_strided(a[0], a[1], dtype=a[2]).normal_() if isinstance(a, tuple) else a
                for a in spec
            ]
            for _ in range(3):
                func(*args, **kw)
            ts = []
            for _ in range(reps):
                t0 = time.perf_counter()
                func(*args, **kw)
                ts.append(time.perf_counter() - t0)
            total += float(np.median(ts))
        return total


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

    def __init__(
        self, pursuers: str, k: int, threads: int, root: Path, chunk: int | None = None
    ) -> None:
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
            members = [(s, root / f"b{k}-{pursuers}-{s}") for s in range(k)]
            b = BatchTrainer(run, members, progress=False, chunk=chunk)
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

    def matmuls(self) -> MatmulRecorder:
        """The matrix products of one update round (sampling included, as ``round`` times it)."""
        with MatmulRecorder() as rec:
            self.update(1)
        return rec

    def close(self) -> None:
        self._close()


def measure(
    pairs: tuple[str, ...] = ("maddpg", "a2maddpg"),
    k: int = 10,
    threads: int = 2,
    reps: int = 5,
    steps: int = 40,
    rounds: int = 10,
    chunks: tuple[int | None, ...] = (None,),
) -> dict[str, Any]:
    """Per pursuer algorithm: medians of t_collect and t_round, single vs batches of ``k``
    (one per entry of ``chunks``: members per update round, ``None`` = the default),
    interleaved in an order reversed every repetition; the paper-scale estimates and the
    per-seed ratio single / batch for each chunking; per contender its round's matmul floor
    (``<name>_matmul_s`` per round, ``<name>_gflop`` per round and ``<name>_floor_s_per_seed``;
    see the module docstring)."""
    import torch

    torch.set_flush_denormal(True)
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for p in pairs:
            cs: dict[str, Contender] = {"single": Contender(p, 1, threads, Path(tmp))}
            for ch in chunks:
                name = f"batch_chunk{'default' if ch is None else ch}"
                cs[name] = Contender(p, k, threads, Path(tmp) / name, chunk=ch)
            rows: dict[str, list[float]] = {}
            for rep in range(reps):
                order = list(cs.items())[:: 1 if rep % 2 == 0 else -1]
                per_seed: dict[str, float] = {}
                for name, c in order:
                    n_r = rounds if c.k == 1 else max(2, 3 * rounds // c.k)
                    t_c, t_r = c.time_collect(steps), c.time_round(n_r)
                    rows.setdefault(f"{name}_collect", []).append(t_c)
                    rows.setdefault(f"{name}_round", []).append(t_r)
                    per_seed[name] = (S_VEC * t_c + U_ROUNDS * t_r) / c.k
                for name, v in per_seed.items():
                    rows.setdefault(f"{name}_s_per_seed", []).append(v)
                    if name != "single":
                        rows.setdefault(f"ratio_{name}", []).append(per_seed["single"] / v)
            floors: dict[str, float] = {}
            for name, c in cs.items():
                rec = c.matmuls()
                floors[f"{name}_matmul_s"] = rec.time_alone()
                floors[f"{name}_gflop"] = sum(map(rec.flops, rec.calls)) / 1e9
            for c in cs.values():
                c.close()
            med: dict[str, Any] = {key: float(np.median(v)) for key, v in rows.items()}
            for name, c in cs.items():
                med.update({key: v for key, v in floors.items() if key.startswith(f"{name}_")})
                t_mm = floors[f"{name}_matmul_s"]
                med[f"{name}_floor_s_per_seed"] = (
                    S_VEC * med[f"{name}_collect"] + U_ROUNDS * t_mm
                ) / c.k
            for key, v in rows.items():
                if key.startswith("ratio_"):
                    med[f"{key}_spread"] = (float(min(v)), float(max(v)))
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
    ap.add_argument("--chunks", default="default", help="comma list: default or members/round")
    a = ap.parse_args()
    chunks = tuple(None if c == "default" else int(c) for c in a.chunks.split(","))
    res = measure(tuple(a.pairs.split(",")), a.k, a.threads, a.reps, chunks=chunks)
    print(json.dumps(res, indent=1))
    for p, r in res.items():
        for key in r:
            if key.startswith("ratio_") and not key.endswith("_spread"):
                name = key.removeprefix("ratio_")
                print(
                    f"{p}: single {r['single_s_per_seed']:.0f} s/seed, {name} K={a.k} "
                    f"{r[f'{name}_s_per_seed']:.0f} s/seed, ratio {r[key]:.2f}; "
                    f"matmul floor {r[f'{name}_floor_s_per_seed']:.0f} s/seed"
                )
