"""The map as a mariner reads it (docs/DESIGN.md §2.4): S-57 ENC cells and a bathymetry raster, turned into
the same roles as the vector layers (land, no-surface) plus grounding hazards, which block like land.

An ENC cell is read through GDAL's S57 driver (pyogrio). Each object class plays the role the mission's
class table gives it (`geo.s57.DEFAULT_CLASS_ROLES`, overridden by `[map] enc_classes`). Water is too
shallow where it is shallower than the vehicle's transit depth plus the under-keel clearance: a depth area
(DEPARE, DRGARE) whose minimum depth DRVAL1 is under that, or unknown; a point hazard (OBSTRN, UWTROC,
WRECKS) whose sounding VALSOU is under it, or unknown (a wreck of unknown depth is a hazard), buffered by
`point_hazard_radius_m`. A bathymetry raster marks every cell whose shallowest value is under it; a cell
the raster has no data for is a hazard too (unknown depth is not deep water), and reported.

Hazards are burnt into the planning grid and the metric model's collision raster as LAND (a grounding is a
grounding), and kept apart in `GridMap.hazards` so the picture can show what they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pyogrio
import shapely
from pyproj import CRS, Transformer

from w2l_mission.config import ChartSources, LayerRef, display_path
from w2l_mission.errors import W2LError, input_error
from w2l_mission.geo.grid import LAND, NO_DEPTH_DATA, POINT_HAZARD, SHALLOW
from w2l_mission.geo.layers import _PYOGRIO_ERRORS, _error, _one_line, _polygonal_part, _reproject

# What the chart needs to be a chart of the mission's sea: at least one of these roles among its layers.
REQUIRED_ROLES = ("land", "depth_area")
# Which attribute gives a class's depth, by role.
DEPTH_ATTRIBUTE = {"depth_area": "DRVAL1", "point_hazard": "VALSOU"}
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


def read_chart(sources: ChartSources, transit_depth_m: float, target_crs, clip_box, source: str) -> Chart:
    """Read the mission's ENC cells (the bathymetry is sampled later, per raster: `hazard_cells`)."""
    target_crs = CRS.from_user_input(target_crs)
    hazard_depth = transit_depth_m + sources.under_keel_clearance_m
    roles: dict[str, list] = {"land": [], "coastline": [], "no_surface": [], "shallow": [], "point_hazards": []}
    for ref in sources.enc:
        for role, geometries in _read_enc(ref, sources, hazard_depth, target_crs, clip_box).items():
            roles[role].extend(geometries)
    return Chart(land=tuple(roles["land"] + roles["coastline"]), no_surface=tuple(roles["no_surface"]),
                 shallow=tuple(roles["shallow"]), point_hazards=tuple(roles["point_hazards"]), sources=sources,
                 hazard_depth_m=hazard_depth, source=source)


def _read_enc(ref: LayerRef, sources: ChartSources, hazard_depth: float, target_crs: CRS, clip_box) -> dict:
    if not ref.path.is_file():
        raise _error(ref, "ENC cell not found; check the path (it is relative to the mission file)")
    try:
        present = {str(name) for name, _ in pyogrio.list_layers(ref.path)}
    except _PYOGRIO_ERRORS as exc:
        raise _error(ref, f"cannot read the file as an S-57 ENC cell ({_one_line(exc)})") from None
    wanted = {acronym: role for acronym, role in sources.class_roles.items() if role != "ignore"}
    required = sorted(a for a, role in wanted.items() if role in REQUIRED_ROLES)
    if not set(required) & present:
        raise _error(ref, f"holds none of the layers a chart of the sea has ({', '.join(required)}; its layers: "
                          f"{', '.join(sorted(present)) or 'none'}); give an ENC base cell of the mission's "
                          "area, or map its land/depth classes in [map] enc_classes")
    to_target = Transformer.from_crs(target_crs, WGS84, always_xy=True)
    x0, y0, x1, y1 = to_target.transform_bounds(*clip_box, densify_pts=21)
    bbox = (x0 - 0.01, y0 - 0.01, x1 + 0.01, y1 + 0.01)   # degrees: a few hundred metres of pad
    radius = sources.point_hazard_radius_m
    out: dict[str, list] = {"land": [], "coastline": [], "no_surface": [], "shallow": [], "point_hazards": []}
    read_any = False
    for acronym in sorted(set(wanted) & present):
        role = wanted[acronym]
        attribute = DEPTH_ATTRIBUTE.get(role)
        try:
            meta, _, wkb, values = pyogrio.raw.read(ref.path, layer=acronym, columns=[attribute] if attribute else [],
                                                    force_2d=True, bbox=bbox)
        except _PYOGRIO_ERRORS as exc:
            raise _error(ref, f"cannot read its {acronym} layer ({_one_line(exc)})") from None
        if attribute and attribute not in meta["fields"]:
            raise _error(ref, f"its {acronym} layer has no {attribute} attribute, so its depths are unknown; "
                              f"give it another role in [map] enc_classes")
        geometries = shapely.from_wkb(wkb) if len(wkb) else np.array([], dtype=object)
        keep = np.array([g is not None and not g.is_empty for g in geometries], dtype=bool)
        geometries = geometries[keep] if len(geometries) else geometries
        if not len(geometries):
            continue
        read_any = True
        geometries = _reproject(ref, geometries, WGS84, target_crs)
        if attribute:
            depth = np.asarray(values[0], dtype=float)[keep]
            # unknown depth (a null DRVAL1 or VALSOU) is a hazard: never assume the water is deep
            geometries = geometries[~(depth >= hazard_depth)]
        if role == "point_hazard" and radius > 0:
            # an area hazard (a foul area) is buffered too: the radius stands for the charted position's error
            geometries = shapely.buffer(geometries, radius, quad_segs=8)
        elif role == "no_surface":
            # an anchorage may be charted as a point: it gets the radius; areas stay as charted
            geometries = np.array([_polygonal_part(g) or (g.buffer(radius, quad_segs=8) if radius > 0 else g)
                                   for g in geometries], dtype=object)
        elif role in ("land", "depth_area"):
            geometries = np.array([_polygonal_part(shapely.make_valid(g)) for g in geometries], dtype=object)
            geometries = geometries[np.array([g is not None for g in geometries], dtype=bool)]
        clipped = shapely.clip_by_rect(geometries, *clip_box) if len(geometries) else geometries
        clipped = [g for g in clipped if g is not None and not g.is_empty]
        target = {"depth_area": "shallow", "point_hazard": "point_hazards"}.get(role, role)
        out[target].extend(clipped)
    if not read_any:
        raise _error(ref, "the ENC cell has no feature inside the mission area; give the cell that charts it "
                          "(its coverage is in its M_COVR layer), or remove it from the mission")
    return out


def hazard_cells(spec, chart: Chart) -> np.ndarray:
    """int8 (H, W) on `spec` (the grid or the finer collision raster): SHALLOW, POINT_HAZARD, NO_DEPTH_DATA or 0.

    Point hazards win over shallow areas in the picture (they are what a mariner looks for); both block."""
    from w2l_mission.geo.rasterize import burn

    kinds = np.zeros((spec.height, spec.width), dtype=np.int8)
    if chart.sources.depth is not None:
        shallow, missing = depth_masks(spec, chart)
        kinds[missing] = NO_DEPTH_DATA
        kinds[shallow] = SHALLOW
    kinds[burn(spec, chart.shallow)] = SHALLOW
    kinds[burn(spec, chart.point_hazards)] = POINT_HAZARD
    return kinds


def apply_hazards(classes: np.ndarray, kinds: np.ndarray) -> np.ndarray:
    """Block the hazard cells in `classes` (in place) and return the kinds left where there is no land
    already: a grounding hazard is a grounding, whatever the cell was."""
    kinds = np.where(classes == LAND, 0, kinds).astype(np.int8)
    classes[kinds != 0] = LAND
    return kinds


def _depth_error(chart: Chart, message: str) -> W2LError:
    return input_error(chart.source or None, "map.depth", f"{display_path(chart.sources.depth.path)} {message}")


def depth_masks(spec, chart: Chart) -> tuple[np.ndarray, np.ndarray]:
    """(shallow, no data) bool (H, W) on `spec` from the bathymetry raster: a cell is shallow where its
    shallowest value is under the hazard depth, and without data where any part of it has none."""
    import rasterio
    from rasterio.errors import RasterioError
    from rasterio.warp import Resampling, reproject
    from rasterio.windows import Window, from_bounds

    path = chart.sources.depth.path
    if not path.is_file():
        raise _depth_error(chart, "not found; give the path of the bathymetry GeoTIFF relative to the mission file")
    dst_crs = rasterio.crs.CRS.from_wkt(spec.crs.to_wkt())
    try:
        with rasterio.open(path) as src:
            if src.crs is None:
                raise _depth_error(chart, "has no CRS, so its cells cannot be placed; write one into it")
            box = Transformer.from_crs(spec.crs, CRS.from_wkt(src.crs.to_wkt()), always_xy=True).transform_bounds(
                *spec.box, densify_pts=21)
            b = src.bounds
            if not (b.left <= box[0] and b.bottom <= box[1] and b.right >= box[2] and b.top >= box[3]):
                raise _depth_error(chart, f"does not cover the mission: it spans x {b.left:.6g}..{b.right:.6g}, y "
                                          f"{b.bottom:.6g}..{b.top:.6g} in {src.crs.to_string()}, the mission's grid "
                                          f"x {box[0]:.6g}..{box[2]:.6g}, y {box[1]:.6g}..{box[3]:.6g}; give a "
                                          "raster over the whole mission area, or smaller bounds")
            # read only the mission's part of the raster (a GEBCO tile is large), a pixel of margin round it
            w = from_bounds(*box, transform=src.transform)
            col0, row0 = math.floor(w.col_off) - 1, math.floor(w.row_off) - 1
            window = Window(col0, row0, math.ceil(w.col_off + w.width) + 1 - col0,
                            math.ceil(w.row_off + w.height) + 1 - row0).intersection(Window(0, 0, src.width, src.height))
            data = src.read(1, window=window, masked=True)
            transform, src_crs = src.window_transform(window), src.crs
    except RasterioError as exc:
        raise _depth_error(chart, f"cannot be read as a raster ({_one_line(exc)})") from None
    depth = np.ma.filled(data.astype(np.float64), np.nan)
    if chart.sources.depth_positive == "up":
        depth = -depth
    if np.isfinite(depth).any() and np.nanmax(depth) <= 0:
        # a sea with no water anywhere: the sign is stated wrong (elevations read as depths, or the reverse)
        stated, other = chart.sources.depth_positive, {"down": "up", "up": "down"}[chart.sources.depth_positive]
        raise _depth_error(chart, f"read with positive = \"{stated}\" puts every cell of the mission at or above "
                                  f"the surface (depths {np.nanmin(depth):g}..{np.nanmax(depth):g} m); the raster "
                                  f"likely holds {'elevations' if stated == 'down' else 'depths'}: give positive = "
                                  f"\"{other}\"")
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


def no_depth_note(grid, kinds: np.ndarray, chart: Chart) -> str:
    """The report of the water cells the bathymetry has no data for ('' when none)."""
    missing = kinds == NO_DEPTH_DATA
    count = int(missing.sum())
    if not count:
        return ""
    row, col = (int(v[0]) for v in np.nonzero(missing))
    lon, lat = grid.cell_to_lonlat(row, col)
    return (f"{display_path(chart.sources.depth.path)} (map.depth) has no data under {count:,} cell(s) of the grid "
            f"that are not land ({100 * count / missing.size:.1f} %, e.g. at lon {float(lon):.5f}, lat "
            f"{float(lat):.5f}); they are planned as grounding hazards (unknown depth), shown as "
            "'no depth data' in grid.png")
