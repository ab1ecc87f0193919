"""The evaluation steps of a reproduction: pure evaluations of its finished run folders.

Everything lands under ``OUT/eval/``; every step skips what is newer than the runs it was
computed from (the robustness suite run by run and cross-play pair by pair: a
reproduction given more seeds evaluates only what the new runs add), and reports only read
these files::

    eval/exp3/<run>.npz, .json   Table 5 start: each exp1 run's trajectory and metrics
    eval/exp4/<run>.csv          exp1 runs on the paired test episodes (Table 6)
    eval/exp5/<run>.csv          exp2 runs (Table 7)
    eval/ablation/<run>.csv      the ablation and sensitivity runs, likewise
    eval/readings/<run>.csv      the readings' exp1 runs, each in its own scenario
    eval/robust/pursuers.csv     exp1 (and ablation) pursuers under test-time perturbation
    eval/robust/evaders.csv      exp2 evaders, likewise
    eval/crossplay/crossplay.csv exp1 pursuers and scripted players against exp2 evaders
                                 and scripted players

The suites' CSVs and tables name a run by its folder relative to ``OUT``
(``runs/p-maddpg_e-maddpg_s0``), never by a machine's path: a reproduction folder can be
moved, renamed or committed, and a rerun still finds its evaluations current.

Paired episodes: episode k is the first episode of env index k under :data:`EVAL_SEED`, for
every policy of every step.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pursuit.experiments.grid import SCALE_SPECS, Cell, cells
from pursuit.experiments.parallel import check_workers
from pursuit.policies.scripted import SCRIPTED
from pursuit.training.runs import DONE

EVAL_SEED = 2021  # the paired test episodes: identical starts for every policy
#: The trained cells each evaluation experiment reads, by training experiment.
PAIRED = {"exp4": "exp1", "exp5": "exp2", "ablation": "ablation", "readings": "readings"}


def finished(out: Path, cell_list: Sequence[Cell], seeds: Sequence[int]) -> list[tuple[Cell, Path]]:
    """The (cell, run folder) of every finished run of ``cell_list`` × ``seeds``."""
    runs = [(c, out / "runs" / c.name(s)) for c in cell_list for s in seeds]
    return [(c, d) for c, d in runs if (d / DONE).is_file()]


def stale(target: Path, run_dirs: Sequence[Path]) -> bool:
    """``target`` is missing or older than one of the runs it is computed from."""
    if not target.is_file():
        return True
    t = target.stat().st_mtime
    return any((d / DONE).stat().st_mtime > t for d in run_dirs if (d / DONE).is_file())


def steps(exps: Sequence[str], seeds: Sequence[int]) -> int:
    """How many evaluation steps :func:`evaluate_all` takes (for the progress bar)."""
    n = 0
    for x in exps:
        if x == "exp3":
            n += len(cells("exp1")) * len(seeds)
        elif x in PAIRED:
            n += len(cells(PAIRED[x])) * len(seeds)
        elif x in ("robust", "crossplay"):
            n += 1
    return n


def evaluate_all(
    out: Path,
    exps: Sequence[str],
    seeds: Sequence[int],
    scale: str,
    log: Callable[[str], None] = print,
    tick: Callable[[], None] | None = None,
    workers: int | None = None,
    part: Callable[[float], None] | None = None,
) -> None:
    """Every evaluation the requested experiments need (nothing trains here); the robustness
    and cross-play suites on ``workers`` processes (default: the number of cores).

    Progress: ``tick()`` once per step of :func:`steps` as it ends; within the robustness
    and the cross-play step (each one step, and long), ``part(f)`` with the fraction f of
    that step done so far."""
    episodes = SCALE_SPECS[scale].eval_episodes
    ticker = tick or (lambda: None)
    if "exp3" in exps:
        for cell, run_dir in _each(out, cells("exp1"), seeds, ticker):
            _exp3(out, cell, run_dir, log)
    for x in exps:
        if x in PAIRED:
            for _cell, run_dir in _each(out, cells(PAIRED[x]), seeds, ticker):
                _paired(out / "eval" / x, run_dir, episodes, log)
    if "robust" in exps:
        ab = "ablation" in exps
        robust(out, seeds, episodes, with_ablation=ab, log=log, workers=workers, part=part)
        ticker()
    if "crossplay" in exps:
        crossplay(out, seeds, episodes, log, workers, part=part)
        ticker()


def _each(
    out: Path, cell_list: Sequence[Cell], seeds: Sequence[int], tick: Callable[[], None]
) -> Any:
    """(cell, run folder) of every finished run, ticking once per run, finished or not."""
    for c in cell_list:
        for s in seeds:
            tick()
            run_dir = out / "runs" / c.name(s)
            if (run_dir / DONE).is_file():
                yield c, run_dir


def _exp3(out: Path, cell: Cell, run_dir: Path, log: Callable[[str], None]) -> None:
    from pursuit.policies.policy import load_policy
    from pursuit.policies.rollout import rollout

    target = out / "eval" / "exp3" / f"{run_dir.name}.npz"
    if not stale(target, [run_dir]):
        return
    policy = load_policy(run_dir)  # first: a run that cannot load leaves no folder behind
    target.parent.mkdir(parents=True, exist_ok=True)
    traj = rollout("exp3", policy.team("pursuer"), policy.team("evader"), seed=EVAL_SEED)
    traj.save(target)
    target.with_suffix(".json").write_text(
        json.dumps({"run": run_dir.name, "metrics": traj.metrics}, indent=2)
    )
    log(f"  exp3: evaluated {run_dir.name}")


def _paired(folder: Path, run_dir: Path, episodes: int, log: Callable[[str], None]) -> None:
    """A run's own pursuers against its own evaders, in its own scenario, on the paired
    episodes: one row per episode."""
    import pandas as pd

    from pursuit.experiments.players import one_torch_thread
    from pursuit.policies.evaluate import play
    from pursuit.policies.policy import load_policy

    target = folder / f"{run_dir.name}.csv"
    if not stale(target, [run_dir]):
        return
    policy = load_policy(run_dir)  # first: a run that cannot load leaves no folder behind
    folder.mkdir(parents=True, exist_ok=True)
    with one_torch_thread():
        rows = play(
            policy.team("pursuer"), policy.team("evader"), policy.scenario, episodes, EVAL_SEED
        )
    pd.DataFrame(rows).to_csv(target, index=False)
    log(f"  {folder.name}: evaluated {run_dir.name}")


#: Evaluation episodes per pool worker below which a reproduction's robustness or cross-play
#: step stays in one process: a worker takes seconds to start (torch, the numba caches),
#: worth a few thousand episodes; 50,000 is about 40 s of one core's evaluation here.
POOL_MIN_EPISODES = 50_000


def pool_size(workers: int | None, episodes: int) -> int:
    """Processes for ``episodes`` episodes of evaluation: ``workers`` (default: the cores),
    fewer where a worker would get less than :data:`POOL_MIN_EPISODES`."""
    return max(1, min(check_workers(workers), episodes // POOL_MIN_EPISODES))


def robust_runs(out: Path, seeds: Sequence[int], with_ablation: bool) -> dict[str, list[Path]]:
    """The runs of the robustness suite, by side: exp1 pursuers (and the ablation variants'
    at their default strengths), exp2 evaders."""
    pursuer_cells = cells("exp1")
    if with_ablation:
        names = {c.name(0) for c in pursuer_cells}
        pursuer_cells += [c for c in cells("ablation") if not c.tag and c.name(0) not in names]
    return {
        "pursuers": [d for _, d in finished(out, pursuer_cells, seeds)],
        "evaders": [d for _, d in finished(out, cells("exp2"), seeds)],
    }


def robust(
    out: Path,
    seeds: Sequence[int],
    episodes: int,
    with_ablation: bool = False,
    log: Callable[[str], None] = print,
    workers: int | None = None,
    part: Callable[[float], None] | None = None,
) -> None:
    """The default robustness suite (every family) on each side's runs, against their own
    trained opponents. A run already in the side's CSV, with the same evaluations and not
    retrained since, keeps its rows: only new or retrained runs are evaluated (each
    evaluation seeds itself, so the rows are those of a whole new suite). ``part(f)``: the
    fraction f of the suite done (each side half of it), as each evaluation finishes."""
    import pandas as pd

    from pursuit.experiments.robustness import (
        FAMILIES,
        RobustnessConfig,
        evaluate_robustness,
        tasks,
        with_worst_case,
    )
    from pursuit.experiments.robustness_view import read_robustness, write_robustness

    suite = tasks(RobustnessConfig(), FAMILIES)
    folder = out / "eval" / "robust"
    sides = robust_runs(out, seeds, with_ablation)
    for i, (side, runs) in enumerate(sides.items()):
        target = folder / f"{side}.csv"
        if not runs:
            continue
        if not stale(target, runs) and _same_runs(target, runs):
            _names_in_folder(target, out, ["run", "opponent"], read_robustness, write_robustness)
            continue
        kept = _kept_rows(target, runs, out, suite, episodes)
        todo = [r for r in runs if relative_name(str(r), out) not in kept]
        again = f", {len(kept)} kept from {target.name}" if kept else ""
        n = f"{len(todo)} run{'' if len(todo) == 1 else 's'}"
        log(f"  robust: {side} of {n} under every perturbation family{again}")
        got = dict(kept)
        if todo:
            fresh = evaluate_robustness(
                todo,
                side=side,
                episodes=episodes,
                seed=EVAL_SEED,
                log=log,
                workers=pool_size(workers, len(todo) * len(suite) * episodes),
                on_progress=None if part is None else _share(part, i, len(sides)),
            )
            fresh = _in_folder(fresh[fresh["family"] != "attack_worst"], out, ["run", "opponent"])
            got |= {str(k): g for k, g in fresh.groupby("run", sort=False)}
        rows = pd.concat([got[relative_name(str(r), out)] for r in runs], ignore_index=True)
        write_robustness(with_worst_case(rows), folder, name=side)


def _kept_rows(
    target: Path,
    runs: Sequence[Path],
    out: Path,
    suite: Sequence[tuple[str, str, float]],
    episodes: int,
) -> dict[str, Any]:
    """The stored rows (worst-case rows left out) of each of ``runs`` that ``target``
    holds in full — every (family, variant, level) of ``suite`` at ``episodes`` episodes,
    computed after the run finished — by the run's name in ``out``."""
    from pursuit.experiments.robustness_view import read_robustness

    if not target.is_file():
        return {}
    t = target.stat().st_mtime
    df = read_robustness(target)
    df = df[df["family"] != "attack_worst"].copy()
    for col in ("run", "opponent"):
        df[col] = [_stored(r, out) for r in df[col]]
    want = sorted(suite)
    kept = {}
    for r in runs:
        name = relative_name(str(r), out)
        rows = df[df["run"] == name]
        if (r / DONE).stat().st_mtime > t or rows.empty:
            continue
        have = sorted(zip(rows["family"], rows["variant"], rows["level"]))
        if have == want and (rows["episodes"] == episodes).all():
            kept[name] = rows
    return kept


def relative_name(name: str, out: Path) -> str:
    """A player's name as a reproduction stores it: a run folder inside ``out`` relative to
    ``out`` (``runs/p-maddpg_e-maddpg_s0``), so that the folder's CSVs and tables hold no
    machine's paths and stay valid when the folder moves; anything else (a scripted name, a
    run elsewhere) unchanged."""
    if name in SCRIPTED:
        return name
    try:
        return Path(name).resolve().relative_to(out.resolve()).as_posix()
    except ValueError:
        return name


def _in_folder(df: Any, out: Path, columns: Sequence[str]) -> Any:
    """``df`` with the players of ``columns`` named by :func:`relative_name`."""
    df = df.copy()
    for col in columns:
        df[col] = [relative_name(str(v), out) for v in df[col]]
    return df


def _names_in_folder(
    target: Path,
    out: Path,
    columns: Sequence[str],
    read: Callable[[Path], Any],
    write: Callable[..., Any],
) -> None:
    """A current CSV that an earlier version wrote with full run paths, rewritten (with its
    table and figure) naming its players by :func:`relative_name`; its modification time
    is kept, since what it was computed from has not changed. Untouched when its names
    already are those."""
    df = read(target)
    named = df.copy()
    for col in columns:
        named[col] = [_stored(v, out) for v in df[col].astype(str)]
    if named[list(columns)].equals(df[list(columns)].astype(str)):
        return
    stat = target.stat()
    write(named, target.parent, name=target.stem)
    os.utime(target, ns=(stat.st_atime_ns, stat.st_mtime_ns))


def _held(stored: Any, column: str, out: Path) -> set[str]:
    """The players of column ``column`` of a stored CSV (read by its validating reader: a
    damaged file is refused naming it), named as :func:`relative_name` names them."""
    return {_stored(h, out) for h in stored[column].astype(str)}


def _stored(name: str, out: Path) -> str:
    """A name read back from a CSV of ``out``, as :func:`relative_name` names it: stored
    names are relative to ``out`` (an earlier version wrote full paths, which ``out / path``
    keeps; an empty name stays empty)."""
    if not name or name in SCRIPTED:
        return name
    return relative_name(str(out / name), out)


def _same_runs(target: Path, runs: Sequence[Path]) -> bool:
    """The CSV was computed from exactly these runs (a reproduction may add seeds)."""
    from pursuit.experiments.robustness_view import read_robustness

    out = target.parents[2]
    return _held(read_robustness(target), "run", out) == {relative_name(str(r), out) for r in runs}


def _share(part: Callable[[float], None], i: int, n: int) -> Callable[[float], None]:
    """``part`` seen by the i-th of n equal shares of a step: f of the share is (i + f) / n."""
    return lambda f: part((i + f) / n)


def crossplay(
    out: Path,
    seeds: Sequence[int],
    episodes: int,
    log: Callable[[str], None] = print,
    workers: int | None = None,
    part: Callable[[float], None] | None = None,
) -> None:
    """Every exp1 pursuer policy and scripted player against every exp2 evader policy and
    scripted player. A pair the CSV already holds, at the same episodes and computed after
    both players' runs finished, keeps its row: only new pairs are evaluated. ``part(f)``:
    the fraction f of the new pairs done, as each finishes."""
    import pandas as pd

    from pursuit.experiments.crossplay import (
        COLUMNS,
        evaluate_crossplay,
        read_crossplay,
        write_crossplay,
    )

    pursuers = [d for _, d in finished(out, cells("exp1"), seeds)]
    evaders = [d for _, d in finished(out, cells("exp2"), seeds)]
    target = out / "eval" / "crossplay" / "crossplay.csv"
    if not pursuers or not evaders:
        return
    if not stale(target, pursuers + evaders) and _crossplay_holds(target, pursuers, evaders):
        _names_in_folder(target, out, ["pursuers", "evaders"], read_crossplay, write_crossplay)
        return
    players_p = [str(d) for d in pursuers] + list(SCRIPTED)
    players_e = [str(d) for d in evaders] + list(SCRIPTED)
    name = {p: relative_name(p, out) for p in players_p + players_e}
    kept = _kept_pairs(target, out, pursuers + evaders, episodes)
    todo = {(p, e) for p in players_p for e in players_e if (name[p], name[e]) not in kept}
    again = f", {len(kept)} pairs kept from {target.name}" if kept else ""
    log(
        f"  crossplay: {len(players_p)} pursuer players × {len(players_e)} evader players, "
        f"{len(todo)} pairs to evaluate{again}"
    )
    got = dict(kept)
    if todo:
        n = pool_size(workers, len(todo) * episodes)
        df = evaluate_crossplay(
            players_p,
            players_e,
            episodes=episodes,
            seed=EVAL_SEED,
            workers=n,
            only=todo,
            on_progress=part,
        )
        df = _in_folder(df, out, ["pursuers", "evaders"])
        got |= {(r.pursuers, r.evaders): r for r in df.itertuples(index=False)}
    rows = [got[name[p], name[e]]._asdict() for p in players_p for e in players_e]
    table = pd.DataFrame(rows, columns=list(COLUMNS))
    write_crossplay(
        table.astype({"pursuers_seed": "Int64", "evaders_seed": "Int64"}), target.parent
    )


def _kept_pairs(target: Path, out: Path, runs: Sequence[Path], episodes: int) -> dict[Any, Any]:
    """The stored rows of ``target`` by (pursuers, evaders) name in ``out``, of the pairs
    at ``episodes`` episodes whose players are scripted or ``runs`` that finished before
    the CSV was written."""
    from pursuit.experiments.crossplay import read_crossplay

    if not target.is_file():
        return {}
    t = target.stat().st_mtime
    current = set(SCRIPTED) | {
        relative_name(str(r), out) for r in runs if (r / DONE).stat().st_mtime <= t
    }
    df = read_crossplay(target)
    for col in ("pursuers", "evaders"):
        df[col] = [_stored(v, out) for v in df[col]]
    return {
        (r.pursuers, r.evaders): r
        for r in df.itertuples(index=False)
        if r.pursuers in current and r.evaders in current and r.episodes == episodes
    }


def _crossplay_holds(target: Path, pursuers: Sequence[Path], evaders: Sequence[Path]) -> bool:
    from pursuit.experiments.crossplay import read_crossplay

    out = target.parents[2]
    want_p = {relative_name(str(d), out) for d in pursuers} | set(SCRIPTED)
    want_e = {relative_name(str(d), out) for d in evaders} | set(SCRIPTED)
    stored = read_crossplay(target)
    return _held(stored, "pursuers", out) == want_p and _held(stored, "evaders", out) == want_e
