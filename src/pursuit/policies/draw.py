"""Pictures of recorded episodes: Fig 13-style plots, animations, single frames.

Everything draws on matplotlib ``Figure`` objects with the Agg canvas, never through
``pyplot``: nothing here needs a display or changes the caller's matplotlib backend.

>>> save_figure(plot_trajectories(traj), "fig13.png")
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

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

from pursuit.config import ScenarioConfig
from pursuit.env.state import EnvState
from pursuit.errors import UsageError
from pursuit.policies.rollout import Trajectory

__all__ = ["GIF_FPS", "animate", "plot_trajectories", "render_frame", "save_figure"]

GIF_FPS = 10
GIF_TITLE_CHARS = 62  # a line of the 8-pt title across the 384-pixel frame
_OBSTACLE = "0.55"


# --------------------------------------------------------------------------- drawing
def _new_axes(width_in: float, height_in: float, dpi: float, fixed: bool) -> tuple[Figure, Axes]:
    """A figure on the Agg canvas with one axes; ``fixed`` margins (fast, for frames) or
    constrained layout (for a figure with a legend beside the arena)."""
    fig = Figure(figsize=(width_in, height_in), dpi=dpi, layout=None if fixed else "constrained")
    FigureCanvasAgg(fig)
    if fixed:
        fig.subplots_adjust(left=0.13, right=0.97, bottom=0.1, top=0.92)
    return fig, fig.add_subplot()


#: Pursuers in warm, evaders in cool hues, each agent its own (tab10, colour-blind aware
#: order); the marker shape tells the team too (pursuers o, evaders *).
PURSUER_COLORS = ("tab:red", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "gold")
EVADER_COLORS = ("tab:blue", "tab:green", "tab:cyan", "tab:olive", "navy", "teal")


def _colors(n_p: int, n_e: int) -> list[Any]:
    """One distinct colour per agent: warm hues for pursuers, cool for evaders (cycled)."""
    return [PURSUER_COLORS[i % len(PURSUER_COLORS)] for i in range(n_p)] + [
        EVADER_COLORS[j % len(EVADER_COLORS)] for j in range(n_e)
    ]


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
    each agent's path in its own colour (warm hues for pursuers, cool for evaders), hollow
    circles at the starts, filled markers at the ends (pursuers ●, evaders ★); the
    pursuers' attack ranges at the end (dashed); an × where each pursuer first got within
    attack range, labelled with the step. Units km.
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
    text = title if title is not None else textwrap.fill(_default_title(traj), width=90)
    ax.set_title(text, fontsize=10)
    return fig


def _legend_extras() -> list[Any]:
    return [
        Line2D([], [], marker="o", mfc="white", mec="black", ls="none", label="start"),
        Line2D([], [], marker="o", color="black", ls="none", ms=7, label="end (pursuer)"),
        Line2D([], [], marker="*", color="black", ls="none", ms=11, label="end (evader)"),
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


def _animation_axes(traj: Trajectory) -> tuple[Figure, Axes]:
    """The animation's 384-pixel figure, its title wrapped to fit and given room."""
    fig, ax = _new_axes(4.8, 4.8, 80, True)
    title = textwrap.fill(_default_title(traj), width=GIF_TITLE_CHARS)
    fig.subplots_adjust(top=0.96 - 0.04 * (title.count("\n") + 1))  # room for every line
    ax.set_title(title, fontsize=8)
    return fig, ax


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
    fig, ax = _animation_axes(traj)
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
