"""What the machine can give: the free memory a request must fit in, and whether a path is a file to read.

Asked before the work starts, so that a request too large for the machine (a MemoryError, or the machine
swapping for an hour, later) or a path that would block the read is refused in one line.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from w2l_mission.errors import input_error

# Memory per unit of what a user can ask for in millions, at its peak: a belief particle (its cell, the
# search's root state of 6 int64, the survivors' copy), a tree-search simulation (one node: visit counts,
# two Q values and an edge per action), a Monte-Carlo run of the risk estimate (outcome, cause, surfacings,
# progress, for the schedule and each baseline). Rounded up.
BYTES_PER_PARTICLE = 128
BYTES_PER_SIMULATION = 256
BYTES_PER_RISK_RUN = 256
# Refuse what would take more than this share of the memory the machine has free.
MEMORY_SHARE = 0.5


def available_memory_bytes() -> int | None:
    """Memory the system can give without swapping (Linux MemAvailable), or None where unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def format_bytes(n: float) -> str:
    """A byte count for a message: '13.8 EB', not '13818127534204049408.0 GB'."""
    if n >= 1e21:
        return "more than 1,000 EB"
    for unit, size in (("EB", 1e18), ("PB", 1e15), ("TB", 1e12), ("GB", 1e9)):
        if n >= size:
            return f"{n / size:,.1f} {unit}"
    return f"{n / 1e6:.0f} MB"


def memory_limit_text(available: int) -> str:
    """The limit a refusal applies, said as it is: a share of the free memory, not all of it."""
    return (f"more than the {format_bytes(MEMORY_SHARE * available)} a command may take "
            f"({100 * MEMORY_SHARE:g} % of the {format_bytes(available)} of memory free)")


def check_fits_memory(count: int, bytes_each: int, source, field: str | None, what: str,
                      available: int | None = -1) -> int:
    """`count` unless `count` x `bytes_each` would not fit in the free memory: then a MissionError saying how
    many would fit."""
    if available == -1:
        available = available_memory_bytes()
    need = int(count) * int(bytes_each)
    if available is not None and need > MEMORY_SHARE * available:
        most = max(1, int(MEMORY_SHARE * available // bytes_each))
        raise input_error(source, field, f"{int(count):,} {what} would need about {format_bytes(need)} of memory, "
                                         f"{memory_limit_text(available)}; give at most {most:,}")
    return int(count)


def not_a_regular_file(path: str | Path) -> str | None:
    """Why `path` cannot be read as an input file, or None when it is a regular file (after links). Asked before
    opening: a FIFO with no writer would block the open for ever, /dev/zero would be read for ever."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return "does not exist"
    except OSError as exc:
        return f"cannot be opened ({exc.strerror})"
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "is a folder, not a file"
    kind = next((name for test, name in ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
                                         (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))
                 if test(mode)), "not a plain file")
    return f"is not a regular file ({kind})"
