"""Promise 7 — bad configuration: hand-written invalid run configs (TOML files and ``--set``
overrides) each exit with code 2, naming the key path, the value and the bound, with "did
you mean" for near names, no traceback, and nothing left on disk; and a hypothesis
property: every generated config is either refused by validation or runs 200 env steps and
a few update rounds with finite outputs — never another exception, never a hang."""

from __future__ import annotations

import math
import string
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from reliability_helpers import pursuit_cmd

from pursuit.algos.learner import Learner
from pursuit.cli import main
from pursuit.config import ConfigError
from pursuit.config.run import PLAYERS, load_run
from pursuit.env.core import SpawnError
from pursuit.env.vector import VecEnv
from pursuit.errors import EXIT_USAGE, NumericalError, UsageError
from pursuit.training.buffer import ReplayBuffer

# (id, TOML text, fragments stderr must hold: the key path, the value, the bound or the hint)
TOML_CASES = [
    # misspelt and unknown keys, at every depth
    ("top-pursuer", 'pursuer = "maddpg"', ["pursuer: unknown key", "did you mean 'pursuers'?"]),
    ("top-evader", 'evader = "flee"', ["evader: unknown key", "did you mean 'evaders'?"]),
    ("table-trian", "[trian]\nepisodes = 3", ["trian: unknown key", "did you mean 'train'?"]),
    ("table-learnr", "[learnr]\ngamma = 0.9", ["learnr: unknown key", "did you mean 'learner'?"]),
    (
        "table-scenaro",
        "[scenaro]\nnum_pursuers = 3",
        ["scenaro: unknown key", "did you mean 'scenario'?"],
    ),
    (
        "train.episode",
        "[train]\nepisode = 10",
        ["train.episode: unknown key", "did you mean 'episodes'?"],
    ),
    (
        "train.batchsize",
        "[train]\nbatchsize = 32",
        ["train.batchsize:", "did you mean 'batch_size'?"],
    ),
    ("train.num_env", "[train]\nnum_env = 4", ["train.num_env:", "did you mean 'num_envs'?"]),
    (
        "train.check_point_every",
        "[train]\ncheck_point_every = 5",
        ["train.check_point_every:", "did you mean 'checkpoint_every'?"],
    ),
    ("train.unrelated", "[train]\nzzz = 5", ["train.zzz: unknown key", "valid keys: batch_size"]),
    (
        "learner.gama",
        "[learner]\ngama = 0.9",
        ["learner.gama: unknown key", "did you mean 'gamma'?"],
    ),
    (
        "learner.actor_hiden",
        "[learner]\nactor_hiden = [64]",
        ["learner.actor_hiden:", "did you mean 'actor_hidden'?"],
    ),
    (
        "learner.hidden-renamed",
        "[learner]\nhidden = [64]",
        ["learner.hidden:", "unknown key", "actor_hidden"],
    ),
    (
        "learner.critic_learning_rate",
        "[learner]\ncritic_learning_rate = 0.01",
        ["learner.critic_learning_rate:", "did you mean 'critic_lr'?"],
    ),
    (
        "scenario.num_pursuer",
        "[scenario]\nnum_pursuer = 3",
        ["scenario.num_pursuer: unknown key", "did you mean 'num_pursuers'?"],
    ),
    (
        "scenario.arena",
        "[scenario]\narena = 10.0",
        ["scenario.arena:", "did you mean 'arena_size'?"],
    ),
    (
        "scenario.pursuer.max_sped",
        "[scenario.pursuer]\nmax_sped = 1.0",
        ["scenario.pursuer.max_sped: unknown key", "did you mean 'max_speed'?"],
    ),
    (
        "scenario.evader.detect_rang",
        "[scenario.evader]\ndetect_rang = 1.0",
        ["scenario.evader.detect_rang:", "did you mean 'detect_range'?"],
    ),
    (
        "scenario.reward.beta_2",
        "[scenario.reward]\nbeta_2 = 1.0",
        ["scenario.reward.beta_2:", "did you mean 'beta2'?", "valid keys: beta1, beta2, beta3"],
    ),
    (
        "scenario.preset-papr",
        '[scenario]\npreset = "papr"',
        ["scenario.preset:", "unknown preset 'papr'", "did you mean 'paper'?"],
    ),
    ("scenario-exp4", 'scenario = "exp4"', ["scenario.preset:", "'exp4'", "did you mean 'exp3'?"]),
    (
        "pursuers-madpg",
        'pursuers = "madpg"',
        ["pursuers:", "'madpg' is not one of", "did you mean 'maddpg'?"],
    ),
    ("evaders-gready", 'evaders = "gready"', ["evaders:", "'gready'", "did you mean 'greedy'?"]),
    (
        "learner.adv_targets",
        '[learner]\nadv_targets = "oponents"',
        ["learner.adv_targets:", "'oponents'", "did you mean 'opponents'?"],
    ),
    # wrong types
    (
        "train.episodes-text",
        '[train]\nepisodes = "ten"',
        ["train.episodes:", "expected an integer", "'ten'"],
    ),
    (
        "train.num_envs-float",
        "[train]\nnum_envs = 2.5",
        ["train.num_envs:", "expected an integer", "2.5"],
    ),
    ("train.seed-bool", "[train]\nseed = true", ["train.seed:", "expected an integer, got true"]),
    ("train.device-int", "[train]\ndevice = 3", ["train.device:", "expected a string", "3"]),
    (
        "learner.gamma-text",
        '[learner]\ngamma = "0.9"',
        ["learner.gamma:", "expected a number", "'0.9'"],
    ),
    (
        "learner.actor_hidden-int",
        "[learner]\nactor_hidden = 64",
        ["learner.actor_hidden:", "expected a list", "64"],
    ),
    (
        "learner.critic_hidden-text",
        '[learner]\ncritic_hidden = ["64"]',
        ["learner.critic_hidden[0]:", "expected an integer", "'64'"],
    ),
    (
        "learner.scale_obs-text",
        '[learner]\nscale_obs = "yes"',
        ["learner.scale_obs:", "true or false", "'yes'"],
    ),
    (
        "scenario.pursuer-number",
        "[scenario]\npursuer = 1.0",
        ["scenario.pursuer:", "expected a table", "1.0"],
    ),
    ("train-number", "train = 5", ["train:", "expected a table", "5"]),
    (
        "scenario.obstacle_radius-one",
        "[scenario]\nobstacle_radius = [1.0]",
        ["scenario.obstacle_radius:", "expected 2 values", "[1.0]"],
    ),
    (
        "scenario.obstacles-pair",
        "[scenario]\nobstacles = [[0.0, 0.0]]",
        ["scenario.obstacles[0]:", "expected 3 values", "[0.0, 0.0]"],
    ),
    # NaN and inf (TOML nan / inf)
    (
        "learner.gamma-nan",
        "[learner]\ngamma = nan",
        ["learner.gamma:", "nan is not a finite number", "(0, 1]"],
    ),
    ("learner.tau-inf", "[learner]\ntau = inf", ["learner.tau:", "inf is not a finite", "(0, 1]"]),
    ("learner.actor_lr-nan", "[learner]\nactor_lr = nan", ["learner.actor_lr:", "nan", "(0, 10]"]),
    (
        "learner.critic_lr--inf",
        "[learner]\ncritic_lr = -inf",
        ["learner.critic_lr:", "-inf", "(0, 10]"],
    ),
    (
        "learner.exploration_std-inf",
        "[learner]\nexploration_std = inf",
        ["learner.exploration_std:", "inf is not a finite", "[0, inf)"],
    ),
    ("scenario.dt-nan", "[scenario]\ndt = nan", ["scenario.dt:", "nan is not a finite", "(0, 60]"]),
    (
        "scenario.pursuer.max_speed-inf",
        "[scenario.pursuer]\nmax_speed = inf",
        ["scenario.pursuer.max_speed:", "inf is not a finite", "(0, inf)"],
    ),
    (
        "scenario.reward.beta1-nan",
        "[scenario.reward]\nbeta1 = nan",
        ["scenario.reward.beta1:", "nan is not a finite number"],
    ),
    (
        "scenario.obs_noise_std-inf",
        "[scenario]\nobs_noise_std = inf",
        ["scenario.obs_noise_std:", "inf", "[0, inf)"],
    ),
    ("train.warmup-nan", "[train]\nwarmup = nan", ["train.warmup:", "expected an integer", "nan"]),
    (
        "scenario.obstacles-x-nan",
        "[scenario]\nobstacles = [[nan, 0.0, 1.0]]",
        ["scenario.obstacles[0][0]:", "nan is not a finite number"],
    ),
    # zero and negative sizes
    (
        "train.episodes-0",
        "[train]\nepisodes = 0",
        ["train.episodes:", "0 is out of range", "[1, 1000000000]"],
    ),
    ("train.num_envs--1", "[train]\nnum_envs = -1", ["train.num_envs:", "-1", "[1, 65536]"]),
    (
        "train.buffer_size-0",
        "[train]\nbuffer_size = 0",
        ["train.buffer_size:", "0", "[1, 1000000000]"],
    ),
    ("train.batch_size-0", "[train]\nbatch_size = 0", ["train.batch_size:", "0", "[1, 10000000]"]),
    (
        "train.update_every--5",
        "[train]\nupdate_every = -5",
        ["train.update_every:", "-5", "[1, 1000000000]"],
    ),
    (
        "train.checkpoint_every-0",
        "[train]\ncheckpoint_every = 0",
        ["train.checkpoint_every:", "0", "[1, 1000000000]"],
    ),
    (
        "train.keep_checkpoints-0",
        "[train]\nkeep_checkpoints = 0",
        ["train.keep_checkpoints:", "0", "[1, 1000]"],
    ),
    (
        "learner.actor_hidden-0",
        "[learner]\nactor_hidden = [64, 0]",
        ["learner.actor_hidden[1]:", "0 is out of range", "[1, 4096]"],
    ),
    (
        "learner.attack_candidates-0",
        "[learner]\nattack_candidates = 0",
        ["learner.attack_candidates:", "0", "[1, 1024]"],
    ),
    (
        "learner.grad_clip_norm-0",
        "[learner]\ngrad_clip_norm = 0.0",
        ["learner.grad_clip_norm:", "0.0", "(0, inf)"],
    ),
    (
        "learner.grad_clip-mode",
        '[learner]\ngrad_clip = "per_agent"',
        ["learner.grad_clip:", "'per_agent' is not one of", "'per_tensor'", "'global'"],
    ),
    (
        "learner.activation",
        '[learner]\nactivation = "gelu"',
        ["learner.activation:", "'gelu' is not one of", "'relu'", "'leaky_relu'"],
    ),
    (
        "learner.round-fused-tanh",
        '[learner]\nround = "fused"\nactivation = "tanh"',
        ["learner.round:", '"fused" cannot compute learner.activation', "autograd"],
    ),
    (
        "learner.round-fused-layernorm",
        '[learner]\nround = "fused"\nlayer_norm = true',
        ["learner.round:", '"fused" cannot compute learner.layer_norm', "LayerNorm"],
    ),
    (
        "scenario.num_pursuers-0",
        "[scenario]\nnum_pursuers = 0",
        ["scenario.num_pursuers:", "0", "[1, 64]"],
    ),
    (
        "scenario.num_evaders-65",
        "[scenario]\nnum_evaders = 65",
        ["scenario.num_evaders:", "65", "[1, 64]"],
    ),
    (
        "scenario.arena_size--20",
        "[scenario]\narena_size = -20.0",
        ["scenario.arena_size:", "-20.0", "(0, 10000]"],
    ),
    (
        "scenario.max_steps-0",
        "[scenario]\nmax_steps = 0",
        ["scenario.max_steps:", "0", "[1, 100000]"],
    ),
    (
        "scenario.sensor_rays-0",
        "[scenario]\nsensor_rays = 0",
        ["scenario.sensor_rays:", "0", "[1, 64]"],
    ),
    (
        "scenario.pursuer.attack_range-0",
        "[scenario.pursuer]\nattack_range = 0.0",
        ["scenario.pursuer.attack_range:", "0.0", "(0, inf)"],
    ),
    (
        "scenario.evader.max_accel-neg",
        "[scenario.evader]\nmax_accel = -0.4",
        ["scenario.evader.max_accel:", "-0.4", "(0, inf)"],
    ),
    # gamma and tau outside (0, 1]
    (
        "learner.gamma-0",
        "[learner]\ngamma = 0.0",
        ["learner.gamma:", "0.0 is out of range", "(0, 1]"],
    ),
    ("learner.gamma-1.01", "[learner]\ngamma = 1.01", ["learner.gamma:", "1.01", "(0, 1]"]),
    ("learner.gamma-neg", "[learner]\ngamma = -0.5", ["learner.gamma:", "-0.5", "(0, 1]"]),
    ("learner.tau-0", "[learner]\ntau = 0", ["learner.tau:", "0", "(0, 1]"]),
    ("learner.tau-2", "[learner]\ntau = 2.0", ["learner.tau:", "2.0", "(0, 1]"]),
    # relations between fields
    (
        "batch-over-buffer",
        "[train]\nbatch_size = 64\nbuffer_size = 32\nwarmup = 32",
        ["train.batch_size:", "64 exceeds buffer_size 32", "[1, buffer_size]"],
    ),
    (
        "warmup-over-buffer",
        "[train]\nwarmup = 5000\nbuffer_size = 2000\nbatch_size = 32",
        ["train.warmup:", "5000 exceeds buffer_size 2000"],
    ),
    (
        "num-envs-over-episodes",
        "[train]\nepisodes = 10\nnum_envs = 20",
        ["train.num_envs:", "20 exceeds train.episodes 10", "[1, 10]"],
    ),
    (
        "warmup-below-batch",
        "[train]\nwarmup = 8\nbatch_size = 32",
        ["train.warmup:", "8 is below batch_size 32"],
    ),
    (
        "train.device-gpu",
        '[train]\ndevice = "gpu"',
        ["train.device:", "'gpu' is not a torch device", "cpu, cuda"],
    ),
    (
        "pursuers-misspelt-variant",
        'pursuers = "a2maddpg-as"',
        ["pursuers:", "'a2maddpg-as' is not one of", "did you mean 'a2maddpg-sa'?"],
    ),
    # geometry that cannot be spawned
    (
        "obstacles-cannot-fit",
        "[scenario]\nnum_obstacles = 64\nobstacle_radius = [3.0, 3.0]",
        ["scenario.num_obstacles:", "64 obstacles of radius >= 3.0 km cannot fit", "20.0 km arena"],
    ),
    (
        "obstacles-cannot-spawn",
        "[scenario]\nnum_obstacles = 64\nobstacle_radius = [1.3, 1.3]",
        ["could not place", "num_obstacles=64", "obstacle_radius=(1.3, 1.3)", "spawn_tries"],
    ),
    (
        "arena-too-small",
        "[scenario]\narena_size = 2.0",
        ["could not place", "arena_size=2 km", "spawn_tries"],
    ),
    (
        "spawn_margin-no-room",
        "[scenario]\nspawn_margin = 10.0",
        ["scenario.spawn_margin:", "10.0 leaves no room", "[0, 10)"],
    ),
    (
        "obstacle-outside",
        "[scenario]\nobstacles = [[50.0, 0.0, 1.0]]",
        ["scenario.obstacles[0]:", "(50.0, 0.0) outside the arena", "[-10, 10]"],
    ),
    (
        "obstacle_radius-min-over-max",
        "[scenario]\nobstacle_radius = [1.3, 0.6]",
        ["scenario.obstacle_radius:", "min 1.3 > max 0.6"],
    ),
    (
        "initial_positions-no-agent",
        "[scenario.initial_positions]\npursuer_7 = [0.0, 0.0]",
        ["scenario.initial_positions.pursuer_7:", "no such agent", "did you mean 'pursuer_"],
    ),
    (
        "initial_positions-outside",
        "[scenario.initial_positions]\npursuer_0 = [15.0, 0.0]",
        ["scenario.initial_positions.pursuer_0.x:", "15.0", "[-10, 10]"],
    ),
    # the file itself
    ("toml-syntax", "[train\nepisodes = 3", ["invalid TOML", "line 1"]),
]

# (id, extra command-line arguments, fragments) — overrides and flags, no file
CLI_CASES = [
    (
        "set-misspelt-nested",
        ["--set", "scenario.pursuer.max_sped=1.2"],
        ["scenario.pursuer.max_sped", "did you mean 'max_speed'?"],
    ),
    (
        "set-bare-word",
        ["--set", "train.batch_size=abc"],
        ["train.batch_size:", "expected an integer", "'abc'"],
    ),
    ("set-nan", ["--set", "learner.gamma=nan"], ["learner.gamma:", "nan", "(0, 1]"]),
    ("set-not-key-value", ["--set", "nokey"], ["--set:", "'nokey' is not KEY=VALUE"]),
    (
        "set-lr-absurd",
        ["--set", "learner.critic_lr=1e6"],
        ["learner.critic_lr:", "1000000.0", "(0, 10]"],
    ),
    ("flag-episodes", ["--episodes", "-3"], ["train.episodes:", "-3", "[1, 1000000000]"]),
    ("flag-num-envs", ["--num-envs", "0"], ["train.num_envs:", "0", "[1, 65536]"]),
    (
        "flag-num-envs-over-episodes",  # the smoke preset's 200 episodes
        ["--num-envs", "60000"],
        ["train.num_envs:", "60000 exceeds train.episodes 200", "allowed [1, train.episodes]"],
    ),
    ("flag-seed", ["--seed", "-1"], ["train.seed:", "-1", "[0, "]),
    ("flag-device", ["--device", "tpu"], ["train.device:", "'tpu'"]),
    (
        "flag-pursuers",
        ["--pursuers", "maddgp"],
        ["pursuers:", "'maddgp'", "did you mean 'maddpg'?"],
    ),
    (
        "missing-config-file",
        ["--config", "/nonexistent/run.toml"],
        ["/nonexistent/run.toml", "does not exist"],
    ),
    ("flag-episodes-text", ["--episodes", "many"], ["--episodes", "invalid int value: 'many'"]),
]


def _expect_usage_error(argv: list[str], run_dir: Path, fragments: list[str], capsys) -> None:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == EXIT_USAGE, err
    for frag in fragments:
        assert frag in err, f"{frag!r} not in: {err}"
    assert "Traceback" not in err
    assert not run_dir.exists(), "a refused config left a run folder behind"


@pytest.mark.parametrize(
    ("text", "fragments"), [c[1:] for c in TOML_CASES], ids=[c[0] for c in TOML_CASES]
)
def test_bad_config_file_exits_2_naming_key_value_and_bound(
    tmp_path: Path, capsys, text, fragments
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "\n")
    argv = [
        "train",
        "--preset",
        "smoke",
        "--config",
        str(bad),
        "--run-dir",
        str(tmp_path / "run"),
        "--no-progress",
    ]
    _expect_usage_error(argv, tmp_path / "run", fragments, capsys)


@pytest.mark.parametrize(
    ("extra", "fragments"), [c[1:] for c in CLI_CASES], ids=[c[0] for c in CLI_CASES]
)
def test_bad_override_exits_2(tmp_path: Path, capsys, extra, fragments) -> None:
    argv = [
        "train",
        "--preset",
        "smoke",
        "--run-dir",
        str(tmp_path / "run"),
        "--no-progress",
        *extra,
    ]
    if extra[0] == "--episodes" and extra[1] == "many":  # argparse's own error: SystemExit(2)
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == EXIT_USAGE
        err = capsys.readouterr().err
        assert all(f in err for f in fragments) and "Traceback" not in err
        return
    _expect_usage_error(argv, tmp_path / "run", fragments, capsys)


def test_there_are_at_least_60_hand_written_bad_configs() -> None:
    assert len(TOML_CASES) + len(CLI_CASES) >= 60
    assert len({c[0] for c in TOML_CASES + CLI_CASES}) == len(TOML_CASES) + len(CLI_CASES)


SUBPROCESS_CASES = [
    "scenario.pursuer.max_sped",
    "learner.gamma-nan",
    "learner.tau-2",
    "arena-too-small",
]


def test_bad_configs_exit_2_end_to_end(tmp_path: Path, children) -> None:
    kids = {}
    for cid in SUBPROCESS_CASES:
        text, fragments = next(c[1:] for c in TOML_CASES if c[0] == cid)
        bad = tmp_path / f"{cid}.toml"
        bad.write_text(text + "\n")
        argv = [
            "train",
            "--preset",
            "smoke",
            "--config",
            str(bad),
            "--run-dir",
            str(tmp_path / cid),
            "--no-progress",
        ]
        kids[cid] = (children.start(pursuit_cmd(argv)), fragments)
    for cid, (kid, fragments) in kids.items():
        assert kid.wait() == EXIT_USAGE, kid.stderr()
        err = kid.stderr()
        assert all(f in err for f in fragments) and "Traceback" not in err, err
        assert not (tmp_path / cid).exists()


# ------------------------------------------------------------------------ property
NAN, INF = math.nan, math.inf
SPECIAL_FLOATS = st.sampled_from([NAN, INF, -INF, 0.0, -1.0, 1e30, -1e30, 1e-30])
SPECIAL_INTS = st.sampled_from([0, -1, 2.5, "3", True, -(2**70), 2**70])
EXTRA_KEY = st.text(string.ascii_lowercase + "_", min_size=1, max_size=12)


def _runs(wild: bool) -> st.SearchStrategy[dict[str, Any]]:
    """Run-config overrides. Tame: values inside (or at the edge of) the valid ranges. Wild:
    ranges reaching past the bounds, NaN/inf/huge/wrong-typed values, random extra keys."""

    def num(lo: float, hi: float, below: float = 0.1) -> st.SearchStrategy[Any]:
        if not wild:
            return st.floats(lo, hi)
        return st.one_of(st.floats(lo - below, hi * 1.2 + below), SPECIAL_FLOATS)

    def intg(lo: int, hi: int) -> st.SearchStrategy[Any]:
        return (
            st.integers(lo, hi)
            if not wild
            else st.one_of(st.integers(lo - 1, hi + 2), SPECIAL_INTS)
        )

    def table(fields: dict[str, st.SearchStrategy[Any]]) -> st.SearchStrategy[dict[str, Any]]:
        body = st.fixed_dictionaries({}, optional=fields)
        if not wild:
            return body
        extra = st.dictionaries(EXTRA_KEY, st.integers(0, 3), max_size=1)
        return st.builds(lambda e, d: {**e, **d}, extra, body)

    team = table(
        {
            "max_speed": num(0.05, 5.0),
            "max_accel": num(0.05, 2.0),
            "detect_range": num(0.05, 5.0),
            "attack_range": num(0.05, 3.0),
        }
    )
    scenario = table(
        {
            "num_pursuers": intg(1, 4),
            "num_evaders": intg(1, 3),
            "num_obstacles": intg(0, 8),
            "arena_size": num(5.0, 60.0, below=6.0),
            "dt": num(0.05, 60.0),
            "max_steps": intg(1, 60),
            "obstacle_radius": st.tuples(num(0.05, 1.0), num(1.0, 2.5)).map(list),
            "obstacle_speed": num(0.0, 1.0),
            "sensor_rays": intg(1, 12),
            "sensor_fov_deg": num(0.0, 360.0),
            "sensors_see_walls": st.booleans()
            if not wild
            else st.one_of(st.booleans(), st.just("yes")),
            "dis_safe": num(0.0, 3.0),
            "spawn_margin": num(0.0, 2.0),
            "spawn_tries": intg(1, 300),
            "obs_noise_std": num(0.0, 2.0),
            "action_noise_std": num(0.0, 2.0),
            "terminate_on_capture": st.booleans(),
            "terminate_on_collision": st.booleans(),
            "pursuer": team,
            "evader": team,
            "reward": table(
                {"beta1": num(-1e3, 1e3), "beta2": num(-1e3, 1e3), "beta3": num(-1e3, 1e3)}
            ),
        }
    )
    learner = table(
        {
            "actor_hidden": st.lists(intg(1, 24), min_size=0, max_size=3),
            "critic_hidden": st.lists(intg(1, 24), min_size=0, max_size=3),
            "activation": st.sampled_from(["relu", "tanh", "elu", "leaky_relu"]),
            "layer_norm": st.booleans(),
            "round": st.sampled_from(["auto", "fused", "autograd"]),
            "grad_clip": st.sampled_from(["per_tensor", "global"]),
            "grad_clip_norm": num(0.01, 10.0),
            "actor_lr": num(1e-5, 10.0),
            "critic_lr": num(1e-5, 10.0),
            "gamma": num(0.01, 1.0),
            "tau": num(0.01, 1.0),
            "action_reg": num(0.0, 1.0),
            "exploration_std": num(0.0, 2.0),
            "scale_obs": st.booleans(),
            "attack_candidates": intg(1, 6),
            "attack_std": num(0.0, 1.0),
            "adv_eps_teammates": num(0.0, 1.0),
            "adv_eps_opponents": num(0.0, 1.0),
            "adv_targets": st.sampled_from(
                ["all", "teammates", "opponents"] + (["nobody"] if wild else [])
            ),
        }
    )
    train = table(
        {
            "num_envs": intg(1, 6),
            "batch_size": intg(1, 64),
            "buffer_size": intg(64, 400),
            "update_every": intg(1, 50),
            "seed": intg(0, 2**63 - 1),
        }
    )
    players = list(PLAYERS) + (["bogus"] if wild else [])
    return st.fixed_dictionaries(
        {"train": train},
        optional={
            "scenario": scenario,
            "learner": learner,
            "pursuers": st.sampled_from(players),
            "evaders": st.sampled_from(players),
        },
    )


RUN = st.one_of(_runs(wild=False), _runs(wild=True))

REFUSALS = (ConfigError, SpawnError, UsageError)  # the CLI maps each to exit code 2


def _finite(*arrays: Any) -> bool:
    return all(bool(np.isfinite(np.asarray(a)).all()) for a in arrays)


@pytest.mark.timeout(600)
@settings(
    max_examples=40,
    deadline=timedelta(seconds=60),
    derandomize=False,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(data=RUN)
def test_every_generated_config_is_refused_or_runs_finite(data: dict[str, Any]) -> None:
    tr = {"num_envs": 3, "batch_size": 16, "buffer_size": 300, **data["train"]}
    b = tr["batch_size"]
    tr.setdefault("warmup", b if type(b) is int and b >= 1 else 16)
    data["train"] = tr
    try:
        run = load_run("smoke", overrides=data)
    except REFUSALS as exc:
        event(f"refused: {type(exc).__name__} {getattr(exc, 'path', '')}")
        return
    t, cfg = run.train, run.scenario
    try:
        env = VecEnv(cfg, t.num_envs, seed=t.seed)
        obs = env.reset()
        shapes = {
            "pursuer": (cfg.num_pursuers, cfg.pursuer_obs_dim),
            "evader": (cfg.num_evaders, cfg.evader_obs_dim),
        }
        buffer = ReplayBuffer(t.buffer_size, shapes, cfg.num_agents, seed=0)
    except REFUSALS as exc:
        event(f"refused at start: {type(exc).__name__}")
        return
    event(f"ran: {run.pursuers} vs {run.evaders}")
    torch.set_num_threads(1)
    learner = Learner(run, seed=t.seed)
    for _ in range(200):
        act = learner.act(obs, explore=True)
        assert _finite(act) and np.abs(act).max() <= 1.0
        try:
            out = env.step(act)
        except SpawnError:  # a tight geometry can fail a later auto-reset: exit 2, said so
            event("refused at an auto-reset: SpawnError")
            return
        assert _finite(out.reward, *out.obs.values(), *out.next_obs.values()), (
            "non-finite env output"
        )
        buffer.add(obs, act, out.reward, out.next_obs, out.terminated)
        obs = out.obs
    for _ in range(3 if learner.teams else 0):
        try:
            stats = learner.update(buffer.sample(t.batch_size))
        except NumericalError as exc:  # allowed only as a reported divergence, never a crash
            pytest.fail(f"update diverged on a valid config: {exc}")
        assert all(_finite(v.numpy()) for v in stats.values())


def test_a_bare_file_name_given_as_a_scenario_says_how_to_name_it(tmp_path, monkeypatch) -> None:
    from pursuit.config import load_scenario
    from pursuit.errors import ConfigError as Err

    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine").write_text("num_obstacles = 3\n")
    with pytest.raises(
        Err, match=r"unknown preset 'mine'; a file of that name is here: give it as ./mine"
    ):
        load_scenario("mine")
    assert load_scenario("./mine").num_obstacles == 3
