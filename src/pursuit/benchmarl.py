"""BenchMARL task for pursuit's batched TorchRL env (:mod:`pursuit.torchrl`).

>>> from benchmarl.algorithms import MaddpgConfig
>>> from benchmarl.experiment import Experiment, ExperimentConfig
>>> from benchmarl.models.mlp import MlpConfig
>>> from pursuit.benchmarl import PursuitTask
>>> task = PursuitTask.PAPER.get_from_yaml()        # or .get_task({"overrides": {...}})
>>> Experiment(task=task, algorithm_config=MaddpgConfig.get_from_yaml(),
...            model_config=MlpConfig.get_from_yaml(), seed=0,
...            config=ExperimentConfig.get_from_yaml()).run()

One task per scenario preset (``PAPER``, ``EXP3``, ``CHASE1V1``); its config
(:class:`TaskConfig`, defaults in ``pursuit/conf/task/pursuit/<name>.yaml``) holds scenario
field ``overrides`` and ``scale_obs``: observations multiplied by
:func:`pursuit.algos.learner.obs_scale` (an ``ObservationNorm`` per group), as pursuit's
learners see them. Groups are the teams, ``pursuer`` and ``evader``; actions are continuous.

Importing this module registers the tasks the way BenchMARL registers its own
environments (``benchmarl.environments.tasks``, ``task_config_registry`` under
``"pursuit/<name>"``, and the config dataclass as the hydra schema ``pursuit_<name>_config``).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

try:
    import benchmarl.environments as _bm_envs
    import torch
    from benchmarl.environments.common import Task, TaskClass
    from benchmarl.utils import _read_yaml_config
    from tensordict import TensorDictBase
    from torchrl.data import Composite
    from torchrl.envs import EnvBase, ObservationNorm, Transform
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        f"pursuit.benchmarl needs BenchMARL ({exc}); install the extra: "
        "pip install 'pursuit[benchmarl]'"
    ) from exc

from pursuit.algos.learner import obs_scale
from pursuit.errors import ConfigError
from pursuit.torchrl import GROUPS, PursuitEnv, make_env

__all__ = ["PursuitClass", "PursuitTask", "TaskConfig", "register"]

ENV_NAME = "pursuit"
CONF_DIR = Path(__file__).parent / "conf" / "task" / ENV_NAME


@dataclass
class TaskConfig:
    """A pursuit task's config: scenario field overrides and observation scaling."""

    overrides: dict[str, Any] = field(default_factory=dict)
    scale_obs: bool = True


def check_config(config: dict[str, Any] | None) -> dict[str, Any]:
    """``config`` with TaskConfig's defaults filled in; a ConfigError names an unknown key."""
    allowed = {f.name for f in fields(TaskConfig)}
    given = dict(config or {})
    unknown = sorted(set(given) - allowed)
    if unknown:
        raise ConfigError(
            f"task.{unknown[0]}", f"unknown key; allowed: {', '.join(sorted(allowed))}"
        )
    cfg = TaskConfig(**given).__dict__
    if not isinstance(cfg["overrides"], dict):
        raise ConfigError("task.overrides", f"expected a mapping, got {cfg['overrides']!r}")
    cfg["overrides"] = dict(cfg["overrides"])  # hydra's DictConfig → plain dict
    return cfg


class PursuitClass(TaskClass):  # type: ignore[misc, unused-ignore]
    """How BenchMARL builds a pursuit task: :func:`pursuit.torchrl.make_env` of the preset."""

    def __init__(self, name: str, config: dict[str, Any] | None) -> None:
        super().__init__(name, check_config(config))

    @property
    def preset(self) -> str:
        return str(self.name).lower()

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        config = copy.deepcopy(self.config)
        preset = self.preset
        return lambda: make_env(preset, num_envs, seed, device, **config["overrides"])

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(_base(env).config.max_steps)

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return {g: list(v) for g, v in _base(env).group_map.items()}

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        for g in GROUPS:
            del spec[(g, "info")]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        spec = env.full_observation_spec_unbatched.clone()
        for g in GROUPS:
            del spec[(g, "observation")]
        return spec

    def state_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    def get_env_transforms(self, env: EnvBase) -> list[Transform]:
        if not self.config["scale_obs"]:
            return []
        cfg = _base(env).config
        return [
            ObservationNorm(
                loc=torch.zeros(()),
                scale=torch.as_tensor(obs_scale(cfg, g)),
                in_keys=[(g, "observation")],
            )
            for g in GROUPS
        ]

    @staticmethod
    def env_name() -> str:
        return ENV_NAME

    @staticmethod
    def log_info(batch: TensorDictBase) -> dict[str, float]:
        """Fraction of collected steps with a pursuer in attack range of an evader."""
        caught = batch.get(("next", "pursuer", "info", "in_attack_range"))
        return {"collection/info/capture_step_rate": caught.any(-2).float().mean().item()}


def _base(env: EnvBase) -> PursuitEnv:
    """The PursuitEnv under any transforms."""
    while not isinstance(env, PursuitEnv):
        env = env.base_env
    return env


class PursuitTask(Task):  # type: ignore[misc, unused-ignore]
    """pursuit's scenario presets as BenchMARL tasks."""

    PAPER = None
    EXP3 = None
    CHASE1V1 = None

    @staticmethod
    def associated_class() -> type[TaskClass]:
        return PursuitClass

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        """The task with its config from ``path`` or pursuit's packaged yaml."""
        src = Path(path) if path is not None else CONF_DIR / f"{self.name.lower()}.yaml"
        config = _read_yaml_config(str(src))
        return self.get_task(config=check_config(config))


def register() -> None:
    """Make the tasks known to BenchMARL as ``pursuit/<name>`` (idempotent)."""
    if PursuitTask not in _bm_envs.tasks:
        _bm_envs.tasks.append(PursuitTask)
    members = list(PursuitTask.__members__.values())
    for task in members:
        name = task.name.lower()
        _bm_envs.task_config_registry[f"{ENV_NAME}/{name}"] = task
        _bm_envs._task_class_registry[f"{ENV_NAME}_{name}"] = TaskConfig
    try:
        from hydra.core.config_store import ConfigStore
    except ImportError:  # pragma: no cover - hydra comes with BenchMARL
        return
    for task in members:
        ConfigStore.instance().store(
            name=f"{ENV_NAME}_{task.name.lower()}_config", group="task", node=TaskConfig
        )


register()
