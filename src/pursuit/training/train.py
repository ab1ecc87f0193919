"""Training: collect → store → update → log → checkpoint, one algorithm per team.

The cadence is SPEC §4's (openai/maddpg): one update round — a gradient step for every
agent of every learned team — each ``update_every`` env steps counted over all envs, once
the buffer holds ``warmup`` transitions. The number of envs changes the speed of a run,
not its number of episodes or updates.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
import warnings
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import torch

from pursuit.algos.learner import Learner
from pursuit.config import ConfigError, to_dict
from pursuit.config.run import RunConfig
from pursuit.env.metrics import episode_metrics
from pursuit.env.state import EnvState
from pursuit.env.vector import VecEnv
from pursuit.errors import CheckpointError, Interrupted, NumericalError, UsageError
from pursuit.seeding import run_seeds
from pursuit.training import checkpoint
from pursuit.training.allocator import retain_freed_memory
from pursuit.training.buffer import ReplayBuffer
from pursuit.training.runs import (
    DONE,
    METRICS,
    RESUMABLE_CHANGES,
    MetricsWriter,
    flatten,
    format_diff,
    prepare_run_dir,
)

CKPT_DIR = "checkpoints"


@dataclass
class Counters:
    episodes: int = 0
    env_steps: int = 0
    vec_steps: int = 0
    updates: int = 0
    metrics_rows: int = 0
    last_ckpt_episode: int = 0


@dataclass
class TrainResult:
    run_dir: Path
    episodes: int
    updates: int
    env_steps: int
    seconds: float
    checkpoint: Path | None


class StopFlag:
    """SIGINT/SIGTERM: the first asks for a clean save-and-exit, a second exits at once."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> StopFlag:
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(ValueError):  # not the main thread: no signal handling
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is not None:
            print("\npursuit: second interrupt, exiting now", file=sys.stderr)
            os._exit(130)
        self.signum = signum
        print(
            f"\npursuit: {signal.Signals(signum).name}: saving a checkpoint, then stopping "
            "(interrupt again to exit at once)",
            file=sys.stderr,
        )

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


class Trainer:
    """Holds every piece of a run; ``run()`` trains to the configured episode count."""

    def __init__(
        self,
        run: RunConfig,
        run_dir: Path | str,
        resume: bool | str = False,
        overwrite: bool = False,
        progress: bool = True,
    ) -> None:
        self.run, self.run_dir, self.progress = run, Path(run_dir), progress
        t = run.train
        if t.device.startswith("cuda") and not torch.cuda.is_available():
            raise UsageError(f"train.device: {t.device!r} but CUDA is not available here; use cpu")
        torch.set_num_threads(t.threads or os.cpu_count() or 1)
        retain_freed_memory()  # process-wide, for the rounds' working set (training.allocator)
        seeds = run_seeds(t.seed)
        # Whatever can refuse the config (memory estimates, unplaceable geometry) runs before
        # the run folder is created, so a refused run leaves nothing behind.
        try:
            self.env = VecEnv(run.scenario, t.num_envs, seed=seeds.env)
        except ConfigError as exc:
            raise ConfigError(f"train.{exc.path}", exc.message) from None
        cfg = run.scenario
        shapes = {
            "pursuer": (cfg.num_pursuers, cfg.pursuer_obs_dim),
            "evader": (cfg.num_evaders, cfg.evader_obs_dim),
        }
        self.buffer = ReplayBuffer(t.buffer_size, shapes, cfg.num_agents, seed=seeds.buffer)
        self.learner = Learner(run, seed=seeds.learner)
        first_obs = self.env.reset()
        resuming = prepare_run_dir(self.run_dir, run, bool(resume), overwrite)
        self.c = Counters()
        self.ckpt_root = self.run_dir / CKPT_DIR
        checkpoint.clean_temporaries(self.ckpt_root)
        self.last_ckpt: Path | None = None
        if resuming:
            path = checkpoint.latest(self.ckpt_root, auto=resume == "auto")
            if path is None:
                warnings.warn(
                    f"{self.ckpt_root}: no checkpoint yet; training {self.run_dir} from the start",
                    stacklevel=2,
                )
                self.obs = first_obs
                keep_rows = 0
            else:
                self._restore(path)
                keep_rows = self.c.metrics_rows
        else:
            self.obs = first_obs
            keep_rows = None
        self.metrics = MetricsWriter(self.run_dir / METRICS, keep_rows)
        self.recent: deque[float] = deque(maxlen=100)
        self.last_stats: dict[str, torch.Tensor] = {}

    # ---------------------------------------------------------------- state
    def state(self) -> dict[str, Any]:
        s = self.env.state
        return {
            "counters": dict(vars(self.c)),
            "learner": self.learner.state_dict(),
            "env": {k: getattr(s, k) for k in s._fields},
            "env_seed": self.env._seed,
            "obs": dict(self.obs),
        }

    def save(self) -> Path:
        """Write a verified checkpoint of everything; prune old ones after it verifies.

        Never rewrites the checkpoint of the current state (a stop right after a periodic
        save), and never writes non-finite weights or optimiser moments: the last good
        checkpoint stays the newest.
        """
        c = self.c
        name = checkpoint.checkpoint_name(c.episodes, c.updates, c.vec_steps)
        if (
            self.last_ckpt is not None
            and self.last_ckpt.name == name
            and checkpoint._is_valid(self.last_ckpt)
        ):
            return self.last_ckpt
        _check_finite_state(self.learner, self.last_ckpt)
        try:
            self.metrics.flush()
        except OSError as exc:
            raise CheckpointError(
                f"{self.metrics.path}: could not write the metrics "
                f"({exc.strerror or exc}); the previous checkpoints are kept"
            ) from None
        c.last_ckpt_episode = c.episodes
        meta = {
            "episodes": c.episodes,
            "updates": c.updates,
            "env_steps": c.env_steps,
            "metrics_rows": c.metrics_rows,
            "config": to_dict(self.run),
        }
        parts = {"state.pt": self.state(), "buffer.pt": self.buffer.state_dict()}
        self.last_ckpt = checkpoint.save(
            self.ckpt_root, name, parts, meta, self.run.train.keep_checkpoints
        )
        return self.last_ckpt

    def _restore(self, path: Path) -> None:
        data = checkpoint.load(path)
        saved = data["manifest"].get("meta", {}).get("config")
        if isinstance(saved, dict):  # the checkpoint says which run wrote it
            old, new = flatten(saved), flatten(to_dict(self.run))
            diff = {
                k: (old.get(k), new.get(k))
                for k in sorted(set(old) | set(new))
                if old.get(k) != new.get(k) and k not in RESUMABLE_CHANGES
            }
            if diff:
                raise CheckpointError(
                    f"{path}: written by a different configuration: {format_diff(diff)}"
                )
        st = data["state.pt"]
        try:
            self.c = Counters(**st["counters"])
            self.learner.load_state_dict(st["learner"])
            self.buffer.load_state_dict(data["buffer.pt"])
        except (RuntimeError, ValueError, KeyError, TypeError) as exc:
            why = " ".join(ln.strip() for ln in str(exc).splitlines()[:2] if ln.strip())
            raise CheckpointError(
                f"{path}: does not fit this run ({type(exc).__name__}: {why[:400]})"
            ) from None
        self.env.state = EnvState(**{k: np.asarray(v) for k, v in st["env"].items()})
        self.env._seed = int(st["env_seed"])
        self.obs = {k: np.asarray(v) for k, v in st["obs"].items()}
        self.env.obs = self.obs
        self.last_ckpt = path

    # ---------------------------------------------------------------- loop
    def collect(self) -> None:
        """One vectorised step of every env, stored; finished episodes logged."""
        a = self.learner.act(self.obs, explore=True)
        out = self.env.step(a)
        if not (
            np.isfinite(out.reward).all()
            and all(np.isfinite(v).all() for v in out.next_obs.values())
        ):
            raise NumericalError(_where_nonfinite(out.reward, out.next_obs, self.env.agent_names))
        self.buffer.add(self.obs, a, out.reward, out.next_obs, out.terminated)
        self.obs = out.obs
        self.c.vec_steps += 1
        self.c.env_steps += self.env.num_envs
        if out.done.any():
            rows = episode_metrics(out, self.run.scenario.num_pursuers)
            self.metrics.write(self.c.episodes, rows, self.c.env_steps, self.c.updates)
            n = len(rows["env"])
            self.c.episodes += n
            self.c.metrics_rows += n
            self.recent.extend(rows["success"].tolist())

    def updates_due(self, steps_before: int) -> int:
        if len(self.buffer) < self.run.warmup or not self.learner.teams:
            return 0
        k = self.run.train.update_every
        return self.c.env_steps // k - steps_before // k

    def update(self, n: int) -> None:
        for _ in range(n):
            batch = self.buffer.sample(self.run.train.batch_size)
            try:
                stats = self.learner.update(batch)
            except NumericalError as exc:
                raise NumericalError(
                    _diagnose(str(exc), batch, self.learner, self.last_ckpt)
                ) from None
            self.last_stats = stats
            self.c.updates += 1

    def run_loop(self) -> TrainResult:
        from tqdm.auto import tqdm

        t = self.run.train
        start, cpu0 = time.perf_counter(), time.process_time()
        # Denormal floats (tiny Adam moments, near-dead ReLUs) run ~100x slower on x86 CPUs;
        # flushing them to zero while training speeds a round up ~15 %. It is process-wide
        # CPU state, so it is switched off again when the loop ends.
        torch.set_flush_denormal(True)
        bar = tqdm(
            total=t.episodes,
            initial=min(self.c.episodes, t.episodes),
            unit="ep",
            disable=not self.progress,
            dynamic_ncols=True,
            desc="train",
        )
        tb = (
            _TensorBoard(self.run_dir / "tb", self.c.episodes)
            if self.progress is not None
            else None
        )
        last_log = self.c.episodes
        steps0 = self.c.env_steps
        try:
            with StopFlag() as stop:
                while self.c.episodes < t.episodes:
                    before_steps, before_eps = self.c.env_steps, self.c.episodes
                    self.collect()
                    self.update(self.updates_due(before_steps))
                    if self.c.episodes != before_eps:
                        bar.update(min(self.c.episodes, t.episodes) - min(before_eps, t.episodes))
                        if self.c.episodes // t.checkpoint_every > before_eps // t.checkpoint_every:
                            self.save()
                        if self.c.episodes - last_log >= t.log_every:
                            last_log = self.c.episodes
                            rate = (self.c.env_steps - steps0) / max(
                                time.perf_counter() - start, 1e-9
                            )
                            cap = float(np.mean(self.recent)) if self.recent else 0.0
                            bar.set_postfix(
                                steps_s=f"{rate:,.0f}", capture=f"{cap:.2f}", updates=self.c.updates
                            )
                            if tb is not None:
                                tb.log(
                                    self.c.episodes, cap, self.last_stats, self.run_dir / METRICS
                                )
                    if stop.signum is not None:
                        path = self.save()
                        raise Interrupted(
                            f"stopped by {signal.Signals(stop.signum).name} at episode "
                            f"{self.c.episodes}; checkpoint {path} verified. "
                            "Continue with --resume"
                        )
            if self.last_ckpt is None or self.last_ckpt.name != checkpoint.checkpoint_name(
                self.c.episodes, self.c.updates, self.c.vec_steps
            ):
                self.save()
            (self.run_dir / DONE).write_text(
                f"{self.c.episodes} episodes, {self.c.updates} updates\n"
            )
        finally:
            torch.set_flush_denormal(False)
            bar.close()
            self.metrics.close()
            if tb is not None:
                tb.close()
            _record_timing(
                self.run_dir,
                time.perf_counter() - start,
                time.process_time() - cpu0,
                self.c.episodes,
            )
        return TrainResult(
            self.run_dir,
            self.c.episodes,
            self.c.updates,
            self.c.env_steps,
            time.perf_counter() - start,
            self.last_ckpt,
        )


def train(
    run: RunConfig,
    run_dir: Path | str,
    resume: bool | str = False,
    overwrite: bool = False,
    progress: bool = True,
) -> TrainResult:
    """Train ``run`` into ``run_dir`` (see :class:`Trainer`); returns counters and timing."""
    return Trainer(run, run_dir, resume=resume, overwrite=overwrite, progress=progress).run_loop()


# ------------------------------------------------------------------------ helpers
TIMING = "timing.json"


def _record_timing(run_dir: Path, wall: float, cpu: float, episodes: int) -> None:
    """Append this session's wall and CPU seconds to ``timing.json`` (kept out of the
    checkpoints, which must be bit-identical between runs)."""
    import json

    path = run_dir / TIMING
    sessions = json.loads(path.read_text()) if path.is_file() else []
    sessions.append(
        {
            "wall_s": round(wall, 3),
            "cpu_s": round(cpu, 3),
            "episodes_end": episodes,
            "ended": time.time(),
        }
    )
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(sessions, indent=1))
    os.replace(tmp, path)


def run_seconds(run_dir: Path) -> tuple[float, float]:
    """(wall, CPU) seconds spent training a run folder, over all its sessions."""
    import json

    path = run_dir / TIMING
    sessions = json.loads(path.read_text()) if path.is_file() else []
    return sum(x["wall_s"] for x in sessions), sum(x["cpu_s"] for x in sessions)


class _TensorBoard:
    """Scalars every ``log_every`` episodes; created lazily so tests need not import it."""

    def __init__(self, path: Path, purge_step: int) -> None:
        self.path, self.purge_step = path, purge_step
        self.writer: Any = None

    def log(
        self, episode: int, capture_rate: float, stats: dict[str, torch.Tensor], metrics: Path
    ) -> None:
        if self.writer is None:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(self.path), purge_step=self.purge_step or None)
        w = self.writer
        w.add_scalar("episode/capture_rate_recent", capture_rate, episode)
        for k, v in stats.items():
            w.add_scalar(f"loss/{k}", float(v.mean()), episode)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def _check_finite_state(learner: Learner, ckpt: Path | None) -> None:
    """Refuse to checkpoint non-finite weights, targets or Adam moments (NumericalError)."""
    keep = f"; the last good checkpoint {ckpt} is kept" if ckpt else "; no checkpoint was written"
    for t, team in learner.teams.items():
        for name, p in team.named_parameters():
            if not bool(torch.isfinite(p).all()):
                raise NumericalError(
                    f"non-finite {t} parameter {name!r} at checkpoint time: not saved{keep}"
                )
        for which, st in learner.optimizer_state(t).items():
            for k in ("exp_avg", "exp_avg_sq"):
                if not all(bool(torch.isfinite(v).all()) for v in st[k]):
                    raise NumericalError(
                        f"non-finite {t} {which} optimiser state {k!r} at "
                        f"checkpoint time: not saved{keep}"
                    )


def _where_nonfinite(reward: np.ndarray, obs: dict[str, np.ndarray], names: tuple[str, ...]) -> str:
    bad = np.argwhere(~np.isfinite(reward))
    if len(bad):
        e, i = bad[0]
        return f"non-finite reward {reward[e, i]} from the environment (env {e}, {names[i]})"
    for team, o in obs.items():
        bad = np.argwhere(~np.isfinite(o))
        if len(bad):
            e, i, d = bad[0]
            return (
                f"non-finite observation from the environment (env {e}, {team}_{i}, component {d})"
            )
    return "non-finite environment output"


def _diagnose(where: str, batch: dict[str, np.ndarray], learner: Learner, ckpt: Path | None) -> str:
    """Say where a non-finite loss came from: the data, a network's weights, or divergence."""
    keep = f"; the last good checkpoint {ckpt} is kept" if ckpt else "; no checkpoint was written"
    for k, v in batch.items():
        if v.dtype.kind == "f" and not np.isfinite(v).all():
            return f"non-finite {where}: the sampled batch holds non-finite {k!r}{keep}"
    for t, team in learner.teams.items():
        # Critics first: a bad critic weight poisons the actor's loss, not the reverse.
        params = sorted(team.named_parameters(), key=lambda kv: not kv[0].startswith("critic."))
        for name, p in params:
            if not torch.isfinite(p).all():
                return f"non-finite {where}: {t} parameter {name!r} is not finite{keep}"
    return (
        f"non-finite {where}: training diverged (learning rate too high? actor_lr="
        f"{learner.run.learner.actor_lr}, critic_lr={learner.run.learner.critic_lr}){keep}"
    )
