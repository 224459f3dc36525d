"""The map's own accuracy in the collision check (docs/DESIGN.md, "The map's accuracy").

A map layer's features are where its maker put them, give or take its positional accuracy: a layer table's
`uncertainty_m` (the mission states it; GSHHG's for St. Thomas is in missions/stt.toml with its source), and for
an S-57 cell its M_QUAL zones, each with its CATZOC category (IHO S-57 Appendix A, attribute CATZOC): the
position of charted features is good to 5 m in zone A1, 20 m in A2, 50 m in B, 500 m in C; D is worse than C
and U unassessed. The accuracy is read as the distance within which the true feature lies (S-57 states CATZOC's
at 95 %), and the collision check fails closed on it: land, and a chart's grounding hazards, are grown by it in
the metric model's collision raster, so a vehicle that passes within the stated accuracy of the charted coast
counts as having hit it. The certified P(failure) is then an upper bound for any coast within its accuracy.
The mission's own start and goal stay water (the user launches and recovers there): the growth stops short of
them by its own width.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import distance_transform_edt

# CATZOC value -> positional accuracy of the zone's features, metres. D is "worse than C" and U
# "unassessed": both taken as twice C, the least that "worse than 500 m" can mean at this buffer's scale.
CATZOC_NAMES = {1: "A1", 2: "A2", 3: "B", 4: "C", 5: "D", 6: "U"}
CATZOC_ACCURACY_M = {1: 5.0, 2: 20.0, 3: 50.0, 4: 500.0, 5: 1000.0, 6: 1000.0}


def catzoc_zones(path, crs, box) -> list[tuple[object, float, str]]:
    """The M_QUAL zones of the S-57 cell at `path` that meet `box` (shapely, in `crs`), as (polygon in `crs`,
    accuracy in metres, CATZOC name); none where the cell has no M_QUAL or its zones no CATZOC."""
    import pyogrio
    import shapely
    from pyproj import Transformer

    present = {str(name) for name, _ in pyogrio.list_layers(path)}
    if "M_QUAL" not in present:
        return []
    meta, _fids, wkb, values = pyogrio.raw.read(path, layer="M_QUAL", columns=["CATZOC"])
    to_grid = Transformer.from_crs(4326, crs, always_xy=True)
    out = []
    for geometry, code in zip(shapely.from_wkb(wkb), values[0]):
        if geometry is None or code is None or (isinstance(code, float) and math.isnan(code)):
            continue
        code = int(code)
        if code not in CATZOC_ACCURACY_M:
            continue
        projected = shapely.transform(geometry, lambda xy: np.column_stack(to_grid.transform(xy[:, 0], xy[:, 1])))
        if projected.intersects(box):
            out.append((projected, CATZOC_ACCURACY_M[code], CATZOC_NAMES[code]))
    return out


def grow_by_accuracy(blocked: np.ndarray, accuracy_m: np.ndarray, cell_m: float, keep: np.ndarray) -> np.ndarray:
    """`blocked` (bool raster) grown, from each blocked cell, by that cell's `accuracy_m` (0: not grown), except
    onto the `keep` cells; a new array."""
    out = blocked.copy()
    for accuracy in np.unique(accuracy_m[blocked & (accuracy_m > 0)]):
        source = blocked & (accuracy_m == accuracy)
        near = distance_transform_edt(~source) * cell_m <= accuracy
        out |= near & ~keep
    return out


def keep_clear(shape: tuple[int, int], cell_m: float, points_rc, radius_m: float) -> np.ndarray:
    """Raster cells within `radius_m` of any of `points_rc` ((row, col) in raster cells, fractional)."""
    rows, cols = np.indices(shape)
    out = np.zeros(shape, bool)
    for r, c in points_rc:
        out |= np.hypot(rows + 0.5 - r, cols + 0.5 - c) * cell_m <= radius_m
    return out


def accuracy_raster(spec, classes: np.ndarray, uncertain_layers, zones) -> np.ndarray:
    """Per cell of the raster `spec` (with its `classes`), the positional accuracy in metres of the land there:
    the largest `uncertainty_m` of the layers that cover it (`uncertain_layers`: (geometries, metres)), and for
    land inside a chart's M_QUAL zone (`zones` of `catzoc_zones`) the zone's; 0 elsewhere."""
    from w2l_mission.geo.grid import LAND
    from w2l_mission.geo.rasterize import burn

    accuracy = np.zeros(classes.shape)
    for geometries, metres in uncertain_layers:
        mask = burn(spec, geometries)
        accuracy[mask] = np.maximum(accuracy[mask], metres)
    land = classes == LAND
    for zone, metres, _name in zones:
        mask = burn(spec, [zone]) & land
        accuracy[mask] = np.maximum(accuracy[mask], metres)
    return accuracy
