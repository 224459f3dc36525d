"""Vector layers -> the planning grid (docs/DESIGN.md, "The model" and "Architecture": geo.grid) and its memory guard
(the grid's GeoTIFF is written by `export.grid_files`).

Rasterizing is conservative on purpose: a cell is LAND if land touches it anywhere (`all_touched=True`), not
only if land covers its centre, because a path through a cell that is half land would run the vehicle
aground. No-surface zones are rasterized the same way (a cell partly in an anchorage is no place to
surface), and land wins where both touch: a cell cannot be navigated at all if any of it is land.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import rasterio
import rasterio.features
from affine import Affine
from pyproj import CRS, Transformer

from w2l_mission.errors import display_path, input_error
from w2l_mission.geo.grid import LAND, NO_SURFACE, WATER, GridMap
from w2l_mission.resources import MEMORY_SHARE, available_memory_bytes, format_bytes, memory_limit_text

# Bytes per cell, at the peak of building a scenario: numpy arrays (the rasterized masks, the classes, A*'s
# cost, best-cost, parent and done arrays, the distance transforms for clearance and snapping with their
# index arrays, the labels of the connectivity check, the direction field's distance/progress arrays) come
# to about 100; the pure-Python A* heap and the direction field's BFS rings hold a few Python tuples per
# cell, about 400 more. The planner's per-cell model arrays are small next to these.
NUMPY_BYTES_PER_CELL = 100
PYTHON_BYTES_PER_CELL = 400
BYTES_PER_CELL = NUMPY_BYTES_PER_CELL + PYTHON_BYTES_PER_CELL

# The smallest grid worth planning on (a path needs room to go round land), and the widest bounds.
MIN_CELLS_ACROSS = 3
MAX_SPAN_DEG = 10.0



@dataclass(frozen=True)
class GridSpec:
    """The grid's geometry before any cell is allocated: what the memory guard looks at."""

    transform: Affine
    height: int
    width: int
    crs: CRS
    cell_size: float

    @property
    def cells(self) -> int:
        return self.height * self.width

    @property
    def box(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the grid in its CRS."""
        x0, y1 = self.transform.c, self.transform.f
        return x0, y1 - self.height * self.cell_size, x0 + self.width * self.cell_size, y1


def grid_spec(mission) -> GridSpec:
    """The grid of a real-map mission: its bounds (or start/goal plus margin) in its metric CRS.

    Edges are aligned to whole multiples of the cell size, so two missions in the same CRS and cell size
    share cell edges (their grids can be compared cell by cell).
    """
    crs = CRS.from_user_input(mission.crs)
    to_xy = Transformer.from_crs(4326, crs, always_xy=True)
    if mission.bounds is not None:
        x0, y0, x1, y1 = to_xy.transform_bounds(*mission.bounds, densify_pts=21)
    else:
        xs, ys = to_xy.transform([mission.start[0], mission.goal[0]], [mission.start[1], mission.goal[1]])
        m = mission.margin_m
        x0, y0, x1, y1 = min(xs) - m, min(ys) - m, max(xs) + m, max(ys) + m
    if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
        raise input_error(mission.source and display_path(mission.source), "crs", f"the mission area cannot be projected to {mission.crs}; "
                                                 "choose a CRS that covers it (leave crs out for its UTM zone)")
    source = mission.source and display_path(mission.source)
    if mission.bounds is not None:
        lon_span, lat_span = mission.bounds[2] - mission.bounds[0], mission.bounds[3] - mission.bounds[1]
        if lon_span > MAX_SPAN_DEG or lat_span > MAX_SPAN_DEG:
            # A metric grid this wide is distorted past use (UTM covers 6 degrees), and far beyond an AUV's
            # range; without this the projected box is garbage and the start seems "outside the bounds".
            raise input_error(source, "bounds", f"span {lon_span:g} x {lat_span:g} degrees; a mission grid covers at "
                                                f"most {MAX_SPAN_DEG:g} degrees (an AUV mission is a few km): give "
                                                "bounds around start and goal, or use margin_m")
    cs = mission.cell_size_m
    extent = min(x1 - x0, y1 - y0)
    if extent < MIN_CELLS_ACROSS * cs:
        raise input_error(source, "cell_size_m", f"{cs:g} m cells leave fewer than {MIN_CELLS_ACROSS} cells across "
                                                 f"the mission area ({extent:,.0f} m); use cells well under "
                                                 f"{extent / MIN_CELLS_ACROSS:,.0f} m (e.g. 50)")
    x0, y0 = math.floor(x0 / cs) * cs, math.floor(y0 / cs) * cs
    x1, y1 = math.ceil(x1 / cs) * cs, math.ceil(y1 / cs) * cs
    width, height = max(1, round((x1 - x0) / cs)), max(1, round((y1 - y0) / cs))
    return GridSpec(transform=Affine(cs, 0.0, x0, 0.0, -cs, y1), height=height, width=width, crs=crs,
                    cell_size=cs)


def estimate_bytes(cells: int) -> int:
    return int(cells) * BYTES_PER_CELL


def _gb(n: float) -> str:
    return format_bytes(n)


def check_memory(height: int, width: int, max_cells: int, source=None, available: int | None = -1) -> int:
    """Refuse a grid too large before allocating it; returns the estimate in bytes.

    Two limits: the mission's `max_cells` (a deliberate cap, so a typo in cell_size_m cannot start an
    hour-long build) and the machine's free memory. `available=-1` reads the machine's.
    """
    cells = int(height) * int(width)
    need = estimate_bytes(cells)
    size = f"the grid would be {height:,} x {width:,} = {cells:,} cells (about {_gb(need)} for the grid and the planner's arrays)"
    if cells > max_cells:
        raise input_error(source, "cell_size_m", f"{size}, more than max_cells = {max_cells:,}; use larger cells, "
                                                 "smaller bounds or margin_m, or raise max_cells")
    if available == -1:
        available = available_memory_bytes()
    if available is not None and need > MEMORY_SHARE * available:
        raise input_error(source, "cell_size_m", f"{size}, {memory_limit_text(available)}; use larger cells or "
                                                 "smaller bounds")
    return need


def burn(spec: GridSpec, geometries) -> np.ndarray:
    """bool (H, W): the cells that any of `geometries` (polygons in the grid's CRS) touches."""
    shape = (spec.height, spec.width)
    geometries = [g for g in geometries if g is not None and not g.is_empty]
    if not geometries:
        return np.zeros(shape, dtype=bool)
    mask = rasterio.features.rasterize(((g, 1) for g in geometries), out_shape=shape,
                                       transform=spec.transform, fill=0, all_touched=True, dtype="uint8")
    return mask.astype(bool)


def rasterize_classes(spec: GridSpec, land, no_surface) -> np.ndarray:
    """int8 (H, W) classes from iterables of polygons in the grid's CRS: land wins over no-surface."""
    classes = np.full((spec.height, spec.width), WATER, dtype=np.int8)
    classes[burn(spec, no_surface)] = NO_SURFACE
    classes[burn(spec, land)] = LAND
    return classes


# A layer's cells, rasterized with all_touched, cover at least its polygons' area; far fewer than that
# means its polygons were lost on the way to the grid, and the map would be planned without them.
COVERAGE_SHARE = 0.5


def check_layer_coverage(spec: GridSpec, layer) -> int:
    """The cells `layer` (a `geo.layers.Layer`, clipped to the grid) gives the grid; a layer that gives none,
    or far fewer than its area predicts, is an error naming the layer (the map check fails closed)."""
    import shapely

    from w2l_mission.geo.layers import ROLE_LABELS

    cells = int(burn(spec, layer.geometries).sum())
    area = float(shapely.area(shapely.union_all(layer.geometries))) if len(layer.geometries) else 0.0
    predicted = area / (spec.cell_size * spec.cell_size)
    if cells == 0 or cells < COVERAGE_SHARE * predicted:
        where = f"{display_path(layer.ref.path)}: {layer.ref.where}" if layer.ref.where else display_path(layer.ref.path)
        raise input_error(where, None, f"the {ROLE_LABELS[layer.role]} layer covers {cells:,} cells of the grid, "
                                       f"but its polygons' area inside it ({area / 1e6:.3g} km2) predicts at least "
                                       f"{math.floor(predicted):,}; check the layer's geometries and CRS")
    return cells


def apply_hazards(classes: np.ndarray, kinds: np.ndarray) -> np.ndarray:
    """Block the hazard cells in `classes` (in place) and return the kinds left where there is no land
    already: a grounding hazard is a grounding, whatever the cell was."""
    kinds = np.where(classes == LAND, 0, kinds).astype(np.int8)
    classes[kinds != 0] = LAND
    return kinds


def build_grid(spec: GridSpec, land, no_surface, name: str = "", hazard_kinds: np.ndarray | None = None) -> GridMap:
    """The planning grid; with `hazard_kinds` (a chart's `geo.chart.hazard_cells` on `spec`), its grounding
    hazards are LAND and named in `hazards`."""
    classes = rasterize_classes(spec, land, no_surface)
    hazards = None if hazard_kinds is None else apply_hazards(classes, hazard_kinds)
    return GridMap(classes=classes, transform=spec.transform, crs=spec.crs, cell_size=spec.cell_size, name=name,
                   hazards=hazards)
