"""The `w2l grid` job: a mission's map rasterized and its path built, written as grid.tif (with its GDAL and
QGIS sidecars), grid.png and path.geojson."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from w2l_mission.export.grid_files import write_geotiff, write_path_geojson
from w2l_mission.outputs import OutputSet

GRID_FILES = ("grid.tif", "grid.tif.aux.xml", "grid.qml", "grid.png", "path.geojson")


@dataclass(frozen=True)
class GridOutcome:
    scenario: object          # the built `scenario.Scenario`
    outdir: Path              # where the files are
    elapsed_s: float


def make_grid_files(mission: str, output: str | Path, *, force: bool = False,
                    note: Callable[[str], None] | None = None) -> GridOutcome:
    """Build `mission` (a file or a bundled mission's name) and write its grid files into `output`;
    `note(text)` hears the scenario's notes before the files are written."""
    from w2l_mission.geo.picture import save_map_png
    from w2l_mission.scenario import load_scenario, resolve_mission

    began = time.perf_counter()
    mission_path = resolve_mission(mission)
    # Check the output folder first: a refusal there should not cost the user the whole build.
    outputs = OutputSet(output, force=force, own=GRID_FILES)
    scenario = load_scenario(mission_path)
    for text in scenario.notes:
        if note is not None:
            note(text)
    grid = scenario.grid
    given = {}
    if scenario.mission is not None and scenario.mission.start is not None:
        given = {"start_given": grid.lonlat_to_xy(*scenario.mission.start),
                 "goal_given": grid.lonlat_to_xy(*scenario.mission.goal)}
    title = f"{scenario.name}: {grid.height} x {grid.width} cells of {grid.cell_size:g} m, path {len(scenario.path)} cells " \
            f"({scenario.path_length_m / 1000:.2f} km)"
    # The three files appear together or not at all (a failed picture must not leave a new grid.tif
    # beside the previous run's picture and path).
    with outputs as folder:
        write_geotiff(grid, folder / "grid.tif")
        save_map_png(grid, folder / "grid.png", scenario.path, title=title, traffic=scenario.traffic, **given)
        write_path_geojson(folder / "path.geojson", scenario)
    return GridOutcome(scenario=scenario, outdir=outputs.target, elapsed_s=time.perf_counter() - began)
