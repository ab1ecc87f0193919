"""reset and step of a batch of games, composed from the kernels; pure functions.

``reset(p, s, mask) -> (s', obs)`` and ``step(p, s, actions) -> (s', out)`` never modify
their inputs. Inside, one compiled loop runs over the env axis (parallel over cores for
large batches); each env's update is a sequence of the per-env kernels of
``dynamics``, ``sensors``, ``rewards``, ``observe`` and ``spawn``. Finished envs are reset
in the same pass (auto-reset is a mask, not a Python branch): ``out.next_obs`` is the
true pre-reset next observation, ``out.obs`` the one to act on next.
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from pursuit.env.dynamics import integrate_agent, move_obstacles_env
from pursuit.env.observe import observe_env
from pursuit.env.params import EnvParams
from pursuit.env.rewards import events_env, rewards_env
from pursuit.env.rng import normal
from pursuit.env.sensors import readings_dirs
from pursuit.env.spawn import spawn_agents_env, spawn_obstacles_env
from pursuit.env.state import EnvState, copy_state
from pursuit.errors import SpawnError
from pursuit.threads import env_threads

PARALLEL_MIN_ENVS = 256  # below this, thread start-up costs more than it saves


_GYM_STEP = (
    "env.step() returns one StepOut, not Gymnasium's (obs, reward, terminated, truncated, "
    "info) tuple: write `out = env.step(actions)` and read its fields (out.obs, out.reward, "
    "out.terminated, out.truncated, out.next_obs, ...; see help(pursuit.StepOut))"
)


_GYM_RESET = (
    "a VecEnv observation is one mapping {'pursuer': (E, P, D), 'evader': (E, V, D)}, not "
    "Gymnasium's (obs, info) pair, and it is not iterated directly: write `obs = env.reset()` "
    "and use obs['pursuer'], obs.items() or obs.keys()"
)


class TeamObs(dict[str, np.ndarray]):
    """Observations of every team: ``{"pursuer": (E, P, D), "evader": (E, V, D)}`` float32.

    A dict that refuses plain iteration (``obs, info = env.reset()`` would silently unpack
    its two keys): use ``obs["pursuer"]``, ``obs.items()``, ``obs.keys()``. ``dict(obs)``
    gives a plain dict. Each row is one agent's observation (Eq 19/20, km and km/s): own
    ``[vx, vy, x, y]``, the teammates' positions relative to it (index order), the
    opponents' relative positions, then the range readings of the sensor rays (km, L = no
    obstacle within range) — 4 + 2 (3 − 1) + 2 · 1 + 5 = 15 numbers in the 3-vs-1 game.
    """

    __slots__ = ()

    def __iter__(self) -> Any:
        raise TypeError(_GYM_RESET)

    def __repr__(self) -> str:
        return "TeamObs(" + ", ".join(f"{k}={describe(v)}" for k, v in self.items()) + ")"


@dataclass(eq=False, slots=True)  # not frozen: frozen fields cost ~1.5 µs a step
class StepOut:
    """What one batched step returns: E envs, N agents (P pursuers first, then V evaders).

    Fields (read them by name; a StepOut is not a tuple and refuses to be unpacked):

    - ``obs``: the observations to act on next, ``{"pursuer": (E, P, D), "evader": (E, V, D)}``
      float32; an env whose episode just ended shows its next episode's first observation.
    - ``next_obs``: the true next observations, before any reset (the bootstrap target's
      input at a time limit); equal to ``obs`` where no episode ended.
    - ``reward``: (E, N) float32, each agent's reward of this step (docs/spec.md §3).
    - ``terminated``: (E,) bool, the episode ended by a terminal event (capture or collision,
      when the scenario's ``terminate_on_*`` options are on).
    - ``truncated``: (E,) bool, the episode reached ``max_steps`` (T = 50) without one.
    - ``in_range``: (E, P) bool, pursuer within attack range of an evader after this step.
    - ``caught_by``: (E, V) int64, how many pursuers are within attack range of each evader.
    - ``collided``: (E, N) bool, the agent is inside an obstacle.
    - ``unsafe``: (E, N) bool, a teammate is closer than ``dis_safe``.
    - ``episode``: end-of-episode accumulators, valid where ``done``: ``return`` (E, N)
      undiscounted returns, ``capture_events`` (E,), ``first_capture_step`` (E,) 1-based
      (0 = none), ``collision_steps`` (E, N), ``length`` (E,) steps; per-episode metrics
      from them: :func:`pursuit.env.metrics.episode_metrics`.
    - ``done`` (property): ``terminated | truncated``.
    """

    obs: TeamObs
    next_obs: TeamObs
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    in_range: np.ndarray
    caught_by: np.ndarray
    collided: np.ndarray
    unsafe: np.ndarray
    episode: dict[str, np.ndarray]

    @property
    def done(self) -> np.ndarray:
        """(E,) bool: the episode ended in this step (terminated or truncated)."""
        return self.terminated | self.truncated

    def _replace(self, **changes: Any) -> StepOut:
        """A copy with some fields replaced (as NamedTuple's ``_replace``)."""
        return dataclasses.replace(self, **changes)

    def __iter__(self) -> Any:
        raise TypeError(_GYM_STEP)

    def __getitem__(self, index: Any) -> Any:
        raise TypeError(_GYM_STEP)

    def __repr__(self) -> str:
        lines = [f"  {f.name}={describe(getattr(self, f.name))}," for f in dataclasses.fields(self)]
        return "StepOut(\n" + "\n".join(lines) + "\n)"


def describe(value: Any) -> str:
    """A short description of an array or a dict of arrays: ``float32(64, 3, 15)``."""
    if isinstance(value, np.ndarray):
        return f"{value.dtype}{value.shape}"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k!r}: {describe(v)}" for k, v in value.items()) + "}"
    return repr(value)


# --------------------------------------------------------------------------- per env
@njit(cache=True)
def _noise_obs(rng: np.ndarray, o: np.ndarray, sigma: float, n_reads: int, sense: float) -> None:
    """Gaussian noise on every component; readings stay in [0, L]."""
    m = o.shape[0]
    for c in range(m):
        o[c] += sigma * normal(rng)
        if c >= m - n_reads:
            o[c] = min(max(o[c], 0.0), sense)


@njit(cache=True)
def _observe(p: EnvParams, pos, vel, head, obst, rng, out_p, out_e, reads) -> None:
    """One env's observations into out_p/out_e; ``reads`` (N, R) is scratch space."""
    n = pos.shape[0]
    n_r = p.ray_angles.shape[0]
    for i in range(n):
        readings_dirs(
            pos[i, 0],
            pos[i, 1],
            head[i],
            obst,
            p.ray_cos,
            p.ray_sin,
            p.sense[i],
            p.see_walls,
            p.half,
            reads[i],
        )
    observe_env(pos, vel, reads, p.n_p, out_p, out_e)
    if p.obs_noise > 0.0:
        for i in range(n):
            o = out_p[i] if i < p.n_p else out_e[i - p.n_p]
            _noise_obs(rng, o, p.obs_noise, n_r, p.sense[i])


@njit(cache=True)
def _reset_env(p: EnvParams, s: EnvState, e: int) -> bool:
    """Start a new episode in env e (in place on the state's arrays)."""
    rng = s.rng[e : e + 1]
    ok = True
    if p.has_fixed_obst:
        s.obst[e] = p.fixed_obst
        s.obst_vel[e] = 0.0
    else:
        ok = spawn_obstacles_env(
            rng,
            p.n_o,
            p.half,
            p.r_min,
            p.r_max,
            p.obst_speed,
            p.spawn_tries,
            s.obst[e],
            s.obst_vel[e],
        )
    if ok:
        ok = spawn_agents_env(
            rng,
            p.n_p,
            p.half,
            s.obst[e],
            p.spawn_margin,
            p.attack,
            p.spawn_tries,
            p.fixed_pos,
            p.fixed_pos_mask,
            p.fixed_head,
            p.fixed_head_mask,
            s.pos[e],
            s.heading[e],
        )
    s.vel[e] = 0.0
    s.t[e] = 0
    s.ep_return[e] = 0.0
    s.ep_capture_events[e] = 0
    s.ep_first_capture[e] = 0
    s.ep_collision_steps[e] = 0
    return ok


@njit(cache=True, inline="always")  # inlined: no per-env copy of the argument tuples
def _step_env(p: EnvParams, s: EnvState, e: int, act, o, ev, r, reads) -> None:
    """Advance env e one step in place; fill its row of the outputs ``o`` and ``ev``.

    ``r`` (N,) and ``reads`` (N, R) are scratch space, reused across envs.
    """
    obs_p, obs_e, nobs_p, nobs_e, rew, term, trunc, fin = o
    in_range, caught_by, collided, unsafe, nearest, failed = ev
    rng = s.rng[e : e + 1]
    n = s.pos.shape[1]
    for i in range(n):
        fx, fy = act[e, i, 0], act[e, i, 1]
        if p.act_noise > 0.0:
            fx = min(max(fx + p.act_noise * normal(rng), -1.0), 1.0)
            fy = min(max(fy + p.act_noise * normal(rng), -1.0), 1.0)
        out = integrate_agent(
            s.pos[e, i, 0],
            s.pos[e, i, 1],
            s.vel[e, i, 0],
            s.vel[e, i, 1],
            s.heading[e, i],
            fx,
            fy,
            p.amax[i],
            p.vmax[i],
            p.dt,
            p.half,
        )
        s.pos[e, i, 0], s.pos[e, i, 1], s.vel[e, i, 0], s.vel[e, i, 1], s.heading[e, i] = out
    if p.obst_speed > 0.0 and not p.has_fixed_obst:
        move_obstacles_env(s.obst[e], s.obst_vel[e], p.dt, p.half)
    events_env(
        s.pos[e],
        s.obst[e],
        p.n_p,
        p.attack,
        p.dis_safe,
        nearest[e],
        in_range[e],
        caught_by[e],
        collided[e],
        unsafe[e],
    )
    rewards_env(
        nearest[e], in_range[e], caught_by[e], collided[e], unsafe[e], p.beta1, p.beta2, p.beta3, r
    )
    s.t[e] += 1
    captures = 0
    for i in range(n):
        rew[e, i] = r[i]
        s.ep_return[e, i] += r[i]
        s.ep_collision_steps[e, i] += collided[e, i]
    for i in range(p.n_p):
        captures += in_range[e, i]
    s.ep_capture_events[e] += captures
    if captures > 0 and s.ep_first_capture[e] == 0:
        s.ep_first_capture[e] = s.t[e]
    term[e] = (p.term_capture and captures > 0) or (p.term_collision and collided[e].any())
    trunc[e] = (not term[e]) and s.t[e] >= p.max_steps
    _observe(p, s.pos[e], s.vel[e], s.heading[e], s.obst[e], rng, nobs_p[e], nobs_e[e], reads)
    if term[e] or trunc[e]:
        ret, cap_ev, first, coll, length = fin
        ret[e] = s.ep_return[e]
        cap_ev[e], first[e], length[e] = s.ep_capture_events[e], s.ep_first_capture[e], s.t[e]
        coll[e] = s.ep_collision_steps[e]
        failed[e] = not _reset_env(p, s, e)
        _observe(p, s.pos[e], s.vel[e], s.heading[e], s.obst[e], rng, obs_p[e], obs_e[e], reads)
    else:
        obs_p[e] = nobs_p[e]
        obs_e[e] = nobs_e[e]


# --------------------------------------------------------------------------- batched
@njit(cache=True, nogil=True)
def _reset_loop(p, s, mask, obs_p, obs_e, failed):
    reads = np.empty((s.pos.shape[1], p.ray_angles.shape[0]))
    for e in range(mask.shape[0]):
        if mask[e]:
            failed[e] = not _reset_env(p, s, e)
        rng = s.rng[e : e + 1]
        _observe(p, s.pos[e], s.vel[e], s.heading[e], s.obst[e], rng, obs_p[e], obs_e[e], reads)


@njit(cache=True, nogil=True)
def _step_loop(p, s, act, o, ev):
    n = s.pos.shape[1]
    r, reads = np.empty(n), np.empty((n, p.ray_angles.shape[0]))
    for e in range(act.shape[0]):
        _step_env(p, s, e, act, o, ev, r, reads)


_POOL: ThreadPoolExecutor | None = None


def num_threads() -> int:
    """Worker threads for large batches (:func:`pursuit.threads.env_threads`)."""
    return env_threads()


def _sliced(tree: Any, a: int, b: int) -> Any:
    """The env rows a:b of every array in a (nested) tuple; views, so writes land in place."""
    if isinstance(tree, np.ndarray):
        return tree[a:b]
    if isinstance(tree, EnvState):
        return EnvState(*(x[a:b] for x in tree))
    return tuple(_sliced(x, a, b) for x in tree)


def _run(kernel: Any, p: EnvParams, *args: Any) -> None:
    """Run ``kernel(p, *args)`` over the env axis; in chunks on threads for large batches.

    The compiled kernels release the GIL, and envs are independent, so chunks run in
    parallel and give results identical to one pass.
    """
    global _POOL
    e_n = args[0].pos.shape[0]
    k = min(num_threads(), e_n // PARALLEL_MIN_ENVS)
    if k <= 1:
        kernel(p, *args)
        return
    if _POOL is None or _POOL._max_workers < k:
        _POOL = ThreadPoolExecutor(max_workers=k, thread_name_prefix="pursuit-env")
    bounds = np.linspace(0, e_n, k + 1).astype(int)
    futures: list[Future[None]] = []
    try:
        for a, b in zip(bounds, bounds[1:]):
            futures.append(_POOL.submit(kernel, p, *_sliced(args, a, b)))
        for f in futures:
            f.result()
    except BaseException:
        # E.g. Ctrl-C or SIGTERM (KeyboardInterrupt) inside submit(), after it started a
        # worker thread and before it registered that thread for interpreter exit, which
        # then waited for it forever. Closing the pool wakes every worker, registered or
        # not (they share one queue); the chunks already running end before we re-raise,
        # so nothing writes into the arrays afterwards.
        pool, _POOL = _POOL, None
        pool.shutdown(wait=False, cancel_futures=True)
        wait(futures)
        raise


def _obs_buffers(p: EnvParams, num_envs: int) -> tuple[np.ndarray, np.ndarray]:
    f4 = np.float32
    return np.empty((num_envs, p.n_p, p.obs_dim_p), f4), np.empty(
        (num_envs, p.n_e, p.obs_dim_e), f4
    )


def _obs_dict(obs_p: np.ndarray, obs_e: np.ndarray) -> TeamObs:
    return TeamObs(pursuer=obs_p, evader=obs_e)


def _raise_spawn(p: EnvParams, failed: np.ndarray) -> None:
    if failed.any():
        raise SpawnError(
            f"could not place every obstacle and agent in env {int(np.argmax(failed))} after "
            f"{p.spawn_tries} tries each (spawn_tries): arena_size={2 * p.half:g} km, "
            f"num_obstacles={p.n_o}, obstacle_radius=({p.r_min:g}, {p.r_max:g}) km, "
            f"spawn_margin={p.spawn_margin:g} km, pursuer.attack_range={p.attack:g} km. "
            "Use a larger arena, fewer or smaller obstacles, or a smaller margin."
        )


def reset(p: EnvParams, s: EnvState, mask: np.ndarray | None = None) -> tuple[EnvState, TeamObs]:
    """New episodes in the envs where ``mask`` (E,) is True (all if None).

    The RNG streams in ``s.rng`` must be seeded (see :func:`pursuit.env.rng.env_keys`).
    Returns the new state and the observations of every env.
    """
    s2 = copy_state(s)
    e_n = s.num_envs
    mask = np.ones(e_n, dtype=np.bool_) if mask is None else np.asarray(mask, dtype=np.bool_)
    obs_p, obs_e = _obs_buffers(p, e_n)
    failed = np.zeros(e_n, dtype=np.bool_)
    _run(_reset_loop, p, s2, mask, obs_p, obs_e, failed)
    _raise_spawn(p, failed)
    return s2, _obs_dict(obs_p, obs_e)


def step(p: EnvParams, s: EnvState, actions: np.ndarray) -> tuple[EnvState, StepOut]:
    """Advance every env one step with force commands ``actions`` (E, N, 2) in [-1, 1]."""
    s2 = copy_state(s)
    e_n, n = s.pos.shape[0], s.pos.shape[1]
    obs_p, obs_e = _obs_buffers(p, e_n)
    nobs_p, nobs_e = np.empty_like(obs_p), np.empty_like(obs_e)
    rew = np.empty((e_n, n), np.float32)
    term, trunc = np.zeros(e_n, np.bool_), np.zeros(e_n, np.bool_)
    fin = (
        np.zeros((e_n, n)),
        np.zeros(e_n, np.int64),
        np.zeros(e_n, np.int64),
        np.zeros((e_n, n), np.int64),
        np.zeros(e_n, np.int64),
    )
    ev = (
        np.zeros((e_n, p.n_p), np.bool_),
        np.zeros((e_n, p.n_e), np.int64),
        np.zeros((e_n, n), np.bool_),
        np.zeros((e_n, n), np.bool_),
        np.empty((e_n, n)),
        np.zeros(e_n, np.bool_),
    )
    act = np.ascontiguousarray(actions, dtype=np.float64)
    _run(_step_loop, p, s2, act, (obs_p, obs_e, nobs_p, nobs_e, rew, term, trunc, fin), ev)
    _raise_spawn(p, ev[5])
    ret, cap_ev, first, coll, length = fin
    episode = {
        "return": ret,
        "capture_events": cap_ev,
        "first_capture_step": first,
        "collision_steps": coll,
        "length": length,
    }
    out = StepOut(
        obs=_obs_dict(obs_p, obs_e),
        next_obs=_obs_dict(nobs_p, nobs_e),
        reward=rew,
        terminated=term,
        truncated=trunc,
        in_range=ev[0],
        caught_by=ev[1],
        collided=ev[2],
        unsafe=ev[3],
        episode=episode,
    )
    return s2, out
