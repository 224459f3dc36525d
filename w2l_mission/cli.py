"""The `w2l` command: one subcommand per job.

Each subcommand lives in `w2l_mission/commands/<name>.py` with `register(subparsers)` adding its parser and
setting `handler`. Modules are imported only for the subcommand that runs, so `w2l grid` does not pay for
compiling the planner.
"""

from __future__ import annotations

import os
import sys

from w2l_mission import __version__, signals
from w2l_mission.errors import W2LError, display_path, printable

SUBCOMMANDS = {
    "grid": "rasterize a mission's map layers into a planning grid and build the waypoint path",
    "run": "simulate one run of a planner along a mission (the paper's Algorithm 1)",
    "plan": "plan a surfacing schedule and write mission files, a risk report and a review",
    "study": "run the planner comparison study over many runs and environments",
    "review": "open a saved Rerun review (.rrd) in the viewer",
}


def build_parser(argv: list[str]):
    import argparse
    import importlib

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


def _standard_streams() -> None:
    """Give a closed stdin/stdout/stderr (`w2l grid ... >&-`) /dev/null: otherwise the first file the
    command opens would get descriptor 1, and a print would write into it."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            opened = os.open(os.devnull, os.O_RDWR)
            if opened != fd:
                os.dup2(opened, fd)
                os.close(opened)
    for name, fd, mode in (("stdin", 0, "r"), ("stdout", 1, "w"), ("stderr", 2, "w")):
        if getattr(sys, name) is None:
            setattr(sys, name, open(fd, mode, closefd=False))


def _interrupted_by(exc: BaseException) -> KeyboardInterrupt | None:
    """A Ctrl-C raised inside compiled code's callback or an extension module's initialization comes out as
    another error (SystemError, ImportError) whose cause is the KeyboardInterrupt: that interrupt, or None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def _command_named(argv: list[str]) -> str:
    return next((a for a in argv if a in SUBCOMMANDS), "")


def _os_error_line(exc: OSError) -> str:
    where = f"{display_path(exc.filename)}: " if exc.filename else ""
    return f"{where}{exc.strerror or exc}"


def _flush_stdout(command: str) -> int | None:
    """Flush stdout now, while an error can still be reported (at exit it would only be 'Exception
    ignored'): `w2l grid ... > /dev/full`."""
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else str(exc)
        # Drop what could not be written, so the interpreter's final flush does not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        print(f"w2l {command}: error: cannot write to standard output ({reason}); files written, if any, "
              "are complete", file=sys.stderr)
        return 1
    return None


def _raised_by_print(exc: BaseException) -> bool:
    import traceback

    frames = traceback.extract_tb(exc.__traceback__)
    return bool(frames) and any(word in (frames[-1].line or "") for word in ("print(", "stdout"))


def main(argv: list[str] | None = None) -> int:
    """The command line. Called with `argv` (by a program, a test), it puts the signal handlers it found back
    when it returns; as the process's entry point (argv None) the process then exits (`signals.finished`)."""
    from_program = argv is not None
    command, watchdog = "", None
    try:
        signals.install()
        argv = sys.argv[1:] if argv is None else argv
        command = _command_named(argv)
        _standard_streams()     # first: the watchdog's pipe must not become a closed stdout's descriptor 1
        watchdog = signals.Watchdog(command or "w2l")
        return _run(argv, watchdog)
    except KeyboardInterrupt as exc:   # during the imports or the parsing
        if watchdog is not None:
            watchdog.finished()
        return signals.announce(command, exc)
    except ImportError:
        # an interrupt inside a C extension's import comes out as that import's failure (numpy's, of datetime)
        if not signals.received():
            raise
        if watchdog is not None:
            watchdog.finished()
        return signals.announce(command, signals.Interrupted(signals.received()))
    finally:
        if watchdog is not None:
            watchdog.close()
        if from_program:
            signals.restore()
        else:
            signals.finished()


def _run(argv: list[str], watchdog) -> int:
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if getattr(args, "handler", None) is None:
        parser.print_help()
        return 2
    watchdog.command = args.command
    try:
        code = int(args.handler(args) or 0)
        signals.raise_if_received()    # one swallowed on the way (a library's bare except) still ends it
        failed = _flush_stdout(args.command)
        return code if failed is None else failed
    except W2LError as exc:
        if signals.received():
            raise signals.Interrupted(signals.received()) from None
        print(f"w2l {args.command}: error: {printable(str(exc))}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:
        watchdog.finished()
        return signals.announce(args.command, exc)
    except BrokenPipeError:
        # The reader went away (`w2l run ... | head`): not an error of ours. Point stdout at devnull so the
        # interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:
        # Disk full, permissions, a read-only filesystem outside the output set (which says what it kept).
        if exc.filename is None and _raised_by_print(exc):
            # A print to a full stdout (> /dev/full): drop the rest of its output and say so.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            print(f"w2l {args.command}: error: cannot write to standard output ({exc.strerror or exc}); "
                  "files written, if any, are complete", file=sys.stderr)
            return 1
        print(f"w2l {args.command}: error: {_os_error_line(exc)}", file=sys.stderr)
        return 1
    except Exception as exc:
        # an interrupt that compiled code turned into its own error: a callback's SystemError ('returned a
        # result with an exception set'), an extension module's ImportError ('initialization failed')
        interrupt = _interrupted_by(exc)
        if interrupt is not None:
            watchdog.finished()
            return signals.announce(args.command, interrupt)
        raise
    finally:
        watchdog.finished()


if __name__ == "__main__":
    raise SystemExit(main())
