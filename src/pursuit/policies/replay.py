"""Replays: recorded episodes as one self-contained HTML page (arena, agents, rays, events).

The page is the template ``replay.html`` (vanilla JavaScript drawing on a canvas; no
network, no server, nothing external) with the episodes embedded as JSON. Every number is
stored as an integer in thousandths of its unit — positions, obstacles and readings in
metres (±0.5 m), velocities in m/s, headings in mrad, rewards and returns in 0.001 — so a
50-step 3v1 episode adds about 14 kB to the 30 kB viewer.

>>> trajs = record_episodes("greedy", "flee", "paper", seed=0, episodes=3)
>>> write_replay(trajs, "replay.html")
"""

from __future__ import annotations

import html
import json
import re
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import to_hex
from tqdm.auto import tqdm

from pursuit.config import ScenarioConfig
from pursuit.env.metrics import json_ready
from pursuit.env.params import make_params
from pursuit.errors import UsageError
from pursuit.policies.draw import _OBSTACLE, _colors, _default_title
from pursuit.policies.rollout import Trajectory, rollout

__all__ = [
    "MAX_EPISODES",
    "SCALE",
    "decode_episode",
    "read_replay",
    "record_episodes",
    "replay_payload",
    "write_replay",
]

SCALE = 1000  # stored integer = round(value × SCALE): metres, m/s, mrad, 0.001 reward
MAX_EPISODES = 1000  # about 12 MB of page at 50 steps each
FORMAT = 1  # version of the embedded data layout
_TOKEN = "/*__REPLAY_DATA__*/"
_RAY_MAP = "Greens"  # sensor readings: dark green = an obstacle close, pale = near the range L


# --------------------------------------------------------------------------- data
def _q(a: np.ndarray) -> list[int]:
    """Flattened, quantised to integers in thousandths (C order)."""
    return np.rint(np.asarray(a, np.float64) * SCALE).astype(np.int64).ravel().tolist()


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(T,) bool → [(first, last)] 1-based steps of each run of True."""
    padded = np.concatenate([[False], flags, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a) + 1, int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _events(traj: Trajectory) -> list[dict[str, Any]]:
    """Capture and collision spans, in step order: which pursuer had which evader within its
    attack range, which agent was inside which obstacle, from step ``t0`` to ``t1``."""
    pos, obst, p = traj.positions, traj.obstacles, traj.num_pursuers
    out = []
    for i in range(p):
        for t0, t1 in _runs(traj.in_range[:, i]):
            d = np.linalg.norm(pos[t0, p:] - pos[t0, i], axis=-1)  # the nearest evader
            e = {"kind": "capture", "agent": i, "other": p + int(np.argmin(d)), "t0": t0}
            out.append({**e, "t1": t1})
    for i in range(traj.collided.shape[1]):
        for t0, t1 in _runs(traj.collided[:, i]):
            gap = np.linalg.norm(obst[t0, :, :2] - pos[t0, i], axis=-1) - obst[t0, :, 2]
            e = {"kind": "collision", "agent": i, "other": int(np.argmin(gap)), "t0": t0}
            out.append({**e, "t1": t1})
    return sorted(out, key=lambda e: (e["t0"], e["kind"], e["agent"]))


def _scenario_view(config: ScenarioConfig) -> dict[str, Any]:
    """The scenario numbers the page draws with (km, rad, s)."""
    p = make_params(config)
    return {
        "half": config.half,
        "dt": config.dt,
        "attack": config.pursuer.attack_range,
        "sense": p.sense.tolist(),
        "ray_angles": [round(float(a), 6) for a in p.ray_angles],
        "max_steps": config.max_steps,
        "obstacle_speed": config.obstacle_speed,
    }


def episode_payload(traj: Trajectory, index: int = 0) -> dict[str, Any]:
    """One episode as the page's JSON: quantised flat arrays (C order) plus what to show."""
    config = traj.scenario()
    n_p, n = traj.num_pursuers, len(traj.agent_names)
    obst = traj.obstacles
    static = bool(np.ptp(obst, axis=0).max() <= 0.0) if obst.size else True
    returns = np.cumsum(traj.rewards.astype(np.float64), axis=0)
    return {
        "index": index,
        "title": _default_title(traj),
        "info": json_ready(traj.info),
        "metrics": json_ready(traj.metrics),
        "scenario": _scenario_view(config),
        "names": list(traj.agent_names),
        "num_pursuers": n_p,
        "colors": [to_hex(c) for c in _colors(n_p, n - n_p)],
        "T": traj.num_steps,
        "K": int(obst.shape[1]),
        "R": int(traj.readings.shape[-1]) if traj.readings is not None else 0,
        "pos": _q(traj.positions),
        "vel": _q(traj.velocities),
        "heading": _q(traj.headings),
        "obst_static": static,
        "obst": _q(obst[0] if static else obst),
        "readings": _q(traj.readings) if traj.readings is not None else None,
        "in_range": traj.in_range.astype(np.int8).ravel().tolist(),
        "collided": traj.collided.astype(np.int8).ravel().tolist(),
        "rewards": _q(traj.rewards),
        "returns": _q(returns),
        "events": _events(traj),
    }


def replay_payload(trajs: Sequence[Trajectory], title: str | None = None) -> dict[str, Any]:
    """Everything the page shows: the episodes, the colours, the units of the numbers."""
    if not trajs:
        raise UsageError("replay: no episodes to write")
    ray_map = colormaps[_RAY_MAP]
    return {
        "format": FORMAT,
        "scale": SCALE,
        "title": title or _page_title(trajs),
        "obstacle_color": to_hex(_OBSTACLE),
        "ray_colors": [to_hex(ray_map(x)) for x in np.linspace(0.95, 0.35, 9)],  # 0 → L
        "episodes": [episode_payload(t, k) for k, t in enumerate(trajs)],
    }


def _page_title(trajs: Sequence[Trajectory]) -> str:
    i = trajs[0].info
    n = f", {len(trajs)} episodes" if len(trajs) > 1 else ""
    return (
        f"pursuit replay: {i.get('scenario', '')}, {i.get('pursuers', '?')} pursuers vs "
        f"{i.get('evaders', '?')} evaders{n}"
    )


def decode_episode(episode: Mapping[str, Any], scale: int = SCALE) -> dict[str, np.ndarray]:
    """The arrays of one embedded episode back in their units (km, km/s, rad), shaped as in
    :class:`Trajectory` — for tools and tests reading a page."""
    t, k, r, n = episode["T"], episode["K"], episode["R"], len(episode["names"])
    obst = np.asarray(episode["obst"], np.float64) / scale
    out = {
        "positions": np.asarray(episode["pos"], np.float64).reshape(t + 1, n, 2) / scale,
        "velocities": np.asarray(episode["vel"], np.float64).reshape(t + 1, n, 2) / scale,
        "headings": np.asarray(episode["heading"], np.float64).reshape(t + 1, n) / scale,
        "obstacles": np.broadcast_to(obst.reshape(-1, k, 3), (t + 1, k, 3)),
        "in_range": np.asarray(episode["in_range"], bool).reshape(t, -1),
        "collided": np.asarray(episode["collided"], bool).reshape(t, n),
        "rewards": np.asarray(episode["rewards"], np.float64).reshape(t, n) / scale,
    }
    if episode["readings"] is not None:
        out["readings"] = np.asarray(episode["readings"], np.float64).reshape(t + 1, n, r) / scale
    return out


# --------------------------------------------------------------------------- page
def _template() -> str:
    return resources.files("pursuit.policies").joinpath("replay.html").read_text("utf-8")


def _script_json(payload: Mapping[str, Any]) -> str:
    """JSON safe inside a <script> element: ``<``, ``>`` and ``&`` only occur in strings,
    where their \\u escapes mean the same, so no ``</script>`` can end the element early."""
    text = json.dumps(payload, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def write_replay(
    trajs: Sequence[Trajectory] | Trajectory, path: str | Path, title: str | None = None
) -> Path:
    """Write the episodes as one self-contained HTML page; returns its path."""
    trajs = [trajs] if isinstance(trajs, Trajectory) else list(trajs)
    path = _html_path(path)
    payload = replay_payload(trajs, title)
    page = _template()
    page = page.replace("__TITLE__", html.escape(payload["title"]))
    page = page.replace(_TOKEN, _script_json(payload))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path


def _html_path(path: str | Path) -> Path:
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise UsageError(f"--out: {str(path)!r}: expected an .html file name")
    return path


def read_replay(path: str | Path) -> dict[str, Any]:
    """The data embedded in a page written by :func:`write_replay`."""
    text = Path(path).read_text("utf-8")
    m = re.search(r'<script type="application/json" id="replay-data">(.*?)</script>', text, re.S)
    if m is None:
        raise UsageError(f"{path}: not a pursuit replay page (no embedded episode data)")
    data: dict[str, Any] = json.loads(m.group(1))
    return data


# --------------------------------------------------------------------------- recording
def record_episodes(
    pursuers: str | Path,
    evaders: str | Path,
    scenario: str | Path | ScenarioConfig | None = None,
    overrides: Mapping[str, Any] | None = None,
    seed: int = 0,
    episodes: int = 1,
    progress: bool = False,
    checkpoint: str = "newest",
) -> list[Trajectory]:
    """Episodes 0 … ``episodes``-1 of two players (scripted names or run folders), from the
    same starts as ``evaluate`` with this seed: deterministic players replay its episodes.

    The scenario and ``overrides`` resolve as for ``evaluate`` (the first trained player's
    training scenario by default, else ``paper``); run folders load as
    :func:`pursuit.load_policy` with ``checkpoint``.
    """
    from pursuit.policies.evaluate import check_episodes
    from pursuit.policies.render import game

    episodes = check_episodes(episodes, MAX_EPISODES)
    config, pol_p, pol_e, label = game(pursuers, evaders, scenario, overrides, seed, checkpoint)
    trajs = []
    for k in tqdm(range(episodes), desc="replay", unit="ep", disable=not progress, leave=False):
        traj = rollout(config, pol_p, pol_e, seed, episode=k)
        traj.info.update(scenario=label, start=k)
        trajs.append(traj)
    return trajs


def replay_players(
    pursuers: str | Path | None = None,
    evaders: str | Path | None = None,
    out: str | Path = "replay.html",
    trajectories: Sequence[str | Path] = (),
    scenario: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    seed: int = 0,
    episodes: int = 1,
    progress: bool = True,
    checkpoint: str = "newest",
) -> Path:
    """The ``replay`` command: record episodes of two players (None: greedy pursuers, a
    fleeing evader — as ``rollout`` and ``render``), or read ``trajectory.npz`` files, and
    write them as one HTML page; prints what it holds and where it went."""
    out = _html_path(out)  # before any episode is played
    if trajectories:
        if pursuers is not None or evaders is not None:
            raise UsageError("replay: give --trajectory, or --pursuers-from/--evaders-from")
        folders = [str(p) for p in trajectories if Path(p).is_dir()]
        if folders:
            raise UsageError(f"--trajectory: a folder, not a trajectory file: {', '.join(folders)}")
        missing = [str(p) for p in trajectories if not Path(p).is_file()]
        if missing:
            raise UsageError(f"--trajectory: no such file: {', '.join(missing)}")
        try:
            trajs = [Trajectory.load(p) for p in trajectories]
        except UsageError as exc:
            raise UsageError(f"--trajectory {exc}") from None
    else:
        trajs = record_episodes(
            "greedy" if pursuers is None else pursuers,
            "flee" if evaders is None else evaders,
            scenario,
            overrides,
            seed,
            episodes,
            progress,
            checkpoint,
        )
    path = write_replay(trajs, out)
    caught = sum(t.metrics.get("first_capture_step") is not None for t in trajs)
    steps = sum(t.num_steps for t in trajs)
    print(f"{len(trajs)} episode{'s' * (len(trajs) > 1)}, {steps} steps, {caught} with a capture")
    print(f"replay: {path} ({path.stat().st_size / 1024:.0f} KiB; open it in a browser)")
    return path
