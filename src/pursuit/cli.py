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
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override, e.g. --set num_obstacles=3 --set pursuer.max_speed=1.2")  # fmt: skip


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
    from pursuit.demo import run_demo

    run_demo(Path(args.out), seed=args.seed)
    return 0


def _cmd_rollout(args: argparse.Namespace) -> int:
    from pursuit.render import render_scripted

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


def build_parser() -> argparse.ArgumentParser:
    from pursuit import __version__

    parser = _Parser(prog="pursuit", description=__doc__.splitlines()[0],
                     formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    parser.add_argument("--version", action="version", version=f"pursuit {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("demo", help="the main job on an embedded default; prints where outputs went")
    p.add_argument("--out", default="demo-output", help="output folder (default: demo-output)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(handler=_cmd_demo)

    p = sub.add_parser("rollout", help="play one episode with scripted policies; figure + animation")
    _add_scenario(p)
    p.add_argument("--pursuers", default="greedy", help="greedy | flee | still | random")
    p.add_argument("--evaders", default="flee", help="greedy | flee | still | random")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="rollout-output")
    p.add_argument("--no-animation", action="store_true", help="skip the GIF")
    p.set_defaults(handler=_cmd_rollout)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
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
                print(f"pursuit: internal error ({type(exc).__name__}); please report it",
                      file=sys.stderr)  # fmt: skip
                return EXIT_INTERNAL
        print(f"pursuit: error: {exc}", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
