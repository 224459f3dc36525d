"""The S-57 vocabulary the chart import uses (docs/DESIGN.md, "The map from a chart"): object class acronyms and the
default table of which class plays which role in the planning grid.

The class list is GDAL's own `s57objectclasses.csv` (IHO S-57 Edition 3.1 object catalogue, as GDAL ships
it), so a class name in a mission file is checked against the catalogue the reader uses.
"""

from __future__ import annotations

import csv
import functools
import os
from pathlib import Path
from types import MappingProxyType

# Roles a class can play (docs/DESIGN.md, "The map from a chart" has the table). Every geometry a class is charted with
# is kept in its role: a point or a line is buffered by `point_hazard_radius_m` (or by the feature's own RADIUS where
# the chart gives one, if larger), since an islet, a pile or a mole charted as a point or line is still there.
# `land`: land (areas as charted); `coastline`: lines burnt into the grid as land (the shore where a land
# polygon is clipped or missing); `depth_area`: areas whose minimum depth DRVAL1 is compared with the
# vehicle's transit depth plus the under-keel clearance; `point_hazard`: objects with a sounding VALSOU
# (shallower than transit depth plus clearance, or unknown: a hazard), every geometry buffered; `hazard`: a
# fixed structure in the water (a pile, a beacon, a light, a platform) whatever the depth, every geometry
# buffered; `unsurveyed`: an area whose depth is unknown, a hazard like a bathymetry cell without data;
# `no_surface`: areas (points and lines buffered) where the vehicle must not surface; `ignore`: not used.
ROLES = ("land", "coastline", "depth_area", "point_hazard", "hazard", "unsurveyed", "no_surface", "ignore")

DEFAULT_CLASS_ROLES = MappingProxyType({
    "LNDARE": "land",            # land area (an islet or a rock above water may be a point)
    "SLCONS": "land",            # shoreline construction: pier, breakwater, mole
    "CAUSWY": "land",            # causeway
    "DAMCON": "land",            # dam
    "PONTON": "land",            # pontoon
    "HULKES": "land",            # hulk
    "FLODOC": "land",            # floating dock
    "COALNE": "coastline",       # coastline
    "DEPARE": "depth_area",      # depth area (DRVAL1..DRVAL2)
    "DRGARE": "depth_area",      # dredged area (DRVAL1: the dredged depth)
    "OBSTRN": "point_hazard",    # obstruction
    "UWTROC": "point_hazard",    # underwater / awash rock
    "WRECKS": "point_hazard",    # wreck
    "PILPNT": "hazard",          # pile
    "BCNCAR": "hazard",          # beacon, cardinal
    "BCNISD": "hazard",          # beacon, isolated danger
    "BCNLAT": "hazard",          # beacon, lateral
    "BCNSAW": "hazard",          # beacon, safe water
    "BCNSPP": "hazard",          # beacon, special purpose
    "LIGHTS": "hazard",          # light on a pile, a beacon, a structure (one on a buoy is left out: geo.chart)
    "OFSPLF": "hazard",          # offshore platform
    "MORFAC": "hazard",          # mooring facility: dolphin, bollard, mooring buoy
    "PYLONS": "hazard",          # pylon / bridge support
    "FSHFAC": "hazard",          # fishing facility: stakes, traps, weirs
    "UNSARE": "unsurveyed",      # unsurveyed area
    "ACHARE": "no_surface",      # anchorage area
    "ACHBRT": "no_surface",      # anchor berth (its RADIUS)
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
