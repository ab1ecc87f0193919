"""The experiment grid of docs/spec.md §6 and the scales it runs at."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from pursuit.algos.variants import ABLATION_ALGOS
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


@dataclass(frozen=True)
class Cell:
    """One trained configuration of the grid (all its seeds): the two players, a ``tag`` for
    anything changed beyond them, and those changes as run-config overrides."""

    pursuers: str
    evaders: str
    tag: str = ""
    overrides: tuple[tuple[str, Any], ...] = ()  # (dotted key, value) pairs

    def name(self, seed: int) -> str:
        return run_name(self.pursuers, self.evaders, seed, self.tag)

    def nested(self) -> dict[str, Any]:
        """The overrides as the nested mapping ``load_run`` takes."""
        out: dict[str, Any] = {}
        for key, value in self.overrides:
            node = out
            *parents, leaf = key.split(".")
            for part in parents:
                node = node.setdefault(part, {})
            node[leaf] = value
        return out


def run_name(pursuers: str, evaders: str, seed: int, tag: str = "") -> str:
    return f"p-{pursuers}_e-{evaders}{'_' + tag if tag else ''}_s{seed}"


#: The sensitivity sweeps of issue 12 §3: each part of A2-MADDPG alone, at other strengths
#: (the defaults, ε = 0.01 and σ_s = 0.05, are the ablation's own cells).
SENSITIVITY_EPS = (0.001, 0.05, 0.1)
SENSITIVITY_SIGMA = (0.01, 0.1)
#: The readings the paper leaves open (issue 12 §4): its literal episode end, and β3 = 0.1.
READINGS: dict[str, tuple[tuple[str, Any], ...]] = {
    "literal": (
        ("scenario.terminate_on_capture", True),
        ("scenario.terminate_on_collision", True),
    ),
    "beta3": (("scenario.reward.beta3", 0.1),),
}


def cells(exp: str) -> list[Cell]:
    """The trained cells of a training experiment (exp1, exp2, ablation, readings)."""
    if exp == "exp1":
        return [Cell(a, "maddpg") for a in ALGOS]
    if exp == "exp2":
        return [Cell("maddpg", a) for a in ALGOS]
    if exp == "ablation":
        eps = [
            Cell(
                "a2maddpg-al",
                "maddpg",
                f"eps{e:g}",
                (("learner.adv_eps_teammates", e), ("learner.adv_eps_opponents", e)),
            )
            for e in SENSITIVITY_EPS
        ]
        sig = [
            Cell("a2maddpg-sa", "maddpg", f"sig{v:g}", (("learner.attack_std", v),))
            for v in SENSITIVITY_SIGMA
        ]
        return [Cell(a, "maddpg") for a in ABLATION_ALGOS] + eps + sig
    if exp == "readings":
        return [Cell(a, "maddpg", f"r-{r}", ov) for r, ov in READINGS.items() for a in ALGOS]
    raise ValueError(exp)


def exp_pairs(exp: str) -> list[tuple[str, str]]:
    """(pursuers, evaders) trained by exp1 or exp2."""
    return [(c.pursuers, c.evaders) for c in cells(exp)]


def training_specs(
    exps: list[str], scale: str, seeds: list[int], device: str = "cpu"
) -> list[RunSpec]:
    """Every run the requested training experiments need, each once (MADDPG vs MADDPG, and
    the exp1 cells the ablation reuses, are shared)."""
    unique: dict[str, Cell] = {}
    for exp in exps:
        for cell in cells(exp):
            unique.setdefault(cell.name(0), cell)
    return [
        RunSpec(cell.name(s), make_run(cell, s, scale, device))
        for cell in unique.values()
        for s in seeds
    ]


def make_run(cell: Cell, seed: int, scale: str, device: str = "cpu") -> RunConfig:
    from pursuit.config.schema import _deep_merge

    train = {**SCALE_SPECS[scale].train, "seed": seed, "device": device}
    over = _deep_merge(
        {"pursuers": cell.pursuers, "evaders": cell.evaders, "train": train}, cell.nested()
    )
    return load_run("paper", overrides=over)
