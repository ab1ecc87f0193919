"""The ``pursuit`` command: help, rollout / render / demo smoke runs, train's messages and
resume rule, ``config show``, one ``--set`` spelling, one message for unknown players."""

from __future__ import annotations

import argparse
import json
import tomllib
from pathlib import Path

import pytest

from pursuit.cli import build_parser, main
from pursuit.config.run import load_run
from pursuit.training.runs import read_config

SMOKE = [
    "--preset",
    "smoke",
    "--set",
    "train.episodes=20",
    "--set",
    "train.num_envs=10",
    "--set",
    "train.batch_size=32",
    "--set",
    "train.buffer_size=2000",
    "--set",
    "train.warmup=200",
    "--no-progress",
]


# ------------------------------------------------------------------------- help
def _subcommands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    """(argv prefix, parser) of every subcommand, nested ones (config show) included."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield (*prefix, name), sub
                yield from _subcommands(sub, (*prefix, name))


COMMANDS = list(_subcommands(build_parser()))


def test_top_level_help_lists_every_command_with_a_line(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    lines = {a.dest: a.help for a in sub._choices_actions}
    assert set(lines) == set(sub.choices)  # every command has its line
    assert {"train", "evaluate", "rollout", "render", "reproduce", "report", "demo"} <= set(lines)
    for name, line in lines.items():
        assert line and f"{name} {line}" in out, name


@pytest.mark.parametrize(("argv", "sub"), COMMANDS, ids=[" ".join(c) for c, _ in COMMANDS])
def test_every_subcommand_help_describes_it_and_every_option(argv, sub, capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main([*argv, "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert sub.description and len(sub.description.splitlines()[0]) > 15, argv
    for action in sub._actions:
        if action.dest in ("help",) or isinstance(action, argparse._SubParsersAction):
            continue
        assert action.help, f"{argv} {action.option_strings or action.dest}: no help text"
        shown = action.default not in (None, False, []) and action.option_strings
        if shown and action.nargs != 0:
            assert f"(default: {action.default})" in " ".join(out.split()), (argv, action.dest)


# ------------------------------------------------------------------------- rollout / render
def test_rollout_records_without_drawing(tmp_path: Path, capsys) -> None:
    out = tmp_path / "r"
    argv = ["rollout", "--scenario", "exp3", "--pursuers", "greedy", "--evaders-from", "flee"]
    argv += ["--seed", "2", "--set", "max_steps=5", "--episodes", "2", "--out", str(out)]
    assert main([*argv, "--no-progress"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "metrics.json",
        "trajectory-0.npz",
        "trajectory-1.npz",
    ]
    record = json.loads((out / "metrics.json").read_text())
    assert [e["metrics"]["length"] for e in record["episodes"]] == [5, 5]
    assert str(out) in capsys.readouterr().out
    # a second recording into the same folder: refused, then replaced on --overwrite
    argv[argv.index("--episodes") + 1] = "1"
    assert main([*argv, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"--out {out} already holds a recording" in err and "--overwrite" in err
    assert len(json.loads((out / "metrics.json").read_text())["episodes"]) == 2
    assert main([*argv, "--no-progress", "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "trajectory-0.npz"]


def test_render_draws_players_or_a_recorded_trajectory(tmp_path: Path, capsys) -> None:
    args = ["render", "--set", "max_steps=3", "--no-animation", "--out", str(tmp_path / "a")]
    assert main(args) == 0
    assert [p.name for p in (tmp_path / "a").iterdir()] == ["trajectory-0.png"]
    rec = tmp_path / "rec"
    assert main(["rollout", "--set", "max_steps=3", "--out", str(rec), "--no-progress"]) == 0
    traj = str(rec / "trajectory-0.npz")
    capsys.readouterr()
    # Both modes: one stem for the png and the gif, and both paths printed.
    for out, argv in (
        (tmp_path / "b", ["render", "--trajectory", traj]),
        (tmp_path / "c", ["render", "--set", "max_steps=3", "--pursuers", "greedy"]),
    ):
        assert main([*argv, "--out", str(out)]) == 0
        names = ["trajectory-0.gif", "trajectory-0.png"]
        assert sorted(p.name for p in out.iterdir()) == names
        printed = capsys.readouterr().out
        assert all(str(out / n) in printed for n in names), printed
    # what would be ignored is refused: how the recorded episode was played is fixed
    for extra, says in (
        (["--seed", "1"], "drop --seed"),
        (["--checkpoint", "auto"], "drop --checkpoint"),
        (["--pursuers", "greedy", "--episode", "2"], "drop --pursuers-from, --episode"),
    ):
        assert main(["render", "--trajectory", traj, *extra, "--out", str(tmp_path)]) == 2
        assert says in capsys.readouterr().err
    # an earlier drawing of the episode is kept unless --overwrite
    again = ["render", "--set", "max_steps=3", "--seed", "4", "--out", str(tmp_path / "c")]
    assert main(again) == 2
    assert "already holds a drawing of trajectory-0" in capsys.readouterr().err
    assert main([*again, "--overwrite"]) == 0


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "--pursuers", "greedy", "--evaders", "flee", "--episodes", "2"],
        ["rollout"],
        ["render"],
        ["replay"],
        ["crossplay", "--pursuers", "greedy", "--evaders", "flee", "--episodes", "2"],
    ],
    ids=lambda a: a[0],
)
@pytest.mark.parametrize(("flag", "value"), [("--seed", "-1"), ("--seed", "1.5")])
def test_a_seed_that_is_no_seed_exits_2_naming_the_flag(argv, flag, value, tmp_path, capsys):
    """Negative seeds once reached NumPy and came back as an internal error (exit 1)."""
    with pytest.raises(SystemExit) as info:  # argparse's own refusal
        main([*argv, flag, value, "--out", str(tmp_path / "o")])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {flag}: " in err and "internal error" not in err
    assert not (tmp_path / "o").exists()


def test_a_negative_episode_exits_2(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["render", "--episode", "-2", "--out", str(tmp_path / "o")])
    assert info.value.code == 2
    assert "argument --episode: -2 out of range; allowed [0, " in capsys.readouterr().err


@pytest.mark.slow
def test_full_demo(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`make demo`'s job: the smoke reproduction (all experiments) plus the baselines."""
    assert main(["demo", "--out", str(tmp_path), "--seeds", "1"]) == 0
    assert (tmp_path / "reproduction" / "report.md").is_file()
    assert "reproduction/report.md" in capsys.readouterr().out


def test_demo(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--out", str(tmp_path), "--seed", "1", "--baselines-only"]) == 0
    for name in (
        "summary.md",
        "summary.json",
        "rollout-paper/trajectory-0.npz",
        "rollout-paper/metrics.json",
        "rollout-paper/trajectory-0.png",
        "rollout-paper/trajectory-0.gif",
        "rollout-exp3/trajectory-0.png",
    ):
        assert (tmp_path / name).is_file(), name
    summary = json.loads((tmp_path / "summary.json").read_text())
    rows = {r["pursuers"]: r for r in summary["rows"]}
    assert set(rows) == {"greedy", "random"} and summary["episodes"] == 200
    rate = rows["greedy"]["success_rate"]
    assert rate["lo"] <= rate["mean"] <= rate["hi"]
    assert "| greedy |" in (tmp_path / "summary.md").read_text()
    assert str(tmp_path) in capsys.readouterr().out
    # a rerun into the same folder replaces the demo's own outputs
    assert main(["demo", "--out", str(tmp_path), "--seed", "2", "--baselines-only"]) == 0
    assert json.loads((tmp_path / "summary.json").read_text())["seed"] == 2


# ------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--scenario", "papr"], "unknown preset 'papr'; did you mean 'paper'?"),
        (["--set", "num_obstacle=3"], "num_obstacle: unknown key; did you mean 'num_obstacles'?"),
        (["--set", "pursuer.max_speed=-1"], "pursuer.max_speed"),
        (["--pursuers", "gredy"], "'gredy' is unknown; did you mean 'greedy'?"),
    ],
)
def test_bad_input_exit_2(
    args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["rollout", *args, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert "Traceback" not in err
    assert not (tmp_path / "x").exists()


UNKNOWN_PLAYER = "'fle' is unknown; did you mean 'flee'?"


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "--pursuers-from", "greedy", "--evaders-from", "fle", "--episodes", "2"],
        ["evaluate", "--pursuers-from", "greedy", "--evaders-from", "fle", "--scenario", "paper"],
        ["render", "--evaders-from", "fle", "--no-animation"],
        ["rollout", "--evaders", "fle"],
        ["train", "--evaders", "fle", "--run-dir", "RUN"],
    ],
    ids=["evaluate", "evaluate-scenario", "render", "rollout", "train"],
)
def test_one_message_for_an_unknown_player(argv, tmp_path: Path, capsys) -> None:
    argv = [a.replace("RUN", str(tmp_path / "run")) for a in argv]
    out = [] if argv[0] in ("evaluate", "train") else ["--out", str(tmp_path / "o")]
    assert main([*argv, *out]) == 2
    err = capsys.readouterr().err
    assert UNKNOWN_PLAYER in err and "still" in err and "Traceback" not in err


@pytest.mark.parametrize("cmd", ["evaluate", "crossplay"])
def test_a_missing_folder_is_no_such_folder(cmd: str, tmp_path: Path, capsys) -> None:
    (tmp_path / "runs" / "maddpg-s0").mkdir(parents=True)
    missing = str(tmp_path / "runs" / "maddpg-s1")
    flag = "--pursuers-from" if cmd == "evaluate" else "--pursuers"
    argv = [cmd, flag, missing, "--evaders-from" if cmd == "evaluate" else "--evaders", "flee"]
    assert main([*argv, *(["--out", str(tmp_path / "o")] if cmd == "crossplay" else [])]) == 2
    err = capsys.readouterr().err
    assert f"{flag}: {missing!r}: no such folder" in err and "is unknown" not in err
    assert f"did you mean {str(tmp_path / 'runs' / 'maddpg-s0')!r}?" in err  # the near sibling
    assert "Traceback" not in err


def test_a_seed_batch_folder_names_its_members(tmp_path: Path, capsys) -> None:
    batch = tmp_path / "a2x"
    for seed in (0, 1, 2):
        (batch / f"seed-{seed}").mkdir(parents=True)
        (batch / f"seed-{seed}" / "config.toml").write_text("")
    argv = ["evaluate", "--pursuers-from", str(batch), "--evaders-from", "flee"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "not a pursuit run folder (no config.toml)" in err
    assert "it holds seed batch members seed-0 … seed-2: pass one of them" in err
    assert f"e.g. {batch / 'seed-0'}" in err and "Traceback" not in err
    (tmp_path / "empty").mkdir()
    assert main(["evaluate", "--pursuers-from", str(tmp_path / "empty"), "--evaders", "flee"]) == 2
    assert "seed batch" not in capsys.readouterr().err


def test_an_algorithm_where_a_run_folder_is_expected(capsys) -> None:
    argv = ["evaluate", "--pursuers-from", "maddpg", "--evaders-from", "flee"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "'maddpg' is an algorithm, not a run folder" in err
    assert "pursuit train --pursuers maddpg --run-dir" in err


# ------------------------------------------------------------------------- --set spelling
def test_evaluate_accepts_both_scenario_spellings_and_a_preset(tmp_path: Path, capsys) -> None:
    base = ["evaluate", "--pursuers-from", "greedy", "--evaders-from", "flee", "--episodes", "8"]
    base += ["--no-progress", "--json"]
    outs = []
    for i, sets in enumerate(
        (["num_pursuers=2"], ["scenario.num_pursuers=2"], ["scenario=exp3"], ["sensor_rays=3"])
    ):
        argv = [*base, str(tmp_path / f"{i}.json")]
        for item in sets:
            argv += ["--set", item]
        assert main(argv) == 0, capsys.readouterr().err
        outs.append(json.loads((tmp_path / f"{i}.json").read_text()))
    assert outs[0] == outs[1]  # one meaning for both spellings
    assert outs[2] != outs[3]


def test_evaluate_refuses_training_keys(capsys) -> None:
    argv = ["evaluate", "--pursuers-from", "greedy", "--evaders-from", "flee"]
    assert main([*argv, "--set", "learner.gamma=0.5"]) == 2
    err = capsys.readouterr().err
    assert "learner.gamma: a training setting" in err and "Traceback" not in err


def test_train_routes_bare_scenario_keys(tmp_path: Path, capsys) -> None:
    from pursuit.cli import _train_config

    args = build_parser().parse_args(
        ["train", "--run-dir", str(tmp_path), "--set", "num_pursuers=2", "--preset", "smoke"]
    )
    assert _train_config(args).scenario.num_pursuers == 2
    assert main(["train", "--set", "num_pursuer=2", "--run-dir", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'num_pursuers'?" in err and "'pursuers'?" not in err


# ------------------------------------------------------------------------- train messages
def test_resume_uses_the_run_config_and_says_when_finished(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    new = ["train", *SMOKE, "--pursuers", "maddpg", "--evaders", "flee", "--run-dir", str(run)]
    assert main(new) == 0
    out = capsys.readouterr().out
    assert "trained 20 episodes" in out and "update round" in out
    resume = ["train", "--run-dir", str(run), "--resume", "--no-progress"]
    assert main(resume) == 0  # no flag repeated: the run's own config.toml
    out = capsys.readouterr().out
    assert "already finished (20 episodes" in out and "in 0.0 s" not in out
    assert main([*resume, "--episodes", "30"]) == 0
    assert "(episodes 20 → 30)" in capsys.readouterr().out
    assert read_config(run).train.episodes == 30 and read_config(run).evaders == "flee"
    assert main([*resume, "--episodes", "10"]) == 0  # fewer than it has: said as such
    out = capsys.readouterr().out
    assert f"{run} already has 30 episodes, more than --episodes 10: nothing to train" in out
    assert "--episodes N with N above 30" in out and "trained" not in out
    assert read_config(run).train.episodes == 30  # the folder keeps its target, not 10
    assert main([*resume, "--set", "learner.gamma=0.9"]) == 3  # refused as before
    assert "learner.gamma: 0.95 → 0.9" in capsys.readouterr().err
    assert main([*resume, "--preset", "smoke"]) == 2
    assert "drop --preset" in capsys.readouterr().err


def test_resume_without_a_run_is_refused_and_creates_nothing(tmp_path: Path, capsys) -> None:
    assert main(["train", "--run-dir", str(tmp_path / "none"), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "holds no pursuit run to resume" in err and "drop --resume" in err
    assert not (tmp_path / "none").exists()


@pytest.mark.parametrize(("n", "text"), [(1, "1 update round"), (2, "2 update rounds")])
def test_update_rounds_are_pluralised(n: int, text: str) -> None:
    from pursuit.cli import _plural

    assert _plural(n, "update round") == text


# ------------------------------------------------------------------------- config show
def test_config_show_prints_loadable_toml(tmp_path: Path, capsys) -> None:
    argv = ["config", "show", "--preset", "smoke", "--set", "num_obstacles=3"]
    assert main([*argv, "--set", "learner.gamma=0.9", "--scenario", "exp3"]) == 0
    text = capsys.readouterr().out
    data = tomllib.loads(text)
    assert data["learner"]["gamma"] == 0.9 and data["scenario"]["num_obstacles"] == 3
    path = tmp_path / "run.toml"
    path.write_text(text)
    shown = load_run(None, path)
    assert shown == load_run(
        "smoke",
        overrides={"learner": {"gamma": 0.9}, "scenario": {"preset": "exp3", "num_obstacles": 3}},
    )


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["report", "{missing}"], "no such folder (give the --out folder of pursuit reproduce"),
        (["report", "{file}"], "is a file, not a folder"),
        (["report", "{folder}"], "no reproduce.json — not a reproduction folder"),
        (
            ["render", "--trajectory", "{folder}", "--out", "{folder}/o"],
            "is a folder, not a trajectory",
        ),
        (["replay", "--trajectory", "{folder}"], "a folder, not a trajectory file"),
    ],
)
def test_a_path_of_the_wrong_kind_is_named_as_what_it_is(tmp_path, capsys, argv, says) -> None:
    (tmp_path / "f").write_text("x")
    (tmp_path / "d").mkdir()
    names = {"missing": tmp_path / "m", "file": tmp_path / "f", "folder": tmp_path / "d"}
    assert main([a.format(**names) for a in argv]) == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err
