"""`w2l grid MISSION -o OUTDIR`: rasterize a mission's map and build its path, for a look before planning.

Writes `grid.tif` (the classes, georeferenced: opens in QGIS), `grid.png` (a picture of the map with the
path) and `path.geojson` (the waypoint path as a line and its start and goal), and prints a summary.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from w2l_mission.commands._options import add_mission_argument, add_output_arguments
from w2l_mission.errors import display_path
from w2l_mission.geo.grid import CLASS_NAMES, HAZARD_NAMES


def register(subparsers, help_text: str) -> None:
    parser = subparsers.add_parser("grid", help=help_text, description=help_text + ".")
    add_mission_argument(parser)
    add_output_arguments(parser, "grid.tif, grid.png and path.geojson")
    parser.set_defaults(handler=run)


def _traffic_summary(scenario) -> list[str]:
    layer = getattr(scenario, "traffic", None)
    if layer is None:
        return []
    density, risk, _share = layer.on_water(scenario.grid.classes)
    busy, water = layer.cells_with_traffic(scenario.grid.classes)
    # the same water cells as the largest figures; a share of a few cells in thousands must not print as 0.0 %
    return [f"traffic: {layer.source}; up to {density:.2f} vessels per km2, a surfacing's risk up to "
            f"{100 * risk:.2f} %, on the {water:,} water cells ({busy:,} of them with traffic, "
            f"{100 * busy / max(water, 1):.2g} %)"]


def summary_lines(scenario, elapsed_s: float, outdir: Path) -> list[str]:
    grid = scenario.grid
    counts = grid.counts()
    total = grid.height * grid.width
    where = f"{grid.cell_size:g} m cells in {grid.crs.to_string()}" if grid.crs is not None else \
        f"synthetic, {grid.cell_size:g} m nominal cells"
    extent = f"{grid.width * grid.cell_size / 1000:.2f} x {grid.height * grid.cell_size / 1000:.2f} km"
    lines = [
        f"grid {scenario.name}: {grid.height} rows x {grid.width} cols = {total:,} cells ({where}; {extent})",
        "  " + ", ".join(f"{name} {counts[name]:,} ({100 * counts[name] / total:.1f} %)" for name in CLASS_NAMES.values()),
    ]
    if grid.hazards is not None:
        # the chart's grounding hazards are counted in land above; say what they are
        lines.append("  of the land, chart hazards: " + ", ".join(
            f"{name} {int(np.count_nonzero(grid.hazards == kind)):,}" for kind, name in HAZARD_NAMES.items()))
    lines += [
        f"path: {len(scenario.path)} cells, {scenario.path_length_m / 1000:.2f} km, "
        f"{scenario.snap_text('start')}, {scenario.snap_text('goal')}",
        *_traffic_summary(scenario),
        f"wrote {display_path(outdir)}/grid.tif, grid.png, path.geojson in {elapsed_s:.2f} s",
    ]
    return lines


def run(args) -> int:
    from w2l_mission.app.grid import make_grid_files

    outcome = make_grid_files(args.mission, args.output, force=args.force,
                              note=lambda text: print(f"note: {text}", file=sys.stderr))
    for line in summary_lines(outcome.scenario, outcome.elapsed_s, outcome.outdir):
        print(line)
    return 0
