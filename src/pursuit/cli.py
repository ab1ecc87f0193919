"""The ``pursuit`` command: thin — parse, validate, call the API, map errors to exit codes.

The exit codes are :data:`pursuit.errors.EXIT_MEANINGS` (``pursuit --help`` lists them).
Set PURSUIT_DEBUG=1 to see full tracebacks.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pursuit.config.overrides import parse_overrides
from pursuit.errors import EXIT_INTERNAL, EXIT_USAGE, UsageError, exit_code, user_message

__all__ = ["build_parser", "main", "parse_overrides"]

Handler = Callable[[argparse.Namespace], int | None]


class _Parser(argparse.ArgumentParser):
    """No abbreviated options (``--pursuer`` is not silently ``--pursuers``: an option
    added later would change what an old command line means); errors exit 2."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> Any:  # argparse's own exit code is 2 too
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"pursuit: error: {message}\n")


class _SubParser(_Parser):
    """A subcommand's parser: arguments it does not know are reported by it — its own usage
    line and a "did you mean" among its options — not handed up to ``pursuit``'s, whose
    usage says nothing about the subcommand."""

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> Any:
        ns, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(unknown_arguments(self, extras))
        return ns, extras


def unknown_arguments(parser: argparse.ArgumentParser, extras: Sequence[str]) -> str:
    """argparse's "unrecognized arguments" line, with the closest option of ``parser`` to
    each unknown one (difflib), where one is close."""
    import difflib

    known = [o for a in parser._actions for o in a.option_strings if o.startswith("--")]
    hints = []
    for arg in extras:
        if arg.startswith("--"):
            close = difflib.get_close_matches(arg.split("=", 1)[0], known, n=1)
            hints += [c for c in close if c not in hints]
    text = f"unrecognized arguments: {' '.join(extras)}"
    return text + (f"; did you mean {' or '.join(hints)}?" if hints else "")


class _Help(argparse.RawDescriptionHelpFormatter):
    """Every option's help ends with its default, when it has a meaningful one."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        empty = default is None or default is False or default == [] or default == argparse.SUPPRESS
        shown = not empty and "%(default)" not in text
        if shown and action.option_strings and action.nargs != 0:
            text += " (default: %(default)s)"
        return text


def _sub(sub: Any, name: str, line: str, details: str = "") -> argparse.ArgumentParser:
    """A subcommand with its one-line description (shown in ``pursuit --help`` too)."""
    return sub.add_parser(
        name,
        help=line,
        description=line[0].upper() + line[1:] + "." + (f"\n\n{details}" if details else ""),
        formatter_class=_Help,
    )


SET_HELP = (
    "scenario override, repeatable: --set num_obstacles=3 --set pursuer.max_speed=1.2; "
    "scenario keys may also be written scenario.KEY, and --set scenario=exp3 picks a preset"
)


def _add_scenario(p: argparse.ArgumentParser, default: str | None) -> None:
    what = " (default: the first trained player's training scenario, else paper)"
    p.add_argument(
        "--scenario",
        default=default,
        help="scenario preset (paper, exp3, chase1v1) or TOML file"
        + (what if default is None else ""),
    )
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)


#: The players of rollout, render and replay when none is given.
DEFAULT_PLAYERS = ("greedy", "flee")


def _add_players(
    p: argparse.ArgumentParser,
    default: tuple[Any, Any] = (None, None),
    required: bool = False,
    shown: tuple[str, str] | None = None,
) -> None:
    """--pursuers-from/--evaders-from (aliases --pursuers/--evaders); ``shown``: the defaults
    the help names where the parser's own is None (filled in by the handler)."""
    for k, (team, dflt) in enumerate(zip(("pursuers", "evaders"), default)):
        extra = f" (default: {shown[k]})" if shown is not None else ""
        p.add_argument(
            f"--{team}-from",
            f"--{team}",
            dest=f"{team}_from",
            default=dflt,
            required=required,
            metavar="PLAYER",
            help=f"the {team}: a run folder (its {team[:-1]} policy) or a scripted policy "
            f"(greedy, flee, still, random){extra}",
        )


CHECKPOINT_HELP = (
    "which checkpoint of a run folder loads: 'newest', refused (exit 3) if it is damaged; "
    "'auto' loads the newest intact one instead, with a warning naming both"
)


def _add_checkpoint(p: argparse.ArgumentParser) -> None:
    from pursuit.policies.policy import CHECKPOINT_CHOICES

    p.add_argument(
        "--checkpoint", choices=CHECKPOINT_CHOICES, default="newest", help=CHECKPOINT_HELP
    )


def _seed_arg(text: str) -> int:
    """An argparse type: a seed (or episode index), an integer in [0, 2⁶³ − 1]; argparse
    names the flag in the error (exit 2)."""
    from pursuit.seeding import MAX_SEED

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"{value} out of range; allowed [0, {MAX_SEED}]")
    return value


def _check_episodes(args: argparse.Namespace, most: float | None = None) -> None:
    """--episodes within the Python API's bounds (default: an evaluation's), named as the flag."""
    from pursuit.policies.evaluate import MAX_EVAL_EPISODES, check_episodes

    check_episodes(args.episodes, MAX_EVAL_EPISODES if most is None else most, name="--episodes")


# --------------------------------------------------------------------------- handlers
def _cmd_demo(args: argparse.Namespace) -> int:
    from pursuit.experiments.demo import run_demo

    run_demo(Path(args.out), seed=args.seed, seeds=args.seeds, reproduction=not args.baselines_only)
    return 0


def _plural(n: int, what: str) -> str:
    return f"{n:,} {what}" + ("" if n == 1 else "s")


def _train_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """--set (either spelling) and the flags as one nested override dict; flags win."""
    from pursuit.config.overrides import normalize_overrides

    ov = normalize_overrides(parse_overrides(args.set), run=True)
    for flag in ("pursuers", "evaders"):
        if getattr(args, flag) is not None:
            ov[flag] = getattr(args, flag)
    train = dict(ov.get("train") or {})
    for flag in ("episodes", "seed", "num_envs", "device"):
        if getattr(args, flag) is not None:
            train[flag] = getattr(args, flag)
    if train:
        ov["train"] = train
    if args.scenario is not None:
        scen = dict(ov.get("scenario") or {})
        given = scen.get("preset")
        if given is not None and str(given) != args.scenario:
            raise UsageError(
                f"--scenario {args.scenario} and --set scenario={given} name two scenarios; "
                "give one"
            )
        ov["scenario"] = {**scen, "preset": args.scenario}
    _check_players(ov)
    return ov


def _check_players(ov: dict[str, Any]) -> None:
    from pursuit.config.run import ALGOS, SCRIPTED
    from pursuit.policies.scripted import unknown_name

    for team in ("pursuers", "evaders"):
        name = ov.get(team)
        if isinstance(name, str) and name not in (*ALGOS, *SCRIPTED):
            raise UsageError(unknown_name(f"--{team}", name, (*ALGOS, *SCRIPTED)))


def _refuse_if_busy(folder: Path, what: str) -> None:
    """A resume of a folder another process is writing is refused (FolderBusy, exit 2)
    before anything is read from it: while that writer sets the folder up, a config it has
    not written yet would read as missing. A folder never locked is no one's."""
    from pursuit.training.runs import LOCK, FolderLock

    if (folder / LOCK).is_file():
        FolderLock(folder, what).acquire().release()


def _train_config(args: argparse.Namespace) -> Any:
    """The run config: a new run's from --preset < --config < --set < flags; a resumed
    run's from its own config.toml, with --config, --set and the flags as changes."""
    from pursuit.config.run import load_run
    from pursuit.config.schema import _deep_merge, read_toml
    from pursuit.training.runs import RunPaths, check_resumable

    ov = _train_overrides(args)
    if args.resume == "no":
        return load_run(args.preset or "paper", args.config, ov)
    run_dir = Path(args.run_dir)
    if args.preset is not None:
        raise UsageError(
            f"--preset with --resume: a resumed run keeps its own {RunPaths(run_dir).config}; "
            "drop --preset (change single fields with --set or the flags)"
        )
    _refuse_if_busy(run_dir, "run folder")
    check_resumable(run_dir, True)
    if args.config is not None:
        ov = _deep_merge(read_toml(args.config), ov)
    return _resumed_run(run_dir, ov)


def _resumed_run(run_dir: Path, ov: dict[str, Any]) -> Any:
    """The run config of the run in ``run_dir`` with the resume's changes ``ov``; an
    --episodes below the run's env count says what it means for this run (its env count is
    fixed at its start) instead of only that the two fields disagree."""
    from pursuit.config.run import load_run
    from pursuit.errors import ConfigError
    from pursuit.training.runs import RunPaths, episodes_saved

    try:
        return load_run(None, RunPaths(run_dir).config, ov)
    except ConfigError as exc:
        episodes = ov.get("train", {}).get("episodes")
        if exc.path != "train.num_envs" or episodes is None:
            raise
        envs = load_run(None, RunPaths(run_dir).config).train.num_envs
        saved = episodes_saved(run_dir)
        raise UsageError(
            f"--episodes {episodes}: the run in {run_dir} plays {envs} games side by side "
            f"(train.num_envs, fixed when it started), so it trains at least {envs} episodes"
            f"; it has {saved:,} already — to train further, pass --episodes above {saved:,}"
        ) from None


def _cmd_train(args: argparse.Namespace) -> int:
    from pursuit.training.batch import read_batch
    from pursuit.training.runs import resume_command
    from pursuit.training.train import train

    if args.seeds is not None or (args.resume != "no" and read_batch(Path(args.run_dir))):
        return _cmd_train_batch(args)
    run = _train_config(args)
    resume: bool | str = {"no": False, "yes": True}.get(args.resume, "auto")
    res = train(
        run,
        Path(args.run_dir),
        resume=resume,
        overwrite=args.overwrite,
        progress=not args.no_progress,
    )
    counts = f"{_plural(res.updates, 'update round')}, {_plural(res.env_steps, 'env step')}"
    further = f"To train further: {resume_command(res.run_dir)} --episodes N"
    if res.already_finished and res.episodes > res.target:
        asked = "--episodes" if args.episodes is not None else "train.episodes"
        print(
            f"{res.run_dir} already has {_plural(res.episodes, 'episode')}, more than "
            f"{asked} {res.target:,}: nothing to train (now {counts}). {further} with N "
            f"above {res.episodes:,}"
        )
    elif res.already_finished:
        print(
            f"{res.run_dir}: already finished ({_plural(res.episodes, 'episode')}, {counts}); "
            f"nothing to train. {further}"
        )
    else:
        new = res.episodes - res.episodes_before
        since = f" (episodes {res.episodes_before} → {res.episodes})" if res.episodes_before else ""
        print(f"trained {_plural(new, 'episode')}{since} in {res.seconds:.1f} s; now {counts}")
    print(f"run folder: {res.run_dir}  (metrics.csv, checkpoints/, tb/, config.toml, timing.json)")
    return 0


def _cmd_train_batch(args: argparse.Namespace) -> int:
    """``train --seeds``: the seeds as one batch, a run folder per seed under --run-dir."""
    from pursuit.config.run import load_run, parse_seeds
    from pursuit.config.schema import _deep_merge, read_toml
    from pursuit.training.batch import member_dir, read_batch, train_batch
    from pursuit.training.runs import has_run

    batch_dir = Path(args.run_dir)
    held = read_batch(batch_dir)
    if args.seed is not None:
        raise UsageError("--seed with --seeds: a batch's members take their seeds from --seeds")
    if args.resume == "no":
        if held is not None or has_run(batch_dir):
            what, how = (
                (f"a seed batch of seeds {held}", "--resume")
                if held is not None
                else ("a single run", "--resume and without --seeds")
            )
            hint = " (--overwrite replaces a run, not a folder of them)" if args.overwrite else ""
            raise UsageError(
                f"--run-dir {batch_dir}: holds {what} already: continue it with {how}, "
                f"choose another folder, or delete it to start again{hint}"
            )
        seeds = parse_seeds(args.seeds)
        run = load_run(args.preset or "paper", args.config, _train_overrides(args))
    else:
        if held is None:
            raise UsageError(
                f"--run-dir {batch_dir}: holds no batch to resume (no batch.json); drop "
                "--resume to start one there"
            )
        _refuse_if_busy(batch_dir, "batch folder")
        seeds = held
        if args.seeds is not None and parse_seeds(args.seeds) != held:
            raise UsageError(f"--seeds: the batch in {batch_dir} holds seeds {held}; drop --seeds")
        if args.preset is not None:
            raise UsageError("--preset with --resume: a resumed batch keeps its members' configs")
        ov = _train_overrides(args)
        if args.config is not None:
            ov = _deep_merge(read_toml(args.config), ov)
        run = _resumed_run(member_dir(batch_dir, seeds[0]), ov)
    resume: bool | str = {"no": False, "yes": True}.get(args.resume, "auto")
    members = [(s, member_dir(batch_dir, s)) for s in seeds]
    results = train_batch(
        run, members, resume, args.overwrite, not args.no_progress, batch_dir=batch_dir
    )
    trained = {r.run_dir for r in results}
    for s, d in members:
        state = "trained" if d in trained else "already finished"
        print(f"  seed {s}: {state} — {d}")
    secs = max((r.seconds for r in results), default=0.0)
    print(f"batch of {len(seeds)} seeds in {batch_dir} ({secs:.1f} s for {len(results)} trained)")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import json
    import math

    from pursuit.env.metrics import json_ready
    from pursuit.experiments.players import METRICS
    from pursuit.policies.evaluate import evaluate

    _check_episodes(args)
    res = evaluate(
        args.pursuers_from,
        args.evaders_from,
        scenario=args.scenario,
        episodes=args.episodes,
        seed=args.seed,
        overrides=parse_overrides(args.set),
        progress=not args.no_progress,
        checkpoint=args.checkpoint,
    )
    s = res.summary
    print(
        f"{s['episodes']} episodes, pursuers {s['pursuers']} vs evaders {s['evaders']}, "
        f"seed {s['seed']}"
    )
    for key in METRICS:
        v = s[key]
        if v["n"] == 0 or not math.isfinite(v["mean"]):  # a first capture with no capture
            print(f"  {key:24s} {'—':>9s}  (n={v['n']}: no episode has a value)")
        else:
            print(f"  {key:24s} {v['mean']:9.3f}  [{v['lo']:.3f}, {v['hi']:.3f}]  (n={v['n']})")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(json_ready(s), indent=2, allow_nan=False) + "\n")
        print(f"summary written to {args.json}")
    return 0


def _cmd_rollout(args: argparse.Namespace) -> int:
    from pursuit.policies.render import MAX_RECORDED, record_players

    _check_episodes(args, MAX_RECORDED)
    record_players(
        args.pursuers_from,
        args.evaders_from,
        scenario=args.scenario,
        overrides=parse_overrides(args.set),
        seed=args.seed,
        episodes=args.episodes,
        out=Path(args.out),
        progress=not args.no_progress,
        checkpoint=args.checkpoint,
        overwrite=args.overwrite,
    )
    return 0


#: Flags that choose how episodes are played; a recorded --trajectory was played already.
PLAYING_FLAGS = (
    "--pursuers-from",
    "--evaders-from",
    "--checkpoint",
    "--scenario",
    "--set",
    "--seed",
)


def _refuse_beside_trajectory(args: argparse.Namespace, flags: Sequence[str]) -> None:
    """--trajectory shows recorded episodes as they were: a UsageError naming any of
    ``flags`` given with it (they would be ignored)."""
    given = [f for f in flags if f in getattr(args, "given", ())]
    if given:
        raise UsageError(
            f"--trajectory shows recorded episodes as they were played; drop {', '.join(given)}"
        )


def _cmd_render(args: argparse.Namespace) -> int:
    from pursuit.policies.render import render_players, render_trajectory

    if args.trajectory is not None:
        _refuse_beside_trajectory(args, (*PLAYING_FLAGS, "--episode"))
        render_trajectory(
            args.trajectory, Path(args.out), not args.no_animation, overwrite=args.overwrite
        )
        return 0
    render_players(
        args.pursuers_from or DEFAULT_PLAYERS[0],
        args.evaders_from or DEFAULT_PLAYERS[1],
        scenario=args.scenario,
        overrides=parse_overrides(args.set),
        seed=args.seed or 0,
        out=Path(args.out),
        animate=not args.no_animation,
        episode=args.episode or 0,
        checkpoint=args.checkpoint,
        overwrite=args.overwrite,
    )
    return 0


def _seed_count(text: str) -> int:
    """reproduce's ``--seeds K``: a count (it trains seeds 0 … K-1), not train's list or
    range of seeds; a range or list is refused saying so (UsageError, exit 2)."""
    import re

    from pursuit.experiments.reproduce import MAX_SEEDS

    text = str(text).strip()
    if re.fullmatch(r"-?\d+", text):
        return int(text)  # out of range: reproduce() says so, naming [1, MAX_SEEDS]
    allowed = f"allowed [1, {MAX_SEEDS}]"
    if re.fullmatch(r"[\d\s,-]*\d[\d\s,-]*", text):
        what = "a list of seeds" if "," in text else "a range of seeds"
        raise UsageError(
            f"--seeds: {text!r} is {what}, but reproduce takes a count of seeds K ({allowed}) "
            f"and trains seeds 0 … K-1 (--seeds 5: seeds 0-4); it is "
            f"`pursuit train --seeds {text}` that takes ranges and lists"
        )
    raise UsageError(
        f"--seeds: {text!r} is not a count of seeds; {allowed} (reproduce trains seeds 0 … K-1)"
    )


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from pursuit.errors import EXIT_PARTIAL
    from pursuit.experiments.reproduce import reproduce

    res = reproduce(
        args.experiments,
        scale=args.scale,
        seeds=_seed_count(args.seeds),
        out=args.out,
        backend=args.backend,
        address=args.address,
        workers=args.workers,
        device=args.device,
        progress=not args.no_progress,
        batch=args.batch_seeds,
        train=not args.no_train,
    )
    if res["failed"]:
        print(
            f"pursuit: {len(res['failed'])} runs failed: {', '.join(res['failed'])}; the "
            f"report uses the others. Rerun the same command to retry only them.",
            file=sys.stderr,
        )
        return EXIT_PARTIAL
    print(f"report: {res['report']}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from pursuit.experiments.report import rebuild

    print(f"report: {', '.join(str(p) for p in rebuild(Path(args.dir)))}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from pursuit.experiments.compare import compare, summary

    res = compare(args.a, args.b, out=args.out)
    for line in summary(res["cells"], res["claims"]):
        print(line)
    print(f"written: {', '.join(str(p) for p in res['paths'])}")
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from pursuit.policies.replay import MAX_EPISODES, replay_players

    if args.trajectory:
        _refuse_beside_trajectory(args, (*PLAYING_FLAGS, "--episodes"))
    _check_episodes(args, MAX_EPISODES)
    replay_players(
        args.pursuers_from,
        args.evaders_from,
        out=Path(args.out),
        trajectories=args.trajectory or (),
        scenario=args.scenario,
        overrides=parse_overrides(args.set),
        seed=args.seed,
        episodes=args.episodes,
        progress=not args.no_progress,
        checkpoint=args.checkpoint,
    )
    return 0


def _add_replay_parser(sub: Any) -> None:
    p = _sub(
        sub,
        "replay",
        "episodes as one self-contained HTML page (slider, play, rays, events)",
        "Record episodes of two players (run folders or scripted policies; greedy pursuers vs "
        "a fleeing evader by default) from evaluate's paired starts, or read trajectory.npz "
        "files, and write them as one HTML page that needs no server and no network.",
    )
    _add_players(p, shown=DEFAULT_PLAYERS)
    _add_checkpoint(p)
    p.add_argument(
        "--trajectory", nargs="+", metavar="NPZ", help="recorded trajectory.npz files instead"
    )
    _add_scenario(p, None)
    p.add_argument("--seed", type=_seed_arg, default=0, help="evaluation seed of the starts")
    p.add_argument("--episodes", type=int, default=1, help="episodes 0 … N-1 to record")
    p.add_argument("--out", default="replay.html", help="the page to write")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_replay)


def _cmd_robustness(args: argparse.Namespace) -> int:
    from pursuit.experiments.robustness import evaluate_robustness, load_robustness, split_overrides
    from pursuit.experiments.robustness_view import write_robustness

    overrides, scenario_overrides = split_overrides(parse_overrides(args.set))
    if args.families is not None:
        overrides["families"] = [f.strip() for f in args.families.split(",") if f.strip()]
    cfg = load_robustness(args.config, overrides)
    df = evaluate_robustness(
        args.runs,
        side=args.side,
        opponent=args.opponent,
        episodes=args.episodes,
        seed=args.seed,
        config=cfg,
        scenario=args.scenario,
        progress=not args.no_progress,
        log=lambda msg: print(f"pursuit: note: {msg}", file=sys.stderr),
        workers=args.workers,
        checkpoint=args.checkpoint,
        overrides=scenario_overrides,
    )
    paths = write_robustness(df, Path(args.out))
    runs = _plural(df["run"].nunique(), "run")
    print(f"robustness: {_plural(len(df), 'row')} ({runs}) written to:")
    for path in paths:
        print(f"  {path}")
    return 0


def _cmd_crossplay(args: argparse.Namespace) -> int:
    from pursuit.experiments.crossplay import evaluate_crossplay, write_crossplay

    df = evaluate_crossplay(
        args.pursuers,
        args.evaders,
        episodes=args.episodes,
        seed=args.seed,
        scenario=args.scenario,
        overrides=parse_overrides(args.set),
        progress=not args.no_progress,
        workers=args.workers,
        checkpoint=args.checkpoint,
    )
    paths = write_crossplay(df, Path(args.out))
    print(f"crossplay: {_plural(len(df), 'pair')} written to:")
    for path in paths:
        print(f"  {path}")
    return 0


def _add_robustness_parsers(sub: Any) -> None:
    """``robustness`` and ``crossplay`` (issue 12 §1–2)."""
    p = _sub(
        sub,
        "robustness",
        "trained policies under test-time perturbation; CSV, tables, figure",
        "Evaluate one team of each run under test-time perturbations (noise, white-box "
        "attacks, world shifts), one curve per algorithm over its seeds. Levels come from a "
        "[robustness] table (--config, --set).",
    )
    p.add_argument(
        "--runs", nargs="+", required=True, metavar="RUN", help="run folders (or scripted names)"
    )
    p.add_argument(
        "--side", required=True, choices=["pursuers", "evaders"], help="the team perturbed"
    )
    p.add_argument(
        "--opponent",
        default="own",
        help="own (each run's other team), a run folder or a scripted policy",
    )
    p.add_argument("--episodes", type=int, default=1000, help="paired episodes per level")
    p.add_argument("--seed", type=_seed_arg, default=2021, help="evaluation seed of the starts")
    p.add_argument(
        "--families",
        help="comma-separated: obs_noise, ray_noise, ray_dropout, action_noise, attack_sample, "
        "attack_pgd, shift (default: all)",
    )
    p.add_argument("--config", metavar="FILE", help="a TOML file with a [robustness] table")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override of the [robustness] table (--set obs_noise=[0,0.5]) or of the "
        "scenario (--set num_obstacles=3, --set scenario=exp3)",
    )
    p.add_argument("--scenario", help="scenario preset or TOML (default: the runs' own)")
    p.add_argument("--out", required=True, help="output folder")
    _workers_arg(p)
    _add_checkpoint(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_robustness)

    p = _sub(
        sub,
        "crossplay",
        "every pursuer policy against every evader policy; success matrix and heatmap",
        "Play every pursuer policy against every evader policy on paired episodes; write the "
        "success-rate matrix per pair and per algorithm pair.",
    )
    for side in ("pursuers", "evaders"):
        p.add_argument(
            f"--{side}",
            nargs="+",
            required=True,
            metavar="RUN|SCRIPTED",
            help="run folders or scripted names (greedy, flee, still, random)",
        )
    p.add_argument("--episodes", type=int, default=1000, help="paired episodes per pair")
    p.add_argument("--seed", type=_seed_arg, default=2021, help="evaluation seed of the starts")
    p.add_argument("--scenario", help="scenario preset or TOML (default: the runs' own)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override, e.g. --set obstacle_speed=0.05",
    )
    p.add_argument("--out", required=True, help="output folder")
    _workers_arg(p)
    _add_checkpoint(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_crossplay)


def _workers_arg(p: Any) -> None:
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes evaluating at once; the results are the same for any number",
    )


def _cmd_config_show(args: argparse.Namespace) -> int:
    from pursuit.config.run import load_run
    from pursuit.training.runs import config_toml

    run = load_run(args.preset, args.config, _train_overrides(args))
    print(config_toml(run, "pursuit config show; train it with --config FILE"), end="")
    return 0


# --------------------------------------------------------------------------- parser
def _train_parser(sub: Any) -> None:
    p = _sub(
        sub,
        "train",
        "train one algorithm (or a scripted policy) per team into a run folder",
        "Precedence for a new run: --preset < --config < --set < flags. With --resume the run\n"
        "continues from its own config.toml; --config, --set and flags given with it are\n"
        "changes, allowed only where they do not change what is computed (train.episodes,\n"
        "device, threads, log_every, checkpoint_every, keep_checkpoints).",
    )
    from pursuit.algos.variants import ALGOS
    from pursuit.policies.scripted import SCRIPTED

    players = ", ".join((*ALGOS, *SCRIPTED))
    p.add_argument(
        "--pursuers", help=f"the pursuers' algorithm or policy: {players} (default: the preset's)"
    )
    p.add_argument(
        "--evaders", help=f"the evaders' algorithm or policy: {players} (default: the preset's)"
    )
    p.add_argument(
        "--preset", help="run preset: smoke, quick or paper (default: paper; not with --resume)"
    )
    p.add_argument(
        "--config",
        metavar="FILE",
        help="a run TOML file (tables scenario, learner, train), e.g. from pursuit config show",
    )
    p.add_argument("--scenario", help="scenario preset or TOML file (default: the preset's, paper)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override, repeatable: --set learner.gamma=0.9 --set train.batch_size=256 "
        "--set num_obstacles=3 (scenario keys bare or as scenario.KEY)",
    )
    p.add_argument(
        "--episodes", type=int, help="episodes to train (default: the preset's; paper 50000)"
    )
    p.add_argument(
        "--seed", type=int, help="run seed; every generator derives from it (default: 0)"
    )
    p.add_argument(
        "--seeds",
        help="train several seeds as one batch in this process, e.g. 0-9 or 0,3,7: one run "
        "folder per seed, --run-dir/seed-S (not with --seed)",
    )
    p.add_argument(
        "--num-envs",
        type=int,
        dest="num_envs",
        help="parallel envs N, at most --episodes; they play side by side and the run stops "
        "at the first step by which --episodes have finished: a multiple of N trains exactly "
        "that many with fixed-length episodes (the default), otherwise up to N-1 more (a note "
        "says how many) (default: the preset's; paper 50)",
    )
    p.add_argument("--device", help="torch device: cpu, cuda or cuda:N (default: cpu)")
    p.add_argument(
        "--run-dir", required=True, help="the run folder to create, or to continue with --resume"
    )
    p.add_argument(
        "--resume",
        nargs="?",
        const="yes",
        default="no",
        choices=["no", "yes", "auto"],
        help="continue the run in --run-dir from its config.toml and newest checkpoint; "
        "'auto' falls back to the newest valid checkpoint if the newest is damaged",
    )
    p.add_argument("--overwrite", action="store_true", help="delete the run in --run-dir first")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_train)


def _play_parsers(sub: Any) -> None:
    p = _sub(
        sub,
        "evaluate",
        "evaluate a pursuer player against an evader player on paired random episodes",
        "Prints success rate, first-capture step, capture events, returns and collision\n"
        "rates with 95 % intervals: Wilson's for rates; for the others mean ± 1.96 SE,\n"
        "clipped to what the quantity can be (a count or step is never below 0, nor above\n"
        "what an episode allows). Episode k starts the same for every pair evaluated with\n"
        "the same seed. A run folder's damaged newest checkpoint is refused (exit 3) unless\n"
        "--checkpoint auto.",
    )
    _add_players(p, required=True)
    _add_checkpoint(p)
    _add_scenario(p, None)
    p.add_argument("--episodes", type=int, default=1000, help="evaluation episodes")
    p.add_argument(
        "--seed", type=_seed_arg, default=0, help="evaluation seed: which starts are played"
    )
    p.add_argument("--json", metavar="FILE", help="also write the summary as JSON here")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_evaluate)

    p = _sub(
        sub,
        "rollout",
        "record episodes of two players (trajectory-K.npz + metrics.json), no drawing",
        "Episode K starts where evaluate's episode K does with the same seed. Draw one\n"
        "afterwards with: pursuit render --trajectory OUT/trajectory-K.npz",
    )
    _add_players(p, default=DEFAULT_PLAYERS)
    _add_checkpoint(p)
    _add_scenario(p, None)
    p.add_argument("--episodes", type=int, default=1, help="episodes to record")
    p.add_argument("--seed", type=_seed_arg, default=0, help="seed of the starts (as evaluate's)")
    p.add_argument("--out", default="rollout-output", help="output folder")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier recording in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_rollout)

    p = _sub(
        sub,
        "render",
        "draw one episode as a PNG (+ GIF): played now by two players, or a recorded one",
        "Players default to greedy pursuers vs a fleeing evader. --trajectory draws a file\n"
        "written by pursuit rollout instead of playing. Episode K is drawn as\n"
        "OUT/trajectory-K.png and .gif, as --trajectory OUT/trajectory-K.npz would be.",
    )
    _add_players(p, shown=DEFAULT_PLAYERS)
    _add_checkpoint(p)
    _add_scenario(p, None)
    p.add_argument(
        "--trajectory",
        metavar="FILE",
        help="draw this recorded trajectory-K.npz instead of playing",
    )
    p.add_argument("--seed", type=_seed_arg, help="seed of the start, as evaluate's (default: 0)")
    p.add_argument("--episode", type=_seed_arg, help="which episode of that seed (default: 0)")
    p.add_argument("--out", default="render-output", help="output folder")
    p.add_argument(
        "--overwrite", action="store_true", help="replace an earlier drawing of the episode"
    )
    p.add_argument("--no-animation", action="store_true", help="PNG only, no GIF")
    p.set_defaults(handler=_cmd_render)


def _experiment_parsers(sub: Any) -> None:
    p = _sub(
        sub,
        "reproduce",
        "rerun the paper's experiments: train, evaluate, write tables, figures, report.md",
        "Experiments: the paper's exp1 … exp5; robust (test-time perturbations), crossplay,\n"
        "ablation (A2-MADDPG's parts alone, a noise control, sensitivity sweeps) and readings\n"
        "(the paper's literal episode end; beta3 = 0.1); all = every one. Rerunning continues\n"
        "where it stopped; finished runs and their evaluations are reused (more seeds: only\n"
        "the new runs train and are evaluated).",
    )
    p.add_argument(
        "experiments",
        nargs="+",
        metavar="EXP",
        help="exp1 … exp5, robust, crossplay, ablation, readings, or all",
    )
    p.add_argument("--scale", default="smoke", help="smoke, quick or paper")
    p.add_argument(
        "--seeds",
        default="1",
        metavar="K",
        help="training seeds per algorithm: a count, seeds 0 … K-1 (train --seeds takes "
        "ranges and lists)",
    )
    p.add_argument(
        "--batch-seeds",
        type=int,
        help="most seeds of one configuration trained together as one batch (default: "
        "all, up to 10 or what memory holds; 1 trains each run alone — the same results)",
    )
    p.add_argument("--out", default="reproduction", help="output folder")
    p.add_argument("--backend", default="local", choices=["local", "ray"], help="where runs train")
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    p.add_argument(
        "--workers",
        type=int,
        help="parallel runs (local backend), and processes of the robustness and cross-play "
        "evaluations (default: the number of cores)",
    )
    p.add_argument("--device", default="cpu", help="torch device for training")
    p.add_argument(
        "--no-train",
        action="store_true",
        help="train nothing: evaluate and report the runs that have finished (a look at a "
        "reproduction stopped half-way; the report says what is missing)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_reproduce)

    p = _sub(
        sub,
        "report",
        "rebuild a reproduction's tables, figures and report.md (never trains or evaluates)",
    )
    p.add_argument(
        "dir",
        help="the folder given to reproduce --out, or to robustness/crossplay --out "
        "(rebuilds robustness.md/.png or crossplay.md/.png from the CSV)",
    )
    p.set_defaults(handler=_cmd_report)

    p = _sub(
        sub,
        "compare",
        "does one reproduction reproduce another? cell by cell, over their seeds",
        "Read the tables (3, 4, 6, 7, exp3), claims, robustness suites (eval/robust) and "
        "cross-play (eval/crossplay) of two reproduction folders (pursuit reproduce --out "
        "folders, or docs/results/quick and docs/results/paper) and test, cell by cell, "
        "whether their per-seed values could come from one distribution: P(A > B) with a "
        "95 % stratified-bootstrap interval, 'same' when it contains 0.5, against the number "
        "of cells expected to differ by chance; and each paper claim's verdict in both (the "
        "Claims table's, and the report's robustness and cross-play comparisons). Writes "
        "compare.md and compare.csv.",
    )
    p.add_argument("a", help="reproduction folder A (e.g. yours)")
    p.add_argument("b", help="reproduction folder B (e.g. docs/results/quick)")
    p.add_argument("--out", help="folder for compare.md and compare.csv (default: A)")
    p.set_defaults(handler=_cmd_compare)

    p = _sub(
        sub,
        "demo",
        "the whole pipeline at smoke scale in a few minutes; prints where its outputs went",
    )
    p.add_argument("--out", default="demo-output", help="output folder")
    p.add_argument("--seed", type=_seed_arg, default=0, help="seed of the scripted baselines")
    p.add_argument("--seeds", type=int, default=2, help="training seeds of the reproduction")
    p.add_argument("--baselines-only", action="store_true", help="skip the smoke reproduction")
    p.set_defaults(handler=_cmd_demo)


def _config_parser(sub: Any) -> None:
    p = _sub(sub, "config", "show the resolved configuration a run would use")
    inner = p.add_subparsers(dest="config_command", required=True, parser_class=_SubParser)
    q = _sub(
        inner,
        "show",
        "print a run's resolved configuration as TOML (loadable with train --config)",
    )
    q.add_argument("--preset", default="paper", help="run preset: smoke, quick or paper")
    q.add_argument("--config", metavar="FILE", help="a run TOML file on top of the preset")
    q.add_argument("--scenario", help="scenario preset or TOML file (default: the preset's)")
    q.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override, as for train"
    )
    none = dict.fromkeys(("pursuers", "evaders", "episodes", "seed", "num_envs", "device"))
    q.set_defaults(handler=_cmd_config_show, **none)  # the train flags _train_overrides reads


def exit_codes_help(width: int = 88) -> str:
    """``pursuit --help``'s list of exit codes, from :data:`pursuit.errors.EXIT_MEANINGS`."""
    import textwrap

    from pursuit.errors import EXIT_MEANINGS

    lines = ["Exit codes:"]
    for code, meaning in EXIT_MEANINGS:
        lines += textwrap.wrap(
            meaning, width, initial_indent=f"  {code:<5}", subsequent_indent=" " * 7
        )
    return "\n".join([*lines, "Set PURSUIT_DEBUG=1 to see full tracebacks."])


def build_parser() -> argparse.ArgumentParser:
    from pursuit import __version__

    parser = _Parser(
        prog="pursuit",
        description="Multi-agent pursuit–evasion (Wan et al., 2021): train, evaluate, record, "
        "draw and reproduce the paper.\n\n" + exit_codes_help(),
        formatter_class=_Help,
    )
    parser.add_argument("--version", action="version", version=f"pursuit {__version__}")
    sub = parser.add_subparsers(
        dest="command", required=True, parser_class=_SubParser, metavar="COMMAND"
    )
    _train_parser(sub)
    _play_parsers(sub)
    _experiment_parsers(sub)
    _config_parser(sub)
    _add_replay_parser(sub)
    _add_robustness_parsers(sub)
    return parser


def _format_warning(message: Warning | str, category: type[Warning], *args: Any, **kw: Any) -> str:
    """Warnings as one line, like errors: no source line that reads like a traceback."""
    return f"pursuit: warning: {message}\n"


def _sigterm_as_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


#: The outputs a command creates (its argument's dest → a folder or a file), checked
#: before its handler starts; every command names its outputs with these.
OUTPUTS = {"out": "folder", "run_dir": "folder", "json": "file"}
#: (command, dest) whose output is a file where :data:`OUTPUTS` says a folder.
FILE_OUTPUTS = {("replay", "out")}


def _outputs(args: argparse.Namespace) -> dict[str, tuple[str, Any]]:
    """The outputs this command line names: flag → (path, "folder" | "file")."""
    found = {}
    for dest, kind in OUTPUTS.items():
        path = getattr(args, dest, None)
        if isinstance(path, str | os.PathLike):
            if (getattr(args, "command", None), dest) in FILE_OUTPUTS:
                kind = "file"
            found["--" + dest.replace("_", "-")] = (os.fspath(path), kind)
    return found


def _given_flags(parser: argparse.ArgumentParser, argv: Sequence[str]) -> frozenset[str]:
    """The flags typed, each by its first name (``--pursuers`` → ``--pursuers-from``), for
    commands that refuse flags they would ignore (abbreviations are off: a flag is typed
    whole)."""
    typed = {t.split("=", 1)[0] for t in argv if t.startswith("--")}
    names: set[str] = set()
    parsers = [parser]
    while parsers:
        for action in parsers.pop()._actions:
            if isinstance(action, argparse._SubParsersAction):
                parsers += list(action.choices.values())
            elif typed & set(action.option_strings):
                names.add(action.option_strings[0])
    return frozenset(names)


def _close_bars() -> None:
    """Close the progress bars a stop or an error left open, so that its message starts on
    a line of its own instead of after a half-drawn bar."""
    std = sys.modules.get("tqdm.std")
    for bar in list(getattr(getattr(std, "tqdm", None), "_instances", ())):
        with contextlib.suppress(Exception):
            bar.close()


def main(argv: Sequence[str] | None = None) -> int:
    from pursuit.errors import Interrupted
    from pursuit.outputs import check_output, clash_message

    parser = build_parser()
    args = parser.parse_args(argv)
    args.given = _given_flags(parser, sys.argv[1:] if argv is None else argv)
    handler: Handler = args.handler
    warnings.formatwarning = _format_warning
    outputs = _outputs(args)
    # SIGTERM outside training (which saves and exits 75) ends a command as Ctrl-C does:
    # cleanly, with its locks released and one line instead of a silent death.
    old_term = None
    with contextlib.suppress(ValueError):  # not the main thread
        old_term = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    try:
        for flag, (path, kind) in outputs.items():  # before any work starts
            check_output(path, flag, kind)
        return int(handler(args) or 0)
    except KeyboardInterrupt:
        _close_bars()
        print("pursuit: interrupted", file=sys.stderr)
        return 130
    except Interrupted as exc:  # a requested stop, saved: not an error
        _close_bars()
        print(f"pursuit: {user_message(exc)}", file=sys.stderr)
        return exit_code(exc) or EXIT_INTERNAL
    except Exception as exc:
        _close_bars()
        code = exit_code(exc)
        clash = clash_message(exc, {f: p for f, (p, _) in outputs.items()})
        if clash is not None:
            code = EXIT_USAGE
        if code is None or os.environ.get("PURSUIT_DEBUG"):
            traceback.print_exc()
            if code is None:
                print(
                    f"pursuit: internal error ({type(exc).__name__}); please report it",
                    file=sys.stderr,
                )
                return EXIT_INTERNAL
        print(f"pursuit: error: {clash or user_message(exc)}", file=sys.stderr)
        return code
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


if __name__ == "__main__":
    sys.exit(main())
