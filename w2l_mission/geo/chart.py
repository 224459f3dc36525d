"""The map as a mariner reads it (docs/DESIGN.md, "The map from a chart"): S-57 ENC cells and a bathymetry raster,
turned into the same roles as the vector layers (land, no-surface) plus grounding hazards, which block like land.

An ENC cell is read through GDAL's S57 driver (pyogrio), with its update files applied (`UPDATES=APPLY`) and
each checked to have been: GDAL skips a corrupt one silently. Each object class plays the role the mission's
class table gives it (`s57.DEFAULT_CLASS_ROLES`, overridden by `[map] enc_classes`), whatever geometry it
is charted with: points and lines are buffered by `point_hazard_radius_m` (or the feature's larger RADIUS).
Water is too shallow where it is shallower than the vehicle's transit depth plus the under-keel clearance: a
depth area (DEPARE, DRGARE) whose minimum depth DRVAL1 is under that, or unknown; a point hazard (OBSTRN,
UWTROC, WRECKS) whose sounding VALSOU is under it, or unknown (a wreck of unknown depth is a hazard). A fixed
structure (a pile, a beacon, a light) is a hazard whatever the depth, and so is an unsurveyed area. A
bathymetry raster marks every cell whose shallowest value is under it; a cell the raster has no data for is a
hazard too (unknown depth is not deep water), and reported.

Hazards are burnt into the planning grid and the metric model's collision raster as LAND (a grounding is a
grounding), and kept apart in `GridMap.hazards` so the picture can show what they are."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyogrio
import shapely
from pyproj import CRS, Transformer

from w2l_mission.config import DEPTH_UNITS, ChartSources, LayerRef
from w2l_mission.errors import W2LError, display_path, input_error
from w2l_mission.geo.grid import NO_DEPTH_DATA, POINT_HAZARD, SHALLOW
from w2l_mission.geo.layers import _PYOGRIO_ERRORS, _error, _one_line, _polygonal_part, _reproject
from w2l_mission.geo.rasterize import burn

# What the chart needs to be a chart of the mission's sea: at least one of these roles among its layers.
REQUIRED_ROLES = ("land", "depth_area")
# Which attribute gives a class's depth, by role.
DEPTH_ATTRIBUTE = {"depth_area": "DRVAL1", "point_hazard": "VALSOU"}
# Where each role's geometries go: the chart's land (coastlines burnt as land), its no-surface areas, and the
# hazards by kind (what the picture calls them).
ROLE_TARGET = {"land": "land", "coastline": "land", "no_surface": "no_surface", "depth_area": "shallow",
               "point_hazard": "point_hazards", "hazard": "point_hazards", "unsurveyed": "unsurveyed"}
# Roles whose areas are buffered too: the radius stands for the error of a hazard's charted position.
BUFFERED_AREAS = ("point_hazard", "hazard")
# Aids to navigation that float; a LIGHTS object charted where one of them is is the light on it.
FLOATING_AIDS = frozenset({"BOYCAR", "BOYINB", "BOYISD", "BOYLAT", "BOYSAW", "BOYSPP", "LITFLT", "LITVES"})
SAME_POSITION_M = 5.0
WGS84 = CRS.from_epsg(4326)


@dataclass(frozen=True)
class Chart:
    """The chart's geometries in the grid's CRS, clipped to it, by role; the bathymetry to sample per grid;
    the depth under which water is a hazard."""

    land: tuple
    no_surface: tuple
    shallow: tuple
    point_hazards: tuple
    sources: ChartSources
    hazard_depth_m: float
    source: str           # the mission file, for messages
    unsurveyed: tuple = ()   # areas of unknown depth (UNSARE): hazards, shown as 'no depth data'


def read_chart(sources: ChartSources, transit_depth_m: float, target_crs, clip_box, source: str) -> Chart:
    """Read the mission's ENC cells (the bathymetry is sampled later, per raster: `hazard_cells`)."""
    target_crs = CRS.from_user_input(target_crs)
    hazard_depth = transit_depth_m + sources.under_keel_clearance_m
    roles: dict[str, list] = {target: [] for target in set(ROLE_TARGET.values())}
    for ref in sources.enc:
        for target, geometries in _read_enc(ref, sources, hazard_depth, target_crs, clip_box).items():
            roles[target].extend(geometries)
    return Chart(land=tuple(roles["land"]), no_surface=tuple(roles["no_surface"]), shallow=tuple(roles["shallow"]),
                 point_hazards=tuple(roles["point_hazards"]), unsurveyed=tuple(roles["unsurveyed"]),
                 sources=sources, hazard_depth_m=hazard_depth, source=source)


def update_files(base: Path) -> tuple[list[Path], list[Path]]:
    """(the update files beside a base cell that GDAL's S57 reader applies: `X.001`, `X.002`, ... up to the
    first number missing, either case of the name; those it leaves because a number before them is missing)."""
    numbered = {}
    for path in base.parent.iterdir():
        suffix = path.suffix[1:]
        if path.stem.lower() == base.stem.lower() and len(suffix) == 3 and suffix.isdigit() and suffix != "000":
            numbered[int(suffix)] = path
    applied = []
    while len(applied) + 1 in numbered:
        applied.append(numbered.pop(len(applied) + 1))
    return applied, [numbered[n] for n in sorted(numbered)]


def _dsid(path: Path, updates: str) -> dict | None:
    """The cell's DSID record (DSID_EXPP, DSID_UPDN, DSID_DSNM, ...), read with UPDATES=`updates`; None where
    GDAL cannot read the file as S-57 or it has none."""
    try:
        meta, _, _, values = pyogrio.raw.read(path, layer="DSID", read_geometry=False, UPDATES=updates)
    except _PYOGRIO_ERRORS:
        return None
    if not len(values) or not len(values[0]):
        return None
    return {name: column[0] for name, column in zip(meta["fields"], values)}


def check_updates(ref: LayerRef) -> list[Path]:
    """The base cell's update files, each checked to be the next update of this cell and to have been applied
    (GDAL skips an update it cannot read without a word, and the grid would be the base cell's): one line
    naming the first bad one otherwise."""
    updates, stranded = update_files(ref.path)
    if stranded:
        missing = f"{ref.path.stem}.{len(updates) + 1:03d}"
        raise _error(ref, f"its update file {stranded[0].name} would not be applied: {missing} is missing, and "
                          "updates apply in order; give every update file of the cell, or remove those after "
                          "the gap")
    if not updates:
        return updates
    if _dsid(ref.path, "IGNORE") is None:
        raise _error(ref, "cannot be read as an S-57 ENC cell (no DSID record); give the cell's .000 file")
    fix = "replace it with the update as issued, or remove it and the update files after it"
    for number, path in enumerate(updates, start=1):
        record = _dsid(path, "IGNORE")
        if record is None:
            raise _error(ref, f"its update file {path.name} cannot be read as S-57 (a corrupt or truncated file); "
                              f"{fix}")
        stated = _whole(record.get("DSID_UPDN"))
        if _whole(record.get("DSID_EXPP")) != 2 or stated != number:
            raise _error(ref, f"its update file {path.name} is not update {number} of the cell (it says exchange "
                              f"purpose {record.get('DSID_EXPP')}, update number {stated}); {fix}")
        # DSNM names the base cell (a hydrographic office's updates) or the file itself (GDAL's writer)
        if Path(str(record.get("DSID_DSNM", ""))).stem.lower() != ref.path.stem.lower():
            raise _error(ref, f"its update file {path.name} updates {record.get('DSID_DSNM')}, not "
                              f"{ref.path.name}; {fix}")
    applied = _dsid(ref.path, "APPLY")
    # GDAL sets the cell's update number to that of the last update it applied
    reached = _whole(applied.get("DSID_UPDN")) if applied is not None else None
    if reached != len(updates):
        bad = updates[min(max(reached or 0, 0), len(updates) - 1)]
        raise _error(ref, f"GDAL cannot apply its update file {bad.name} (the cell reads as update "
                          f"{reached if reached is not None else 'none'} of {len(updates)}); {fix}")
    return updates


def _whole(value) -> int | None:
    """A DSID number (GDAL gives some as strings), or None where it is none."""
    try:
        return int(str(value).strip())
    except (TypeError, ValueError):
        return None


def _feature_radius(radius_m: float, count: int, chart_radius=None) -> np.ndarray:
    """Per feature: the mission's radius, or the chart's own RADIUS where it is larger (metres: an ENC's
    lengths are metres)."""
    if chart_radius is None:
        return np.full(count, radius_m)
    given = np.asarray(chart_radius, dtype=float)
    return np.where(np.isfinite(given) & (given > radius_m), given, radius_m)


def _in_role(geometry, role: str, radius: float):
    """A feature's geometry as its role keeps it: areas as charted (or buffered, for the hazards whose radius
    stands for the charted position's error), points and lines buffered; None when nothing is left."""
    if role == "coastline":
        return geometry
    if shapely.get_type_id(geometry) in (shapely.GeometryType.POLYGON, shapely.GeometryType.MULTIPOLYGON):
        area = _polygonal_part(shapely.make_valid(geometry))
        if area is not None and role in BUFFERED_AREAS and radius > 0:
            return area.buffer(radius, quad_segs=8)
        return area
    # a point or a line: an islet, a pile or a mole charted without an area is still there
    return geometry.buffer(radius, quad_segs=8) if radius > 0 else geometry


def _floating_aids(ref: LayerRef, present: set, bbox, target_crs: CRS):
    """The positions of the cell's buoys, light floats and light vessels in the grid's CRS (one MultiPoint),
    or None where it charts none."""
    points = []
    for acronym in sorted(FLOATING_AIDS & present):
        try:
            _, _, wkb, _ = pyogrio.raw.read(ref.path, layer=acronym, columns=[], force_2d=True, bbox=bbox,
                                            UPDATES="APPLY")
        except _PYOGRIO_ERRORS as exc:
            raise _error(ref, f"cannot read its {acronym} layer ({_one_line(exc)})") from None
        if wkb is not None and len(wkb):
            points.extend(g for g in shapely.from_wkb(wkb) if g is not None and not g.is_empty)
    if not points:
        return None
    return shapely.union_all(_reproject(ref, np.array(points, dtype=object), WGS84, target_crs))


def _enc_layers(ref: LayerRef) -> set[str]:
    """The layers (object classes) the cell holds, its update files checked first."""
    if not ref.path.is_file():
        raise _error(ref, "ENC cell not found; check the path (it is relative to the mission file)")
    try:
        present = {str(name) for name, _ in pyogrio.list_layers(ref.path)}
    except _PYOGRIO_ERRORS as exc:
        if any(update_files(ref.path)):
            check_updates(ref)   # a bad update makes GDAL refuse the whole cell: name the update
        raise _error(ref, f"cannot read the file as an S-57 ENC cell ({_one_line(exc)})") from None
    check_updates(ref)
    return present


def _read_enc(ref: LayerRef, sources: ChartSources, hazard_depth: float, target_crs: CRS, clip_box) -> dict:
    present = _enc_layers(ref)
    wanted = {acronym: role for acronym, role in sources.class_roles.items() if role != "ignore"}
    required = sorted(a for a, role in wanted.items() if role in REQUIRED_ROLES)
    if not set(required) & present:
        raise _error(ref, f"holds none of the layers a chart of the sea has ({', '.join(required)}; its layers: "
                          f"{', '.join(sorted(present)) or 'none'}); give an ENC base cell of the mission's "
                          "area, or map its land/depth classes in [map] enc_classes")
    to_target = Transformer.from_crs(target_crs, WGS84, always_xy=True)
    x0, y0, x1, y1 = to_target.transform_bounds(*clip_box, densify_pts=21)
    bbox = (x0 - 0.01, y0 - 0.01, x1 + 0.01, y1 + 0.01)   # degrees: a few hundred metres of pad
    out: dict[str, list] = {target: [] for target in set(ROLE_TARGET.values())}
    read_any = False
    for acronym in sorted(set(wanted) & present):
        role = wanted[acronym]
        kept = _class_geometries(ref, acronym, role, present, bbox, target_crs, sources.point_hazard_radius_m,
                                 hazard_depth)
        if kept is None:
            continue
        read_any = True
        clipped = shapely.clip_by_rect(np.array(kept, dtype=object), *clip_box) if kept else []
        out[ROLE_TARGET[role]].extend(g for g in clipped if g is not None and not g.is_empty)
    if not read_any:
        raise _error(ref, "the ENC cell has no feature inside the mission area; give the cell that charts it "
                          "(its coverage is in its M_COVR layer), or remove it from the mission")
    return out


def _class_geometries(ref: LayerRef, acronym: str, role: str, present: set, bbox, target_crs: CRS, radius: float,
                      hazard_depth: float) -> list | None:
    """One object class's features inside `bbox`, in the grid's CRS, as its role keeps them (the shallow ones
    only, for a depth role); None where the class charts nothing there."""
    attribute = DEPTH_ATTRIBUTE.get(role)
    try:
        fields = set(pyogrio.read_info(ref.path, layer=acronym, UPDATES="APPLY")["fields"])
        columns = [c for c in (attribute, "RADIUS") if c and c in fields]
        meta, _, wkb, values = pyogrio.raw.read(ref.path, layer=acronym, columns=columns, force_2d=True,
                                                bbox=bbox, UPDATES="APPLY")
    except _PYOGRIO_ERRORS as exc:
        raise _error(ref, f"cannot read its {acronym} layer ({_one_line(exc)})") from None
    if attribute and attribute not in fields:
        raise _error(ref, f"its {acronym} layer has no {attribute} attribute, so its depths are unknown; "
                          f"give it another role in [map] enc_classes")
    columns = dict(zip(meta["fields"], values))
    geometries = shapely.from_wkb(wkb) if len(wkb) else np.array([], dtype=object)
    keep = np.array([g is not None and not g.is_empty for g in geometries], dtype=bool)
    if not keep.any():
        return None
    radii = _feature_radius(radius, len(geometries), columns.get("RADIUS"))[keep]
    geometries = _reproject(ref, geometries[keep], WGS84, target_crs)
    if attribute:
        depth = np.asarray(columns[attribute], dtype=float)[keep]
        # unknown depth (a null DRVAL1 or VALSOU) is a hazard: never assume the water is deep
        shallow = ~(depth >= hazard_depth)
        geometries, radii = geometries[shallow], radii[shallow]
    if acronym == "LIGHTS":
        # a light on a buoy floats with it (buoys are not hazards: a channel's would close it); a light on
        # a structure stands where the structure is charted
        afloat = _floating_aids(ref, present, bbox, target_crs)
        if afloat is not None:
            fixed = shapely.distance(geometries, afloat) > SAME_POSITION_M
            geometries, radii = geometries[fixed], radii[fixed]
    kept = [_in_role(g, role, r) for g, r in zip(geometries, radii)]
    return [g for g in kept if g is not None and not g.is_empty]


def hazard_cells(spec, chart: Chart) -> np.ndarray:
    """int8 (H, W) on `spec` (the grid or the finer collision raster): SHALLOW, POINT_HAZARD, NO_DEPTH_DATA or 0.

    Point hazards win over shallow areas in the picture (they are what a mariner looks for); both block."""
    kinds = np.zeros((spec.height, spec.width), dtype=np.int8)
    if chart.sources.depth is not None:
        shallow, missing = depth_masks(spec, chart)
        kinds[missing] = NO_DEPTH_DATA
        kinds[shallow] = SHALLOW
    kinds[burn(spec, chart.unsurveyed)] = NO_DEPTH_DATA
    kinds[burn(spec, chart.shallow)] = SHALLOW
    kinds[burn(spec, chart.point_hazards)] = POINT_HAZARD
    return kinds


# The units a raster's metadata may name (GDAL's band unit type, a vertical CRS's axis unit), by the unit's
# key of `config.DEPTH_UNITS`; the US survey foot is its own (1200/3937 m), read as "ft" if the mission says so.
UNIT_NAMES = {"m": "m", "metre": "m", "meter": "m", "metres": "m", "meters": "m",
              "ft": "ft", "foot": "ft", "feet": "ft", "international foot": "ft", "foot (international)": "ft",
              "us survey foot": "ftUS", "ftus": "ftUS", "us_survey_foot": "ftUS", "foot_us": "ftUS", "us-ft": "ftUS",
              "fathom": "fathom", "fathoms": "fathom", "fm": "fathom"}
METRES_PER_UNIT = {**DEPTH_UNITS, "ftUS": 1200.0 / 3937.0}
# No sea is deeper (the Challenger Deep, 10,935 m), no coast higher than this: a raster of unstated unit with
# values beyond it is not in metres (or its no-data value is not declared).
DEEPEST_SEA_M = 11_000.0


def crs_label(crs: CRS) -> str:
    """A CRS as a user reads it: EPSG:4326, or its name; never its WKT."""
    epsg = crs.to_epsg()
    return f"EPSG:{epsg}" if epsg else crs.name


def _lonlat_span(box) -> str:
    return f"lon {box[0]:.4f}..{box[2]:.4f}, lat {box[1]:.4f}..{box[3]:.4f}"


def _unit_key(name: str) -> str | None:
    return UNIT_NAMES.get(" ".join(name.strip().lower().split())) if name and name.strip() else None


def depth_unit(chart: Chart, src, raster_crs: CRS) -> tuple[float, str | None]:
    """(metres per unit of the raster's values, the unit as stated or None): the mission's `units`, checked
    against the raster's own where it names one (band 1's unit type, or its vertical CRS's axis); metres
    where neither says (a raster in projected feet must say)."""
    found, where = None, ""
    band_unit = (src.units or ("",))[0] or ""
    if band_unit.strip():
        found, where = _unit_key(band_unit), f"its band unit {band_unit!r}"
        if found is None:
            raise _depth_error(chart, f"says its values are in {band_unit!r}, which is none of m, ft, fathom; convert "
                                      "the raster to one of them")
    elif raster_crs.is_compound and raster_crs.sub_crs_list[1].axis_info:
        unit = raster_crs.sub_crs_list[1].axis_info[0].unit_name
        found, where = _unit_key(unit), f"its vertical CRS {crs_label(raster_crs.sub_crs_list[1])} in {unit}"
    stated = chart.sources.depth_units
    if stated is not None and found is not None and stated != found.removesuffix("US"):
        raise _depth_error(chart, f"is in {found.removesuffix('US')} by {where}, but map.depth.units = \"{stated}\"; "
                                  "remove units (the raster says), or correct the raster's metadata")
    if found is not None:
        return METRES_PER_UNIT[found], found
    if stated is not None:
        return METRES_PER_UNIT[stated], stated
    horizontal = raster_crs.sub_crs_list[0] if raster_crs.is_compound else raster_crs
    axis_units = {axis.unit_name.lower() for axis in horizontal.axis_info}
    if any("foot" in unit or "feet" in unit for unit in axis_units):
        raise _depth_error(chart, f"is in a CRS of feet ({crs_label(horizontal)}) and does not say the unit of its "
                                  "values: give map.depth.units = \"ft\" or \"m\"")
    return 1.0, None


def _depth_error(chart: Chart, message: str) -> W2LError:
    return input_error(chart.source or None, "map.depth", f"{display_path(chart.sources.depth.path)} {message}")


def depth_masks(spec, chart: Chart) -> tuple[np.ndarray, np.ndarray]:
    """(shallow, no data) bool (H, W) on `spec` from the bathymetry raster: a cell is shallow where its
    shallowest value is under the hazard depth, and without data where any part of it has none."""
    import rasterio
    from rasterio.warp import Resampling, reproject

    path = chart.sources.depth.path
    if not path.is_file():
        raise _depth_error(chart, "not found; give the path of the bathymetry GeoTIFF relative to the mission file")
    data, transform, src_crs, metres_per_unit, said = _depth_window(spec, chart)
    depth = _depths_m(chart, data, metres_per_unit, said)
    dst_crs = rasterio.crs.CRS.from_wkt(spec.crs.to_wkt())
    valid = np.isfinite(depth).astype(np.uint8)
    shallowest = np.full((spec.height, spec.width), np.nan)
    covered = np.full((spec.height, spec.width), 2, dtype=np.uint8)
    # min: a grid cell is as shallow as its shallowest part, and has no data where any part has none
    reproject(depth, shallowest, src_transform=transform, src_crs=src_crs, src_nodata=np.nan,
              dst_transform=spec.transform, dst_crs=dst_crs, dst_nodata=np.nan, resampling=Resampling.min)
    reproject(valid, covered, src_transform=transform, src_crs=src_crs, dst_transform=spec.transform,
              dst_crs=dst_crs, dst_nodata=2, resampling=Resampling.min)
    missing = (covered != 1) | ~np.isfinite(shallowest)
    shallow = ~missing & (shallowest < chart.hazard_depth_m)
    return shallow, missing


def _depth_window(spec, chart: Chart):
    """The raster's values over the mission (a masked array), their transform and CRS, the metres per unit and
    the unit as stated (`depth_unit`); the raster checked to have a CRS and to cover the mission."""
    import rasterio
    from rasterio.errors import RasterioError
    from rasterio.windows import Window, from_bounds

    try:
        with rasterio.open(chart.sources.depth.path) as src:
            if src.crs is None:
                raise _depth_error(chart, "has no CRS, so its cells cannot be placed; write one into it")
            raster_crs = CRS.from_wkt(src.crs.to_wkt())
            horizontal = raster_crs.sub_crs_list[0] if raster_crs.is_compound else raster_crs
            box = Transformer.from_crs(spec.crs, horizontal, always_xy=True).transform_bounds(*spec.box,
                                                                                            densify_pts=21)
            b = src.bounds
            if not (b.left <= box[0] and b.bottom <= box[1] and b.right >= box[2] and b.top >= box[3]):
                raster_box = Transformer.from_crs(horizontal, WGS84, always_xy=True).transform_bounds(
                    b.left, b.bottom, b.right, b.top, densify_pts=21)
                grid_box = Transformer.from_crs(spec.crs, WGS84, always_xy=True).transform_bounds(*spec.box,
                                                                                                densify_pts=21)
                raise _depth_error(chart, f"does not cover the mission: it spans {_lonlat_span(raster_box)} (its "
                                          f"CRS {crs_label(raster_crs)}), the mission's grid "
                                          f"{_lonlat_span(grid_box)}; give a raster over the whole mission area, "
                                          "or smaller bounds")
            metres_per_unit, said = depth_unit(chart, src, raster_crs)
            # read only the mission's part of the raster (a GEBCO tile is large), a pixel of margin round it
            w = from_bounds(*box, transform=src.transform)
            col0, row0 = math.floor(w.col_off) - 1, math.floor(w.row_off) - 1
            window = Window(col0, row0, math.ceil(w.col_off + w.width) + 1 - col0,
                            math.ceil(w.row_off + w.height) + 1 - row0).intersection(Window(0, 0, src.width, src.height))
            data = src.read(1, window=window, masked=True)
            return data, src.window_transform(window), src.crs, metres_per_unit, said
    except RasterioError as exc:
        raise _depth_error(chart, f"cannot be read as a raster ({_one_line(exc)})") from None


def _depths_m(chart: Chart, data, metres_per_unit: float, said: str | None) -> np.ndarray:
    """The raster's values as depths in metres, positive down (NaN where it has no data); a unit or a sign
    the values contradict is an error."""
    depth = np.ma.filled(data.astype(np.float64), np.nan)
    if said is None and np.isfinite(depth).any() and np.nanmax(np.abs(depth)) > DEEPEST_SEA_M:
        raise _depth_error(chart, f"states no unit, and its values ({np.nanmin(depth):.0f}..{np.nanmax(depth):.0f}) "
                                  f"are beyond any sea's depth in metres ({DEEPEST_SEA_M:,.0f} m); give map.depth."
                                  "units = \"ft\" or \"fathom\", or declare the raster's no-data value")
    depth *= metres_per_unit
    if chart.sources.depth_positive == "up":
        depth = -depth
    if np.isfinite(depth).any() and np.nanmax(depth) <= 0:
        # a sea with no water anywhere: the sign is stated wrong (elevations read as depths, or the reverse)
        stated, other = chart.sources.depth_positive, {"down": "up", "up": "down"}[chart.sources.depth_positive]
        raise _depth_error(chart, f"read with positive = \"{stated}\" puts every cell of the mission at or above "
                                  f"the surface (depths {np.nanmin(depth):g}..{np.nanmax(depth):g} m); the raster "
                                  f"likely holds {'elevations' if stated == 'down' else 'depths'}: give positive = "
                                  f"\"{other}\"")
    return depth


def no_depth_note(grid, kinds: np.ndarray, chart: Chart) -> str:
    """The report of the water cells the bathymetry has no data for ('' when none; an unsurveyed area of the
    chart is no fault of the raster's)."""
    if chart.sources.depth is None:
        return ""
    missing = (kinds == NO_DEPTH_DATA) & ~burn(grid, chart.unsurveyed)
    count = int(missing.sum())
    if not count:
        return ""
    row, col = (int(v[0]) for v in np.nonzero(missing))
    lon, lat = grid.cell_to_lonlat(row, col)
    return (f"{display_path(chart.sources.depth.path)} (map.depth) has no data under {count:,} cell(s) of the grid "
            f"that are not land ({100 * count / missing.size:.1f} %, e.g. at lon {float(lon):.5f}, lat "
            f"{float(lat):.5f}); they are planned as grounding hazards (unknown depth), shown as "
            "'no depth data' in grid.png")
