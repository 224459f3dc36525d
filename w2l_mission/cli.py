"""The `w2l` command: one subcommand per job.

Each subcommand lives in `w2l_mission/commands/<name>.py` with `register(subparsers)` adding its parser and
setting `handler`. Modules are imported only for the subcommand that runs, so `w2l grid` does not pay for
compiling the planner.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from w2l_mission import __version__
from w2l_mission.errors import W2LError

SUBCOMMANDS = {
    "grid": "rasterize a mission's map layers into a planning grid and build the waypoint path",
    "run": "simulate one run of a planner along a mission (the paper's Algorithm 1)",
    "plan": "plan a surfacing schedule and write mission files, a risk report and a review",
    "study": "run the planner comparison study over many runs and environments",
    "review": "open a saved Rerun review (.rrd) in the viewer",
}


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="w2l", description="When to surface: AUV surfacing schedules.")
    parser.add_argument("--version", action="version", version=f"w2l-mission {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    requested = next((a for a in argv if not a.startswith("-")), None)
    for name, help_text in SUBCOMMANDS.items():
        if name == requested or requested not in SUBCOMMANDS:
            try:
                module = importlib.import_module(f"w2l_mission.commands.{name}")
            except ModuleNotFoundError as exc:
                if exc.name != f"w2l_mission.commands.{name}":
                    raise
                continue  # a subcommand not built yet is simply not offered
            module.register(sub, help_text)
        else:
            sub.add_parser(name, help=help_text)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if getattr(args, "handler", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.handler(args) or 0)
    except W2LError as exc:
        print(f"w2l {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"w2l {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`w2l run ... | head`): not an error of ours. Point stdout at devnull so the
        # interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    raise SystemExit(main())
