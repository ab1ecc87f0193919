"""Promise 2 — exact resume in a new process: 2N straight equals N, stop, resume N in a
fresh interpreter — every tensor of the final checkpoint (parameters, targets, Adam moments,
buffer, every RNG, counters) and every metrics row, split at an episode boundary and
mid-episode. (SIGTERM at a random vec step, another mid-episode split: test_signals.py.)"""

from __future__ import annotations

import json
import random
from pathlib import Path

from reliability_helpers import (
    PY,
    SMALL,
    final_hashes,
    manifest,
    metrics,
    newest,
    pursuit_cmd,
    run_config,
    train_argv,
)

from pursuit.training.train import train

STOP_AT = """
import json, sys
from pursuit.config.run import load_run
from pursuit.training.train import Trainer
run = load_run("smoke", overrides=json.loads(sys.argv[1]))
t = Trainer(run, sys.argv[2], progress=False)
for _ in range(int(sys.argv[3])):  # the training loop's body, stopped at a chosen vec step
    before = t.c.env_steps
    t.collect()
    t.update(t.updates_due(before))
assert 0 < t.env.state.t[0] < run.scenario.max_steps, "not mid-episode"
t.save()
t.metrics.close()
"""


def test_resume_in_a_new_process_equals_straight_run(tmp_path: Path, children) -> None:
    overrides = {"pursuers": "a2maddpg", "evaders": "maddpg", "train": SMALL}
    # Mid-episode: a random vec step after the warm-up, not at an episode end (T = 50).
    k = random.choice([v for v in range(25, 195) if v % 50])
    boundary = children.start(pursuit_cmd(train_argv(tmp_path / "boundary", episodes=20)))
    mid = children.start([PY, "-c", STOP_AT, json.dumps(overrides), str(tmp_path / "mid"), str(k)])
    straight = train(run_config(), tmp_path / "straight", progress=False)
    assert boundary.wait() == 0, boundary.stderr()
    assert mid.wait() == 0, mid.stderr()
    first = {w: manifest(newest(tmp_path / w))["meta"] for w in ("boundary", "mid")}
    assert first["boundary"]["episodes"] == 20 and first["mid"]["env_steps"] == 10 * k
    assert first["mid"]["updates"] > 0, "split before any update round"

    resumes = [
        children.start(pursuit_cmd(train_argv(tmp_path / w, resume="yes")))
        for w in ("boundary", "mid")
    ]
    for kid in resumes:
        assert kid.wait() == 0, kid.stderr()
    want = final_hashes(tmp_path / "straight")
    assert straight.updates > first["mid"]["updates"]
    for w in ("boundary", "mid"):
        assert final_hashes(tmp_path / w) == want, f"{w} split (vec step {k})"
        assert metrics(tmp_path / w) == metrics(tmp_path / "straight"), f"{w} split (vec step {k})"
