"""Train BenchMARL's MAPPO (or MADDPG) on pursuit's paper game, through pursuit's task.

    pip install -e '.[benchmarl]'
    python examples/benchmarl_mappo.py                      # MAPPO, 3M frames (BenchMARL's default)
    python examples/benchmarl_mappo.py --algorithm maddpg
    python examples/benchmarl_mappo.py --tiny               # about a minute: a smoke run

BenchMARL writes its CSV logs and checkpoints under ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from benchmarl.algorithms import MaddpgConfig, MappoConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig

from pursuit.benchmarl import PursuitTask


def main(argv: list[str] | None = None) -> Any:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--algorithm", choices=("mappo", "maddpg"), default="mappo")
    ap.add_argument("--tiny", action="store_true", help="a few thousand frames, no evaluation")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("benchmarl-output"))
    args = ap.parse_args(argv)

    task = PursuitTask.PAPER.get_from_yaml()  # 3 pursuers vs 1 evader; groups by team
    algorithm = (MappoConfig if args.algorithm == "mappo" else MaddpgConfig).get_from_yaml()
    config = ExperimentConfig.get_from_yaml()
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    config.loggers = ["csv"]
    config.save_folder = str(args.out)
    if args.tiny:  # 2 iterations of 64 envs x 50 steps; small minibatches
        config.max_n_frames = None
        config.max_n_iters = 2
        config.on_policy_collected_frames_per_batch = 3200
        config.on_policy_n_envs_per_worker = 64
        config.on_policy_n_minibatch_iters = 2
        config.on_policy_minibatch_size = 800
        config.off_policy_collected_frames_per_batch = 3200
        config.off_policy_n_envs_per_worker = 64
        config.off_policy_n_optimizer_steps = 8
        config.off_policy_train_batch_size = 256
        config.evaluation = False
        config.render = False
    args.out.mkdir(parents=True, exist_ok=True)
    experiment = Experiment(
        task=task,
        algorithm_config=algorithm,
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=args.seed,
        config=config,
    )
    experiment.run()
    print(
        f"{args.algorithm} on pursuit/paper: {experiment.total_frames} frames; "
        f"logs and checkpoints in {experiment.folder_name}"
    )
    return experiment


if __name__ == "__main__":
    main()
