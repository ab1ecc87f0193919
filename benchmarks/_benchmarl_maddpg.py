"""BenchMARL's MADDPG on VMAS ``simple_tag``, set up for ``train_throughput.py``.

Imported only when BenchMARL is wanted: importing this module imports the peer stack and raises
:class:`PeerUnavailable` (an ImportError) with a one-line reason if any of it is missing.

Two critic configurations are built with BenchMARL's own classes:

* ``"all"`` (the one compared against pursuit): every agent of every group has its own critic
  (``share_param_critic=False``) that sees **all four agents' observations and actions** --
  MADDPG's centralised critic. BenchMARL keeps one replay buffer per group and strips the other
  groups' keys from it, and its critics read only their own group, so two small subclasses do the
  wiring: :class:`AllAgentsExperiment` keeps every group's keys in every group's buffer (it
  overrides ``Experiment._get_excluded_keys`` to drop only the ``info`` entries), and
  :class:`MaddpgAllAgents` overrides ``Maddpg.get_value_module`` to put a
  :class:`JointObsAction` module in front of BenchMARL's ``Mlp`` critic (its ``MultiAgentMLP``,
  ``centralised=False``, ``share_params=False``: one 64x64 MLP per agent, vmapped over agents)
  that concatenates every group's observation and action into one vector per agent. At the next
  step (TD target) the other groups' actions are not in the data; they are then computed by the
  other groups' BenchMARL policies with ``torch.no_grad`` -- BenchMARL's MADDPG has no target
  actor (``DDPGLoss(delay_actor=False)``), so this matches how it computes its own group's
  next action. Losses, optimisers, grad clipping, soft target updates, the collector and the
  training loop are BenchMARL's, unchanged.
* ``"team"``: BenchMARL's stock MADDPG critics, which see only their own group's observations and
  actions (``share_param_critic`` as given; the YAML default is True, one critic per group). Kept
  for reference to PEERS.md's 21-24 ms figure.
"""

from __future__ import annotations

import copy
import logging
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch


class PeerUnavailable(ImportError):
    """BenchMARL (or torchrl / tensordict / vmas) cannot be imported or set up."""


warnings.filterwarnings("ignore", category=DeprecationWarning)
warnings.filterwarnings("ignore", message=".*No episode terminated.*")
try:
    import benchmarl
    import tensordict
    import torchrl
    import vmas
    from benchmarl.algorithms import MaddpgConfig
    from benchmarl.algorithms.maddpg import Maddpg
    from benchmarl.environments import VmasTask
    from benchmarl.experiment import Callback, Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from tensordict.nn import TensorDictModuleBase, TensorDictSequential
    from torchrl.data import Composite, Unbounded
except Exception as exc:  # ImportError, or a broken dependency raising at import time
    raise PeerUnavailable(
        f"cannot import BenchMARL's stack ({type(exc).__name__}: {exc}); install it with "
        "`.venv-bench/bin/pip install -r benchmarks/requirements.txt` (see PEERS.md)"
    ) from None

logging.getLogger("torchrl").setLevel(logging.WARNING)

VERSIONS = {
    m.__name__: str(getattr(m, "__version__", "?")) for m in (benchmarl, torchrl, tensordict, vmas)
}


class _Shared:
    """A reference that deep copies (DDPGLoss copies its networks) and pickling leave alone:
    a deep copy returns the same object, a pickle stores None."""

    def __init__(self, obj: Any) -> None:
        self.obj = obj

    def __deepcopy__(self, memo: dict[int, Any]) -> _Shared:
        return self

    def __getstate__(self) -> dict[str, Any]:
        return {"obj": None}


class JointObsAction(TensorDictModuleBase):  # type: ignore[misc, unused-ignore]
    """Writes (group, "joint_obs_action"): every group's observation and action, concatenated
    in group order, one copy per agent of ``group`` (an expanded view, not a copy)."""

    def __init__(self, group: str, groups: list[str], n_agents: int, algo: Any) -> None:
        super().__init__()
        self.group, self.groups, self.n_agents = group, list(groups), n_agents
        self.in_keys = [(g, k) for g in self.groups for k in ("observation", "action")]
        self.out_keys = [(group, "joint_obs_action")]
        self._algo = _Shared(algo)

    def forward(self, td: Any) -> Any:
        parts = []
        for g in self.groups:
            if (g, "action") not in td.keys(True, True):
                if g == self.group:
                    raise KeyError(f"{g!r} action missing in the critic's input")
                # Next step (TD target): the other group's action from its BenchMARL policy,
                # without gradient (BenchMARL's MADDPG has no target actor).
                with torch.no_grad():
                    self._algo.obj.get_policy_for_loss(g)(td)
            obs, act = td.get((g, "observation")), td.get((g, "action"))
            parts += [obs.flatten(-2), act.flatten(-2)]
        joint = torch.cat(parts, dim=-1)
        lead = joint.shape[:-1]
        td.set(
            (self.group, "joint_obs_action"),
            joint.unsqueeze(-2).expand(*lead, self.n_agents, joint.shape[-1]),
        )
        return td


def joint_width(observation_spec: Any, action_spec: Any, groups: list[str]) -> int:
    """Width of the joint observation-action vector over ``groups``."""
    return sum(
        int(observation_spec[g, "observation"].shape.numel())
        + int(action_spec[g, "action"].shape.numel())
        for g in groups
    )


class MaddpgAllAgents(Maddpg):  # type: ignore[misc, unused-ignore]
    """BenchMARL's MADDPG with per-agent critics over all groups' observations and actions."""

    def get_value_module(self, group: str) -> Any:
        n_agents = len(self.group_map[group])
        groups = list(self.group_map)
        width = joint_width(self.observation_spec, self.action_spec, groups)
        in_spec = Composite(
            {
                group: Composite(
                    {"joint_obs_action": Unbounded(shape=(n_agents, width))}, shape=(n_agents,)
                )
            }
        )
        out_spec = Composite(
            {
                group: Composite(
                    {"state_action_value": Unbounded(shape=(n_agents, 1))}, shape=(n_agents,)
                )
            }
        )
        critic = self.critic_model_config.get_model(
            input_spec=in_spec,
            output_spec=out_spec,
            n_agents=n_agents,
            centralised=False,  # each agent's MLP reads its own copy of the joint vector
            input_has_agent_dim=True,
            agent_group=group,
            share_params=False,
            device=self.device,
            action_spec=self.action_spec,
        )
        return TensorDictSequential(JointObsAction(group, groups, n_agents, self), critic)


@dataclass
class MaddpgAllAgentsConfig(MaddpgConfig):  # type: ignore[misc, unused-ignore]
    """``MaddpgConfig`` whose algorithm is :class:`MaddpgAllAgents`."""

    @staticmethod
    def associated_class() -> type:
        return MaddpgAllAgents


class AllAgentsExperiment(Experiment):  # type: ignore[misc, unused-ignore]
    """BenchMARL's Experiment, keeping every group's keys in every group's replay buffer."""

    def _get_excluded_keys(self, group: str) -> list[Any]:
        keys: list[Any] = ["info"]
        for g in self.group_map:
            keys += [(g, "info"), ("next", g, "info")]
        return keys


class IterationTimer(Callback):  # type: ignore[misc, unused-ignore]
    """Times whole BenchMARL iterations between successive ``on_batch_collected`` calls.

    Iteration k runs from the return of ``on_batch_collected(k)`` to the entry of
    ``on_batch_collected(k + 1)``: training on batch k (every group's optimizer steps),
    BenchMARL's bookkeeping, and the collection of batch k + 1. Whatever ``hook`` does (the
    other contenders' repetitions) happens inside the callback, off BenchMARL's clock.
    """

    def __init__(self) -> None:
        super().__init__()
        self.stamps: list[tuple[float, float]] = []  # (entry, exit) of each call
        self.train_end: list[float] = []  # after the last group's optimizer steps, per iteration
        self.hook = _Shared(None)

    def on_batch_collected(self, batch: Any) -> None:
        t_in = time.perf_counter()
        hook = self.hook.obj
        if hook is not None:
            hook(len(self.stamps))
        self.stamps.append((t_in, time.perf_counter()))

    def on_train_end(self, training_td: Any, group: str) -> None:
        if group == list(self.experiment.train_group_map)[-1]:
            self.train_end.append(time.perf_counter())


def build_experiment(
    critic: str,
    *,
    num_envs: int,
    frames_per_batch: int,
    optimizer_steps: int,
    max_iters: int,
    batch_size: int = 1024,
    buffer_size: int = 100_000,
    hidden: tuple[int, ...] = (64, 64),
    lr: float = 0.01,
    gamma: float = 0.95,
    tau: float = 0.01,
    grad_clip: float = 0.5,
    episode_steps: int = 50,
    seed: int = 0,
    with_timer: bool = False,
    save_folder: str | None = None,
) -> tuple[Any, dict[str, Any]]:
    """A BenchMARL MADDPG experiment on VMAS simple_tag (3 adversaries, 1 agent, 2 landmarks).

    ``critic``: "all" (per-agent critics over all agents) or "team" (BenchMARL's stock critics,
    own group only, ``share_param_critic`` = YAML default). Returns (experiment, description).
    """
    task = VmasTask.SIMPLE_TAG.get_from_yaml()
    task.config.update(
        {"num_adversaries": 3, "num_good_agents": 1, "num_landmarks": 2, "max_steps": episode_steps}
    )
    ec = ExperimentConfig.get_from_yaml()
    overrides: dict[str, Any] = {
        "sampling_device": "cpu",
        "train_device": "cpu",
        "buffer_device": "cpu",
        "prefer_continuous_actions": True,
        "share_policy_params": False,  # one actor per agent, as pursuit
        "gamma": gamma,
        "lr": lr,
        "adam_eps": 1e-8,  # torch's default, as pursuit
        "clip_grad_norm": True,
        "clip_grad_val": grad_clip,
        "soft_target_update": True,
        "polyak_tau": tau,
        "off_policy_n_envs_per_worker": num_envs,
        "off_policy_collected_frames_per_batch": frames_per_batch,
        "off_policy_n_optimizer_steps": optimizer_steps,
        "off_policy_train_batch_size": batch_size,
        "off_policy_memory_size": buffer_size,
        "off_policy_init_random_frames": 0,
        "off_policy_use_prioritized_replay_buffer": False,
        "max_n_iters": max_iters,
        "max_n_frames": None,
        "evaluation": False,
        "render": False,
        "loggers": [],
        "create_json": False,
        "checkpoint_interval": 0,
        "checkpoint_at_end": False,
        "save_folder": save_folder or tempfile.mkdtemp(prefix="benchmarl-bench-"),
    }
    for k, v in overrides.items():
        setattr(ec, k, v)
    model = MlpConfig(
        num_cells=list(hidden), activation_class=torch.nn.ReLU, layer_class=torch.nn.Linear
    )
    if critic == "all":
        algo = MaddpgAllAgentsConfig(
            share_param_critic=False, loss_function="l2", delay_value=True, use_tanh_mapping=True
        )
        exp_cls = AllAgentsExperiment
    elif critic == "team":
        algo = MaddpgConfig.get_from_yaml()
        exp_cls = Experiment
    else:
        raise ValueError(f"critic must be 'all' or 'team', not {critic!r}")
    callbacks = [IterationTimer()] if with_timer else []
    try:
        with warnings.catch_warnings():  # SyncDataCollector's deprecation notice
            warnings.simplefilter("ignore", DeprecationWarning)
            exp = exp_cls(
                task=task,
                algorithm_config=algo,
                model_config=model,
                critic_model_config=copy.deepcopy(model),
                seed=seed,
                config=ec,
                callbacks=callbacks,
            )
    except Exception as exc:
        raise PeerUnavailable(
            f"BenchMARL experiment setup failed ({type(exc).__name__}: {exc})"
        ) from None
    n_critic_params = {
        g: sum(int(x.numel()) for x in exp.algorithm.get_parameters(g)["loss_value"])
        for g in exp.group_map
    }
    desc = {
        "api": (
            "benchmarl.experiment.Experiment"
            + (" subclass AllAgentsExperiment" if critic == "all" else "")
            + "(task=VmasTask.SIMPLE_TAG.get_from_yaml() + config.update(num_adversaries=3, "
            "num_good_agents=1, num_landmarks=2, max_steps=50), algorithm_config="
            + (
                "MaddpgAllAgentsConfig(share_param_critic=False, loss_function='l2', "
                "delay_value=True, use_tanh_mapping=True)"
                if critic == "all"
                else "MaddpgConfig.get_from_yaml()"
            )
            + f", model_config=critic_model_config=MlpConfig(num_cells={list(hidden)}, "
            "activation_class=nn.ReLU, layer_class=nn.Linear), config=ExperimentConfig."
            "get_from_yaml() with the overrides listed)"
        ),
        "critic": (
            "per-agent critic over all 4 agents' observations and actions (MADDPG)"
            if critic == "all"
            else "BenchMARL's stock critic: own group's observations and actions only, "
            f"share_param_critic={getattr(algo, 'share_param_critic', '?')}"
        ),
        "critic_input_width": {
            g: joint_width(
                exp.observation_spec,
                exp.action_spec,
                list(exp.group_map) if critic == "all" else [g],
            )
            for g in exp.group_map
        },
        "critic_params": n_critic_params,
        "group_map": {g: list(v) for g, v in exp.group_map.items()},
        "experiment_config_overrides": {k: v for k, v in overrides.items() if k != "save_folder"},
    }
    return exp, desc


def fill_buffers(exp: Any, iterations: int) -> None:
    """Collect ``iterations`` batches with BenchMARL's collector into its per-group buffers."""
    collector_iter = iter(exp.collector)
    for _ in range(iterations):
        batch = next(collector_iter).detach()
        for group in exp.train_group_map:
            gb = batch.exclude(*exp._get_excluded_keys(group))
            gb = exp.algorithm.process_batch(group, gb).reshape(-1)
            exp.replay_buffers[group].extend(gb)


def sample_batches(exp: Any) -> dict[str, Any]:
    """One minibatch per group from its replay buffer (BenchMARL's own sampler)."""
    return {g: exp.replay_buffers[g].sample() for g in exp.train_group_map}


def update_round(exp: Any, batches: dict[str, Any]) -> None:
    """One update round on pre-sampled minibatches: ``Experiment._optimizer_loop`` per group,
    minus its ``replay_buffers[group].sample()`` (losses, backward, grad clip, Adam steps,
    priority update, soft target update -- the same calls, in the same order)."""
    for group, subdata in batches.items():
        loss_vals = exp.losses[group](subdata)
        training_td = loss_vals.detach()
        loss_vals = exp.algorithm.process_loss_vals(group, loss_vals)
        for loss_name, loss_value in loss_vals.items():
            if loss_name in exp.optimizers[group]:
                optimizer = exp.optimizers[group][loss_name]
                loss_value.backward()
                grad_norm = exp._grad_clip(optimizer)
                training_td.set(f"grad_norm_{loss_name}", torch.tensor(grad_norm))
                optimizer.step()
                optimizer.zero_grad()
        exp.replay_buffers[group].update_tensordict_priority(subdata)
        if exp.target_updaters[group] is not None:
            exp.target_updaters[group].step()


def update_round_as_shipped(exp: Any) -> None:
    """One update round exactly as BenchMARL runs it: ``_optimizer_loop(group)`` per group
    (includes sampling the minibatch from the group's replay buffer)."""
    for group in exp.train_group_map:
        exp._optimizer_loop(group)


def run_with_hook(exp: Any, hook: Callable[[int], None]) -> IterationTimer:
    """``exp.run()`` as shipped, calling ``hook(k)`` inside the k-th ``on_batch_collected``.

    Returns the experiment's :class:`IterationTimer` with its perf_counter stamps.
    """
    timer: IterationTimer = exp.callbacks[0]
    timer.hook = _Shared(hook)
    exp.run()
    return timer
