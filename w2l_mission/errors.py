"""The error tree, and how an error reads on the terminal.

`W2LError` is the root: the command line prints its message as a single line and exits with its
`exit_code`, without a traceback. Below it:

- `MissionError` (also a `ValueError`): bad input -- a mission file, a map layer, a parameter, an output
  folder. It carries `source` (the file, or the command-line option) and `field` (the key or column inside
  it), and its message reads `source: field: what is wrong and the fix`.
- `NoSchedule`: the input is valid, but no surfacing schedule can be exported (none meets the failure
  budget, or the planner could not bring the vehicle to the goal).
- `OutputError`: writing the outputs failed (disk full, permissions): not the input's fault, exit 1.
"""

from __future__ import annotations

from pathlib import Path


class W2LError(Exception):
    """An error the user can act on: the message says what and the fix."""

    exit_code = 2


class MissionError(W2LError, ValueError):
    """Bad input: `source` (the file or option) and `field` (the key inside it) say where, `detail` what."""

    def __init__(self, detail: str, source: str | Path | None = None, field: str | None = None):
        self.detail = detail
        self.source = None if source in (None, "") else str(source)
        self.field = field or None
        super().__init__(": ".join([p for p in (self.source, self.field) if p] + [detail]))

    def located(self, source: str | Path | None) -> "MissionError":
        """This error naming `source` as its file, where it named none (a stage that does not know the
        file raised it)."""
        return self if self.source is not None or source in (None, "") else MissionError(self.detail, source,
                                                                                          self.field)


class NoSchedule(W2LError):
    """No surfacing schedule to export: none meets the failure budget, or the planner found no way to the
    goal. `source` names the planner (or the option) the schedule was asked of."""

    def __init__(self, message: str, source: str | None = None):
        self.source = source
        super().__init__(message)


class OutputError(W2LError):
    """Writing the outputs failed (disk full, permissions, a read-only filesystem): not the input's fault,
    so exit 1; the message names the file and says what was kept."""

    exit_code = 1


def input_error(source: str | Path | None, field: str | None, message: str) -> MissionError:
    """A `MissionError` whose message reads `source: field: message`.

    `source` is the file (or the command-line option) the bad value came from, `field` the key or column
    inside it; either may be None when it does not apply.
    """
    return MissionError(message, source, field)


def printable(text: str) -> str:
    """`text` with control characters written as escapes (ESC as \\x1b), for a line on the terminal: a value
    quoted from the user's file must not move the cursor, change colours or split the one line in two."""
    return "".join(char if char.isprintable() or char == " " else
                   (f"\\x{ord(char):02x}" if ord(char) < 0x100 else f"\\u{ord(char):04x}") for char in text)


def display_path(path: str | Path | None) -> str:
    """`path` relative to the working folder when under it: shorter, and what the user typed ('' for None)."""
    if path is None:
        return ""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def check_whole(value, source: str, minimum: int, field: str | None = None) -> int:
    """`value` as an int >= `minimum`, or a `MissionError` naming `source` (and `field`). bool is refused:
    True as a count of runs is a bug upstream, not a number."""
    import numpy as np

    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise input_error(source, field, f"expected a whole number, got {value!r}")
    if value < minimum:
        raise input_error(source, field, f"must be >= {minimum}, got {value}")
    return int(value)
