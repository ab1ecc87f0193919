"""The ``pursuit`` command: thin — parse, validate, call the API, map errors to exit codes.

Exit codes: 0 ok · 1 internal error (a bug) · 2 bad input · 3 unusable checkpoint ·
4 numerical fault in training · 75 interrupted after saving (resume with ``--resume``).
Set ``PURSUIT_DEBUG=1`` to see full tracebacks.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pursuit.errors import EXIT_INTERNAL, EXIT_USAGE, exit_code

Handler = Callable[[argparse.Namespace], int | None]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> Any:  # argparse's own exit code is 2 too
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"pursuit: error: {message}\n")


def _add_scenario(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="paper", help="preset name or TOML file (default: paper)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override, e.g. --set num_obstacles=3 --set pursuer.max_speed=1.2",
    )


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["a.b=1", "c=true"]`` → ``{"a": {"b": 1}, "c": True}``; values parsed as TOML."""
    import tomllib

    from pursuit.config import ConfigError

    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError("--set", f"{item!r} is not KEY=VALUE")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw  # a bare word: a string
        node = out
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return out


def _cmd_demo(args: argparse.Namespace) -> int:
    from pursuit.experiments.demo import run_demo

    run_demo(Path(args.out), seed=args.seed, seeds=args.seeds, reproduction=not args.baselines_only)
    return 0


def _cmd_rollout(args: argparse.Namespace) -> int:
    from pursuit.policies.render import render_scripted

    render_scripted(
        scenario=args.scenario,
        overrides=parse_overrides(args.set),
        pursuers=args.pursuers,
        evaders=args.evaders,
        seed=args.seed,
        out=Path(args.out),
        animate=not args.no_animation,
    )
    return 0


def _run_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """CLI flags → a nested override dict for :func:`pursuit.config.run.load_run`."""
    ov = parse_overrides(args.set)
    for flag in ("pursuers", "evaders"):
        if getattr(args, flag) is not None:
            ov[flag] = getattr(args, flag)
    train = ov.setdefault("train", {})
    for flag in ("episodes", "seed", "num_envs", "device"):
        if getattr(args, flag) is not None:
            train[flag] = getattr(args, flag)
    if args.scenario is not None:
        scen = ov.setdefault("scenario", {})
        if isinstance(scen, dict):
            scen.setdefault("preset", args.scenario)
    return ov


def _cmd_train(args: argparse.Namespace) -> int:
    from pursuit.config.run import load_run
    from pursuit.training.train import train

    run = load_run(args.preset, args.config, _run_overrides(args))
    resume: bool | str = {"no": False, "yes": True}.get(args.resume, "auto")
    res = train(
        run,
        Path(args.run_dir),
        resume=resume,
        overwrite=args.overwrite,
        progress=not args.no_progress,
    )
    print(
        f"trained {res.episodes} episodes ({res.updates} update rounds, {res.env_steps:,} env "
        f"steps) in {res.seconds:.1f} s"
    )
    print(f"run folder: {res.run_dir}  (metrics.csv, checkpoints/, tb/, config.toml)")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import json

    from pursuit.policies.evaluate import evaluate

    res = evaluate(
        args.pursuers_from,
        args.evaders_from,
        scenario=args.scenario,
        episodes=args.episodes,
        seed=args.seed,
        overrides=parse_overrides(args.set),
        progress=not args.no_progress,
    )
    s = res.summary
    print(
        f"{s['episodes']} episodes, pursuers {s['pursuers']} vs evaders {s['evaders']}, "
        f"seed {s['seed']}"
    )
    for key in (
        "success_rate",
        "first_capture_step",
        "capture_events",
        "return_pursuers",
        "return_evaders",
        "collision_rate_pursuers",
        "collision_rate_evaders",
    ):
        v = s[key]
        print(f"  {key:24s} {v['mean']:9.3f}  [{v['lo']:.3f}, {v['hi']:.3f}]  (n={v['n']})")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(s, indent=2))
        print(f"summary written to {args.json}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from pursuit.policies.render import render_players

    render_players(
        args.pursuers_from,
        args.evaders_from,
        scenario=args.scenario,
        overrides=parse_overrides(args.set),
        seed=args.seed,
        out=Path(args.out),
        animate=not args.no_animation,
    )
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from pursuit.errors import EXIT_PARTIAL
    from pursuit.experiments.reproduce import reproduce

    res = reproduce(
        args.experiments,
        scale=args.scale,
        seeds=args.seeds,
        out=args.out,
        backend=args.backend,
        address=args.address,
        workers=args.workers,
        device=args.device,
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
    from pursuit.experiments.report import build_report

    print(f"report: {build_report(Path(args.dir))}")
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from pursuit.policies.replay import replay_players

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
    )
    return 0


def _add_replay_parser(sub: Any) -> None:
    p = sub.add_parser(
        "replay",
        help="episodes as one self-contained HTML page (slider, play, rays, events)",
        description="Record episodes of two players (run folders or scripted policies) from "
        "evaluate's paired starts, or read trajectory.npz files, and write them as one HTML "
        "page that needs no server and no network.",
    )
    p.add_argument("--pursuers-from", help="run folder or scripted policy name")
    p.add_argument("--evaders-from", help="run folder or scripted policy name")
    p.add_argument(
        "--trajectory", nargs="+", metavar="NPZ", help="recorded trajectory.npz files instead"
    )
    p.add_argument("--scenario", help="scenario preset or TOML (default: the training one)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed of the starts")
    p.add_argument("--episodes", type=int, default=1, help="episodes 0 … N-1 (default 1)")
    p.add_argument("--out", default="replay.html", help="the page to write (default replay.html)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(handler=_cmd_replay)


def _cmd_robustness(args: argparse.Namespace) -> int:
    from pursuit.experiments.robustness import evaluate_robustness, load_robustness
    from pursuit.experiments.robustness_view import write_robustness

    overrides = parse_overrides(args.set)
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
    )
    paths = write_robustness(df, Path(args.out))
    print(f"robustness: {len(df)} rows ({df['run'].nunique()} runs) written to:")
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
    )
    paths = write_crossplay(df, Path(args.out))
    print(f"crossplay: {len(df)} pairs written to:")
    for path in paths:
        print(f"  {path}")
    return 0


def _add_robustness_parsers(sub: Any) -> None:
    """``robustness`` and ``crossplay`` (issue 12 §1–2)."""
    p = sub.add_parser(
        "robustness",
        help="trained policies under test-time perturbation; CSV, tables, figure",
        description="Evaluate one team of each run under test-time perturbations (noise, "
        "white-box attacks, world shifts), one curve per algorithm over its seeds. Levels "
        "come from a [robustness] table (--config, --set).",
    )
    p.add_argument(
        "--runs", nargs="+", required=True, metavar="RUN", help="run folders (or scripted names)"
    )
    p.add_argument("--side", required=True, choices=["pursuers", "evaders"])
    p.add_argument(
        "--opponent",
        default="own",
        help="own (each run's other team), a run folder or a scripted policy (default: own)",
    )
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=2021, help="evaluation seed (default 2021)")
    p.add_argument(
        "--families",
        help="comma-separated: obs_noise, ray_noise, ray_dropout, action_noise, attack_sample, "
        "attack_pgd, shift (default: all)",
    )
    p.add_argument("--config", help="a TOML file with a [robustness] table")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override of the [robustness] table, e.g. --set obs_noise=[0,0.5]",
    )
    p.add_argument("--scenario", help="scenario preset or TOML (default: the runs' own)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(handler=_cmd_robustness)

    p = sub.add_parser(
        "crossplay",
        help="every pursuer policy against every evader policy; matrix + heat-map",
        description="Play every pursuer policy against every evader policy on paired "
        "episodes; write the success-rate matrix per pair and per algorithm pair.",
    )
    for side in ("pursuers", "evaders"):
        p.add_argument(
            f"--{side}",
            nargs="+",
            required=True,
            metavar="RUN|SCRIPTED",
            help="run folders or scripted names (greedy, flee, still, random)",
        )
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=2021, help="evaluation seed (default 2021)")
    p.add_argument("--scenario", help="scenario preset or TOML (default: the runs' own)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override, e.g. --set obstacle_speed=0.05",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(handler=_cmd_crossplay)


def build_parser() -> argparse.ArgumentParser:
    from pursuit import __version__

    parser = _Parser(
        prog="pursuit",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"pursuit {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser(
        "demo", help="the main job on an embedded default; prints where outputs went"
    )
    p.add_argument("--out", default="demo-output", help="output folder (default: demo-output)")
    p.add_argument("--seed", type=int, default=0, help="seed of the scripted baselines")
    p.add_argument("--seeds", type=int, default=2, help="training seeds of the reproduction")
    p.add_argument("--baselines-only", action="store_true", help="skip the smoke reproduction")
    p.set_defaults(handler=_cmd_demo)

    p = sub.add_parser(
        "rollout", help="play one episode with scripted policies; figure + animation"
    )
    _add_scenario(p)
    p.add_argument("--pursuers", default="greedy", help="greedy | flee | still | random")
    p.add_argument("--evaders", default="flee", help="greedy | flee | still | random")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="rollout-output")
    p.add_argument("--no-animation", action="store_true", help="skip the GIF")
    p.set_defaults(handler=_cmd_rollout)

    p = sub.add_parser(
        "train",
        help="train one algorithm per team; writes a run folder",
        description="Train pursuers and evaders (an algorithm or a scripted "
        "policy per team). Precedence: --preset < --config < --set < flags.",
    )
    p.add_argument("--pursuers", help="imddpg | maddpg | a2maddpg | greedy | flee | still | random")
    p.add_argument("--evaders", help="imddpg | maddpg | a2maddpg | greedy | flee | still | random")
    p.add_argument("--preset", default="paper", help="smoke | quick | paper (default: paper)")
    p.add_argument("--config", help="a run TOML file (tables: scenario, learner, train)")
    p.add_argument("--scenario", help="scenario preset or TOML file (default: the preset's)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override, e.g. --set learner.gamma=0.9 --set scenario.num_obstacles=3",
    )
    p.add_argument("--episodes", type=int)
    p.add_argument("--seed", type=int)
    p.add_argument("--num-envs", type=int, dest="num_envs")
    p.add_argument("--device", help="cpu | cuda | cuda:N")
    p.add_argument("--run-dir", required=True, help="the run folder to create (or resume)")
    p.add_argument(
        "--resume",
        nargs="?",
        const="yes",
        default="no",
        choices=["no", "yes", "auto"],
        help="continue the run in --run-dir; 'auto' falls back to the newest valid "
        "checkpoint if the newest is damaged",
    )
    p.add_argument("--overwrite", action="store_true", help="delete the run in --run-dir first")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(handler=_cmd_train)

    p = sub.add_parser(
        "reproduce",
        help="rerun the paper's experiments; tables, figures, report.md",
        description="Train the experiment grid, evaluate it and write the report. "
        "Rerunning continues where it stopped; finished runs are reused.",
    )
    p.add_argument("experiments", nargs="+", metavar="EXP", help="exp1 … exp5, or all")
    p.add_argument("--scale", default="smoke", help="smoke | quick | paper (default: smoke)")
    p.add_argument("--seeds", type=int, default=1, help="training seeds per algorithm (default 1)")
    p.add_argument("--out", default="reproduction", help="output folder (default: reproduction)")
    p.add_argument("--backend", default="local", choices=["local", "ray"])
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    p.add_argument("--workers", type=int, help="parallel runs (local backend; default: cores)")
    p.add_argument("--device", default="cpu", help="torch device for training")
    p.set_defaults(handler=_cmd_reproduce)

    p = sub.add_parser("report", help="rebuild a reproduction's tables and figures (never trains)")
    p.add_argument("dir", help="the folder given to reproduce --out")
    p.set_defaults(handler=_cmd_report)

    for name, helptext in (
        ("evaluate", "evaluate players on paired random episodes (95 % CIs)"),
        ("render", "draw one episode of two players: PNG + GIF"),
    ):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--pursuers-from", required=True, help="run folder or scripted policy name")
        p.add_argument("--evaders-from", required=True, help="run folder or scripted policy name")
        p.add_argument("--scenario", help="scenario preset or TOML (default: the training one)")
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
        p.add_argument("--seed", type=int, default=0)
        if name == "evaluate":
            p.add_argument("--episodes", type=int, default=1000)
            p.add_argument("--json", help="write the summary as JSON here")
            p.add_argument("--no-progress", action="store_true")
            p.set_defaults(handler=_cmd_evaluate)
        else:
            p.add_argument("--out", default="render-output")
            p.add_argument("--no-animation", action="store_true")
            p.set_defaults(handler=_cmd_render)
    _add_replay_parser(sub)
    _add_robustness_parsers(sub)
    return parser


def _format_warning(message: Warning | str, category: type[Warning], *args: Any, **kw: Any) -> str:
    """Warnings as one line, like errors: no source line that reads like a traceback."""
    return f"pursuit: warning: {message}\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    warnings.formatwarning = _format_warning
    try:
        return int(handler(args) or 0)
    except KeyboardInterrupt:
        print("pursuit: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        code = exit_code(exc)
        if code is None or os.environ.get("PURSUIT_DEBUG"):
            traceback.print_exc()
            if code is None:
                print(
                    f"pursuit: internal error ({type(exc).__name__}); please report it",
                    file=sys.stderr,
                )
                return EXIT_INTERNAL
        print(f"pursuit: error: {exc}", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
