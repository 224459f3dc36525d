"""Command-line options that several subcommands share, so they read and fail the same way everywhere."""

from __future__ import annotations

from w2l_mission.errors import check_whole, input_error


def add_mission_argument(parser) -> None:
    from w2l_mission.scenario import BUILTIN_MISSIONS

    parser.add_argument("mission", metavar="MISSION",
                        help="mission .toml file, or a built-in mission: " + ", ".join(BUILTIN_MISSIONS))


def add_output_arguments(parser, what: str) -> None:
    parser.add_argument("-o", "--output", required=True, metavar="OUTDIR",
                        help=f"folder for {what} (created; must be empty unless --force)")
    parser.add_argument("--force", action="store_true", help="write into a non-empty output folder")


def whole_number(text, option: str, minimum: int):
    """`text` (from argparse, a str or None) as an int >= `minimum`; None stays None."""
    if text is None:
        return None
    try:
        value = int(text)
    except ValueError:
        raise input_error(option, None, f"expected a whole number, got {text!r}") from None
    return check_whole(value, option, minimum)
