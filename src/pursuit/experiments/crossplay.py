"""``pursuit crossplay``: every pursuer policy against every evader policy (issue 12 §2).

Each pair plays :func:`pursuit.policies.evaluate.play`'s paired starts (episode k = env
index k of ``seed``), with the scripted players' generator made afresh per pair exactly as
:func:`pursuit.policies.evaluate.evaluate` makes it, so each cell equals ``evaluate`` on
that pair. Training opponents were one algorithm; cross-play shows whether a policy
generalises to opponents it never met.

:func:`evaluate_crossplay` returns the rows of ``crossplay.csv`` (one per pair, the names as
given); :func:`crossplay_matrix`, :func:`crossplay_table` and :func:`crossplay_figure` are
pure functions of those rows, so ``pursuit report`` rebuilds them without playing.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Collection, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pursuit.config import ScenarioConfig
from pursuit.errors import UsageError
from pursuit.experiments import paper, stored
from pursuit.experiments.parallel import check_workers, ordered_map
from pursuit.experiments.players import (
    Contender,
    check_seeds,
    common_scenario,
    contenders,
    loaded,
    one_torch_thread,
    summary,
)
from pursuit.experiments.stats import fmt_ci, mean_intervals
from pursuit.policies.evaluate import check_episodes
from pursuit.seeding import check_seed

#: Columns of ``crossplay.csv``, in file order.
COLUMNS = (
    "pursuers",
    "evaders",
    "success_rate",
    "lo",
    "hi",
    "episodes",
    "pursuers_algorithm",
    "pursuers_seed",
    "evaders_algorithm",
    "evaders_seed",
    "first_capture_step",
    "collision_rate_pursuers",
    "collision_rate_evaders",
)
RATES = ("success_rate", "collision_rate_pursuers", "collision_rate_evaders")


def evaluate_crossplay(
    pursuers: Sequence[str | Path],
    evaders: Sequence[str | Path],
    episodes: int = 1000,
    seed: int = 2021,
    scenario: str | Path | ScenarioConfig | None = None,
    overrides: Mapping[str, Any] | None = None,
    progress: bool = False,
    workers: int = 1,
    only: Collection[tuple[str, str]] | None = None,
    checkpoint: str = "newest",
    on_progress: Callable[[float], None] | None = None,
) -> pd.DataFrame:
    """One row per (pursuer, evader) pair (:data:`COLUMNS`): rates over ``episodes`` paired
    episodes, ``lo``/``hi`` the success rate's Wilson 95 % interval over episodes.

    ``pursuers``/``evaders``: run folders (their pursuer / evader team) or scripted names.
    ``workers``: processes evaluating at once (the rows are the same for any number).
    ``only``: evaluate just these (pursuer, evader) pairs of names as given in
    ``pursuers``/``evaders`` (the rows are those of the whole table: every pair seeds
    itself); a pair naming a player not given is a UsageError.
    ``checkpoint``: "newest" refuses a run whose newest checkpoint is damaged; "auto" loads
    its newest intact one (:func:`pursuit.load_policy`). ``on_progress``: called with the
    fraction of the pairs done, as each finishes.
    """
    from tqdm.auto import tqdm

    episodes = check_episodes(episodes, name="--episodes")
    check_workers(workers)
    seed = check_seed(seed)
    ps = contenders(pursuers, "pursuer", "--pursuers", checkpoint)
    es = contenders(evaders, "evader", "--evaders", checkpoint)
    check_seeds(ps, "--pursuers")
    check_seeds(es, "--evaders")
    wanted = None if only is None else _check_only(only, ps, es)
    cfg = common_scenario(ps + es, scenario, overrides)
    pairs = [(p, e) for p in ps for e in es if wanted is None or (p.name, e.name) in wanted]
    bar = tqdm(total=len(pairs) * episodes, unit="ep", disable=not progress, desc="crossplay")

    count = [0]

    def finished(job: _Pair) -> None:
        names = f"{Path(job.pursuers.name).name} vs {Path(job.evaders.name).name}"
        bar.set_postfix_str(names, refresh=False)
        bar.update(episodes)
        count[0] += 1
        if on_progress is not None:
            on_progress(count[0] / len(pairs))

    work = [_Pair(p, e, cfg, episodes, seed) for p, e in pairs]
    recs = ordered_map(_pair, work, workers, done=finished)
    bar.close()
    df = pd.DataFrame(recs, columns=list(COLUMNS))
    return df.astype({"pursuers_seed": "Int64", "evaders_seed": "Int64"})


def _check_only(
    only: Collection[tuple[str, str]], ps: Sequence[Contender], es: Sequence[Contender]
) -> set[tuple[str, str]]:
    """``only`` as a set of (pursuer, evader) names (a Path counts as its text); a pair that
    is not one of the names as given in ``pursuers`` × ``evaders`` is a UsageError naming
    it and the names it could have used."""
    names = {"pursuers": [c.name for c in ps], "evaders": [c.name for c in es]}
    wanted = set()
    for pair in only:
        if isinstance(pair, (str, bytes)) or not isinstance(pair, Sequence) or len(pair) != 2:
            raise UsageError(f"only: {pair!r} is not a (pursuer, evader) pair of names")
        p, e = str(pair[0]), str(pair[1])
        for side, name in (("pursuers", p), ("evaders", e)):
            if name not in names[side]:
                near = difflib.get_close_matches(name, names[side], n=1)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                raise UsageError(
                    f"only: the pair {(p, e)!r} names {side[:-1]} {name!r}, which is not one "
                    f"of the {side} given{hint}; pairs are matched by the names as given in "
                    f"{side}: {', '.join(map(repr, names[side]))}"
                )
        wanted.add((p, e))
    return wanted


class _Pair(NamedTuple):
    """One (pursuer, evader) evaluation of :func:`evaluate_crossplay`: a pool worker's job."""

    pursuers: Contender
    evaders: Contender
    cfg: ScenarioConfig
    episodes: int
    seed: int


def _pair(job: _Pair) -> dict[str, Any]:
    from pursuit.policies.evaluate import play, wilson_ci
    from pursuit.seeding import eval_rng

    p, e, cfg, episodes = loaded(job.pursuers), loaded(job.evaders), job.cfg, job.episodes
    rng = eval_rng(job.seed)
    with one_torch_thread():
        rows = play(p.player(cfg, rng), e.player(cfg, rng), cfg, episodes, job.seed)
    m = summary(rows)
    ci = wilson_ci(int(np.sum(rows["success"])), episodes)
    return (
        {"pursuers": p.name, "evaders": e.name, "success_rate": m["success_rate"]}
        | {"lo": ci["lo"], "hi": ci["hi"], "episodes": episodes}
        | {"pursuers_algorithm": p.algorithm, "pursuers_seed": p.seed}
        | {"evaders_algorithm": e.algorithm, "evaders_seed": e.seed}
        | {k: m[k] for k in COLUMNS[10:]}
    )


def _one_way(g: pd.DataFrame, col: str) -> list[list[float]]:
    """A cell's rates averaged over one side's runs, for each side with several runs."""
    out = []
    for side in ("pursuers", "evaders"):
        per = g.groupby(side, sort=False)[col].mean()
        if len(per) > 1:
            out.append(per.tolist())
    return out


def crossplay_matrix(df: pd.DataFrame) -> pd.DataFrame:
    """Per (pursuer algorithm, evader algorithm): ``pairs``, the runs on each side, and each
    rate's mean over the cell's pairs with a 95 % interval over seeds (``_lo``, ``_hi``).

    One side with several runs: the bootstrap over its runs (of the rates averaged over the
    other side's runs). Both sides: the pairs of a crossed design are not independent, so
    the wider of the two one-way intervals (over pursuer runs, over evader runs).
    """
    recs, ways = [], []
    for (pa, ea), g in df.groupby(["pursuers_algorithm", "evaders_algorithm"], sort=False):
        rec: dict[str, Any] = {"pursuers_algorithm": pa, "evaders_algorithm": ea}
        rec |= {"pairs": len(g), "pursuer_runs": g["pursuers"].nunique()}
        rec["evader_runs"] = g["evaders"].nunique()
        for col in RATES:
            rec[col] = float(g[col].mean())
            ways.append(_one_way(g, col))
        recs.append(rec)
    got = iter(mean_intervals([w for cell in ways for w in cell]))
    cells = iter(ways)
    for rec in recs:
        for col in RATES:
            lo_hi = [next(got)[1:] for _ in next(cells)]
            lo, hi = max(lo_hi, key=lambda b: b[1] - b[0]) if lo_hi else (np.nan, np.nan)
            rec[f"{col}_lo"], rec[f"{col}_hi"] = lo, hi
    return pd.DataFrame.from_records(recs)


def _label(algo: str) -> str:
    return paper.LABELS.get(algo, algo)


def _ci(r: pd.Series, col: str, digits: int = 3) -> str:
    return fmt_ci(float(r[col]), float(r[f"{col}_lo"]), float(r[f"{col}_hi"]), digits)


def crossplay_table(df: pd.DataFrame, mat: pd.DataFrame | None = None) -> str:
    """``crossplay.md``: the per-algorithm matrix (success rate, then collision rates), and
    every pair. ``mat``: :func:`crossplay_matrix` of ``df``, if already computed."""
    mat = crossplay_matrix(df) if mat is None else mat
    pa = list(dict.fromkeys(df["pursuers_algorithm"]))
    ea = list(dict.fromkeys(df["evaders_algorithm"]))
    n = int(df["episodes"].max()) if len(df) else 0
    lines = [
        "# Cross-play: every pursuer policy against every evader policy",
        "",
        f"{n} paired episodes per pair (the same starts for every pair). Per algorithm pair: "
        "mean over the pairs of training seeds [95 % bootstrap interval over seeds; none "
        "with one seed per side]. Rows: pursuers; columns: evaders.",
    ]
    for col, what in (
        ("success_rate", "Success rate (the pursuers capture)"),
        ("collision_rate_pursuers", "Collision rate of the pursuers"),
        ("collision_rate_evaders", "Collision rate of the evaders"),
    ):
        lines += [
            "",
            f"## {what}",
            "",
            "| pursuers \\ evaders | " + " | ".join(map(_label, ea)) + " |",
        ]
        lines.append("|---|" + "---|" * len(ea))
        for p in pa:
            cells = []
            for e in ea:
                r = mat[(mat["pursuers_algorithm"] == p) & (mat["evaders_algorithm"] == e)]
                cells.append(_ci(r.iloc[0], col) if len(r) else "—")
            lines.append(f"| {_label(p)} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Every pair",
        "",
        "| pursuers | evaders | success rate [Wilson 95 %] | "
        "first capture step | collision rate, pursuers | collision rate, evaders |",
    ]
    lines.append("|---|---|---|---|---|---|")
    for _, r in df.iterrows():
        lines.append(
            f"| {r['pursuers']} | {r['evaders']} | {fmt_ci(r['success_rate'], r['lo'], r['hi'], 3)}"
            f" | {fmt_ci(r['first_capture_step'], np.nan, np.nan, 1)} | "
            f"{r['collision_rate_pursuers']:.3f} | {r['collision_rate_evaders']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def crossplay_figure(df: pd.DataFrame, mat: pd.DataFrame | None = None) -> Figure:
    """Heat-map of the per-algorithm success-rate matrix, each cell annotated with its
    mean [interval]; rows pursuers, columns evaders. ``mat``: :func:`crossplay_matrix`."""
    mat = crossplay_matrix(df) if mat is None else mat
    pa = list(dict.fromkeys(df["pursuers_algorithm"]))
    ea = list(dict.fromkeys(df["evaders_algorithm"]))
    grid = np.full((len(pa), len(ea)), np.nan)
    text = [["—"] * len(ea) for _ in pa]
    for _, r in mat.iterrows():
        i, j = pa.index(r["pursuers_algorithm"]), ea.index(r["evaders_algorithm"])
        grid[i, j] = r["success_rate"]
        text[i][j] = _ci(r, "success_rate", 2).replace(" [", "\n[")
    fig = Figure(figsize=(1.6 * len(ea) + 2.4, 0.9 * len(pa) + 1.6), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    im = ax.imshow(grid, vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto")
    for i in range(len(pa)):
        for j in range(len(ea)):
            dark = np.isnan(grid[i, j]) or grid[i, j] < 0.6
            ax.text(
                j,
                i,
                text[i][j],
                ha="center",
                va="center",
                fontsize=8,
                color="white" if dark else "black",
            )
    ax.set_xticks(range(len(ea)), [_label(a) for a in ea])
    ax.set_yticks(range(len(pa)), [_label(a) for a in pa])
    ax.set_xlabel("evaders")
    ax.set_ylabel("pursuers")
    fig.colorbar(im, ax=ax, label="success rate (capture)")
    ax.set_title("Cross-play success rate (mean over seeds [95 % interval])", fontsize=10)
    return fig


#: ``crossplay.csv`` as :func:`write_crossplay` writes it.
TABLE = stored.Table(
    COLUMNS,
    "pursuit crossplay",
    kinds={"episodes": "int", "pursuers_seed": "int?", "evaders_seed": "int?"}
    | dict.fromkeys(("success_rate", "lo", "hi", "first_capture_step", *RATES[1:]), "float"),
    checks={
        "pursuers": stored.name,
        "evaders": stored.name,
        "success_rate": stored.rate,
        "lo": stored.rate,
        "hi": stored.rate,
        "episodes": stored.positive,
        "pursuers_algorithm": stored.name,
        "pursuers_seed": stored.seed,
        "evaders_algorithm": stored.name,
        "evaders_seed": stored.seed,
        "first_capture_step": stored.nan_or_nonneg,
        "collision_rate_pursuers": stored.rate,
        "collision_rate_evaders": stored.rate,
    },
)


def read_crossplay(path: str | Path) -> pd.DataFrame:
    """``crossplay.csv`` back as written, checked: one not as :func:`write_crossplay` writes
    it is a UsageError naming the file, the line, the column, the value and what is
    allowed."""
    return TABLE.read(path)


def write_crossplay(df: pd.DataFrame, out: str | Path, name: str = "crossplay") -> list[Path]:
    """Write ``<name>.csv`` and build the table and heat-map from it; returns the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv = out / f"{name}.csv"
    df[list(COLUMNS)].to_csv(csv, index=False)
    return [csv, *rebuild_crossplay(out, name)]


def rebuild_crossplay(out: str | Path, name: str = "crossplay") -> list[Path]:
    """``<name>.md`` and ``<name>.png`` from ``out/<name>.csv`` alone."""
    out = Path(out)
    df = read_crossplay(out / f"{name}.csv")
    md, png = out / f"{name}.md", out / f"{name}.png"
    mat = crossplay_matrix(df)
    md.write_text(crossplay_table(df, mat))
    crossplay_figure(df, mat).savefig(png)
    return [md, png]
