"""The mission file: TOML in, a validated, frozen `Mission` out (docs/DESIGN.md, "The job" and "Architecture").

Every value is checked here, once, with its unit, so the stages after this one can trust what they get.
Unknown keys are refused with the list of allowed ones: a misspelt `cel_size_m` must not quietly fall back
to a default. Every error names the mission file, the field (as a dotted TOML path), the bad value and what
is allowed.

A mission is either a real map (`[map] land = [...]`, `no_surface = [...]`, a nautical chart `enc = [...]`,
a bathymetry raster `depth = {...}`, start and goal in lon/lat) or
one of the study's synthetic grids (`[map] ascii = "envs/x.txt"`, start and goal marked S and G in the
file). Layer paths are relative to the mission file.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, fields, replace
from dataclasses import field as dataclass_field
from datetime import datetime, timezone
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from pyproj import CRS
from pyproj.exceptions import CRSError

from w2l_mission.constants import PROBABILITY_SUM_TOLERANCE
from w2l_mission.errors import W2LError, display_path, input_error
from w2l_mission.model_registry import MODELS
from w2l_mission.params import (
    ERROR_SPECS,
    GROUP_CLASSES,
    GROUP_RULES,
    MAX_CURRENT_COMPONENTS,
    PLANNER_RULES,
    PLANNERS,
    VELOCITY_REFERENCES,
    BadValue,
    ModelParams,
    NavigationParams,
    PlannerParams,
    VehicleParams,
    check_integer,
    check_number,
    check_planner_fields,
    check_planner_params,
    check_value,
    default_params,
)
from w2l_mission.params import format_number as _fmt
from w2l_mission.params import show_value as _show
from w2l_mission.resources import BYTES_PER_PARTICLE, BYTES_PER_SIMULATION, check_fits_memory, not_a_regular_file
from w2l_mission.s57 import DEFAULT_CLASS_ROLES, ROLES, object_class_codes

# Defaults of the mission-level fields (metres unless the name says otherwise).
DEFAULT_CELL_SIZE_M = 50.0
DEFAULT_SYNTHETIC_CELL_SIZE_M = 1.0   # the study's grids have no place on Earth: one unit per cell
DEFAULT_CLEARANCE_M = 0.0
DEFAULT_SNAP_MAX_M = 250.0
DEFAULT_MARGIN_M = 1000.0
# 4 M cells is a 2,000 x 2,000 grid: 100 km square at 50 m, far more than an AUV mission needs, and
# small enough that the planner's per-cell arrays stay well under a gigabyte.
DEFAULT_MAX_CELLS = 4_000_000

TOP_KEYS = ("name", "start", "goal", "crs", "bounds", "margin_m", "cell_size_m", "clearance_m", "snap_max_m",
            "max_cells", "map", "vehicle", "model", "planner", "route_candidates")
# How many routes `w2l plan` compares by mission time (plan/candidates.py): the searched route at clearance_m,
# then at twice, four times ... that clearance, further offshore.
DEFAULT_ROUTE_CANDIDATES = 3
MAP_KEYS = ("land", "no_surface", "path", "ascii", "traffic", "enc", "depth", "under_keel_clearance_m",
            "point_hazard_radius_m", "enc_classes")
CHART_KEYS = ("enc", "depth", "under_keel_clearance_m", "point_hazard_radius_m", "enc_classes")
DEPTH_TABLE_KEYS = ("path", "positive", "units")
# The units a bathymetry raster's values may be in, and metres per unit (a fathom is 6 international feet).
DEPTH_UNITS = {"m": 1.0, "ft": 0.3048, "fathom": 1.8288}
DEPTH_POSITIVE = ("down", "up")   # down: the values are depths; up: elevations (negative under the sea)
# The water the vehicle keeps under it at transit depth, and the radius round a charted point hazard (a
# wreck's or rock's charted position is good to some tens of metres on a large-scale chart).
DEFAULT_UNDER_KEEL_CLEARANCE_M = 2.0
DEFAULT_POINT_HAZARD_RADIUS_M = 50.0
TRAFFIC_KEYS = ("raster", "scale", "ais", "start", "end", "encounter_m", "vessel_speed_m_s", "max_failed_share",
                "tag_block_epoch")
# An AIS file whose sentences fail their checksum more often than this is refused: a receiver log has a few
# (collisions on the radio link), a damaged file or a bad link many, and the density would be wrong.
DEFAULT_MAX_FAILED_SHARE = 0.05
# The conversion density -> P(a surfacing fails), docs/DESIGN.md, "Traffic: a graded surfacing risk": a vessel passing
# within `encounter_m` of the surfaced vehicle counts as a collision; vessels move at `vessel_speed_m_s` (10 kn).
DEFAULT_ENCOUNTER_M = 25.0
DEFAULT_VESSEL_SPEED_M_S = 5.0
LAYER_TABLE_KEYS = ("path", "layer", "crs", "uncertainty_m")


@dataclass(frozen=True)
class LayerRef:
    """One map layer named in the mission file.

    `path` is absolute (resolved against the mission file's folder); `layer` picks one layer of a
    multi-layer file (GeoPackage); `crs` states the CRS of data that carries none (a Shapefile without its
    .prj); `field` is where in the mission file it was given, for error messages (e.g. `map.land[1]`);
    `uncertainty_m` the layer's positional accuracy (geo/accuracy.py; 0: taken as exact).
    """

    path: Path
    layer: str | None = None
    crs: str | None = None
    field: str = ""
    mission: str = ""   # the mission file as shown to the user
    uncertainty_m: float = 0.0

    @property
    def where(self) -> str:
        """`map.land[1] in missions/x.toml`: the field, for messages."""
        return f"{self.field} in {self.mission}" if self.mission else self.field


@dataclass(frozen=True)
class ChartSources:
    """The chart-based sources of a real map (docs/DESIGN.md, "The map from a chart"): S-57 ENC cells and a bathymetry
    raster.

    `class_roles` is the S-57 class -> role table (`s57.DEFAULT_CLASS_ROLES` with the mission's
    `enc_classes` over it); `depth_positive` says whether the raster holds depths ("down") or elevations
    ("up"), `depth_units` their unit where the mission says (else the raster's metadata does). A cell is a
    grounding hazard where the water is shallower than the vehicle's transit depth plus
    `under_keel_clearance_m`.
    """

    enc: tuple[LayerRef, ...] = ()
    depth: LayerRef | None = None
    depth_positive: str = "down"
    depth_units: str | None = None   # "m", "ft", "fathom" as the mission states it; None: the raster's own
    under_keel_clearance_m: float = DEFAULT_UNDER_KEEL_CLEARANCE_M
    point_hazard_radius_m: float = DEFAULT_POINT_HAZARD_RADIUS_M
    class_roles: Mapping[str, str] = dataclass_field(default_factory=lambda: DEFAULT_CLASS_ROLES)

    @property
    def given(self) -> bool:
        return bool(self.enc) or self.depth is not None


@dataclass(frozen=True)
class TrafficRef:
    """`[map.traffic]`: where the vessel density comes from and how it becomes a surfacing's risk.

    Exactly one source: `raster` (a density raster, vessels per km2 after multiplying by `scale`) or `ais`
    (AIS position files, CSV or NMEA, counted as vessel-hours over [`start`, `end`), UTC; a file with more
    than `max_failed_share` of its sentences failing their checksum is refused, and `tag_block_epoch` is the
    UTC time a receiver's relative tag-block clock counts from). Paths are absolute.
    """

    raster: Path | None = None
    scale: float = 1.0
    ais: tuple[Path, ...] = ()
    start: datetime | None = None
    end: datetime | None = None
    encounter_m: float = DEFAULT_ENCOUNTER_M
    vessel_speed_m_s: float = DEFAULT_VESSEL_SPEED_M_S
    mission: str = ""   # the mission file as shown to the user
    max_failed_share: float = DEFAULT_MAX_FAILED_SHARE   # of an AIS file's sentences failing their checksum
    tag_block_epoch: datetime | None = None   # what a receiver's relative tag-block time c: counts from (UTC)

    def where(self, key: str) -> str:
        """`missions/x.toml: map.traffic.ais[0]`: the file and field, for messages."""
        return f"{self.mission}: map.traffic.{key}" if self.mission else f"map.traffic.{key}"


@dataclass(frozen=True)
class Mission:
    """A validated mission file.

    Real maps: `start`/`goal` are (lon, lat) in degrees, `crs` the metric CRS of the grid (default: the UTM
    zone of the mission's centre), `bounds` (lon_min, lat_min, lon_max, lat_max) or else `margin_m` around
    start and goal. Synthetic maps: `ascii` is set, `start`/`goal`/`bounds`/`crs` are None and the map file
    marks start and goal. `planners` maps each planner name of `params.PLANNERS` to its parameters.
    """

    name: str
    source: Path | None
    start: tuple[float, float] | None
    goal: tuple[float, float] | None
    land: tuple[LayerRef, ...]
    no_surface: tuple[LayerRef, ...]
    path: LayerRef | None
    ascii: Path | None
    bounds: tuple[float, float, float, float] | None
    margin_m: float | None
    crs: str | None
    cell_size_m: float
    clearance_m: float
    snap_max_m: float
    max_cells: int
    vehicle: VehicleParams
    model: ModelParams
    planners: Mapping[str, PlannerParams]
    navigation: NavigationParams = NavigationParams()
    chart: ChartSources = ChartSources()
    traffic: TrafficRef | None = None
    route_candidates: int = DEFAULT_ROUTE_CANDIDATES

    @property
    def synthetic(self) -> bool:
        return self.ascii is not None


# --- small validators ---------------------------------------------------------------------------------


class _Checker:
    """Validates values from one mission file; every error it raises names that file."""

    def __init__(self, source: Path | None):
        self.source = source

    def error(self, field: str, message: str) -> W2LError:
        return input_error(display_path(self.source) if self.source else None, field, message)

    def keys(self, table: Mapping[str, Any], allowed: tuple[str, ...], where: str) -> None:
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                field = f"{where}.{key}" if where else key
                raise self.error(field, f"unknown key{hint}; allowed keys here: {', '.join(allowed)}")

    def table(self, value: Any, field: str) -> Mapping[str, Any]:
        if not isinstance(value, dict):
            raise self.error(field, f"must be a table ([{field}]), got {_show(value)}")
        return value

    def number(self, value: Any, field: str, unit: str = "", **bounds) -> float:
        """`value` as a float within `bounds` (the keyword arguments of `params.check_number`)."""
        try:
            return check_number(value, unit, **bounds)
        except BadValue as exc:
            raise self.error(field, str(exc)) from None

    def integer(self, value: Any, field: str, *, minimum: int | None = None) -> int:
        try:
            return check_integer(value, minimum=minimum)
        except BadValue as exc:
            raise self.error(field, str(exc)) from None

    def value(self, value: Any, field: str, rule) -> Any:
        """`value` checked against its rule (`params.check_value`)."""
        try:
            return check_value(value, rule)
        except BadValue as exc:
            raise self.error(field, str(exc)) from None

    def string(self, value: Any, field: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.error(field, f"must be a non-empty string, got {_show(value)}")
        if "\x00" in value:   # no file name, CRS or name holds one (and the OS refuses it in a path)
            raise self.error(field, f"holds a NUL character (U+0000), got {_show(value)}; remove it")
        return value

    def lonlat(self, value: Any, field: str) -> tuple[float, float]:
        if not isinstance(value, list) or len(value) != 2:
            raise self.error(field, f"must be [lon, lat] in degrees, got {_show(value)}")
        lon = self.number(value[0], f"{field}[0] (lon)", "degrees", minimum=-180, maximum=180)
        lat = self.number(value[1], f"{field}[1] (lat)", "degrees", minimum=-90, maximum=90)
        return lon, lat


def _printable(check: _Checker, text: str, field: str) -> str:
    """`text` unless it holds a control character (ESC, BEL, a newline, ...): printed, such a name would drive
    the terminal, and no XML file (GPX, KML) can hold it."""
    import unicodedata

    for i, char in enumerate(text):
        if unicodedata.category(char) in ("Cc", "Cs") or char in "\u2028\u2029":
            name = unicodedata.name(char, f"U+{ord(char):04X}")
            raise check.error(field, f"holds a control character ({name}, U+{ord(char):04X}) at position {i + 1}; "
                                     "give printable text")
    return text


# --- parameter tables -> dataclasses ------------------------------------------------------------------

# (unit, kind, bounds) for every parameter. kind "int" or "float"; bounds as keyword arguments of
# `_Checker.number`/`integer`. Kept beside the dataclasses' field lists so a new parameter without a rule
# is caught by the test suite rather than silently unvalidated.
VEHICLE_RULES: dict[str, tuple[str, str, dict]] = {
    # Bounds no vehicle is outside: a speed of 1e-300 m/s wrote an ETA of 5e303 s into the mission files.
    "speed_m_s": ("m/s", "float", {"minimum": 0.05, "maximum": 20}),
    "transit_depth_m": ("m", "float", {"minimum": 0, "maximum": 11000}),   # the deepest ocean
    # > 0: a fix needs time at the surface; <= 65535: ArduSub's hold counter is 16 bits of seconds
    "gps_fix_hold_s": ("s", "float", {"minimum": 0, "min_open": True, "maximum": 65535}),
    "surface_time_s": ("s", "float", {"minimum": 0, "maximum": 86400}),
    # > 0: ArduSub reads a hold at z = 0 as "the current altitude" (docs/ARDUSUB.md); <= 1: deeper is not a fix
    "surface_hold_depth_m": ("m", "float", {"minimum": 0, "min_open": True, "maximum": 1}),
    "final_surfacing": ("(true = end the mission at the surface at the goal)", "switch", {}),
}
# [vehicle.navigation]; "choice" kinds list their allowed strings, "file" is a path relative to the mission.
NAVIGATION_RULES: dict[str, tuple[str, str, dict]] = {
    "model": ("", "choice", {"choices": MODELS}),   # the registered models' names, a third package's too
    # over 100 % of the distance travelled is no navigation at all, and certainly a unit mistake
    "along_track_pct": ("% of distance travelled", "float", {"minimum": 0, "maximum": 100}),
    "cross_track_pct": ("% of distance travelled", "float", {"minimum": 0, "maximum": 100}),
    "error_spec": ("", "choice", {"choices": ERROR_SPECS}),
    "random_walk_m_per_sqrt_m": ("m per sqrt(m)", "float", {"minimum": 0, "maximum": 10}),
    "velocity_reference": ("", "choice", {"choices": VELOCITY_REFERENCES}),
    "current_east_m_s": ("m/s", "float", {"minimum": -10, "maximum": 10}),
    "current_north_m_s": ("m/s", "float", {"minimum": -10, "maximum": 10}),
    "current_sigma_m_s": ("m/s", "float", {"minimum": 0, "maximum": 10}),
    "current_raster": ("(GeoTIFF: band 1 east, band 2 north, m/s)", "file", {}),
    "gps_error_m": ("m (1-sigma per axis)", "float", {"minimum": 0, "min_open": True, "maximum": 1000}),
    "surface_drift_sigma_m_s": ("m/s", "float", {"minimum": 0, "maximum": 10}),
    "decision_spacing_m": ("m", "float", {"minimum": 0, "min_open": True}),
    "goal_radius_m": ("m", "float", {"minimum": 0, "min_open": True}),
    "hazard_cell_m": ("m", "float", {"minimum": 0, "min_open": True}),
    "learn_from_fixes": ("(true = the navigator estimates the current at every fix and steers with it)",
                         "switch", {}),
    # > 0: a current that decorrelates instantly is not a current; inf (TOML `inf`) = constant over the run
    "current_correlation_time_s": ("s (inf = constant over the run)", "float",
                                   {"minimum": 0, "min_open": True, "allow_inf": True}),
    "error_rates_persist": ("(true = the error rates are a heading bias and a speed scale factor for the run)",
                            "switch", {}),
    # [low, high]: read by `_scale_range`, not `_apply`
    "error_scale_range": ("(the run's factor on the % errors, [low, high])", "range", {"minimum": 0, "maximum": 100}),
    # [{ east_m_s, north_m_s, weight }, ...]: read by `_current_mixture`, not `_apply`
    "current_mixture": ("(forecasts that may each be the current's kind, with their weights)", "mixture", {}),
}
MODEL_RULES: dict[str, tuple[str, str, dict]] = {
    "p_move_ok": ("(probability)", "float", {"minimum": 0, "maximum": 1}),
    "p_overshoot": ("(probability)", "float", {"minimum": 0, "maximum": 1}),
    "p_undershoot": ("(probability)", "float", {"minimum": 0, "maximum": 1}),
    "reinvigoration": ("(fraction of particles)", "float", {"minimum": 0, "maximum": 1}),
    "gps_noise_m": ("m", "float", {"minimum": 0}),
    "max_steps": ("steps (0 = automatic)", "int", {"minimum": 0}),
}


def _apply(check: _Checker, base, table: Mapping[str, Any], rules: dict, where: str, extra_keys=(),
           folder: Path | None = None):
    """`base` with the fields of `table` replaced, each validated by its rule."""
    check.keys(table, tuple(rules) + tuple(extra_keys), where)
    changes = {}
    for key, value in table.items():
        if key in extra_keys:
            continue
        unit, kind, _bounds = rules[key]
        field = f"{where}.{key}"
        if kind == "file":
            path = (folder or Path.cwd()) / check.string(value, field)
            problem = not_a_regular_file(path)
            if problem:
                raise check.error(field, f"{display_path(path)} {problem}; give the path of the {unit.strip('()')} "
                                         "relative to the mission file")
            changes[key] = str(path.resolve())
        else:
            changes[key] = check.value(value, field, rules[key])
    return replace(base, **changes)


def _model(check: _Checker, table: Mapping[str, Any]) -> ModelParams:
    model = _apply(check, ModelParams(), table, MODEL_RULES, "model")
    total = model.p_move_ok + model.p_overshoot + model.p_undershoot
    if abs(total - 1.0) > PROBABILITY_SUM_TOLERANCE:
        raise check.error(
            "model.p_move_ok + p_overshoot + p_undershoot",
            f"the three motion probabilities must sum to 1, got {model.p_move_ok:g} + {model.p_overshoot:g} "
            f"+ {model.p_undershoot:g} = {total:g}",
        )
    return model


def _navigation(check: _Checker, table: Mapping[str, Any], vehicle: VehicleParams, *, synthetic: bool,
                folder: Path) -> NavigationParams:
    """`[vehicle.navigation]`: the metric model by default on a real map, the paper's cells on the study's
    synthetic grids (which have no size on Earth)."""
    base = NavigationParams(model="paper-grid" if synthetic else "metric")
    ranges = {key for key, (_unit, kind, _bounds) in NAVIGATION_RULES.items() if kind == "range"}
    check.keys(table, tuple(NAVIGATION_RULES), "vehicle.navigation")
    nav = _apply(check, base, {k: v for k, v in table.items() if k not in ranges | {"current_mixture"}},
                 NAVIGATION_RULES, "vehicle.navigation", folder=folder)
    for key in ranges & set(table):
        nav = replace(nav, **{key: _scale_range(check, table[key], f"vehicle.navigation.{key}",
                                                **NAVIGATION_RULES[key][2])})
    if "current_mixture" in table:
        nav = replace(nav, current_mixture=_current_mixture(check, table))
    if nav.model == "metric" and nav.velocity_reference == "water" and not nav.current_raster:
        speed = math.hypot(nav.current_east_m_s, nav.current_north_m_s)
        if speed >= vehicle.speed_m_s:
            raise check.error("vehicle.navigation.current_east_m_s, current_north_m_s",
                              f"a current of {speed:g} m/s is at or above the vehicle's speed of "
                              f"{vehicle.speed_m_s:g} m/s (vehicle.speed_m_s): it cannot make way against it. "
                              "Check the units (m/s, not knots) or the vehicle's speed")
    return nav


def _current_mixture(check: _Checker, table: Mapping[str, Any]) -> tuple:
    """[{ east_m_s, north_m_s, weight }, ...]: 2 to MAX_CURRENT_COMPONENTS forecasts whose weights sum to 1, in
    place of the one forecast (current_east/north_m_s, current_raster)."""
    field = "vehicle.navigation.current_mixture"
    value = table["current_mixture"]
    if not isinstance(value, list) or not 2 <= len(value) <= MAX_CURRENT_COMPONENTS:
        raise check.error(field, f"must be a list of 2 to {MAX_CURRENT_COMPONENTS} tables "
                                 f"{{ east_m_s = ..., north_m_s = ..., weight = ... }}, got {_show(value)}")
    others = [key for key in ("current_east_m_s", "current_north_m_s", "current_raster") if key in table]
    if others:
        raise check.error(field, f"replaces the one forecast: remove {', '.join(others)} or the mixture")
    components = []
    for k, item in enumerate(value):
        where = f"{field}[{k}]"
        item = check.table(item, where)
        check.keys(item, ("east_m_s", "north_m_s", "weight"), where)
        components.append((check.number(item.get("east_m_s", 0.0), f"{where}.east_m_s", minimum=-10, maximum=10),
                           check.number(item.get("north_m_s", 0.0), f"{where}.north_m_s", minimum=-10, maximum=10),
                           check.number(item.get("weight"), f"{where}.weight", minimum=0, maximum=1)))
    total = sum(weight for _east, _north, weight in components)
    if abs(total - 1.0) > PROBABILITY_SUM_TOLERANCE:
        shown = " + ".join(_fmt(weight) for _east, _north, weight in components)
        raise check.error(f"{field}[*].weight", f"the weights must sum to 1, got {shown} = {_fmt(total)}")
    return tuple(components)


def _scale_range(check: _Checker, value: Any, field: str, *, minimum: float, maximum: float) -> tuple[float, float]:
    """[low, high], each in [minimum, maximum], low at most high."""
    if not isinstance(value, list) or len(value) != 2:
        raise check.error(field, f"must be [low, high], two numbers, got {_show(value)}")
    low = check.number(value[0], f"{field}[0] (low)", minimum=minimum, maximum=maximum)
    high = check.number(value[1], f"{field}[1] (high)", minimum=minimum, maximum=maximum)
    if low > high:
        raise check.error(field, f"the low end {_fmt(low)} exceeds the high end {_fmt(high)}; write [low, high]")
    return low, high


def _planners(check: _Checker, table: Mapping[str, Any]) -> dict[str, PlannerParams]:
    """`[planner]` overrides for every planner, then `[planner.<name>]` for one; each value checked by its rule
    in `params`, and reported under the table it came from."""
    check.keys(table, tuple(PLANNER_RULES) + PLANNERS, "planner")
    common = {k: v for k, v in table.items() if k not in PLANNERS}
    source = display_path(check.source) if check.source else None
    result = {}
    for name in PLANNERS:
        own = check.table(table.get(name, {}), f"planner.{name}")
        check.keys(own, tuple(PLANNER_RULES), f"planner.{name}")

        def field_name(key: str, own=own, name=name) -> str:
            return f"planner.{name}.{key}" if key in own else f"planner.{key}"

        # [planner] first, on its own, so that a bad shared value is refused even where a planner's own table
        # replaces it; the budget once both apply.
        params = check_planner_fields(default_params(name).with_changes(**common), source, field_name)
        params = check_planner_params(params.with_changes(**own), source, field_name)
        for key, each in (("particles", BYTES_PER_PARTICLE), ("simulations", BYTES_PER_SIMULATION)):
            check_fits_memory(params.flat()[key], each, source, field_name(key), key)
        result[name] = params
    return result



# --- map section ----------------------------------------------------------------------------------------


def _layer(check: _Checker, entry: Any, field: str, folder: Path) -> LayerRef:
    if isinstance(entry, str):
        path, layer, crs = check.string(entry, field), None, None
    elif isinstance(entry, dict):
        check.keys(entry, LAYER_TABLE_KEYS, field)
        if "path" not in entry:
            raise check.error(field, "a layer table needs path = \"file\" (and optionally layer, crs)")
        path = check.string(entry["path"], f"{field}.path")
        layer = check.string(entry["layer"], f"{field}.layer") if "layer" in entry else None
        crs = _crs(check, entry["crs"], f"{field}.crs", projected=False) if "crs" in entry else None
        uncertainty = (check.number(entry["uncertainty_m"], f"{field}.uncertainty_m", "m", minimum=0)
                       if "uncertainty_m" in entry else 0.0)
    else:
        raise check.error(field, f"must be a file path or a table {{path = ..., layer = ...}}, got {_show(entry)}")
    return LayerRef(path=(folder / path).resolve(), layer=layer, crs=crs, field=field,
                    mission=display_path(check.source), uncertainty_m=uncertainty if isinstance(entry, dict) else 0.0)


def _layers(check: _Checker, value: Any, field: str, folder: Path) -> tuple[LayerRef, ...]:
    if isinstance(value, (str, dict)):
        value = [value]  # one layer may be given without the list brackets
    if not isinstance(value, list):
        raise check.error(field, f"must be a list of layer files, got {_show(value)}")
    return tuple(_layer(check, entry, f"{field}[{i}]", folder) for i, entry in enumerate(value))


def _crs(check: _Checker, value: Any, field: str, *, projected: bool) -> str:
    text = check.string(value, field)
    try:
        crs = CRS.from_user_input(text)
    except CRSError:
        raise check.error(field, f"{text!r} is not a CRS pyproj knows; give e.g. \"EPSG:32620\"") from None
    if projected:
        unit = crs.axis_info[0].unit_name if crs.axis_info else ""
        if not crs.is_projected or unit not in ("metre", "meter"):
            raise check.error(field, f"{text!r} is not a projected CRS in metres (cells are metres); "
                                     "give e.g. a UTM zone such as \"EPSG:32620\", or leave crs out")
    return text


def utm_crs(lon: float, lat: float) -> str:
    """The WGS 84 UTM zone containing (lon, lat), e.g. EPSG:32620 for St. Thomas.

    The plain 6-degree zones: the Norway/Svalbard exceptions only matter for which zone is 'official', and
    any neighbouring zone is an accurate metric CRS over an AUV mission's few kilometres.
    """
    zone = min(int((lon + 180.0) // 6.0) + 1, 60)
    return f"EPSG:{(32600 if lat >= 0 else 32700) + zone}"


def _bounds(check: _Checker, value: Any) -> tuple[float, float, float, float]:
    if not isinstance(value, list) or len(value) != 4:
        raise check.error("bounds", f"must be [lon_min, lat_min, lon_max, lat_max] in degrees, got {_show(value)}")
    names = ("lon_min", "lat_min", "lon_max", "lat_max")
    out = []
    for i, (name, v) in enumerate(zip(names, value)):
        limit = 180 if name.startswith("lon") else 90
        out.append(check.number(v, f"bounds[{i}] ({name})", "degrees", minimum=-limit, maximum=limit))
    lon_min, lat_min, lon_max, lat_max = out
    if lon_min >= lon_max and lon_min - lon_max > 180:
        raise check.error("bounds", f"lon_min {_fmt(lon_min)} > lon_max {_fmt(lon_max)}: a mission across the "
                                    "antimeridian (180 degrees) is not supported; split it into two missions, one "
                                    "each side of 180")
    if lon_min >= lon_max or lat_min >= lat_max:
        raise check.error("bounds", f"needs lon_min < lon_max and lat_min < lat_max, got {_show(value)}")
    return lon_min, lat_min, lon_max, lat_max


# --- the mission ----------------------------------------------------------------------------------------


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file; raise `W2LError` naming the file and field on any mistake."""
    path = Path(path)
    problem = not_a_regular_file(path)
    if problem == "does not exist":
        raise input_error(path, None, "mission file not found; give the path of a mission .toml file")
    if problem == "is a folder, not a file":
        raise input_error(path, None, "is a folder; give the path of a mission .toml file")
    if problem:
        raise input_error(path, None, f"{problem}; give the path of a mission .toml file")
    try:
        text = path.read_text(encoding="utf-8-sig")   # -sig: a byte-order mark (Windows editors) is no error
    except (OSError, UnicodeDecodeError) as exc:
        raise input_error(path, None, f"cannot read the mission file ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise input_error(path, None, f"not valid TOML ({exc})") from None
    except RecursionError:
        raise _too_deep(path) from None
    try:
        return mission_from_dict(data, source=path.resolve(), folder=path.resolve().parent)
    except RecursionError:   # a value nested deeper than Python's stack, printed in a message
        raise _too_deep(path) from None


def _too_deep(path: Path) -> W2LError:
    return input_error(path, None, "values nested too deeply to read (arrays or tables inside one another "
                                   "hundreds of levels deep); no mission field nests more than 2 levels")


def mission_from_dict(data: Mapping[str, Any], *, source: Path | None = None,
                      folder: Path | None = None) -> Mission:
    """Validate a mission given as a dict (the parsed TOML); `folder` anchors relative layer paths."""
    check = _Checker(source)
    folder = folder or Path.cwd()
    check.keys(data, TOP_KEYS, "")

    if "map" not in data:
        raise check.error("map", "missing; add a [map] table with land = [...] (and no_surface = [...]) "
                                 "or ascii = \"file.txt\"")
    map_table = check.table(data["map"], "map")
    check.keys(map_table, MAP_KEYS, "map")
    default_name = source.stem if source is not None else "mission"
    name = _printable(check, check.string(data.get("name", default_name), "name"), "name")

    vehicle_table = check.table(data.get("vehicle", {}), "vehicle")
    vehicle = _apply(check, VehicleParams(), vehicle_table, VEHICLE_RULES, "vehicle", extra_keys=("navigation",))
    common = dict(
        name=name,
        source=source,
        vehicle=vehicle,
        navigation=_navigation(check, check.table(vehicle_table.get("navigation", {}), "vehicle.navigation"),
                               vehicle, synthetic="ascii" in map_table, folder=folder),
        model=_model(check, check.table(data.get("model", {}), "model")),
        planners=MappingProxyType(_planners(check, check.table(data.get("planner", {}), "planner"))),
        clearance_m=check.number(data.get("clearance_m", DEFAULT_CLEARANCE_M), "clearance_m", "m", minimum=0),
        max_cells=check.integer(data.get("max_cells", DEFAULT_MAX_CELLS), "max_cells", minimum=1),
        route_candidates=check.integer(data.get("route_candidates", DEFAULT_ROUTE_CANDIDATES), "route_candidates",
                                       minimum=1),
    )

    if "ascii" in map_table:
        return _synthetic_mission(check, data, map_table, folder, common)
    return _real_mission(check, data, map_table, folder, common)


def _synthetic_mission(check, data, map_table, folder, common) -> Mission:
    for key in ("land", "no_surface", "path", "traffic", *CHART_KEYS):
        if key in map_table:
            raise check.error(f"map.{key}", "cannot be combined with map.ascii (the ASCII map holds all classes "
                                            "and has no place on Earth)")
    for key in ("start", "goal", "bounds", "margin_m", "crs", "snap_max_m"):
        if key in data:
            raise check.error(key, "does not apply to an ASCII map: it has no place on Earth and marks its "
                                   "start and goal with S and G; remove this key")
    ascii_path = (folder / check.string(map_table["ascii"], "map.ascii")).resolve()
    cell_size = check.number(data.get("cell_size_m", DEFAULT_SYNTHETIC_CELL_SIZE_M), "cell_size_m", "m",
                             minimum=0, min_open=True)
    return Mission(start=None, goal=None, land=(), no_surface=(), path=None, ascii=ascii_path, bounds=None,
                   margin_m=None, crs=None, cell_size_m=cell_size, snap_max_m=0.0, **common)


def _real_mission(check, data, map_table, folder, common) -> Mission:
    for key in ("start", "goal"):
        if key not in data:
            raise check.error(key, f"missing; give {key} = [lon, lat] in degrees")
    start = check.lonlat(data["start"], "start")
    goal = check.lonlat(data["goal"], "goal")
    if not {"land", "no_surface", "enc", "depth"} & set(map_table):
        raise check.error("map", "names no layer; give land = [\"coast.geojson\", ...] and/or no_surface = [...], "
                                 "a chart enc = [\"cell.000\"] or a bathymetry depth = {path = ..., positive = ...}")
    land = _layers(check, map_table.get("land", []), "map.land", folder)
    no_surface = _layers(check, map_table.get("no_surface", []), "map.no_surface", folder)
    for key, given in (("land", land), ("no_surface", no_surface)):
        if key in map_table and not given:
            raise check.error(f"map.{key}", "is an empty list; name at least one layer file, or remove the key")
    route = _layer(check, map_table["path"], "map.path", folder) if "path" in map_table else None
    chart = _chart(check, map_table, folder)

    if "bounds" in data and "margin_m" in data:
        raise check.error("bounds", "give either bounds or margin_m, not both")
    bounds = _bounds(check, data["bounds"]) if "bounds" in data else None
    margin = None
    if bounds is None:
        margin = check.number(data.get("margin_m", DEFAULT_MARGIN_M), "margin_m", "m", minimum=0)
    else:
        lon_min, lat_min, lon_max, lat_max = bounds
        for key, (lon, lat) in (("start", start), ("goal", goal)):
            if not (lon_min <= lon <= lon_max and lat_min <= lat <= lat_max):
                raise check.error(key, f"[{lon:g}, {lat:g}] lies outside bounds {list(bounds)}; widen the bounds")

    if "crs" in data:
        crs = _crs(check, data["crs"], "crs", projected=True)
        area = CRS.from_user_input(crs).area_of_use
        points = [start, goal] if bounds is None else [(bounds[0], bounds[1]), (bounds[2], bounds[3])]
        if area is not None and not all(area.west - 1 <= lon <= area.east + 1 and area.south - 1 <= lat <= area.north + 1
                                        for lon, lat in points):
            raise check.error("crs", f"{crs} is meant for lon {area.west:g}..{area.east:g}, lat {area.south:g}.."
                                     f"{area.north:g}, not this mission's area; leave crs out to use "
                                     f"the mission's UTM zone ({utm_crs(*points[0])})")
    else:
        if bounds is not None:
            centre = ((bounds[0] + bounds[2]) / 2, (bounds[1] + bounds[3]) / 2)
        else:
            centre = ((start[0] + goal[0]) / 2, (start[1] + goal[1]) / 2)
        crs = utm_crs(*centre)

    cell_size = check.number(data.get("cell_size_m", DEFAULT_CELL_SIZE_M), "cell_size_m", "m",
                             minimum=0, min_open=True)
    snap_max = check.number(data.get("snap_max_m", DEFAULT_SNAP_MAX_M), "snap_max_m", "m", minimum=0)
    traffic = _traffic(check, map_table["traffic"], folder) if "traffic" in map_table else None
    return Mission(start=start, goal=goal, land=land, no_surface=no_surface, path=route, ascii=None,
                   bounds=bounds, margin_m=margin, crs=crs, cell_size_m=cell_size, snap_max_m=snap_max,
                   chart=chart, traffic=traffic, **common)


def _chart(check: _Checker, map_table: Mapping[str, Any], folder: Path) -> ChartSources:
    """`[map] enc`, `depth` and their settings (docs/DESIGN.md, "The map from a chart")."""
    enc = _layers(check, map_table["enc"], "map.enc", folder) if "enc" in map_table else ()
    if "enc" in map_table and not enc:
        raise check.error("map.enc", "is an empty list; name at least one ENC cell (.000), or remove the key")
    for ref in enc:
        if ref.layer is not None or ref.crs is not None:
            raise check.error(ref.field, "an ENC cell is read whole and is always WGS 84; give only its path")
        if ref.path.suffix.lower() != ".000":
            raise check.error(ref.field, f"{ref.path.name!r} is not an S-57 base cell; give the cell's .000 file "
                                         "(its updates .001, .002, ... beside it are applied)")
    depth, positive, units = None, "down", None
    if "depth" in map_table:
        entry = map_table["depth"]
        if not isinstance(entry, dict) or "positive" not in entry:
            raise check.error("map.depth", "say whether the raster holds depths or elevations: depth = "
                                           "{ path = \"bathymetry.tif\", positive = \"down\" } (depths below the "
                                           "surface) or positive = \"up\" (elevations, negative under the sea), "
                                           "and units = \"m\", \"ft\" or \"fathom\" where the raster does not say")
        check.keys(entry, DEPTH_TABLE_KEYS, "map.depth")
        if "path" not in entry:
            raise check.error("map.depth", "needs path = \"bathymetry.tif\" (a GeoTIFF, any CRS)")
        if entry["positive"] not in DEPTH_POSITIVE:
            raise check.error("map.depth.positive", f"must be \"down\" (depths) or \"up\" (elevations), got "
                                                    f"{_show(entry['positive'])}")
        positive = entry["positive"]
        if "units" in entry:
            if entry["units"] not in DEPTH_UNITS:
                raise check.error("map.depth.units", f"must be one of {', '.join(map(repr, DEPTH_UNITS))}, got "
                                                     f"{_show(entry['units'])}")
            units = entry["units"]
        depth = LayerRef(path=(folder / check.string(entry["path"], "map.depth.path")).resolve(),
                         field="map.depth", mission=display_path(check.source))
    for key, needs in (("under_keel_clearance_m", "enc or map.depth"), ("point_hazard_radius_m", "enc"),
                       ("enc_classes", "enc")):
        if key in map_table and not (enc or (depth is not None and needs != "enc")):
            raise check.error(f"map.{key}", f"applies to map.{needs}, which the mission does not give; remove it")
    roles = dict(DEFAULT_CLASS_ROLES)
    overrides = check.table(map_table.get("enc_classes", {}), "map.enc_classes")
    known = object_class_codes()
    for acronym, role in overrides.items():
        field = f"map.enc_classes.{acronym}"
        if acronym not in known:
            close = difflib.get_close_matches(acronym.upper(), list(known), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise check.error(field, f"{acronym!r} is not an S-57 object class{hint}; give its six-letter acronym "
                                     "as in the IHO S-57 object catalogue (e.g. RESARE, PILPNT)")
        if role not in ROLES:
            raise check.error(field, f"must be one of {', '.join(map(repr, ROLES))}, got {_show(role)}")
        roles[acronym] = role
    return ChartSources(
        enc=enc, depth=depth, depth_positive=positive, depth_units=units,
        under_keel_clearance_m=check.number(map_table.get("under_keel_clearance_m", DEFAULT_UNDER_KEEL_CLEARANCE_M),
                                            "map.under_keel_clearance_m", "m", minimum=0, maximum=100),
        point_hazard_radius_m=check.number(map_table.get("point_hazard_radius_m", DEFAULT_POINT_HAZARD_RADIUS_M),
                                           "map.point_hazard_radius_m", "m", minimum=0, maximum=10000),
        class_roles=MappingProxyType(roles))


def _utc(check: _Checker, value: Any, field: str) -> datetime:
    """An ISO 8601 time as an aware UTC datetime: a TOML datetime or a string; no offset means UTC (as the
    AIS archives write their times)."""
    if isinstance(value, str):
        try:
            value = datetime.fromisoformat(value.strip())
        except ValueError:
            raise check.error(field, f"{_show(value)} is not an ISO 8601 time; give e.g. "
                                     "\"2024-03-01T00:00:00Z\" (UTC)") from None
    if not isinstance(value, datetime):
        raise check.error(field, f"must be an ISO 8601 time such as \"2024-03-01T00:00:00Z\", got {_show(value)}")
    return value.replace(tzinfo=timezone.utc) if value.tzinfo is None else value.astimezone(timezone.utc)


def _traffic(check: _Checker, value: Any, folder: Path) -> TrafficRef:
    """`[map.traffic]`: one density source (a raster, or AIS files with their time window) and the
    conversion's two figures (docs/DESIGN.md, "The map from a chart")."""
    table = check.table(value, "map.traffic")
    check.keys(table, TRAFFIC_KEYS, "map.traffic")
    if ("raster" in table) == ("ais" in table):
        raise check.error("map.traffic", "give one density source: raster = \"density.tif\" (vessels per km2) "
                                         "or ais = [\"positions.csv\" | \"positions.nmea\"] with start and end")

    def existing(entry: Any, field: str) -> Path:
        path = (folder / check.string(entry, field)).resolve()
        problem = not_a_regular_file(path)
        if problem:
            raise check.error(field, f"{display_path(path)} {problem}; give the path of a file relative to the "
                                     "mission file")
        return path

    changes: dict[str, Any] = {"mission": display_path(check.source) if check.source else ""}
    if "raster" in table:
        for key in ("start", "end", "max_failed_share", "tag_block_epoch"):
            if key in table:
                raise check.error(f"map.traffic.{key}", "applies to ais only (a raster is already a density); "
                                                        "remove it")
        changes["raster"] = existing(table["raster"], "map.traffic.raster")
        changes["scale"] = check.number(table.get("scale", 1.0), "map.traffic.scale",
                                        "(multiplies the raster into vessels per km2)", minimum=0, min_open=True)
    else:
        if "scale" in table:
            raise check.error("map.traffic.scale", "applies to a raster only (AIS is counted in vessels per km2); "
                                                   "remove it")
        changes["max_failed_share"] = check.number(table.get("max_failed_share", DEFAULT_MAX_FAILED_SHARE),
                                                   "map.traffic.max_failed_share",
                                                   "(share of an AIS file's sentences)", minimum=0, maximum=1)
        if "tag_block_epoch" in table:
            changes["tag_block_epoch"] = _utc(check, table["tag_block_epoch"], "map.traffic.tag_block_epoch")
        files = table["ais"] if isinstance(table["ais"], list) else [table["ais"]]
        if not files:
            raise check.error("map.traffic.ais", "is an empty list; name at least one AIS file")
        changes["ais"] = tuple(existing(f, f"map.traffic.ais[{i}]") for i, f in enumerate(files))
        for key in ("start", "end"):
            if key not in table:
                raise check.error(f"map.traffic.{key}", "missing; AIS positions are counted over a time window: "
                                                        "give start and end, ISO 8601 UTC")
            changes[key] = _utc(check, table[key], f"map.traffic.{key}")
        if changes["end"] <= changes["start"]:
            raise check.error("map.traffic.end", f"{changes['end'].isoformat()} is not after start "
                                                 f"{changes['start'].isoformat()}; give end > start")
    changes["encounter_m"] = check.number(table.get("encounter_m", DEFAULT_ENCOUNTER_M), "map.traffic.encounter_m",
                                          "m", minimum=0, min_open=True, maximum=10000)
    changes["vessel_speed_m_s"] = check.number(table.get("vessel_speed_m_s", DEFAULT_VESSEL_SPEED_M_S),
                                               "map.traffic.vessel_speed_m_s", "m/s", minimum=0, min_open=True,
                                               maximum=50)
    return TrafficRef(**changes)


def rules_cover_params() -> bool:
    """True when every parameter dataclass field has a validation rule (checked by the tests)."""
    vehicle = {f.name for f in fields(VehicleParams)} == set(VEHICLE_RULES)
    navigation = {f.name for f in fields(NavigationParams)} == set(NAVIGATION_RULES)
    model = {f.name for f in fields(ModelParams)} == set(MODEL_RULES)
    planner = all({f.name for f in fields(GROUP_CLASSES[group])} == set(rules) for group, rules in GROUP_RULES.items())
    return vehicle and navigation and model and planner
