"""The study's synthetic grids (docs/DESIGN.md, "The environments of the study"), kept as readable ASCII files in
`missions/envs/`.

One character per cell, one line per grid row, row 0 at the top (north):

    .  water            #  land (obstacle)       ~  no-surface water (shipping lane)
    S  start (water)    G  goal (water)

Lines starting with `;` are comments (the format's own description sits in each file's header); blank lines
are ignored. Every row must have the same width and the file must mark exactly one S and one G. The paper
never published its layouts, so these are designed from its descriptions; `missions/envs/README.md`
explains each design.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from w2l_mission.errors import input_error
from w2l_mission.geo.grid import LAND, NO_SURFACE, WATER, GridMap

SYMBOLS = {".": WATER, "#": LAND, "~": NO_SURFACE, "S": WATER, "G": WATER}
SYMBOL_OF_CLASS = {WATER: ".", LAND: "#", NO_SURFACE: "~"}
COMMENT = ";"


@dataclass(frozen=True)
class AsciiMap:
    classes: np.ndarray          # int8 (H, W) of WATER / LAND / NO_SURFACE
    start: tuple[int, int]       # (row, col)
    goal: tuple[int, int]


def parse_ascii(text: str, source: str | Path = "<ascii map>") -> AsciiMap:
    """Parse the ASCII map format above; errors name the file, line and column."""
    rows: list[list[int]] = []
    start = goal = None
    width = None
    for line_number, raw in enumerate(text.splitlines(), start=1):
        line = raw.rstrip()
        if not line or line.lstrip().startswith(COMMENT):
            continue
        if width is None:
            width = len(line)
        elif len(line) != width:
            raise input_error(source, f"line {line_number}",
                              f"row has {len(line)} cells but the first row has {width}; every row needs the same width")
        row_index = len(rows)
        row = []
        for col, char in enumerate(line):
            if char not in SYMBOLS:
                raise input_error(source, f"line {line_number}, column {col + 1}",
                                  f"unknown cell {char!r}; allowed: . water, # land, ~ no-surface, S start, G goal")
            if char in "SG":
                if (start if char == "S" else goal) is not None:
                    raise input_error(source, f"line {line_number}, column {col + 1}",
                                      f"a second {char}; the map needs exactly one S and one G")
                if char == "S":
                    start = (row_index, col)
                else:
                    goal = (row_index, col)
            row.append(SYMBOLS[char])
        rows.append(row)
    if not rows:
        raise input_error(source, None, "the ASCII map has no rows")
    for char, cell in (("S", start), ("G", goal)):
        if cell is None:
            raise input_error(source, None, f"the ASCII map marks no {char}; mark the {'start' if char == 'S' else 'goal'} cell with {char}")
    return AsciiMap(classes=np.array(rows, dtype=np.int8), start=start, goal=goal)


def load_ascii(path: str | Path) -> AsciiMap:
    path = Path(path)
    if not path.is_file():
        raise input_error(path, None, "ASCII map file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise input_error(path, None, f"cannot read the ASCII map ({exc})") from None
    return parse_ascii(text, path)


def synthetic_grid(path: str | Path, name: str = "", cell_size: float = 1.0) -> tuple[GridMap, tuple[int, int], tuple[int, int]]:
    """Load an ASCII map into a `GridMap.synthetic` (no CRS) with its start and goal cells."""
    amap = load_ascii(path)
    grid = GridMap.synthetic(amap.classes, name=name or Path(path).stem, cell_size=cell_size)
    return grid, amap.start, amap.goal


def format_ascii(classes: np.ndarray, start=None, goal=None, header: str = "") -> str:
    """The ASCII text of a grid (the inverse of `parse_ascii`), for writing designed maps."""
    lines = [f"{COMMENT} {h}".rstrip() for h in header.splitlines()] if header else []
    for r, row in enumerate(np.asarray(classes)):
        chars = [SYMBOL_OF_CLASS[int(v)] for v in row]
        if start is not None and r == start[0]:
            chars[start[1]] = "S"
        if goal is not None and r == goal[0]:
            chars[goal[1]] = "G"
        lines.append("".join(chars))
    return "\n".join(lines) + "\n"
