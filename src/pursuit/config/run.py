"""Learner, training and run configuration (docs/spec.md §4, Table 2), frozen and validated.

A run is one scenario, one player per team (a learner or a scripted policy), the learner
hyper-parameters shared by both teams, and the training schedule. ``RunConfig`` loads from
TOML presets (``presets/runs/*.toml``) or files, with overrides, through the same
validation as the scenario: unknown keys and out-of-range values raise ``ConfigError``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pursuit.algos.variants import ALGOS
from pursuit.config.scenario import ScenarioConfig, load_scenario
from pursuit.config.schema import (
    POSITIVE,
    UNIT_OPEN_CLOSED,
    Bound,
    _deep_merge,
    build,
    preset_names,
    read_preset,
    read_toml,
    spec,
)
from pursuit.errors import ConfigError
from pursuit.policies.scripted import SCRIPTED

#: Everything that can play a team: a learning algorithm or a scripted policy.
PLAYERS: tuple[str, ...] = ALGOS + SCRIPTED


@dataclass(frozen=True)
class LearnerConfig:
    """Hyper-parameters of every learned team (Table 2 and docs/spec.md §4)."""

    actor_hidden: tuple[int, ...] = spec((64, 64), Bound(1, 4096), "actor hidden layer widths")
    critic_hidden: tuple[int, ...] = spec((64, 64), Bound(1, 4096), "critic hidden layer widths")
    activation: Literal["relu", "tanh", "elu", "leaky_relu"] = spec(
        "relu", None, "nonlinearity of the hidden layers"
    )
    layer_norm: bool = spec(False, None, "LayerNorm after each hidden layer's affine map")
    round: Literal["auto", "fused", "autograd"] = spec(
        "auto", None, "update round: fused (written out), autograd, or auto (fused if it can)"
    )
    actor_lr: float = spec(0.01, Bound(0.0, 10.0, lo_open=True), "Adam learning rate, actor")
    critic_lr: float = spec(0.01, Bound(0.0, 10.0, lo_open=True), "Adam learning rate, critic")
    gamma: float = spec(0.95, UNIT_OPEN_CLOSED, "discount factor γ")
    tau: float = spec(0.01, UNIT_OPEN_CLOSED, "soft target update rate τ")
    grad_clip: Literal["per_tensor", "global"] = spec(
        "per_tensor", None, "clip each parameter tensor (openai/maddpg) or each agent's network"
    )
    grad_clip_norm: float = spec(0.5, POSITIVE, "gradient-norm bound of the clip")
    action_reg: float = spec(1e-3, Bound(0.0, None), "penalty on the actor's pre-tanh output²")
    exploration_std: float = spec(0.1, Bound(0.0, None), "Gaussian action noise σ")
    scale_obs: bool = spec(True, None, "scale observations by arena half-size, v_max and L")
    attack_candidates: int = spec(8, Bound(1, 1024), "state attack: noisy copies N_a")
    attack_std: float = spec(0.05, Bound(0.0, None), "state attack (and obs noise): σ_s, scaled")
    adv_eps_teammates: float = spec(0.01, Bound(0.0, None), "adversarial step ε for teammates")
    adv_eps_opponents: float = spec(0.01, Bound(0.0, None), "adversarial step ε for opponents")
    adv_targets: Literal["all", "teammates", "opponents"] = spec("all", None, "whom to perturb")

    def __post_init__(self) -> None:
        from pursuit.algos.capabilities import choose_round

        try:
            choose_round(self)  # refuses round = "fused" for a network it cannot compute
        except ConfigError as exc:
            raise ConfigError(exc.path.removeprefix("learner."), exc.message) from None


@dataclass(frozen=True)
class TrainConfig:
    """The schedule: docs/spec.md §4's openai/maddpg cadence by default.

    The ``num_envs`` envs play their episodes side by side and a run stops at the first
    vectorised step by which ``episodes`` have finished. With fixed-length episodes (the
    default: no ``terminate_on_*``) they all end together, so a run trains exactly
    ``episodes`` when it is a multiple of ``num_envs``, and the next multiple otherwise;
    with episodes that end early it may train up to ``num_envs - 1`` more. ``num_envs``
    above ``episodes`` is refused.
    """

    episodes: int = spec(50_000, Bound(1, 10**9), "episodes to train")
    num_envs: int = spec(
        50, Bound(1, 65_536), "parallel envs, at most episodes; lockstep (see TrainConfig)"
    )
    seed: int = spec(0, Bound(0, 2**63 - 1), "run seed; every generator derives from it")
    buffer_size: int = spec(100_000, Bound(1, 10**9), "replay capacity, joint transitions")
    batch_size: int = spec(1024, Bound(1, 10**7), "minibatch size")
    update_every: int = spec(100, Bound(1, 10**9), "env steps (over all envs) per update round")
    warmup: int | None = spec(
        None, Bound(1, 10**10), "transitions before updates (None: batch × T)"
    )
    checkpoint_every: int = spec(1000, Bound(1, 10**9), "episodes between checkpoints")
    keep_checkpoints: int = spec(2, Bound(1, 1000), "checkpoints kept on disk")
    log_every: int = spec(100, Bound(1, 10**9), "episodes between TensorBoard/progress updates")
    device: str = spec("cpu", None, "torch device: cpu, cuda, cuda:1, …")
    threads: int = spec(
        0, Bound(0, 1024), "torch CPU threads (0: $OMP_NUM_THREADS if set, else every usable core)"
    )

    def __post_init__(self) -> None:
        if self.num_envs > self.episodes:
            raise ConfigError(
                "num_envs",
                f"{self.num_envs} exceeds train.episodes {self.episodes} (each env plays at "
                f"least one episode); allowed [1, train.episodes] = [1, {self.episodes}]",
            )
        if self.batch_size > self.buffer_size:
            raise ConfigError(
                "batch_size",
                f"{self.batch_size} exceeds buffer_size {self.buffer_size}; "
                "allowed [1, buffer_size]",
            )
        if self.warmup is not None and self.warmup > self.buffer_size:
            raise ConfigError("warmup", f"{self.warmup} exceeds buffer_size {self.buffer_size}")
        if self.warmup is not None and self.warmup < self.batch_size:
            raise ConfigError("warmup", f"{self.warmup} is below batch_size {self.batch_size}")
        dev = self.device
        if not re.fullmatch(r"cpu|mps|cuda(:\d+)?", dev):
            raise ConfigError("device", f"{dev!r} is not a torch device; use cpu, cuda or cuda:N")


@dataclass(frozen=True)
class RunConfig:
    """One training run: world, players, learner, schedule."""

    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    pursuers: str = spec("maddpg", None, "algorithm or scripted policy", choices=PLAYERS)
    evaders: str = spec("maddpg", None, "algorithm or scripted policy", choices=PLAYERS)
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def __post_init__(self) -> None:
        warm = self.warmup
        if warm > self.train.buffer_size:
            raise ConfigError(
                "train.warmup",
                f"batch × T = {warm} exceeds buffer_size {self.train.buffer_size}; "
                "set train.warmup",
            )

    @property
    def warmup(self) -> int:
        """Transitions in the buffer before the first update (openai: batch × T)."""
        t = self.train
        return t.warmup if t.warmup is not None else t.batch_size * self.scenario.max_steps

    def player(self, team: str) -> str:
        return self.pursuers if team == "pursuer" else self.evaders


def run_preset_names() -> list[str]:
    return preset_names("presets/runs")


def load_run(
    preset: str | None = "paper",
    config_file: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> RunConfig:
    """Resolve a run config: preset, then a TOML file, then overrides (each deeper wins).

    The scenario table may name a scenario preset: ``scenario = "exp3"`` or
    ``[scenario] preset = "exp3"`` plus fields.
    """
    data: dict[str, Any] = read_preset(preset, "presets/runs", "preset") if preset else {}
    if config_file is not None:
        data = _deep_merge(data, read_toml(config_file))
    data = _deep_merge(data, dict(overrides or {}))
    scen = data.pop("scenario", {})
    if isinstance(scen, str):
        scen = {"preset": scen}
    scen = dict(scen)
    base = scen.pop("preset", "paper")
    scenario = _scenario(base, scen)
    return build(RunConfig, {**data, "scenario": scenario})


def _scenario(base: str, fields: dict[str, Any]) -> ScenarioConfig:
    try:
        return load_scenario(base, **fields)
    except ConfigError as exc:
        path = "preset" if exc.path == "scenario" else exc.path  # an unknown preset name
        raise ConfigError(f"scenario.{path}" if path else "scenario", exc.message) from None


#: The most seeds one batch (or one ``--seeds`` list) may hold.
MAX_SEEDS = 1024


def parse_seeds(text: str, what: str = "--seeds") -> list[int]:
    """Seeds from ``"0-9"``, ``"0,3,7"`` or ``"0-4,8"`` (ranges inclusive), in the order given.

    Empty lists, malformed parts, negative or too large seeds, reversed ranges, duplicates
    and more than :data:`MAX_SEEDS` seeds are a ConfigError naming the problem.
    """
    seeds: list[int] = []
    parts = [p.strip() for p in str(text).split(",")]
    if not any(parts):
        raise ConfigError(what, f"{text!r} names no seed; give e.g. 0-9 or 0,3,7")
    for part in parts:
        if part.startswith("-"):
            raise ConfigError(what, f"{part!r}: seeds are never negative; allowed [0, 2^63 - 1]")
        lo_s, dash, hi_s = part.partition("-")
        try:
            lo = int(lo_s)
            hi = int(hi_s) if dash else lo
        except ValueError:
            raise ConfigError(
                what, f"{part!r} in {text!r} is not a seed or a range (e.g. 0-9, or 0,3,7)"
            ) from None
        if hi < lo:
            raise ConfigError(what, f"{part!r}: a range runs from low to high (e.g. 0-9)")
        if hi > 2**63 - 1 or hi - lo + 1 + len(seeds) > MAX_SEEDS:
            raise ConfigError(what, f"{text!r}: at most {MAX_SEEDS} seeds in [0, 2^63 - 1]")
        seeds.extend(range(lo, hi + 1))
    dup = sorted({s for s in seeds if seeds.count(s) > 1})
    if dup:
        raise ConfigError(what, f"{text!r} repeats seed(s) {', '.join(map(str, dup))}")
    return seeds
