"""The players an evaluation suite meets (run folders or scripted names), shared by
:mod:`pursuit.experiments.robustness` and :mod:`pursuit.experiments.crossplay`.

A :class:`Contender` is one team of one command-line entry: its name as given, its
algorithm (the run's player for that team, or the scripted name), its training seed, its
training scenario and, for a run folder, the loaded policy (once).
"""

from __future__ import annotations

import contextlib
import copy
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pursuit.config import ScenarioConfig, to_dict
from pursuit.config.run import SCRIPTED
from pursuit.errors import CheckpointError, UsageError
from pursuit.policies.evaluate import scenario_with
from pursuit.policies.scripted import make_scripted
from pursuit.training.runs import RESUMABLE_CHANGES, config_diff, read_config

#: Per-evaluation summary columns (means over episodes), in file order.
METRICS = (
    "success_rate",
    "first_capture_step",
    "capture_events",
    "return_pursuers",
    "return_evaders",
    "collision_rate_pursuers",
    "collision_rate_evaders",
)


@dataclass
class Contender:
    """One team of one player given on the command line."""

    name: str  # as given: a run folder or a scripted name
    team: str  # "pursuer" | "evader"
    algorithm: str  # the run's player for ``team``, or the scripted name
    seed: int | None  # the run's training seed; None for a scripted name
    scenario: ScenarioConfig | None  # the run's training scenario
    policy: Any = field(default=None, repr=False)  # pursuit.policies.policy.Policy, lazily
    checkpoint: str = "newest"  # which checkpoint loads: load_policy's ``checkpoint``
    trained: dict[str, Any] | None = field(default=None, repr=False)  # the run's config

    def __getstate__(self) -> dict[str, Any]:
        """Pickled (for a pool worker) without the loaded policy, which reloads there."""
        return {**self.__dict__, "policy": None}

    @property
    def is_run(self) -> bool:
        return self.scenario is not None

    @property
    def learned(self) -> bool:
        """True when this team has networks (a learned team of a run folder)."""
        return self.is_run and self.load().learner.teams.get(self.team) is not None

    def load(self) -> Any:
        from pursuit.policies.policy import load_policy

        if self.policy is None:
            self.policy = load_policy(self.name, checkpoint=self.checkpoint)
        return self.policy

    def player(self, cfg: ScenarioConfig, rng: np.random.Generator) -> Any:
        """A team player for ``cfg``: a scripted name draws from ``rng`` (the evaluation's
        shared generator, as :func:`pursuit.policies.evaluate.evaluate`); a run's scripted
        team is a fresh copy of the one loaded, so every evaluation starts from its state."""
        if not self.is_run:
            return make_scripted(self.name, self.team, cfg, rng=rng)
        from pursuit.policies.policy import compatibility

        policy = self.load()
        diff = compatibility(policy.scenario, cfg)
        if diff:
            raise CheckpointError(
                f"{self.name}: trained for another scenario: "
                + ", ".join(f"{k}: {x} → {y}" for k, (x, y) in diff.items())
            )
        p = policy.team(self.team)
        return p if self.team in policy.learner.teams else copy.deepcopy(p)


#: A pool worker's loaded run folders, by name: its jobs arrive pickled, without policies.
#: (A worker lives for one evaluation; the calling process never caches.)
_LOADED: dict[str, Any] = {}


def loaded(c: Contender) -> Contender:
    """``c`` with its policy loaded: in a pool worker once per run folder, else once per
    Contender (:meth:`Contender.load`)."""
    from pursuit.experiments.parallel import in_worker

    if not c.is_run:
        return c
    if in_worker():
        if c.policy is None:
            c.policy = _LOADED.get(c.name)
        _LOADED[c.name] = c.load()
    else:
        c.load()
    return c


def contender(spec: str | Path, team: str, flag: str, checkpoint: str = "newest") -> Contender:
    """The ``team`` of ``spec`` (a scripted name or a run folder); ``flag`` names the
    command-line option in messages; a run folder's policy loads as
    :func:`pursuit.load_policy` with ``checkpoint``."""
    if str(spec) in SCRIPTED:
        return Contender(str(spec), team, str(spec), None, None)
    path = Path(spec)
    if not path.is_dir():
        from pursuit.policies.policy import not_a_player

        raise UsageError(not_a_player(flag, spec))
    run = read_config(path)
    return Contender(
        str(spec),
        team,
        run.player(team),
        run.train.seed,
        run.scenario,
        checkpoint=checkpoint,
        trained=to_dict(run),
    )


def contenders(
    specs: Sequence[str | Path], team: str, flag: str, checkpoint: str = "newest"
) -> list[Contender]:
    """:func:`contender` of each spec, duplicates dropped; an empty list is a UsageError. One
    spec given alone (a str or Path, not in a list) is one player, not its letters."""
    if isinstance(specs, (str, os.PathLike)):
        specs = [specs]
    if not specs:
        raise UsageError(f"{flag}: no players given (run folders or {', '.join(SCRIPTED)})")
    return [contender(s, team, flag, checkpoint) for s in dict.fromkeys(str(s) for s in specs)]


def common_scenario(
    players: Sequence[Contender],
    scenario: str | Path | ScenarioConfig | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> ScenarioConfig:
    """The one scenario every run folder among ``players`` was trained in (or ``scenario``
    if given, else ``paper`` for scripted players only), with ``overrides``. Runs of
    different scenarios are a UsageError naming two of them and the fields that differ."""
    runs = [c for c in players if c.scenario is not None]
    for c in runs[1:]:
        assert runs[0].scenario is not None and c.scenario is not None
        diff = config_diff(to_dict(runs[0].scenario), to_dict(c.scenario))
        if diff:
            fields = ", ".join(f"{k}: {x} vs {y}" for k, (x, y) in diff.items())
            raise UsageError(
                f"runs {runs[0].name} and {c.name} were trained in different scenarios "
                f"({fields}); evaluate them in separate calls"
            )
    first = runs[0].scenario if runs else None
    return scenario_with(scenario, overrides, lambda: first if first is not None else "paper")


#: Run-config fields in which the runs of one group may differ besides the seed: those a
#: resume may change, but the episode count (how fast, how often saved and logged).
NOT_THE_EXPERIMENT = (RESUMABLE_CHANGES - {"train.episodes"}) | {"train.seed"}


def check_seeds(players: Sequence[Contender], flag: str) -> None:
    """Refuse a group (the run folders of one algorithm, pooled into one mean and interval
    over seeds) that is not replicates of one experiment: two runs with the same training
    seed would count one replicate twice, and runs whose configurations differ in more
    than :data:`NOT_THE_EXPERIMENT` (another preset, episode count, opponent or
    hyper-parameter) are different experiments."""
    seen: dict[tuple[str, int], str] = {}
    first: dict[str, Contender] = {}
    for c in players:
        if c.seed is None:
            continue
        key = (c.algorithm, c.seed)
        if key in seen:
            raise UsageError(
                f"{flag}: {seen[key]} and {c.name} are both {c.algorithm} with training seed "
                f"{c.seed}; a group's runs must differ in seed"
            )
        seen[key] = c.name
        lead = first.setdefault(c.algorithm, c)
        diff = config_diff(lead.trained or {}, c.trained or {})
        diff = {k: v for k, v in diff.items() if k not in NOT_THE_EXPERIMENT}
        if diff:
            shown = list(diff.items())
            fields = ", ".join(f"{k}: {x} vs {y}" for k, (x, y) in shown[:4])
            more = f" and {len(shown) - 4} more" if len(shown) > 4 else ""
            raise UsageError(
                f"{flag}: {lead.name} and {c.name} are both {c.algorithm} but were trained "
                f"differently ({fields}{more}); the runs of one algorithm are pooled as seeds "
                "of one experiment: evaluate them in separate calls"
            )


def summary(rows: Mapping[str, np.ndarray]) -> dict[str, float]:
    """:data:`METRICS` of one evaluation's per-episode rows (means over its episodes; the
    first-capture step over the episodes with a capture, NaN if none)."""
    fc = np.asarray(rows["first_capture_step"], np.float64)
    return {
        "success_rate": float(np.mean(rows["success"])),
        "first_capture_step": float(fc[~np.isnan(fc)].mean()) if (~np.isnan(fc)).any() else np.nan,
        "capture_events": float(np.mean(rows["capture_events"])),
        "return_pursuers": float(np.mean(rows["return_pursuers"])),
        "return_evaders": float(np.mean(rows["return_evaders"])),
        "collision_rate_pursuers": float(np.mean(rows["collided_pursuers"])),
        "collision_rate_evaders": float(np.mean(rows["collided_evaders"])),
    }


@contextlib.contextmanager
def one_torch_thread() -> Iterator[None]:
    """Run torch on one thread inside: evaluation's matmuls are tiny ((n, 1000, 64)), and
    extra intra-op threads only spin against the env's numba threads (measured 0.2 ms vs
    4–24 ms per layer on this 2-core machine under load)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)
