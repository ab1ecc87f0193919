"""``pursuit robustness``: trained policies under test-time perturbation (issue 12 §1).

Every run of ``runs`` plays its team (``side``) against ``opponent`` on the paired starts
of :func:`pursuit.policies.evaluate.play` (episode k = env index k of ``seed``) once
unperturbed ("clean") and once per family and level; only that team is perturbed
(:mod:`pursuit.policies.perturb`), except ``shift``, which changes the world of both
sides (``obstacle_speed``, ``num_obstacles``, ``evader.max_speed`` by default; observation
sizes unchanged, each policy keeps its training-time observation scaling). Runs of one
algorithm with different seeds form one curve; every level-0 row equals the clean one.

The evaluation writes nothing but rows (:func:`evaluate_robustness` → a DataFrame, stored
as ``robustness.csv``); the table and figure are pure functions of those rows
(:mod:`pursuit.experiments.robustness_view`), so ``pursuit report`` rebuilds them.
"""

from __future__ import annotations

import difflib
import types
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, NamedTuple, get_args

import pandas as pd

from pursuit.config import NONNEG, POSITIVE, Bound, ScenarioConfig, build, load_scenario, read_toml
from pursuit.config.schema import _deep_merge, spec
from pursuit.errors import ConfigError, UsageError
from pursuit.experiments.parallel import check_workers, ordered_map
from pursuit.experiments.players import (
    METRICS,
    Contender,
    check_seeds,
    common_scenario,
    contender,
    contenders,
    loaded,
    one_torch_thread,
    summary,
)
from pursuit.policies.evaluate import check_episodes
from pursuit.policies.perturb import ATTACKS, PGD_KINDS, Perturbation, WhiteBox, generators
from pursuit.seeding import check_seed

Family = Literal[
    "obs_noise", "ray_noise", "ray_dropout", "action_noise", "attack_sample", "attack_pgd", "shift"
]
FAMILIES: tuple[str, ...] = get_args(Family)
SIDES = {"pursuers": "pursuer", "evaders": "evader", "pursuer": "pursuer", "evader": "evader"}
#: Columns of ``robustness.csv``, in file order.
COLUMNS = (
    "family",
    "variant",
    "level",
    "algorithm",
    "seed",
    "run",
    "side",
    "opponent",
    "episodes",
    *METRICS,
    "worst_of",
)
#: Scenario fields a shift may not change: they set the observation's size.
FIXED_BY_OBS = ("num_pursuers", "num_evaders", "sensor_rays")
DEFAULT_SHIFT = types.MappingProxyType(
    {
        "obstacle_speed": (0.0, 0.05, 0.1),
        "num_obstacles": (2.0, 4.0, 6.0),
        "evader.max_speed": (1.3, 1.5),
    }
)


@dataclass(frozen=True)
class RobustnessConfig:
    """The ``[robustness]`` table: which families run, at which levels, and the attacks'
    settings. Each level list is swept in its order."""

    families: tuple[Family, ...] = spec(FAMILIES, None, "families to run (default: all)")
    obs_noise: tuple[float, ...] = spec(
        (0.0, 0.1, 0.25, 0.5, 1.0), NONNEG, "σ on velocities (km/s) and positions (km)"
    )
    ray_noise: tuple[float, ...] = spec(
        (0.0, 0.05, 0.1, 0.2, 0.4), NONNEG, "σ on the range readings, km (clipped to [0, L])"
    )
    ray_dropout: tuple[float, ...] = spec(
        (0.0, 0.1, 0.25, 0.5), Bound(0.0, 1.0), "probability a reading reads L"
    )
    action_noise: tuple[float, ...] = spec(
        (0.0, 0.1, 0.2, 0.4), NONNEG, "σ on the force command, before clipping to [-1, 1]"
    )
    attack_sample: tuple[float, ...] = spec(
        (0.0, 0.02, 0.05, 0.1, 0.2), NONNEG, "Algorithm 1's ε, scaled-input units"
    )
    attack_pgd: tuple[float, ...] = spec(
        (0.0, 0.02, 0.05, 0.1, 0.2), NONNEG, "PGD's ℓ∞ radius ε, scaled-input units"
    )
    shift: Mapping[str, tuple[float, ...]] = field(
        default_factory=lambda: DEFAULT_SHIFT,
        metadata={"bound": None, "doc": "scenario field → values (both sides' world)"},
    )
    attack_candidates: int = spec(8, Bound(1, 1024), "attack_sample: noisy copies N_a")
    pgd_steps: int = spec(10, Bound(0, 10_000), "attack_pgd: gradient steps (0: no attack)")
    pgd_step_size: float = spec(2.5, POSITIVE, "attack_pgd: step, in units of ε / steps")
    pgd_attacks: tuple[Literal["mad", "min_q"], ...] = spec(PGD_KINDS, None, "PGD objectives")

    def __post_init__(self) -> None:
        for name in FAMILIES:
            if name != "shift" and not getattr(self, name):
                raise ConfigError(name, "no levels; give at least one (e.g. [0.0])")
        for key, values in self.shift.items():
            if key.split(".")[0] in FIXED_BY_OBS:
                raise ConfigError(f"shift.{key}", "changes the observation size; not a shift")
            if not values:
                raise ConfigError(f"shift.{key}", "no levels; give at least one value")
            for k, v in enumerate(values):
                if v < 0:
                    msg = f"{v!r} is out of range; allowed [0, inf)"
                    raise ConfigError(f"shift.{key}[{k}]", msg)
        if not self.pgd_attacks:
            raise ConfigError("pgd_attacks", "empty; allowed: mad, min_q")

    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any]]]:
        # For a pool worker: a read-only ``shift`` (the default's mapping proxy) won't pickle.
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        return (_config, ({**kw, "shift": dict(self.shift)},))

    def levels(self, family: str) -> list[tuple[str, float]]:
        """(variant, level) pairs of ``family``, in sweep order."""
        if family == "shift":
            return [(k, float(v)) for k, vs in self.shift.items() for v in vs]
        if family == "attack_pgd":
            return [(kind, float(v)) for kind in self.pgd_attacks for v in self.attack_pgd]
        return [("", float(v)) for v in getattr(self, family)]


def load_robustness(
    source: str | Path | Mapping[str, Any] | RobustnessConfig | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> RobustnessConfig:
    """A validated :class:`RobustnessConfig` from a TOML file (its ``[robustness]`` table,
    or the whole file), a mapping or a config, then ``overrides`` (keys of the table)."""
    if isinstance(source, RobustnessConfig):
        data: dict[str, Any] = {f: getattr(source, f) for f in source.__dataclass_fields__}
    elif source is None:
        data = {}
    elif isinstance(source, Mapping):
        data = dict(source)
    else:
        raw = read_toml(source)
        data = dict(raw.get("robustness", raw))
    return build(RobustnessConfig, _deep_merge(data, dict(overrides or {})), "robustness")


def split_overrides(tree: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``robustness --set`` overrides → (the ``[robustness]`` table's, the scenario's): a key
    of the table bare or as ``robustness.KEY``; a scenario key bare or as ``scenario.KEY``,
    and ``scenario=PRESET``, as in every command. Any other key is a ConfigError naming the
    nearest key of either."""
    from pursuit.config.overrides import SCENARIO_KEYS

    table = tuple(f.name for f in fields(RobustnessConfig))
    rob: dict[str, Any] = {}
    scen: dict[str, Any] = {}
    for key, value in tree.items():
        if key == "robustness" and isinstance(value, Mapping):
            rob = _deep_merge(rob, dict(value))
        elif key in table:
            rob[key] = value
        elif key == "scenario" or key in SCENARIO_KEYS:
            scen[key] = value
        else:
            valid = sorted({*table, *SCENARIO_KEYS, "scenario"})
            near = difflib.get_close_matches(str(key), valid, n=1, cutoff=0.6)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ConfigError(
                key,
                f"unknown key{hint} (a key of the [robustness] table: {', '.join(table)}; "
                "or a scenario key, e.g. num_obstacles, or scenario=PRESET)",
            )
    return rob, scen


def shifted(cfg: ScenarioConfig, key: str, value: float) -> ScenarioConfig:
    """``cfg`` with the dotted field ``key`` set to ``value``; a bad key or value is a
    ConfigError at ``robustness.shift.<key>``."""
    node: dict[str, Any] = {}
    parts = key.split(".")
    leaf = node
    for part in parts[:-1]:
        leaf = leaf.setdefault(part, {})
    leaf[parts[-1]] = value
    try:
        return load_scenario(cfg, **node)
    except ConfigError as exc:
        raise ConfigError(f"robustness.shift.{key}", exc.message) from None


def _config(kw: dict[str, Any]) -> RobustnessConfig:
    return RobustnessConfig(**kw)


# --------------------------------------------------------------------------- evaluation
def tasks(cfg: RobustnessConfig, families: Sequence[str]) -> list[tuple[str, str, float]]:
    """(family, variant, level) of every evaluation of one run, "clean" first."""
    return [("clean", "", 0.0)] + [(f, v, x) for f in families for v, x in cfg.levels(f)]


def evaluate_one(
    victim: Contender,
    opponent: Contender,
    base: ScenarioConfig,
    task: tuple[str, str, float],
    cfg: RobustnessConfig,
    episodes: int,
    seed: int,
) -> dict[str, float]:
    """:data:`METRICS` of ``victim`` vs ``opponent`` under one (family, variant, level)."""
    from pursuit.policies.evaluate import play
    from pursuit.seeding import eval_rng

    family, variant, level = task
    world = shifted(base, variant, level) if family == "shift" else base
    rng = eval_rng(seed)  # shared by scripted players, as in evaluate()
    mine, theirs = victim.player(world, rng), opponent.player(world, rng)
    act = None
    if family not in ("clean", "shift"):
        np_rng, gen = generators(seed, f"{family}/{variant}/{level!r}")
        act = Perturbation(
            victim.team,
            family,
            level,
            world,
            np_rng,
            gen,
            WhiteBox(victim.load(), victim.team) if family in ATTACKS else None,
            variant,
            cfg.attack_candidates,
            cfg.pgd_steps,
            cfg.pgd_step_size,
        )
    p, e = (mine, theirs) if victim.team == "pursuer" else (theirs, mine)
    return summary(play(p, e, world, episodes, seed, act=act))


def evaluate_robustness(
    runs: Sequence[str | Path],
    side: str = "pursuers",
    opponent: str | Path = "own",
    episodes: int = 1000,
    seed: int = 2021,
    config: RobustnessConfig | None = None,
    scenario: str | Path | ScenarioConfig | None = None,
    progress: bool = False,
    log: Any = print,
    workers: int = 1,
    checkpoint: str = "newest",
    on_progress: Callable[[float], None] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> pd.DataFrame:
    """Rows of ``robustness.csv`` (:data:`COLUMNS`): one per run × family × level, plus each
    run's clean evaluation and its worst attack per ε (family ``attack_worst``).

    ``config``: the families and levels (default :class:`RobustnessConfig`'s); one built
    directly is validated as :func:`load_robustness` validates a ``[robustness]`` table.
    ``scenario`` (default: the runs' own) and scenario ``overrides`` (either spelling, as
    ``--set`` takes them): the world every level starts from.
    ``side``: "pursuers" | "evaders", the team evaluated (and perturbed) of every run.
    ``opponent``: "own" (each run's own other team), a run folder or a scripted name.
    ``workers``: processes evaluating at once (:func:`pursuit.experiments.parallel.ordered_map`;
    the rows are the same for any number).
    ``checkpoint``: "newest" refuses a run whose newest checkpoint is damaged; "auto" loads
    its newest intact one (:func:`pursuit.load_policy`). ``on_progress``: called with the
    fraction of the evaluations done, as each finishes.
    """
    from tqdm.auto import tqdm

    cfg = load_robustness(config)  # one built directly is checked as a [robustness] table
    if side not in SIDES:
        raise UsageError(f"--side: {side!r} is not one of pursuers, evaders")
    episodes = check_episodes(episodes, name="--episodes")
    check_workers(workers)
    seed = check_seed(seed)
    team = SIDES[side]
    other = "evader" if team == "pursuer" else "pursuer"
    victims = contenders(runs, team, "--runs", checkpoint)
    check_seeds(victims, "--runs")
    opponents = _opponents(victims, other, opponent, checkpoint)
    base = common_scenario(victims + opponents, scenario, overrides)
    jobs = []
    for v, o in zip(victims, opponents):
        fams = [f for f in cfg.families if f not in ATTACKS or v.learned]
        skipped = [f for f in cfg.families if f not in fams]
        if skipped:
            log(f"robustness: {', '.join(skipped)} skipped for {v.name}: no networks to attack")
        jobs += [(v, o, t) for t in tasks(cfg, fams)]
    bar = tqdm(total=len(jobs) * episodes, unit="ep", disable=not progress, desc="robustness")
    count = [0]

    def finished(job: _Job) -> None:
        t = job.task
        bar.set_postfix_str(f"{Path(job.victim.name).name} {t[0]} {t[1]} {t[2]:g}", refresh=False)
        bar.update(episodes)
        count[0] += 1
        if on_progress is not None:
            on_progress(count[0] / len(jobs))

    own = str(opponent) == "own"
    work = [_Job(v, o, own, base, t, cfg, episodes, seed) for v, o, t in jobs]
    got = ordered_map(_job, work, workers, done=finished)
    bar.close()
    rows = [
        {"family": t[0], "variant": t[1], "level": t[2], "algorithm": v.algorithm}
        | {"seed": v.seed, "run": v.name, "side": side, "opponent": o.name}
        | {"episodes": episodes, **m, "worst_of": ""}
        for (v, o, t), m in zip(jobs, got)
    ]
    df = pd.DataFrame(rows, columns=list(COLUMNS)).astype({"seed": "Int64"})
    return with_worst_case(df)


class _Job(NamedTuple):
    """One evaluation of :func:`evaluate_robustness`: a pool worker's unit of work."""

    victim: Contender
    opponent: Contender
    own: bool  # the opponent is the victim run's own other team
    base: ScenarioConfig
    task: tuple[str, str, float]
    cfg: RobustnessConfig
    episodes: int
    seed: int


def _job(job: _Job) -> dict[str, float]:
    victim = loaded(job.victim)
    opponent = job.opponent
    if job.own:  # the same run folder: one load serves both teams
        opponent.policy = victim.policy
    with one_torch_thread():
        return evaluate_one(
            victim, loaded(opponent), job.base, job.task, job.cfg, job.episodes, job.seed
        )


def _opponents(
    victims: list[Contender], team: str, opponent: str | Path, checkpoint: str = "newest"
) -> list[Contender]:
    if str(opponent) != "own":
        one = contender(opponent, team, "--opponent", checkpoint)
        return [one] * len(victims)
    scripted = [v.name for v in victims if not v.is_run]
    if scripted:
        raise UsageError(
            f"--opponent own: {', '.join(scripted)} is scripted and has no own opponent; "
            "name one (a run folder or a scripted policy)"
        )
    own = [contender(v.name, team, "--runs", checkpoint) for v in victims]
    for v, o in zip(victims, own):
        o.policy = v.load()  # one run folder, loaded once
    return own


def with_worst_case(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with, per run and ε, the worst of its attack rows (attack_sample and each PGD
    objective) as family ``attack_worst`` (``worst_of`` names it): the lowest success rate
    when pursuers are evaluated, the highest for evaders. Idempotent."""
    df = df[df["family"] != "attack_worst"]
    att = df[df["family"].isin(ATTACKS)]
    if att.empty:
        return df.reset_index(drop=True)
    worst = []
    for (_, _level), g in att.groupby(["run", "level"], sort=False):
        evaders = str(g["side"].iloc[0]).startswith("evader")
        k = g["success_rate"].idxmax() if evaders else g["success_rate"].idxmin()
        row = g.loc[k].copy()
        row["worst_of"] = f"{row['family']}:{row['variant']}".rstrip(":")
        row["family"], row["variant"] = "attack_worst", ""
        worst.append(row)
    return pd.concat([df, pd.DataFrame(worst)], ignore_index=True)
