"""Recorded episodes and their pictures: rollouts, Fig 13-style plots, animations, frames.

Everything draws on matplotlib ``Figure`` objects with the Agg canvas, never through
``pyplot``: nothing here needs a display or changes the caller's matplotlib backend.

>>> traj = rollout("exp3", make_scripted("greedy", "pursuer", cfg),
...                make_scripted("flee", "evader", cfg), seed=0)
>>> save_figure(plot_trajectories(traj, cfg), "fig13.png")
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib import animation
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Rectangle
from matplotlib.ticker import MaxNLocator
from PIL import Image
from tqdm.auto import tqdm

from pursuit.config import ScenarioConfig, load_scenario, to_dict
from pursuit.env import core
from pursuit.env.state import EnvState
from pursuit.env.vector import VecEnv, check_actions
from pursuit.errors import UsageError
from pursuit.metrics import episode_metrics
from pursuit.scripted import TeamPolicy, joint_action

__all__ = [
    "Trajectory",
    "animate",
    "episode_record",
    "plot_trajectories",
    "render_frame",
    "render_scripted",
    "rollout",
    "save_figure",
    "terminal_state",
]

GIF_FPS = 10
_OBSTACLE = "0.55"


# --------------------------------------------------------------------------- records
def episode_record(metrics: Mapping[str, np.ndarray], k: int = 0) -> dict[str, float | int | None]:
    """Row ``k`` of :func:`pursuit.metrics.episode_metrics` as JSON-ready Python scalars.

    ``first_capture_step`` is an int, or ``None`` for an episode without capture (NaN).
    """
    row: dict[str, float | int | None] = {}
    for key, col in metrics.items():
        if key == "env":
            continue
        v = col[k].item()
        if isinstance(v, float) and math.isnan(v):
            v = None
        row[key] = int(v) if key == "first_capture_step" and v is not None else v
    return row


def terminal_state(env: VecEnv, prev: EnvState, actions: Any) -> EnvState:
    """The state right after ``env.step(actions)`` from ``prev``, before any auto-reset.

    ``VecEnv.step`` restarts finished envs in the same pass, so its state after an
    episode's last step is already the next episode's start. This replays that step with
    episode ends switched off; the kernels are pure and each env's random stream lives in
    ``prev``, so the replay is exact (same action and observation noise draws).
    """
    p = env.params._replace(max_steps=1 << 62, term_capture=False, term_collision=False)
    a = check_actions(actions, env.num_envs, env.agent_names)
    return core.step(p, prev, a)[0]


def _partial_metrics(env: VecEnv, out: core.StepOut) -> dict[str, np.ndarray]:
    """Metrics of the episodes in progress, from the state's running accumulators."""
    s = env.state
    ep = {
        "return": s.ep_return,
        "capture_events": s.ep_capture_events,
        "first_capture_step": s.ep_first_capture,
        "collision_steps": s.ep_collision_steps,
        "length": s.t,
    }
    ones = np.ones(env.num_envs, dtype=np.bool_)
    return episode_metrics(out._replace(truncated=ones, episode=ep), env.config.num_pursuers)


@dataclass(eq=False)
class Trajectory:
    """One recorded episode (env 0) of T steps, N agents (P pursuers first), K obstacles.

    Index ``t`` of the per-state arrays is the state after step ``t`` (0 = the start).
    """

    positions: np.ndarray  # (T+1, N, 2) km
    velocities: np.ndarray  # (T+1, N, 2) km/s
    headings: np.ndarray  # (T+1, N) rad
    obstacles: np.ndarray  # (T+1, K, 3) x, y, r km
    in_range: np.ndarray  # (T, P) bool: pursuer within attack range of an evader at step t+1
    collided: np.ndarray  # (T, N) bool: inside an obstacle
    rewards: np.ndarray  # (T, N) float32
    metrics: dict[str, float | int | None]  # SPEC §5, see pursuit.metrics.EPISODE_COLUMNS
    agent_names: tuple[str, ...]
    num_pursuers: int
    config: dict[str, Any] = field(default_factory=dict)  # the scenario, as plain data
    info: dict[str, Any] = field(default_factory=dict)  # scenario label, seed, policy names

    @property
    def num_steps(self) -> int:
        return int(self.rewards.shape[0])

    @property
    def first_in_range(self) -> np.ndarray:
        """(P,) int: 1-based step at which each pursuer first got within attack range, 0 = never."""
        hit = self.in_range.any(axis=0)
        return np.where(hit, np.argmax(self.in_range, axis=0) + 1, 0)

    def scenario(self) -> ScenarioConfig:
        """The recorded scenario as a validated config."""
        return load_scenario(self.config)

    _ARRAYS = (
        "positions",
        "velocities",
        "headings",
        "obstacles",
        "in_range",
        "collided",
        "rewards",
    )

    def save(self, path: str | Path) -> Path:
        """Write a compressed ``.npz`` (arrays, plus the rest as JSON); returns its path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "metrics": self.metrics,
            "agent_names": list(self.agent_names),
            "num_pursuers": self.num_pursuers,
            "config": self.config,
            "info": self.info,
        }
        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        with np.load(Path(path), allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in cls._ARRAYS}
        return cls(
            **arrays,
            metrics=meta["metrics"],
            agent_names=tuple(meta["agent_names"]),
            num_pursuers=meta["num_pursuers"],
            config=meta["config"],
            info=meta["info"],
        )


# --------------------------------------------------------------------------- rollout
def _label(scenario: Any) -> str:
    """A short name for titles: the preset's name, the TOML file's stem, else "custom"."""
    if isinstance(scenario, Path) or (isinstance(scenario, str) and scenario.endswith(".toml")):
        return Path(scenario).stem
    return scenario if isinstance(scenario, str) else "custom"


def rollout(
    env_or_scenario: VecEnv | str | Path | ScenarioConfig,
    pursuer_policy: TeamPolicy,
    evader_policy: TeamPolicy,
    seed: int,
    max_steps: int | None = None,
) -> Trajectory:
    """Play one episode from ``reset(seed)`` and record env 0 of the VecEnv.

    A policy is anything with ``act(obs_team (E, n, D)) -> (E, n, 2)``. The recording stops
    at the episode's end, or after ``max_steps`` steps (the metrics are then those of the
    unfinished episode). Given a scenario, a VecEnv with one env is made for it.
    """
    env = (
        env_or_scenario
        if isinstance(env_or_scenario, VecEnv)
        else VecEnv(load_scenario(env_or_scenario), num_envs=1, seed=seed)
    )
    limit = env.config.max_steps if max_steps is None else int(max_steps)
    if limit < 1:
        raise UsageError(f"max_steps: {max_steps!r} out of range; allowed [1, inf) or None")
    obs = env.reset(seed=seed)
    states = [env.state]
    in_range, collided, rewards = [], [], []
    metrics: dict[str, np.ndarray] | None = None
    for _ in range(limit):
        a = joint_action(pursuer_policy, evader_policy, obs)
        prev = env.state
        out = env.step(a)
        done = bool(out.done[0])
        states.append(terminal_state(env, prev, a) if done else env.state)
        in_range.append(out.in_range[0])
        collided.append(out.collided[0])
        rewards.append(out.reward[0])
        if done:
            metrics = episode_metrics(out, env.config.num_pursuers)
            break
        obs = out.obs
    if metrics is None:
        metrics = _partial_metrics(env, out)
    return Trajectory(
        positions=np.stack([s.pos[0] for s in states]),
        velocities=np.stack([s.vel[0] for s in states]),
        headings=np.stack([s.heading[0] for s in states]),
        obstacles=np.stack([s.obst[0] for s in states]),
        in_range=np.stack(in_range),
        collided=np.stack(collided),
        rewards=np.stack(rewards),
        metrics=episode_record(metrics, 0),
        agent_names=env.agent_names,
        num_pursuers=env.config.num_pursuers,
        config=to_dict(env.config),
        info={
            "scenario": _label(env_or_scenario),
            "seed": int(seed),
            "pursuers": _policy_name(pursuer_policy),
            "evaders": _policy_name(evader_policy),
        },
    )


def _policy_name(policy: Any) -> str:
    return str(getattr(policy, "name", type(policy).__name__))


# --------------------------------------------------------------------------- drawing
def _new_axes(width_in: float, height_in: float, dpi: float, fixed: bool) -> tuple[Figure, Axes]:
    """A figure on the Agg canvas with one axes; ``fixed`` margins (fast, for frames) or
    constrained layout (for a figure with a legend beside the arena)."""
    fig = Figure(figsize=(width_in, height_in), dpi=dpi, layout=None if fixed else "constrained")
    FigureCanvasAgg(fig)
    if fixed:
        fig.subplots_adjust(left=0.13, right=0.97, bottom=0.1, top=0.92)
    return fig, fig.add_subplot()


def _colors(n_p: int, n_e: int) -> list[Any]:
    """Pursuers in shades of red, evaders in shades of blue."""
    reds, blues = matplotlib.colormaps["Reds"], matplotlib.colormaps["Blues"]
    shade = lambda n: np.linspace(0.55, 0.95, n) if n > 1 else np.array([0.8])  # noqa: E731
    return [reds(x) for x in shade(n_p)] + [blues(x) for x in shade(n_e)]


def _arena(ax: Axes, config: ScenarioConfig) -> None:
    h = config.half
    ax.add_patch(Rectangle((-h, -h), 2 * h, 2 * h, fill=False, lw=1.2, color="black"))
    pad = 0.03 * 2 * h
    ax.set_xlim(-h - pad, h + pad)
    ax.set_ylim(-h - pad, h + pad)
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.yaxis.set_major_locator(MaxNLocator(5))
    ax.set_aspect("equal")
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")


def _config_of(traj: Trajectory, config: ScenarioConfig | None) -> ScenarioConfig:
    return config if config is not None else traj.scenario()


def plot_trajectories(
    traj: Trajectory,
    config: ScenarioConfig | None = None,
    ax: Axes | None = None,
    title: str | None = None,
) -> Figure:
    """Fig 13-style picture of an episode; returns the figure (drawn into ``ax`` if given).

    The arena; obstacles (gray discs at their final place, a faint path if they moved);
    each pursuer's path in shades of red, evaders' in blue, hollow circles at the starts,
    filled markers at the ends; the pursuers' attack ranges at the end (dashed); an ×
    where each pursuer first got within attack range, labelled with the step. Units km.
    ``config`` defaults to the one recorded in ``traj``.
    """
    config = _config_of(traj, config)
    fig, ax = _new_axes(8.4, 6.4, 100, False) if ax is None else (ax.get_figure(root=True), ax)
    assert fig is not None
    _arena(ax, config)
    pos, n_p = traj.positions, traj.num_pursuers
    for k, (x, y, r) in enumerate(traj.obstacles[-1]):
        ax.add_patch(Circle((x, y), r, color=_OBSTACLE, alpha=0.7, lw=0))
        path = traj.obstacles[:, k, :2]
        if np.ptp(path, axis=0).max() > 1e-9:
            ax.plot(path[:, 0], path[:, 1], color=_OBSTACLE, alpha=0.4, lw=1, ls=":")
    colors = _colors(n_p, len(traj.agent_names) - n_p)
    for i, name in enumerate(traj.agent_names):
        c, end = colors[i], ("o" if i < n_p else "*")
        ax.plot(pos[:, i, 0], pos[:, i, 1], color=c, lw=1.6, label=name.replace("_", " "))
        ax.plot(*pos[0, i], marker="o", mfc="white", mec=c, ms=7, mew=1.5)
        ax.plot(*pos[-1, i], marker=end, color=c, ms=9 if i < n_p else 13)
        if i < n_p:
            ring = Circle(tuple(pos[-1, i]), config.pursuer.attack_range, fill=False, color=c)
            ax.add_patch(ring).set(linestyle="--", linewidth=1)
    for i, t in enumerate(traj.first_in_range):
        if t > 0:
            ax.plot(*pos[t, i], marker="x", color="black", ms=10, mew=2)
            ax.annotate(f"t={t}", pos[t, i], xytext=(5, 5), textcoords="offset points", fontsize=8)
    handles = [*ax.get_legend_handles_labels()[0], *_legend_extras()]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    ax.set_title(title if title is not None else _default_title(traj), fontsize=10)
    return fig


def _legend_extras() -> list[Any]:
    return [
        Line2D([], [], marker="o", mfc="white", mec="black", ls="none", label="start"),
        Line2D([], [], marker="x", mew=2, color="black", ls="none", label="first in attack range"),
        Line2D([], [], color="black", ls="--", lw=1, label="attack range (end)"),
        Patch(color=_OBSTACLE, alpha=0.7, label="obstacle"),
    ]


def _default_title(traj: Trajectory) -> str:
    i, m = traj.info, traj.metrics
    first = m.get("first_capture_step")
    cap = f"first capture at step {first}" if first is not None else "no capture"
    who = f"{i.get('pursuers', '?')} pursuers vs {i.get('evaders', '?')} evaders"
    return f"{i.get('scenario', '')} (seed {i.get('seed', '?')}): {who}, {cap}"


def save_figure(fig: Figure, path: str | Path) -> list[Path]:
    """Write ``fig`` as PNG; a ``.pdf`` path writes the PDF and a PNG beside it."""
    path = Path(path)
    if path.suffix.lower() not in (".png", ".pdf"):
        raise UsageError(f"figure path {str(path)!r}: expected a .png or .pdf file name")
    path.parent.mkdir(parents=True, exist_ok=True)
    png = path.with_suffix(".png")
    fig.savefig(png, dpi=150)
    if path.suffix.lower() == ".pdf":
        fig.savefig(path)
        return [png, path]
    return [png]


class _Scene:
    """The artists of one moving picture of a game, updated in place frame by frame."""

    def __init__(self, ax: Axes, config: ScenarioConfig, trails: bool, blit: bool = False) -> None:
        _arena(ax, config)
        self.ax, self.blit = ax, blit
        n_p, n, n_o = config.num_pursuers, config.num_agents, config.n_obstacles
        self.n_p, self.attack = n_p, config.pursuer.attack_range
        self.head_len = 0.04 * config.arena_size
        colors = _colors(n_p, config.num_evaders)
        self.obst = [Circle((0, 0), 1, color=_OBSTACLE, alpha=0.7, lw=0) for _ in range(n_o)]
        self.trails = (
            [ax.plot([], [], color=colors[i], lw=1.4)[0] for i in range(n)] if trails else []
        )
        self.heads = [ax.plot([], [], color=colors[i], lw=2)[0] for i in range(n)]
        self.dots = [
            ax.plot(
                [],
                [],
                marker="o" if i < n_p else "*",
                ms=8 if i < n_p else 12,
                color=colors[i],
                ls="none",
            )[0]
            for i in range(n)
        ]
        self.rings = [Circle((0, 0), self.attack, fill=False, color=colors[i]) for i in range(n_p)]
        for patch in self.obst + self.rings:
            ax.add_patch(patch)
        self.clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=9)
        self.moving: list[Artist] = [
            *self.obst,
            *self.trails,
            *self.heads,
            *self.dots,
            *self.rings,
            self.clock,
        ]
        for artist in self.moving:
            artist.set_animated(blit)  # animated artists stay out of the background

    def show(self, traj: Trajectory, t: int) -> None:
        """Pose the scene at state ``t`` of ``traj``; when blitting, draw the moving artists."""
        hit = traj.in_range[t - 1] if t > 0 else None
        self.update(
            traj.positions[t], traj.headings[t], traj.obstacles[t], t, traj.positions[: t + 1], hit
        )
        if self.blit:
            for artist in self.moving:
                self.ax.draw_artist(artist)

    def update(
        self,
        pos: np.ndarray,
        heading: np.ndarray,
        obst: np.ndarray,
        t: int,
        trail: np.ndarray | None = None,
        in_range: np.ndarray | None = None,
    ) -> None:
        """pos (N, 2) km, heading (N,) rad, obst (K, 3), trail (t+1, N, 2), in_range (P,)."""
        for patch, (x, y, r) in zip(self.obst, obst, strict=True):
            patch.set_center((x, y))
            patch.set_radius(r)
        for i, line in enumerate(self.trails):
            if trail is not None:
                line.set_data(trail[:, i, 0], trail[:, i, 1])
        tip = pos + self.head_len * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
        for i, (dot, head) in enumerate(zip(self.dots, self.heads, strict=True)):
            dot.set_data([pos[i, 0]], [pos[i, 1]])
            head.set_data([pos[i, 0], tip[i, 0]], [pos[i, 1], tip[i, 1]])
        for i, ring in enumerate(self.rings):
            ring.set_center((pos[i, 0], pos[i, 1]))
            hit = in_range is not None and bool(in_range[i])
            ring.set_linestyle("-" if hit else "--")
            ring.set_linewidth(2.0 if hit else 1.0)
        self.clock.set_text(f"t = {t}")


def render_frame(
    state: EnvState, config: ScenarioConfig, env: int = 0, size_px: int = 480
) -> np.ndarray:
    """(size_px, size_px, 3) uint8 picture of env ``env`` of ``state`` (positions, headings,
    obstacles, the pursuers' attack ranges, the step count)."""
    fig, ax = _new_axes(size_px / 100, size_px / 100, 100, True)
    scene = _Scene(ax, config, trails=False)
    scene.update(state.pos[env], state.heading[env], state.obst[env], int(state.t[env]))
    canvas = fig.canvas
    assert isinstance(canvas, FigureCanvasAgg)
    canvas.draw()
    return np.ascontiguousarray(np.asarray(canvas.buffer_rgba())[..., :3])


def _check_animation_path(path: Path) -> None:
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise UsageError(f"animation path {str(path)!r}: expected a .gif or .mp4 file name")
    if suffix == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise UsageError(
            f"writing {str(path)!r} needs ffmpeg on the PATH, which was not found; "
            "install ffmpeg or write a .gif instead"
        )


def animate(
    traj: Trajectory,
    config: ScenarioConfig | None,
    path: str | Path,
    fps: int = GIF_FPS,
    progress: bool = True,
) -> Path:
    """Write the episode as a GIF (Pillow) or an MP4 (needs ffmpeg), one frame per state.

    GIF frames are blitted (only the moving artists are redrawn over a cached background)
    and share one palette, taken from the last frame, which holds every trail: about 4×
    faster than matplotlib's ``PillowWriter``, which redraws and re-quantises each frame,
    and free of palette flicker. MP4 goes through matplotlib's ``FFMpegWriter``.
    """
    path = Path(path)
    _check_animation_path(path)
    config = _config_of(traj, config)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = _new_axes(4.8, 4.8, 80, True)
    ax.set_title(_default_title(traj), fontsize=7)
    gif = path.suffix.lower() == ".gif"
    scene = _Scene(ax, config, trails=True, blit=gif)
    steps = tqdm(
        range(traj.num_steps + 1),
        desc=f"animation {path.name}",
        unit="frame",
        disable=not progress,
        leave=False,
    )
    if gif:
        canvas = fig.canvas
        assert isinstance(canvas, FigureCanvasAgg)
        canvas.draw()
        background = canvas.copy_from_bbox(fig.bbox)
        frames = []
        for t in steps:
            canvas.restore_region(background)
            scene.show(traj, t)
            frames.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3]))
        palette = frames[-1].quantize(colors=255)
        frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
        frames[0].save(
            path, save_all=True, append_images=frames[1:], loop=0, duration=round(1000 / fps)
        )
        return path
    writer = animation.FFMpegWriter(fps=fps)
    with writer.saving(fig, str(path), dpi=80):
        for t in steps:
            scene.show(traj, t)
            writer.grab_frame()
    return path


_write_animation = animate  # render_scripted's ``animate`` argument shadows the name


# --------------------------------------------------------------------------- CLI job
def render_scripted(
    scenario: str | Path | ScenarioConfig,
    overrides: Mapping[str, Any],
    pursuers: str,
    evaders: str,
    seed: int,
    out: Path,
    animate: bool = True,
) -> dict[str, Path]:
    """One episode of scripted policies: see :func:`render_players`."""
    return render_players(pursuers, evaders, scenario, overrides, seed, out, animate)


def render_players(
    pursuers: str | Path,
    evaders: str | Path,
    scenario: str | Path | ScenarioConfig | None = None,
    overrides: Mapping[str, Any] | None = None,
    seed: int = 0,
    out: Path = Path("render-output"),
    animate: bool = True,
) -> dict[str, Path]:
    """One episode of two players — scripted names or trained run folders — drawn to ``out``.

    Writes ``trajectory.png``, ``trajectory.npz``, ``metrics.json`` and, if ``animate``,
    ``episode.gif``; prints a one-line summary and where the files went. Returns the
    paths keyed ``figure``, ``trajectory``, ``metrics``, ``animation``. The scenario
    defaults to the training scenario of a run folder, else ``paper``.
    """
    from pursuit.evaluate import team_player
    from pursuit.runs import read_config

    if scenario is None:
        runs = [Path(x) for x in (pursuers, evaders) if Path(x).is_dir()]
        scenario = read_config(runs[0]).scenario if runs else "paper"
    config = load_scenario(scenario, **dict(overrides or {}))
    rng_p, rng_e = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    pol_p = team_player(pursuers, "pursuer", config, rng_p)
    pol_e = team_player(evaders, "evader", config, rng_e)
    traj = rollout(config, pol_p, pol_e, seed)
    traj.info["scenario"] = _label(scenario)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "figure": out / "trajectory.png",
        "trajectory": out / "trajectory.npz",
        "metrics": out / "metrics.json",
    }
    save_figure(plot_trajectories(traj, config), paths["figure"])
    traj.save(paths["trajectory"])
    record = {**traj.info, "metrics": traj.metrics, "config": traj.config}
    paths["metrics"].write_text(json.dumps(record, indent=2) + "\n")
    if animate:
        paths["animation"] = _write_animation(traj, config, out / "episode.gif")
    print(summary_line(traj))
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
    return paths


def summary_line(traj: Trajectory) -> str:
    """One line: who played, first capture, capture events, collisions, team returns."""
    m, i = traj.metrics, traj.info
    first = m["first_capture_step"]
    cap = f"first capture at step {first}" if first is not None else "no capture"
    return (
        f"{i['scenario']} seed {i['seed']}: {i['pursuers']} pursuers vs {i['evaders']} "
        f"evaders, {traj.num_steps} steps: {cap}, {m['capture_events']} capture events; "
        f"steps inside obstacles: pursuers {m['collision_steps_pursuers']}, evaders "
        f"{m['collision_steps_evaders']}; mean return: pursuers {m['return_pursuers']:.1f}, "
        f"evaders {m['return_evaders']:.1f}"
    )
