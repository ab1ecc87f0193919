"""Promise 9 — memory: absurd replay buffers or env counts are refused before allocation,
naming the key, the estimate and the available memory (estimates within 10 % of what is
really allocated); after the buffer fills, resident memory stops growing (slow)."""

from __future__ import annotations

import json
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from reliability_helpers import PY, train_argv

from pursuit import memory as memory_mod
from pursuit.cli import main
from pursuit.config import ConfigError, load_scenario
from pursuit.env.vector import MAX_ENVS, VecEnv, estimate_bytes
from pursuit.errors import EXIT_USAGE, UsageError
from pursuit.training.buffer import ReplayBuffer

BIG = {
    "num_pursuers": 64,
    "num_evaders": 64,
    "sensor_rays": 64,
    "num_obstacles": 64,
    "obstacle_radius": (0.1, 0.2),
    "arena_size": 1000.0,
}


def test_absurd_buffer_is_refused_before_allocation(tmp_path: Path, capsys) -> None:
    tracemalloc.start()
    rc = main(train_argv(tmp_path / "run", buffer_size=10**9))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    err = capsys.readouterr().err
    assert rc == EXIT_USAGE, err
    assert (
        "train.buffer_size: 1000000000 transitions need" in err
        and "MiB of memory is available" in err
    )
    assert "Traceback" not in err
    assert peak < 200 * 2**20, f"{peak / 2**20:.0f} MiB allocated before the refusal"
    assert not (tmp_path / "run").exists()  # refused before the run folder was made


def test_absurd_env_count_is_refused_before_allocation() -> None:
    cfg = load_scenario("paper", **BIG)
    tracemalloc.start()
    with pytest.raises(
        ConfigError, match=r"num_envs: 1048576 envs need about [\d,]+ MiB .* only [\d,]+ MiB"
    ):
        VecEnv(cfg, MAX_ENVS)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 50 * 2**20


def test_env_count_refused_via_the_cli_names_the_key_estimate_and_memory(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    monkeypatch.setattr(memory_mod, "available_memory", lambda: 2**30)  # a 1 GiB machine
    argv = [
        *train_argv(tmp_path / "run", num_envs=65536, episodes=65536),
        "--set",
        "scenario.num_pursuers=16",
        "--set",
        "scenario.num_evaders=16",
    ]
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == EXIT_USAGE, err
    assert (
        "train.num_envs: 65536 envs need about" in err
        and "only 1,024 MiB of memory is available" in err
    )
    assert "Traceback" not in err and not (tmp_path / "run").exists()
    # The buffer is checked the same way on the same (small) machine.
    with pytest.raises(
        UsageError, match=r"train.buffer_size: 10000000 transitions need [\d,]+ MiB, but only 1,024"
    ):
        ReplayBuffer(10**7, {"pursuer": (3, 15), "evader": (1, 15)}, 4)


@pytest.mark.parametrize(
    "shapes",
    [
        {"pursuer": (3, 15), "evader": (1, 15)},
        {"pursuer": (1, 11), "evader": (1, 11)},
        {"pursuer": (64, 322), "evader": (64, 322)},
    ],
)
def test_buffer_estimate_within_10_percent_of_the_allocation(shapes) -> None:
    n = sum(k for k, _ in shapes.values())
    cap = 2000
    est = ReplayBuffer.estimate_bytes(cap, shapes, n)
    tracemalloc.start()
    buf = ReplayBuffer(cap, shapes, n)
    real = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    assert abs(est - buf.nbytes) / buf.nbytes < 0.10
    assert abs(est - real) / real < 0.10


@pytest.mark.parametrize(
    ("overrides", "num_envs"),
    [
        ({}, 4096),
        ({"num_pursuers": 16, "num_evaders": 8, "num_obstacles": 10, "sensor_rays": 16}, 1024),
        ({"num_pursuers": 1, "num_evaders": 1, "num_obstacles": 0, "sensor_rays": 1}, 8192),
        (BIG, 32),
    ],
)
def test_env_estimate_within_10_percent_of_what_a_step_holds(overrides, num_envs: int) -> None:
    cfg = load_scenario("paper", **overrides)
    env = VecEnv(cfg, num_envs, seed=0)
    env.reset()
    act = np.zeros((num_envs, cfg.num_agents, 2), np.float32)
    env.step(act)
    held = sum(a.nbytes for a in env.state)
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    env.step(act)
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    real = (
        held + peak
    )  # the state, and what a step allocates next to it (its copy, outputs, actions)
    est = estimate_bytes(cfg, num_envs)
    assert abs(est - real) / real < 0.10, (est, real)


RSS_SCRIPT = """
import json, sys
from pursuit.config.run import load_run
from pursuit.training.train import Trainer

def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024

fills = int(sys.argv[2])  # one fill = 200 vec steps x 10 envs = 2000 transitions = 40 episodes
run = load_run("smoke", overrides={"pursuers": "a2maddpg", "evaders": "maddpg", "train": {
    "episodes": 40 * fills, "num_envs": 10, "batch_size": 32, "buffer_size": 2000, "warmup": 200,
    "checkpoint_every": 20, "log_every": 10, "threads": 1}})
t = Trainer(run, sys.argv[1], progress=False)
samples = []
collect = t.collect

def sampled():  # the real training loop (updates, metrics, TensorBoard, saves), RSS sampled
    collect()
    if t.c.vec_steps % 200 == 0:
        samples.append({"fills": t.c.vec_steps // 200, "rss": rss()})

t.collect = sampled
t.run_loop()
print(json.dumps(samples))
"""


@pytest.mark.slow
def test_resident_memory_stops_growing_once_the_buffer_is_full(tmp_path: Path, children) -> None:
    kid = children.start([PY, "-c", RSS_SCRIPT, str(tmp_path / "run"), "24"])
    assert kid.wait(600) == 0, kid.stderr()
    samples = json.loads(kid.stdout().strip().splitlines()[-1])
    rss = {s["fills"]: s["rss"] for s in samples}
    # After 4 fills (buffer full, every code path warm: updates, saves, metrics), 20 more
    # fills: the buffer is rewritten 20 times over, resident memory must stay flat.
    growth = rss[24] - rss[4]
    assert growth < 8 * 2**20, f"RSS grew {growth / 2**20:.1f} MiB: {samples}"


def test_a_container_memory_limit_counts_as_the_available_memory(
    tmp_path: Path, monkeypatch
) -> None:
    limit, usage = tmp_path / "memory.max", tmp_path / "memory.current"
    limit.write_text(f"{2**30}\n")
    usage.write_text(f"{100 * 2**20}\n")
    monkeypatch.setattr(memory_mod, "CGROUP_MEMORY", ((str(limit), str(usage)),))
    assert memory_mod.available_memory() == 2**30 - 100 * 2**20  # less than the host's MemAvailable
    with pytest.raises(UsageError, match=r"only 924 MiB of memory is available"):
        ReplayBuffer(5 * 10**6, {"pursuer": (3, 15), "evader": (1, 15)}, 4)
    limit.write_text("max\n")  # no limit: the host's figure
    assert memory_mod.available_memory() > 2**30
