"""The S-57 vocabulary the chart import uses (docs/DESIGN.md §2.4): object class acronyms and the default
table of which class plays which role in the planning grid.

The class list is GDAL's own `s57objectclasses.csv` (IHO S-57 Edition 3.1 object catalogue, as GDAL ships
it), so a class name in a mission file is checked against the catalogue the reader uses.
"""

from __future__ import annotations

import csv
import functools
import os
from pathlib import Path
from types import MappingProxyType

# Roles a class can play. `land`: areas that are land; `coastline`: lines burnt into the grid as land (the
# shore where a land polygon is clipped or missing); `depth_area`: areas whose minimum depth DRVAL1 is
# compared with the vehicle's transit depth plus the under-keel clearance; `point_hazard`: objects with a
# sounding VALSOU (shallower than transit depth plus clearance, or unknown: a hazard), buffered by
# `point_hazard_radius_m`; `no_surface`: areas (points and lines buffered by that radius) where the vehicle
# must not surface; `ignore`: not used.
ROLES = ("land", "coastline", "depth_area", "point_hazard", "no_surface", "ignore")

DEFAULT_CLASS_ROLES = MappingProxyType({
    "LNDARE": "land",            # land area
    "COALNE": "coastline",       # coastline
    "DEPARE": "depth_area",      # depth area (DRVAL1..DRVAL2)
    "DRGARE": "depth_area",      # dredged area (DRVAL1: the dredged depth)
    "OBSTRN": "point_hazard",    # obstruction
    "UWTROC": "point_hazard",    # underwater / awash rock
    "WRECKS": "point_hazard",    # wreck
    "ACHARE": "no_surface",      # anchorage area
    "FAIRWY": "no_surface",      # fairway
    "TSSLPT": "no_surface",      # traffic separation scheme lane part
    "TSEZNE": "no_surface",      # traffic separation zone
})


@functools.lru_cache(maxsize=1)
def object_class_codes() -> MappingProxyType:
    """S-57 object class acronym -> code (OBJL), from the s57objectclasses.csv GDAL reads."""
    import pyogrio

    path = Path(pyogrio.get_gdal_data_path() or os.environ.get("GDAL_DATA", "")) / "s57objectclasses.csv"
    with open(path, newline="", encoding="latin-1") as f:
        return MappingProxyType({row["Acronym"]: int(row["Code"]) for row in csv.DictReader(f)})
