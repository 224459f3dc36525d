"""A scenario: everything the planners need about one mission, built once (docs/DESIGN.md, "Architecture", the geo
half).

    mission.toml -> config -> geo.layers -> geo.rasterize (GridMap) -> snap start/goal
                 -> geo.path (Theta*'s straight legs for the metric model, A*'s cells for the paper's) -> direction field

`load_scenario(path)` runs that pipeline for a mission file; `builtin_scenario(name)` for the missions that
ship with the package (the study's synthetic grids and St. Thomas); `scenario_from_grid(...)` for a grid
made in code (tests, textbook problems).
"""

from __future__ import annotations

import math
import os
import site
import sys
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from w2l_mission.config import Mission, display_path, load_mission
from w2l_mission.errors import MissionError, W2LError, input_error
from w2l_mission.geo import path as geopath
from w2l_mission.geo.grid import LAND, GridMap
from w2l_mission.geo.layers import read_area_layer, read_path_layer
from w2l_mission.geo.rasterize import build_grid, check_layer_coverage, check_memory, grid_spec
from w2l_mission.geo.synthetic import synthetic_grid
from w2l_mission.geo.traffic import TrafficLayer, traffic_layer
from w2l_mission.params import PLANNERS, ModelParams, NavigationParams, PlannerParams, VehicleParams, default_params

BUILTIN_MISSIONS = {
    "training": "training.toml",
    "training-nolanes": "training-nolanes.toml",
    "tunnel": "tunnel.toml",
    "harbour": "harbour.toml",
    "reef": "reef.toml",
    "stt": "stt.toml",
    "stt-paper": "stt-paper.toml",
    "stt-chart": "stt-chart.toml",
    "stt-west": "stt-west.toml",
    "stt-traffic": "stt-traffic.toml",
}
DATA_ENV = "W2L_DATA"          # a folder holding missions/ and maps/, overriding where they are looked for
DATA_SHARE = Path("share") / "w2l-mission"   # where a (non-editable) install puts them: see data_root()


@dataclass(frozen=True)
class Scenario:
    """One mission ready to plan: the grid, the path from start to goal, the direction field and parameters.

    `path` is (N, 2) int64 (row, col), 4-connected, navigable, path[0] the start and path[-1] the goal.
    `direction` is int8 (H, W) of UP/DOWN/LEFT/RIGHT (`geo.grid`), NO_DIRECTION on land and on water that
    cannot reach the path. `route` is the route the metric model flies, its vertices (start, turns, goal) as
    (K, 2) cells joined by straight legs, `path` the cells under them; None: the turns of `path`
    (`route_cells`). `start_snap_m`/`goal_snap_m` are how far the mission's points are from their
    waypoints (cell centres; 0 for synthetic grids): a point moved to reach navigable water, or the point in
    its own cell (`moved_to_water` tells them apart). `notes` are what the importer repaired or noticed.
    """

    name: str
    mission: Mission | None
    grid: GridMap
    path: np.ndarray
    direction: np.ndarray
    start_snap_m: float
    goal_snap_m: float
    vehicle: VehicleParams
    model: ModelParams
    planners: Mapping[str, PlannerParams]
    notes: tuple[str, ...] = field(default=())
    navigation: NavigationParams = NavigationParams(model="paper-grid")
    # the metric model's collision raster (classes, a whole number of times finer than the grid; None: the
    # grid itself) and forecast current ((2, H, W) east, north m/s; None: the constant of `navigation`)
    hazard: np.ndarray | None = field(default=None, repr=False)
    current: np.ndarray | None = field(default=None, repr=False)
    # `[map.traffic]` on the grid: vessel density and P(a surfacing fails) per cell (docs/DESIGN.md,
    # "Traffic: a graded surfacing risk"); None: no traffic layer, no graded risk
    traffic: TrafficLayer | None = field(default=None, repr=False)
    route: np.ndarray | None = field(default=None, repr=False)
    # the map's stated positional accuracy the collision check grew land by: (what states it, metres) per
    # source, a land layer's `uncertainty_m` or a chart's M_QUAL zone; () where the map is taken as exact
    map_accuracy: tuple[tuple[str, float], ...] = ()

    @property
    def route_cells(self) -> np.ndarray:
        """The route's vertices (start, turns, goal) as (K, 2) cells."""
        if self.route is not None:
            return self.route
        return self.path[geopath.route_indices(self.grid, self.path, [])]

    @property
    def start(self) -> tuple[int, int]:
        return int(self.path[0, 0]), int(self.path[0, 1])

    @property
    def goal(self) -> tuple[int, int]:
        return int(self.path[-1, 0]), int(self.path[-1, 1])

    @property
    def path_length_m(self) -> float:
        if self.route is not None:
            return geopath.route_length_m(self.route, self.grid.cell_size)
        return geopath.path_length_m(self.path, self.grid.cell_size)

    def moved_to_water(self, which: str) -> bool:
        """Whether the mission's `which` ("start" or "goal") was moved to another cell to reach navigable
        water, rather than kept in the cell it lies in."""
        if self.mission is None or self.mission.start is None:
            return False
        given = self.grid.lonlat_to_cell(*(self.mission.start if which == "start" else self.mission.goal))
        return tuple(int(v) for v in given) != (self.start if which == "start" else self.goal)

    def snap_text(self, which: str) -> str:
        """'start (3, 4) moved 120 m to water' only where it moved; else how far its cell's centre is."""
        cell, metres = (self.start, self.start_snap_m) if which == "start" else (self.goal, self.goal_snap_m)
        if self.moved_to_water(which):
            return f"{which} {cell} moved {metres:.0f} m to water"
        return f"{which} {cell} in water where given ({metres:.0f} m from its cell's centre)"


def _default_planners() -> Mapping[str, PlannerParams]:
    return MappingProxyType({name: default_params(name) for name in PLANNERS})


def scenario_from_grid(name: str, grid: GridMap, start, goal, *, clearance_m: float = 0.0,
                       vehicle: VehicleParams | None = None, model: ModelParams | None = None,
                       planners: Mapping[str, PlannerParams] | None = None,
                       navigation: NavigationParams | None = None, any_angle: bool = False) -> Scenario:
    """A scenario on a grid built in code: A* from `start` to `goal` (cells), or Theta*'s straight legs with
    `any_angle`; paper parameters and the paper-grid model by default."""
    route = geopath.any_angle_route(grid, start, goal, clearance_m=clearance_m) if any_angle else None
    path = geopath.route_path(route) if any_angle else geopath.astar_path(grid, start, goal, clearance_m=clearance_m)
    return Scenario(name=name, mission=None, grid=grid, path=path, route=route,
                    direction=geopath.direction_field(grid.classes, path), start_snap_m=0.0, goal_snap_m=0.0,
                    vehicle=vehicle or VehicleParams(), model=model or ModelParams(),
                    planners=planners if planners is not None else _default_planners(),
                    navigation=navigation or NavigationParams(model="paper-grid"))


def _prefixed(mission: Mission, exc: MissionError) -> MissionError:
    """A path-stage error (which names the field: start, goal, path) naming the mission file as its source."""
    return exc.located(display_path(mission.source)) if mission.source else exc


def _synthetic(mission: Mission):
    grid, start, goal = synthetic_grid(mission.ascii, name=mission.name, cell_size=mission.cell_size_m)
    check_memory(grid.height, grid.width, mission.max_cells, display_path(mission.source))
    return grid, start, goal, 0.0, 0.0, None, (), CollisionRaster(None)


def _check_depth_leaves_water(grid, chart, mission: Mission) -> None:
    """A bathymetry raster that blocks every water cell (all nodata or NaN, every depth too shallow: a sign or
    a unit stated wrong) is the raster's fault, not the land layer's: say so, naming it."""
    from w2l_mission.geo.grid import LAND, NO_DEPTH_DATA, SHALLOW

    depth = chart.sources.depth
    if depth is None or grid.hazards is None or not (grid.classes == LAND).all():
        return
    water = grid.hazards != 0            # cells that are water on the land layers, blocked by the chart
    if not water.any():
        return
    unknown = int((grid.hazards[water] == NO_DEPTH_DATA).sum())
    where = f"{display_path(depth.path)} (map.depth)"
    if unknown == int(water.sum()):
        why = (f"has no data (nodata or NaN) under any of the mission's {unknown:,} water cells; check the "
               "raster's nodata value and that it holds depths over this area")
    else:
        shallow = int((grid.hazards[water] == SHALLOW).sum())
        why = (f"leaves no water cell deep enough: {shallow:,} of the {int(water.sum()):,} are shallower than "
               f"{chart.hazard_depth_m:g} m (transit depth + under-keel clearance), {unknown:,} have no data; "
               "check the raster's sign (positive = \"down\" or \"up\") and its unit (metres)")
    raise input_error(display_path(mission.source), "map.depth", f"{where} {why}")


def _real(mission: Mission):
    spec = grid_spec(mission)
    check_memory(spec.height, spec.width, mission.max_cells, display_path(mission.source))
    notes: list[str] = []
    layers = {}
    uncertain = []   # (geometries, uncertainty_m) of the land layers that state their accuracy
    for role in ("land", "no_surface"):
        layers[role] = []
        for ref in getattr(mission, role):
            layer = read_area_layer(ref, role, spec.crs, clip_box=spec.box)
            check_layer_coverage(spec, layer)   # every layer given must show in the grid (fails closed)
            notes.extend(layer.notes)
            layers[role].extend(layer.geometries)
            if role == "land" and ref.uncertainty_m > 0:
                uncertain.append((layer.geometries, ref.uncertainty_m, ref))
    chart = None
    if mission.chart.given:
        from w2l_mission.geo.chart import hazard_cells, no_depth_note, read_chart

        chart = read_chart(mission.chart, mission.vehicle.transit_depth_m, spec.crs, spec.box,
                           display_path(mission.source))
        layers["land"].extend(chart.land)
        layers["no_surface"].extend(chart.no_surface)
    grid = build_grid(spec, layers["land"], layers["no_surface"], name=mission.name,
                      hazard_kinds=None if chart is None else hazard_cells(spec, chart))
    if chart is not None:
        _check_depth_leaves_water(grid, chart, mission)
    if chart is not None and (note := no_depth_note(grid, grid.hazards, chart)):
        notes.append(note)

    route = None
    if mission.path is not None:
        # The user's route: errors from reading and rasterizing it name the route file and map.path.
        line = read_path_layer(mission.path, spec.crs)
        route = geopath.rasterize_path_line(grid, line, source=f"{display_path(mission.path.path)}: "
                                                               f"{mission.path.where}")
        start, goal = tuple(route[0]), tuple(route[-1])
    else:
        try:
            start, _ = geopath.snap_to_navigable(grid, grid.lonlat_to_cell(*mission.start), mission.snap_max_m,
                                                 "start")
            goal, _ = geopath.snap_to_navigable(grid, grid.lonlat_to_cell(*mission.goal), mission.snap_max_m,
                                                "goal")
        except MissionError as exc:
            raise _prefixed(mission, exc) from None
    # How far the waypoint is from the point the user gave (not cell centre to cell centre): what the
    # vehicle will actually be off by, measured the same way for a snapped point and a route's end.
    start_snap, goal_snap = (_distance_to_cell(grid, point, cell)
                             for point, cell in ((mission.start, start), (mission.goal, goal)))
    if route is not None:
        for what, moved in (("start", start_snap), ("goal", goal_snap)):
            if moved > mission.snap_max_m + grid.cell_size:
                raise input_error(display_path(mission.source), what,
                                  f"the path line ends {moved:.0f} m from the mission's {what}, more than "
                                  f"snap_max_m = {mission.snap_max_m:g} m; make the line run from start to goal")
    raster = CollisionRaster(None)
    if mission.navigation.model == "metric":
        raster, raster_notes = _hazard_raster(mission, spec, layers, chart, uncertain, (start, goal))
        notes.extend(raster_notes)
    return grid, start, goal, start_snap, goal_snap, route, tuple(notes), raster


@dataclass(frozen=True)
class CollisionRaster:
    """The metric model's collision raster (None: the planning grid serves) and the map accuracy it counts."""

    classes: np.ndarray | None
    accuracy: tuple[tuple[str, float], ...] = ()


def _hazard_raster(mission: Mission, spec, layers, chart=None, uncertain=(),
                   ends=()) -> tuple[CollisionRaster, list[str]]:
    """The collision raster of the metric model: the same layers rasterized at `hazard_cell_m` or finer (a
    whole divisor of the cell size), so that the risk of a track does not grow with the planning cell; made
    coarser, with a note, where it would exceed the mission's `max_cells`. A chart's grounding hazards
    (shallows, rocks and wrecks, cells without depth data) are collisions here as in the grid. Land is grown
    by the map's stated accuracy (`uncertain` layers, a chart's M_QUAL zones; geo/accuracy.py), short of the
    mission's start and goal (`ends`, planning cells)."""
    import shapely
    from affine import Affine

    from w2l_mission.geo.accuracy import accuracy_raster, catzoc_zones, grow_by_accuracy, keep_clear
    from w2l_mission.geo.rasterize import GridSpec, apply_hazards, rasterize_classes

    factor = max(1, math.ceil(mission.cell_size_m / mission.navigation.hazard_cell_m - 1e-9))
    notes = []
    while factor > 1 and spec.height * spec.width * factor * factor > mission.max_cells:
        factor -= 1
        notes = [f"the collision raster is at {mission.cell_size_m / factor:g} m, coarser than hazard_cell_m = "
                 f"{mission.navigation.hazard_cell_m:g} m, to stay within max_cells = {mission.max_cells}"]
    zones = []
    if chart is not None:
        for ref in mission.chart.enc:
            zones.extend(catzoc_zones(ref.path, spec.crs, shapely.box(*spec.box)))
    if factor == 1 and not uncertain and not zones:
        return CollisionRaster(None), notes
    t = spec.transform
    fine = GridSpec(transform=Affine(t.a / factor, 0.0, t.c, 0.0, t.e / factor, t.f), height=spec.height * factor,
                    width=spec.width * factor, crs=spec.crs, cell_size=spec.cell_size / factor)
    classes = rasterize_classes(fine, layers["land"], layers["no_surface"])
    if chart is not None:
        from w2l_mission.geo.chart import hazard_cells

        apply_hazards(classes, hazard_cells(fine, chart))
    if uncertain or zones:
        accuracy = accuracy_raster(fine, classes, [(g, m) for g, m, _ref in uncertain], zones)
        keep = keep_clear(classes.shape, fine.cell_size, [((r + 0.5) * factor, (c + 0.5) * factor) for r, c in ends],
                          float(accuracy.max()))
        grown = grow_by_accuracy(classes == LAND, accuracy, fine.cell_size, keep)
        classes[grown] = LAND
        accuracy = tuple((f"{display_path(ref.path)} ({ref.field})", float(metres)) for _g, metres, ref in uncertain)
        accuracy += tuple((f"chart zone {name}", float(metres)) for name, metres in
                          sorted({(n, m) for _z, m, n in zones}, key=lambda nm: nm[1]))
        notes.append("the map's accuracy enters the collision check: land grown by "
                     + ", ".join(f"{what} {metres:g} m" for what, metres in accuracy)
                     + " (docs/DESIGN.md, \"`metric`: the vehicle's navigation in metres\")")
        return CollisionRaster(classes, accuracy), notes
    return CollisionRaster(classes), notes


def read_current_raster(path: str, grid: GridMap, source: str) -> np.ndarray:
    """(2, H, W) east, north m/s on the planning grid from a GeoTIFF (bands 1-2, any CRS), bilinear; every
    cell of the grid must be covered."""
    import rasterio
    from rasterio.errors import RasterioError
    from rasterio.warp import Resampling, reproject

    field_name = "vehicle.navigation.current_raster"
    if grid.crs is None:
        raise input_error(source, field_name, "a current raster needs a map with a CRS; the synthetic grids "
                                              "have none: give current_east_m_s / current_north_m_s instead")
    try:
        with rasterio.open(path) as src:
            if src.count < 2:
                raise input_error(source, field_name, f"{display_path(path)} has {src.count} band(s); it needs "
                                                      "two: band 1 = east, band 2 = north, in m/s")
            if src.crs is None:
                raise input_error(source, field_name, f"{display_path(path)} has no CRS; write one into it")
            out = np.full((2, grid.height, grid.width), np.nan)
            for band in (1, 2):
                reproject(source=rasterio.band(src, band), destination=out[band - 1], src_nodata=src.nodata,
                          dst_transform=grid.transform, dst_crs=rasterio.crs.CRS.from_wkt(grid.crs.to_wkt()),
                          dst_nodata=np.nan, resampling=Resampling.bilinear)
    except RasterioError as exc:
        raise input_error(source, field_name, f"cannot read {display_path(path)} as a raster ({exc})") from None
    missing = ~np.isfinite(out).all(axis=0)
    if missing.any():
        x0, y0, x1, y1 = grid.transform.c, grid.transform.f + grid.transform.e * grid.height, \
            grid.transform.c + grid.transform.a * grid.width, grid.transform.f
        raise input_error(source, field_name, f"{display_path(path)} does not cover the mission: "
                                              f"{int(missing.sum())} of {missing.size} grid cells have no current "
                                              f"(the grid spans x {x0:.0f}..{x1:.0f}, y {y0:.0f}..{y1:.0f} in "
                                              f"{grid.crs.to_string()}); give a raster over the whole map")
    return out


def _distance_to_cell(grid: GridMap, lonlat, cell) -> float:
    x, y = grid.lonlat_to_xy(*lonlat)
    cx, cy = grid.cell_to_xy(*cell)
    return float(np.hypot(x - cx, y - cy))


def build_scenario(mission: Mission) -> Scenario:
    """Run the pipeline for a validated mission."""
    build = _synthetic if mission.synthetic else _real
    grid, start, goal, start_snap, goal_snap, route, notes, raster = build(mission)
    current = None
    if mission.navigation.model == "metric" and mission.navigation.current_raster:
        current = read_current_raster(mission.navigation.current_raster, grid, display_path(mission.source))
    traffic = None
    if mission.traffic is not None:
        exposure = mission.vehicle.gps_fix_hold_s + mission.vehicle.surface_time_s
        traffic = traffic_layer(mission.traffic, grid, exposure)
    legs = None
    try:
        if route is not None:
            path = route
        elif mission.navigation.model == "metric":
            # the metric model flies straight legs between stations: the turns the water requires, no stairs
            legs = geopath.any_angle_route(grid, start, goal, clearance_m=mission.clearance_m)
            path = geopath.route_path(legs)
        else:
            # the paper's cell model moves one cell up, down, left or right: its route is the cells themselves
            path = geopath.astar_path(grid, start, goal, clearance_m=mission.clearance_m)
    except MissionError as exc:
        raise _prefixed(mission, exc) from None
    direction = geopath.direction_field(grid.classes, path)
    return Scenario(name=mission.name, mission=mission, grid=grid, path=path, direction=direction,
                    start_snap_m=float(start_snap), goal_snap_m=float(goal_snap), vehicle=mission.vehicle,
                    model=mission.model, planners=mission.planners, notes=notes, navigation=mission.navigation,
                    hazard=raster.classes, current=current, traffic=traffic, route=legs,
                    map_accuracy=raster.accuracy)


def load_scenario(mission_path: str | Path) -> Scenario:
    """Mission file -> Scenario; every user mistake raises `W2LError` naming the file and field."""
    return build_scenario(load_mission(mission_path))


# --- the bundled missions and maps ------------------------------------------------------------------------


def _candidate_roots() -> list[Path]:
    roots = []
    if os.environ.get(DATA_ENV):
        roots.append(Path(os.environ[DATA_ENV]))
    # A source checkout or an editable install: missions/ and maps/ sit beside the package folder.
    roots.append(Path(__file__).resolve().parent.parent)
    # A wheel install: pyproject's data-files put them under <prefix>/share/w2l-mission (venv or system),
    # or under the user base for `pip install --user`.
    for prefix in dict.fromkeys((sys.prefix, sys.base_prefix, site.getuserbase() if hasattr(site, "getuserbase") else "")):
        if prefix:
            roots.append(Path(prefix) / DATA_SHARE)
    return roots


def data_root() -> Path:
    """The folder holding the bundled `missions/` and `maps/`."""
    roots = _candidate_roots()
    for root in roots:
        if (root / "missions").is_dir() and (root / "maps").is_dir():
            return root
    raise W2LError("cannot find the bundled missions/ and maps/ folders (looked in "
                   + ", ".join(str(r) for r in roots) + f"); set {DATA_ENV} to the folder that holds them")


def builtin_mission_path(name: str) -> Path:
    if name not in BUILTIN_MISSIONS:
        raise input_error(None, "mission", f"no built-in mission {name!r}; choose one of {', '.join(BUILTIN_MISSIONS)} "
                                           "or give a mission file")
    return data_root() / "missions" / BUILTIN_MISSIONS[name]


def builtin_scenario(name: str) -> Scenario:
    """One of the bundled missions (`BUILTIN_MISSIONS`): the study's grids and the real-map missions."""
    return load_scenario(builtin_mission_path(name))


def resolve_mission(argument: str | Path) -> Path:
    """A command-line MISSION: an existing file, else a built-in mission's name."""
    path = Path(argument)
    if str(argument) in BUILTIN_MISSIONS and not path.is_file():
        # A folder (or anything but a file) of that name here, e.g. an output folder `./stt`, is not a
        # mission file: the name means the built-in mission. A file of that name is the user's own mission.
        return builtin_mission_path(str(argument))
    return path
