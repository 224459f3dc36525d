"""Reading the mission's vector map layers (docs/DESIGN.md, "Architecture": geo.layers): read, check, repair, reproject,
clip.

Formats: GeoJSON, Shapefile (also zipped), GeoPackage, KML/KMZ and FlatGeobuf, all through pyogrio (GDAL) and
shapely; geopandas is not needed. Each layer has a role: `land` and `no_surface` are areas (polygons),
`path` is the user's route (one line).

What can go wrong in a user's file is an error naming the file and the mission field: missing or unreadable
file, no features, no CRS where one is needed, points or lines where areas are needed. What can be fixed
without guessing is fixed and reported as a note: invalid polygons (self-intersections, from digitizing
by hand) are repaired with `shapely.make_valid`.

A layer given for a role must contribute to the grid. One that lies wholly outside it is an error, not a
note: a coastline with a wrong CRS, swapped lon/lat or the wrong hemisphere would otherwise vanish and the
mission would be planned across land. The error says where the layer is (in the mission's CRS) and the
likely cause.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pyogrio
import pyogrio.errors
import shapely
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError

from w2l_mission.config import LayerRef
from w2l_mission.errors import W2LError, display_path, input_error
from w2l_mission.resources import not_a_regular_file

# Extensions pyogrio/GDAL read for us, by driver. `.zip` is a zipped Shapefile (GDAL's /vsizip/).
FORMATS = {
    ".geojson": "GeoJSON", ".json": "GeoJSON", ".shp": "Shapefile", ".zip": "zipped Shapefile",
    ".gpkg": "GeoPackage", ".kml": "KML", ".kmz": "KMZ", ".fgb": "FlatGeobuf",
}
ROLE_LABELS = {"land": "land", "no_surface": "no-surface", "path": "path"}

_POLYGONAL = {shapely.GeometryType.POLYGON, shapely.GeometryType.MULTIPOLYGON}
_LINEAR = {shapely.GeometryType.LINESTRING, shapely.GeometryType.MULTILINESTRING}
_PYOGRIO_ERRORS = (
    pyogrio.errors.DataSourceError, pyogrio.errors.DataLayerError, pyogrio.errors.GeometryError,
    pyogrio.errors.FieldError, pyogrio.errors.FeatureError, pyogrio.errors.CRSError,
)


@dataclass(frozen=True)
class Layer:
    """One area layer ready to rasterize: polygons in the grid's CRS, clipped to the grid, and what was done."""

    ref: LayerRef
    role: str
    geometries: np.ndarray          # shapely (Multi)Polygons, object array
    source_crs: str
    features_read: int
    notes: tuple[str, ...]


def _error(ref: LayerRef, message: str) -> W2LError:
    return input_error(display_path(ref.path), ref.where or None, message)


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())


def _check_file(ref: LayerRef) -> None:
    path = ref.path
    problem = not_a_regular_file(path)
    if problem == "does not exist":
        raise _error(ref, "layer file not found; check the path (it is relative to the mission file)")
    if path.is_dir():
        raise _error(ref, "is a folder; give the layer file itself (e.g. coast.shp or coast.gpkg)")
    if problem:
        raise _error(ref, f"{problem}; give the layer file itself (e.g. coast.shp or coast.gpkg)")
    if path.suffix.lower() not in FORMATS:
        kinds = ", ".join(f"{ext} ({name})" for ext, name in FORMATS.items())
        raise _error(ref, f"unsupported file type {path.suffix or '(no extension)'!r}; supported: {kinds}")
    needs = {".kml": ("KML", "LIBKML"), ".kmz": ("LIBKML",)}.get(path.suffix.lower())
    if needs and not set(needs) & set(pyogrio.list_drivers()):
        raise _error(ref, f"this GDAL ({pyogrio.__gdal_version_string__}) has no {' or '.join(needs)} driver; "
                          "convert the file to GeoJSON or GeoPackage (e.g. with ogr2ogr or QGIS)")


def _layer_name(ref: LayerRef) -> str | None:
    """The layer to read: the one named in the mission, or the file's only layer."""
    try:
        layers = pyogrio.list_layers(ref.path)
    except _PYOGRIO_ERRORS as exc:
        raise _error(ref, f"cannot read the file as {FORMATS[ref.path.suffix.lower()]} ({_one_line(exc)})") from None
    names = [str(name) for name, _ in layers]
    if ref.layer is not None:
        if ref.layer not in names:
            raise _error(ref, f"has no layer {ref.layer!r}; its layers are: {', '.join(names) or '(none)'}")
        return ref.layer
    if not names:
        raise _error(ref, "the file holds no layer")
    if len(names) > 1:
        raise _error(ref, f"holds {len(names)} layers ({', '.join(names)}); pick one with "
                          f"{{path = \"{ref.path.name}\", layer = \"{names[0]}\"}}")
    return None


def _source_crs(ref: LayerRef, file_crs: str | None) -> CRS:
    stated = CRS.from_user_input(ref.crs) if ref.crs else None
    if file_crs is None:
        if stated is None:
            hint = " (its .prj file is missing)" if ref.path.suffix.lower() == ".shp" else ""
            raise _error(ref, f"the layer has no CRS{hint}, so its coordinates cannot be placed on the grid; "
                              f"add one to the file or give the layer as {{path = \"{ref.path.name}\", "
                              "crs = \"EPSG:...\"}")
        return stated
    try:
        crs = CRS.from_user_input(file_crs)
    except CRSError:
        raise _error(ref, f"the layer's CRS is not understood ({file_crs[:60]}...)") from None
    if stated is not None and not crs.equals(stated, ignore_axis_order=True):
        raise _error(ref, f"crs = {ref.crs!r} is given in the mission, but the file says {crs.to_string()}; "
                          "remove crs from the mission (it is only for files without one)")
    return crs


def _read(ref: LayerRef, target_crs: CRS, clip_box: tuple[float, float, float, float] | None):
    """(geometries, fids, source CRS, features in the file, the file's bounds or None when it holds no
    geometry, notes): the raw read, filtered to the grid's box; every vertex a number."""
    _check_file(ref)
    layer = _layer_name(ref)
    # GDAL's complaints come as Python warnings (4 lines each, before our one): kept, and said in our words.
    with warnings.catch_warnings(record=True) as complaints:
        warnings.simplefilter("always")
        geometries, fids, source_crs, total, bounds = _read_features(ref, layer, target_crs, clip_box)
    said = list(dict.fromkeys(" ".join(str(w.message).split()) for w in complaints))
    if any("Unsupported geometry type" in text for text in said):
        if all(g is None for g in geometries):
            raise _error(ref, f"GDAL cannot read the geometry type of its {total} feature(s) (a GeoJSON \"LinearRing\" "
                              "is no GeoJSON type); give Polygons (a ring's coordinates inside one more pair of "
                              "brackets) or MultiPolygons")
    notes = tuple(f"{display_path(ref.path)}: GDAL: {text}" for text in said)
    coordinates, index = shapely.get_coordinates(geometries, return_index=True)
    not_numbers = ~np.isfinite(coordinates).all(axis=1)
    if not_numbers.any():
        first = int(np.argmax(not_numbers))
        raise _error(ref, f"feature {fids[index[first]]} has a vertex that is not a number "
                          f"({', '.join(f'{v:g}' for v in coordinates[first])}: NaN or infinity); fix or remove that "
                          "vertex")
    return geometries, fids, source_crs, total, bounds, notes


def _read_features(ref: LayerRef, layer: str | None, target_crs: CRS, clip_box):
    try:
        info = pyogrio.read_info(ref.path, layer=layer, force_feature_count=True, force_total_bounds=True)
    except _PYOGRIO_ERRORS as exc:
        raise _error(ref, f"cannot read the layer ({_one_line(exc)})") from None
    if info["features"] == 0:
        raise _error(ref, "the layer has no features; give a layer with at least one geometry")
    source_crs = _source_crs(ref, info["crs"])
    bbox = None
    if clip_box is not None:
        # Read only features near the grid (a coastline layer may be the whole world); the grid box's image
        # in the layer's CRS is curved, so densify its edges and pad it.
        to_source = Transformer.from_crs(target_crs, source_crs, always_xy=True)
        x0, y0, x1, y1 = to_source.transform_bounds(*clip_box, densify_pts=21)
        pad_x, pad_y = 0.05 * (x1 - x0), 0.05 * (y1 - y0)
        bbox = (x0 - pad_x, y0 - pad_y, x1 + pad_x, y1 + pad_y)
    try:
        _, fids, wkb, _ = pyogrio.raw.read(ref.path, layer=layer, columns=[], force_2d=True, bbox=bbox,
                                           return_fids=True)
        geometries = shapely.from_wkb(wkb)
    except (*_PYOGRIO_ERRORS, shapely.errors.GEOSException) as exc:
        raise _error(ref, f"cannot read the layer's features ({_one_line(exc)})") from None
    bounds = info.get("total_bounds")
    if bounds is not None and not np.isfinite(np.asarray(bounds, dtype=float)).all():
        bounds = None
    return geometries, np.asarray(fids), source_crs, int(info["features"]), bounds


def _type_name(geometry) -> str:
    return geometry.geom_type if geometry is not None else "empty geometry"


def _polygonal_part(geometry):
    """The polygons of a geometry (collection), or None: what an area layer keeps of a repaired feature."""
    if geometry is None or geometry.is_empty:
        return None
    if shapely.get_type_id(geometry) in _POLYGONAL:
        return geometry
    parts = [p for p in shapely.get_parts(geometry) if shapely.get_type_id(p) in _POLYGONAL]
    return shapely.union_all(parts) if parts else None


def _reproject(ref: LayerRef, geometries: np.ndarray, source_crs: CRS, target_crs: CRS) -> np.ndarray:
    if source_crs.equals(target_crs, ignore_axis_order=True):
        return geometries
    transformer = Transformer.from_crs(source_crs, target_crs, always_xy=True)
    out = shapely.transform(geometries, lambda x, y: transformer.transform(x, y), interleaved=False)
    coords = shapely.get_coordinates(out)
    if len(coords) and not np.isfinite(coords).all():
        raise _error(ref, f"some coordinates cannot be projected from {source_crs.to_string()} to "
                          f"{target_crs.to_string()}; check the layer's CRS (lon/lat swapped?)")
    return out


def read_area_layer(ref: LayerRef, role: str, target_crs, clip_box=None) -> Layer:
    """Read an area layer (`land` or `no_surface`) as valid polygons in `target_crs`, clipped to `clip_box`.

    `clip_box` is (x_min, y_min, x_max, y_max) in `target_crs` (the grid's extent), or None for no clip.
    """
    if role not in ("land", "no_surface"):
        raise ValueError(f"not an area role: {role}")
    target_crs = CRS.from_user_input(target_crs)
    label = ROLE_LABELS[role]
    geometries, fids, source_crs, total, file_bounds, gdal_notes = _read(ref, target_crs, clip_box)
    notes: list[str] = list(gdal_notes)
    where = f"{display_path(ref.path)} ({ref.where})" if ref.where else display_path(ref.path)

    present = np.array([g is not None and not g.is_empty for g in geometries], dtype=bool)
    if (~present).any():
        notes.append(f"{where}: skipped {int((~present).sum())} feature(s) without geometry")
    geometries, fids = geometries[present], fids[present]

    # Areas only: a point or a line has no inside to rasterize, and guessing a buffer would be silent.
    for geometry, fid in zip(geometries, fids):
        type_id = shapely.get_type_id(geometry)
        kinds = {type_id} if type_id != shapely.GeometryType.GEOMETRYCOLLECTION else {
            shapely.get_type_id(p) for p in shapely.get_parts(geometry)}
        if not kinds <= _POLYGONAL:
            raise _error(ref, f"feature {fid} is a {_type_name(geometry)}, but a {label} layer needs areas "
                              "(Polygon or MultiPolygon); buffer points or lines into polygons first")

    invalid = ~shapely.is_valid(geometries)
    if invalid.any():
        reasons = shapely.is_valid_reason(geometries[invalid])
        repaired = shapely.make_valid(geometries[invalid])
        geometries = geometries.copy()
        geometries[invalid] = [_polygonal_part(g) for g in repaired]
        examples = "; ".join(f"feature {fid}: {reason}" for fid, reason in zip(fids[invalid][:3], reasons[:3]))
        more = f" and {int(invalid.sum()) - 3} more" if invalid.sum() > 3 else ""
        notes.append(f"{where}: repaired {int(invalid.sum())} invalid polygon(s) with make_valid ({examples}{more})")
        keep = np.array([g is not None for g in geometries], dtype=bool)
        geometries, fids = geometries[keep], fids[keep]

    geometries = _reproject(ref, geometries, source_crs, target_crs)
    if clip_box is not None and len(geometries):
        clipped = shapely.clip_by_rect(geometries, *clip_box)
        # Clipping can leave slivers of lower dimension on the box's edge; keep the areas.
        clipped = np.array([_polygonal_part(g) for g in clipped], dtype=object)
        keep = np.array([g is not None for g in clipped], dtype=bool)
        geometries = clipped[keep]
    if len(geometries) == 0:
        raise _error(ref, _outside_message(label, total, file_bounds, source_crs, target_crs, clip_box))
    return Layer(ref=ref, role=role, geometries=np.asarray(geometries, dtype=object),
                 source_crs=source_crs.to_string(), features_read=total, notes=tuple(notes))


def _span(box, unit: str) -> str:
    x0, y0, x1, y1 = box
    digits = 0 if unit == "m" else 4
    return f"x {x0:.{digits}f}..{x1:.{digits}f}, y {y0:.{digits}f}..{y1:.{digits}f}"


def _intersects(a, b) -> bool:
    return a[0] <= b[2] and b[0] <= a[2] and a[1] <= b[3] and b[1] <= a[3]


def _likely_cause(bounds, source_crs: CRS, grid_in_source) -> str:
    """Why a layer lies elsewhere, judged from its bounds in its own CRS and the grid's box in that CRS."""
    x0, y0, x1, y1 = bounds
    name = source_crs.to_string()
    looks_like_degrees = -180 <= x0 and x1 <= 180 and -90 <= y0 and y1 <= 90
    if source_crs.is_geographic:
        if not looks_like_degrees:
            return (f"its coordinates are not degrees although its CRS ({name}) is lon/lat: the CRS is declared "
                    "wrong (projected coordinates, e.g. metres of a UTM zone?)")
        if grid_in_source is None:
            return f"its CRS ({name}) may be declared wrong"
        if _intersects((y0, x0, y1, x1), grid_in_source):
            return "lon/lat are swapped (the file holds lat, lon): swap them where the layer was exported"
        if _intersects((-x1, y0, -x0, y1), grid_in_source):
            return "the longitudes have the wrong sign (east for west): the layer is in the other hemisphere"
        if _intersects((x0, -y1, x1, -y0), grid_in_source):
            return "the latitudes have the wrong sign (north for south): the layer is in the other hemisphere"
    elif looks_like_degrees and max(abs(x0), abs(x1), abs(y0), abs(y1)) > 0:
        return (f"its coordinates look like lon/lat degrees, but its CRS ({name}) is projected: the CRS is "
                "declared wrong (EPSG:4326?)")
    return f"the layer covers another area, or its CRS ({name}) is declared wrong"


def _outside_message(label: str, total: int, bounds, source_crs: CRS, target_crs: CRS, clip_box) -> str:
    if bounds is None:
        return (f"the {label} layer contributes nothing to the grid: its {total} feature(s) hold only null or "
                "empty geometries; export the layer again with its geometry, or remove it from the mission")
    grid_text = _span(clip_box, "m") if clip_box is not None else "?"
    grid_in_source = None
    try:
        where = Transformer.from_crs(source_crs, target_crs, always_xy=True).transform_bounds(*bounds, densify_pts=21)
        where_text = _span(where, "m") if np.isfinite(where).all() else "(cannot be placed)"
        if clip_box is not None:
            grid_in_source = Transformer.from_crs(target_crs, source_crs, always_xy=True).transform_bounds(
                *clip_box, densify_pts=21)
            if not np.isfinite(grid_in_source).all():
                grid_in_source = None
    except Exception:  # pyproj raises several types for an area it cannot project
        where_text = "(cannot be placed)"
    return (f"the {label} layer contributes nothing to the grid: its {total} feature(s) cover {where_text} in "
            f"{target_crs.to_string()}, the grid {grid_text}; likely cause: "
            f"{_likely_cause(bounds, source_crs, grid_in_source)}; fix the layer, or remove it from the mission "
            "if it is not meant to cover this area")


def read_path_layer(ref: LayerRef, target_crs) -> shapely.LineString:
    """The user's route: one LineString (a MultiLineString that joins into one line is accepted)."""
    target_crs = CRS.from_user_input(target_crs)
    geometries, _, source_crs, _, _, _ = _read(ref, target_crs, None)
    geometries = [g for g in geometries if g is not None and not g.is_empty]
    if len(geometries) != 1:
        raise _error(ref, f"a path layer needs exactly one line feature, found {len(geometries)}")
    line = geometries[0]
    if shapely.get_type_id(line) not in _LINEAR:
        raise _error(ref, f"the path feature is a {_type_name(line)}; give a LineString from start to goal")
    if line.geom_type == "MultiLineString":
        line = shapely.line_merge(line)
        if line.geom_type != "LineString":
            raise _error(ref, "the path's MultiLineString does not join into one line; give a single LineString")
    return _reproject(ref, np.array([line], dtype=object), source_crs, target_crs)[0]
