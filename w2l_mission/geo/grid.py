"""The planning grid: a class per cell, georeferenced by an affine transform and a CRS.

Row 0 is the north edge and column 0 the west edge (the raster convention of rasterio and GDAL), so a
GridMap can be written as a GeoTIFF as it is. Cells are addressed as (row, col) everywhere in the project.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from affine import Affine
from pyproj import CRS, Transformer

WATER = 0
LAND = 1
NO_SURFACE = 2
CLASS_NAMES = {WATER: "water", LAND: "land", NO_SURFACE: "no-surface"}
# What makes a LAND cell of a chart-based map a grounding hazard (`GridMap.hazards`; 0: land or none):
# the models only need LAND, the picture and the summary tell them apart (docs/DESIGN.md, "The map from a chart").
SHALLOW = 1         # water shallower than transit depth + under-keel clearance (chart depth area, bathymetry)
POINT_HAZARD = 2    # a charted rock, wreck, obstruction or fixed structure (pile, beacon, light), with its radius
NO_DEPTH_DATA = 3   # unknown depth (no bathymetry data here, or a chart's unsurveyed area): planned as a hazard
HAZARD_NAMES = {SHALLOW: "shallow water", POINT_HAZARD: "rock / wreck / obstruction / structure",
                NO_DEPTH_DATA: "no depth data"}

# The four LLP commands, as (d_row, d_col): up (north), down (south), left (west), right (east).
UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3
NO_DIRECTION = -1
STEPS = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]], dtype=np.int64)


@dataclass(frozen=True)
class GridMap:
    """H x W cells of WATER, LAND or NO_SURFACE.

    `transform` maps (col, row) of a cell's upper-left corner to projected (x, y) in `crs`, as rasterio does.
    `hazards` (int8, same shape, or None) says which LAND cells are chart hazards (SHALLOW, POINT_HAZARD,
    NO_DEPTH_DATA). `crs` is None for the study's synthetic grids, which have cells but no place on Earth; geographic
    conversions then raise.
    """

    classes: np.ndarray
    transform: Affine
    crs: CRS | None
    cell_size: float
    name: str = ""
    hazards: np.ndarray | None = field(default=None, repr=False, compare=False)
    _to_lonlat: Transformer | None = field(default=None, init=False, repr=False, compare=False)
    _from_lonlat: Transformer | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        classes = np.ascontiguousarray(self.classes, dtype=np.int8)
        if classes.ndim != 2:
            raise ValueError("GridMap.classes must be a 2-D array")
        object.__setattr__(self, "classes", classes)
        if self.hazards is not None and np.shape(self.hazards) != classes.shape:
            raise ValueError("GridMap.hazards must have the shape of classes")
        if self.crs is not None:
            crs = CRS.from_user_input(self.crs)
            object.__setattr__(self, "crs", crs)
            object.__setattr__(self, "_to_lonlat", Transformer.from_crs(crs, 4326, always_xy=True))
            object.__setattr__(self, "_from_lonlat", Transformer.from_crs(4326, crs, always_xy=True))

    @property
    def shape(self) -> tuple[int, int]:
        return self.classes.shape  # type: ignore[return-value]

    @property
    def height(self) -> int:
        return self.classes.shape[0]

    @property
    def width(self) -> int:
        return self.classes.shape[1]

    def in_bounds(self, row, col):
        row, col = np.asarray(row), np.asarray(col)
        return (row >= 0) & (row < self.height) & (col >= 0) & (col < self.width)

    def navigable(self) -> np.ndarray:
        """Cells the vehicle may occupy underwater (water and no-surface water)."""
        return self.classes != LAND

    def counts(self) -> dict[str, int]:
        return {name: int(np.count_nonzero(self.classes == value)) for value, name in CLASS_NAMES.items()}

    # --- cell <-> projected coordinates ---------------------------------------------------------------
    def cell_to_xy(self, row, col):
        """Projected (x, y) of the centre of cell (row, col); arrays broadcast."""
        t = self.transform
        col = np.asarray(col, dtype=float) + 0.5
        row = np.asarray(row, dtype=float) + 0.5
        return t.a * col + t.b * row + t.c, t.d * col + t.e * row + t.f

    def xy_to_cell(self, x, y):
        """The (row, col) of the cell containing projected (x, y); may lie outside the grid."""
        t = ~self.transform
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        col, row = t.a * x + t.b * y + t.c, t.d * x + t.e * y + t.f
        return np.floor(row).astype(np.int64), np.floor(col).astype(np.int64)

    # --- cell <-> lon/lat -----------------------------------------------------------------------------
    def _require_crs(self) -> None:
        if self.crs is None:
            raise ValueError(f"grid {self.name or ''!s} is synthetic: it has no CRS, so no lon/lat")

    def xy_to_lonlat(self, x, y):
        self._require_crs()
        return self._to_lonlat.transform(x, y)

    def lonlat_to_xy(self, lon, lat):
        self._require_crs()
        return self._from_lonlat.transform(lon, lat)

    def cell_to_lonlat(self, row, col):
        return self.xy_to_lonlat(*self.cell_to_xy(row, col))

    def lonlat_to_cell(self, lon, lat):
        return self.xy_to_cell(*self.lonlat_to_xy(lon, lat))

    @classmethod
    def synthetic(cls, classes: np.ndarray, name: str = "", cell_size: float = 1.0) -> GridMap:
        """A grid with no geography: cell (row, col) spans x in [col, col+1], y in [-row-1, -row] cells."""
        transform = Affine(cell_size, 0.0, 0.0, 0.0, -cell_size, 0.0)
        return cls(classes=classes, transform=transform, crs=None, cell_size=cell_size, name=name)
