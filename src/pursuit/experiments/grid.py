"""The experiment grid of docs/spec.md §6 and the scales it runs at."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from pursuit.config.run import RunConfig, load_run
from pursuit.experiments.paper import ALGOS
from pursuit.experiments.sweep import RunSpec

Scale = Literal["smoke", "quick", "paper"]
SCALES: tuple[str, ...] = ("smoke", "quick", "paper")


@dataclass(frozen=True)
class ScaleSpec:
    """How big a reproduction is: training schedule overrides and evaluation sizes."""

    train: dict[str, Any]
    eval_episodes: int
    table_window: float  # fraction of the last episodes the training tables average over
    smooth: int  # episodes in the moving average of the training curves


SCALE_SPECS: dict[str, ScaleSpec] = {
    # About a minute for `all` on 2 cores: it shows the pipeline, not learning.
    "smoke": ScaleSpec(
        {
            "episodes": 150,
            "num_envs": 25,
            "batch_size": 64,
            "buffer_size": 5000,
            "warmup": 500,
            "checkpoint_every": 75,
            "log_every": 25,
        },
        100,
        0.2,
        25,
    ),
    # Well under an hour for `all` with 3 seeds on 2 cores; Table 2 hyper-parameters.
    "quick": ScaleSpec(
        {
            "episodes": 10_000,
            "num_envs": 50,
            "batch_size": 1024,
            "buffer_size": 100_000,
            "checkpoint_every": 1000,
            "log_every": 100,
        },
        1000,
        0.2,
        500,
    ),
    # The paper: 50,000 episodes; the tables average the last 10,000 (docs/spec.md §5).
    "paper": ScaleSpec(
        {
            "episodes": 50_000,
            "num_envs": 50,
            "batch_size": 1024,
            "buffer_size": 100_000,
            "checkpoint_every": 1000,
            "log_every": 500,
        },
        1000,
        0.2,
        1000,
    ),
}


def run_name(pursuers: str, evaders: str, seed: int) -> str:
    return f"p-{pursuers}_e-{evaders}_s{seed}"


def exp_pairs(exp: str) -> list[tuple[str, str]]:
    """(pursuers, evaders) trained by exp1 or exp2."""
    if exp == "exp1":
        return [(a, "maddpg") for a in ALGOS]
    if exp == "exp2":
        return [("maddpg", a) for a in ALGOS]
    raise ValueError(exp)


def training_specs(
    exps: list[str], scale: str, seeds: list[int], device: str = "cpu"
) -> list[RunSpec]:
    """Every run the requested experiments need, each once (MADDPG vs MADDPG is shared)."""
    pairs: list[tuple[str, str]] = []
    for exp in exps:
        for pair in exp_pairs(exp):
            if pair not in pairs:
                pairs.append(pair)
    specs = []
    for p, e in pairs:
        for s in seeds:
            run = make_run(p, e, s, scale, device)
            specs.append(RunSpec(run_name(p, e, s), run))
    return specs


def make_run(pursuers: str, evaders: str, seed: int, scale: str, device: str = "cpu") -> RunConfig:
    train = {**SCALE_SPECS[scale].train, "seed": seed, "device": device}
    return load_run("paper", overrides={"pursuers": pursuers, "evaders": evaders, "train": train})
