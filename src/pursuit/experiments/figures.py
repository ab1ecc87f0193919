"""Figures 9–13 and the performance profiles: pure functions of stored run folders (training
curves, trajectories) and of the tables built from them."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pursuit.experiments import paper, stats
from pursuit.experiments.grid import exp_pairs, run_name
from pursuit.experiments.tables import read_metrics, runs_of, seed_values

COLORS = {"imddpg": "tab:green", "maddpg": "tab:orange", "a2maddpg": "tab:blue"}


#: What each curve of Figures 9-12 reads from a run's metrics.csv.
_NEEDS = {"return_all": ("return_pursuers", "return_evaders")}


def _curves(
    out: Path, exp: str, seeds: list[int], columns: Sequence[str], smooth: int
) -> dict[str, dict[str, np.ndarray]]:
    """{column: {algo: (n_seeds, n_episodes)}}: each of ``columns`` per episode, smoothed
    (NaN-aware mean), reading each finished run's metrics once for all of them."""
    needs = [c for col in columns for c in _NEEDS.get(col, (col,))]
    res: dict[str, dict[str, np.ndarray]] = {col: {} for col in columns}
    for algo, runs in runs_of(out, exp, seeds).items():  # finished runs only
        rows: dict[str, list[np.ndarray]] = {col: [] for col in columns}
        for _, run in runs:
            m = read_metrics(run, needs)
            if m is None or not len(m):
                continue
            for col in columns:
                if col == "return_all":
                    n_p, n_e = 3, 1  # the paper's 3v1: mean over all agents
                    y = (n_p * m["return_pursuers"] + n_e * m["return_evaders"]) / (n_p + n_e)
                else:
                    y = m[col]
                smoothed = y.rolling(smooth, min_periods=max(1, smooth // 5)).mean()
                rows[col].append(smoothed.to_numpy())
        for col, got in rows.items():
            if got:
                n = min(len(r) for r in got)
                res[col][algo] = np.stack([r[:n] for r in got])
    return res


def _band(ax: Axes, curves: dict[str, np.ndarray], ylabel: str) -> None:
    """Mean over seeds with a 95 % normal band (none with one seed)."""
    for algo, ys in curves.items():
        x = np.arange(1, ys.shape[1] + 1)
        with warnings.catch_warnings():  # all-NaN columns (no capture yet) stay NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(ys, axis=0) if ys.shape[0] else ys[0]
            ax.plot(
                x, mean, color=COLORS[algo], lw=1.2, label=f"{paper.LABELS[algo]} (n={ys.shape[0]})"
            )
            if ys.shape[0] > 1:
                half = 1.96 * np.nanstd(ys, axis=0, ddof=1) / np.sqrt(ys.shape[0])
                ax.fill_between(x, mean - half, mean + half, color=COLORS[algo], alpha=0.2, lw=0)
    ax.set_xlabel("episode")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def _figure(panels: int, width: float = 4.2) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(width * panels, 3.4), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(1, panels, k + 1) for k in range(panels)]
    return fig, axes


def returns_figure(out: Path, exp: str, seeds: list[int], smooth: int) -> Figure:
    """Fig 9 (exp1) / Fig 11 (exp2): average episode return of (a) all agents, (b) pursuers,
    (c) evaders, smoothed over ``smooth`` episodes."""
    fig, axes = _figure(3)
    cols = ("return_all", "return_pursuers", "return_evaders")
    curves = _curves(out, exp, seeds, cols, smooth)
    for ax, col, title in zip(axes, cols, ("(a) all agents", "(b) pursuers", "(c) evaders")):
        _band(ax, curves[col], "average return")
        ax.set_title(title)
    axes[0].legend(fontsize=8)
    num = 9 if exp == "exp1" else 11
    who = "pursuers" if exp == "exp1" else "evaders"
    fig.suptitle(
        f"Fig {num} — {exp}: {who} trained by each algorithm (moving average, {smooth} episodes)"
    )
    return fig


def capture_figure(out: Path, exp: str, seeds: list[int], smooth: int) -> Figure:
    """Fig 10 (exp1) / Fig 12 (exp2): (a) earliest pursuit time, (b) capture events."""
    fig, axes = _figure(2, 4.8)
    curves = _curves(out, exp, seeds, ("first_capture_step", "capture_events"), smooth)
    _band(axes[0], curves["first_capture_step"], "first capture step")
    axes[0].set_title("(a) earliest pursuit time (episodes with a capture)")
    _band(axes[1], curves["capture_events"], "capture events / episode")
    axes[1].set_title("(b) successful number of the pursuers")
    axes[0].legend(fontsize=8)
    num = 10 if exp == "exp1" else 12
    fig.suptitle(f"Fig {num} — {exp} (moving average, {smooth} episodes)")
    return fig


def trajectories_figure(out: Path, seed: int) -> Figure:
    """Fig 13: each exp1 pursuer team from the Table 5 start (training seed ``seed``)."""
    from pursuit.policies.draw import plot_trajectories
    from pursuit.policies.rollout import Trajectory

    fig, axes = _figure(3, 4.6)
    fig.set_size_inches(15.0, 5.4)
    for ax, (p, e) in zip(axes, exp_pairs("exp1")):
        path = out / "eval" / "exp3" / f"{run_name(p, e, seed)}.npz"
        if not path.is_file():
            ax.set_title(f"{paper.LABELS[p]}: not evaluated")
            ax.set_axis_off()
            continue
        traj = Trajectory.load(path)
        first = traj.metrics.get("first_capture_step")
        steps = f"first capture at step {first}" if first is not None else "no capture in 50 steps"
        plot_trajectories(
            traj, ax=ax, title=f"{paper.LABELS[p]}: {steps}\n(paper: {paper.EXP3_STEPS[p]} steps)"
        )
        ax.title.set_fontsize(9)
        legend = ax.get_legend()
        if legend is not None and p != "a2maddpg":  # one legend for the three panels
            legend.remove()
    fig.suptitle(
        f"Fig 13 — Experiment 3 from Table 5's start (training seed {seed}; MADDPG evader)"
    )
    return fig


#: τ grid of the performance profiles (percent).
TAUS = np.linspace(0.0, 100.0, 201)


def profiles_figure(panels: list[tuple[str, str, pd.DataFrame]]) -> Figure:
    """Performance profiles: per algorithm, the fraction of training seeds whose rate is
    ≥ τ, for τ in [0, 100] %, with rliable's 95 % bootstrap band (none with one seed).

    ``panels``: (title, row key, table) for each panel, e.g. Table 6's success rate.
    """
    fig, axes = _figure(len(panels), 4.8)
    for ax, (title, row, df) in zip(axes, panels):
        scores = {a: seed_values(df, row, a) for a in paper.ALGOS}
        for algo, (prof, lo, hi) in stats.performance_profiles(scores, TAUS).items():
            n = len(stats.finite(scores[algo]))
            ax.plot(TAUS, prof, color=COLORS[algo], lw=1.4, label=f"{paper.LABELS[algo]} (n={n})")
            if n > 1:
                ax.fill_between(TAUS, lo, hi, color=COLORS[algo], alpha=0.18, lw=0)
        ax.set_xlabel("τ (%)")
        ax.set_ylabel("fraction of seeds with rate ≥ τ")
        ax.set_xlim(0, 100)
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Performance profiles over training seeds (95 % stratified-bootstrap bands)")
    return fig


def save(fig: Figure, out: Path, name: str) -> list[Path]:
    paths = [out / f"{name}.png", out / f"{name}.pdf"]
    for p in paths:
        fig.savefig(p)
    return paths
