"""Command-line options that several subcommands share, so they read and fail the same way everywhere."""

from __future__ import annotations

from w2l_mission.errors import check_whole, input_error
from w2l_mission.resources import BYTES_PER_PARTICLE, BYTES_PER_RISK_RUN, BYTES_PER_SIMULATION, check_fits_memory


def add_mission_argument(parser) -> None:
    from w2l_mission.scenario import BUILTIN_MISSIONS

    parser.add_argument("mission", metavar="MISSION",
                        help="mission .toml file, or a built-in mission: " + ", ".join(BUILTIN_MISSIONS))


def add_output_arguments(parser, what: str) -> None:
    parser.add_argument("-o", "--output", required=True, metavar="OUTDIR",
                        help=f"folder for {what} (created; must be empty unless --force)")
    parser.add_argument("--force", action="store_true", help="write into a non-empty output folder")


# Options that allocate per unit: checked against the free memory before anything is built.
BYTES_EACH = {"--particles": BYTES_PER_PARTICLE, "--simulations": BYTES_PER_SIMULATION, "--runs": BYTES_PER_RISK_RUN}


def whole_number(text, option: str, minimum: int, bytes_each: int | None = None):
    """`text` (from argparse, a str or None) as an int >= `minimum`; None stays None. With `bytes_each`
    (or for an option of BYTES_EACH), refused when that many would not fit in memory."""
    if text is None:
        return None
    try:
        value = int(text)
    except ValueError:
        raise input_error(option, None, f"expected a whole number, got {text!r}") from None
    value = check_whole(value, option, minimum)
    bytes_each = BYTES_EACH.get(option) if bytes_each is None else bytes_each
    if bytes_each:
        check_fits_memory(value, bytes_each, option, None, option.lstrip("-"))
    return value
