"""Writing small S-57 ENC cells (`.000`) with GDAL's own S57 writer (docs/DESIGN.md, "The map from a chart").

For the tests and for the example chart in `maps/stt-chart/`, not for charts to navigate by. Why not
pyogrio: GDAL's S57 driver creates every object-class layer when it creates the file and then refuses
CreateLayer and update mode, while pyogrio's writer creates one layer per call; so this module drives the
same libgdal that pyogrio bundles through its C API (ctypes), one dataset, many layers.

S-57 keeps geometry apart from the features: a feature record points at spatial records (isolated nodes
for points; edges between connected nodes for lines and area boundaries), and GDAL's writer writes exactly
those records from the primitive layers (IsolatedNode, ConnectedNode, Edge) and the feature's
NAME_RCNM/NAME_RCID pointer lists. `write_enc` builds that topology: one isolated node per point, one edge
from a node back to itself per polygon ring, one edge between two nodes per line. GDAL's reader assembles
the polygons again from the edges, as it does for a hydrographic office's cell.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import glob
from dataclasses import dataclass, field
from pathlib import Path

import pyogrio
import shapely

from w2l_mission.s57 import object_class_codes

# S-57 record names of the vector primitives (IHO S-57 Edition 3.1, part 3, 7.2.1.1)
RCNM_VI, RCNM_VC, RCNM_VE = 110, 120, 130
PRIM_POINT, PRIM_LINE, PRIM_AREA = 1, 2, 3
# S-57 orientation/usage/mask codes of a feature-to-spatial pointer: forward, exterior, show; 255 = null
ORNT_FORWARD, USAG_EXTERIOR, USAG_INTERIOR, MASK_SHOW, NULL_CODE = 1, 1, 2, 2, 255
GRUP_SKIN_OF_EARTH, GRUP_OTHER = 1, 2
# Classes of the skin of the earth (group 1: they tile the cell); every other class is group 2.
SKIN_OF_EARTH = {"DEPARE", "DRGARE", "LNDARE", "UNSARE", "FLODOC", "HULKES", "PONTON"}
# Coordinates are stored as integers: 1e7 per degree is about 1 cm.
COMF = 10_000_000
SOMF = 10
# Record ids of update N start at N times this (a cell written here has far fewer records).
UPDATE_RCID_STRIDE = 1_000_000


@dataclass
class EncFeature:
    """One feature of a cell: an S-57 class acronym, a shapely geometry in lon/lat (WGS 84) and attributes
    by their S-57 acronym (DRVAL1 = 5.0, VALSOU = 2.1, OBJNAM = "...")."""

    acronym: str
    geometry: object
    attributes: dict = field(default_factory=dict)


def _libgdal() -> ctypes.CDLL:
    """The libgdal pyogrio loaded (its wheel bundles one in pyogrio.libs), else the system's."""
    here = Path(pyogrio.__file__).resolve().parent
    bundled = sorted(glob.glob(str(here.parent / "pyogrio.libs" / "libgdal*"))) + \
        sorted(glob.glob(str(here / ".dylibs" / "libgdal*")))
    name = bundled[0] if bundled else ctypes.util.find_library("gdal")
    if not name:
        raise RuntimeError("cannot find the GDAL library pyogrio uses")
    lib = ctypes.CDLL(name)
    p, i, d, s = ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_char_p
    for fn, res, args in (
        ("GDALAllRegister", None, []),
        ("GDALGetDriverByName", p, [s]),
        ("GDALCreate", p, [p, s, i, i, i, i, ctypes.POINTER(s)]),
        ("GDALClose", i, [p]),
        ("GDALDatasetGetLayerByName", p, [p, s]),
        ("OGR_L_GetLayerDefn", p, [p]),
        ("OGR_L_CreateFeature", i, [p, p]),
        ("OGR_FD_GetFieldIndex", i, [p, s]),
        ("OGR_F_Create", p, [p]),
        ("OGR_F_Destroy", None, [p]),
        ("OGR_F_SetFieldInteger", None, [p, i, i]),
        ("OGR_F_SetFieldDouble", None, [p, i, d]),
        ("OGR_F_SetFieldString", None, [p, i, s]),
        ("OGR_F_SetFieldIntegerList", None, [p, i, i, ctypes.POINTER(i)]),
        ("OGR_G_CreateFromWkb", i, [s, p, ctypes.POINTER(p), i]),
        ("OGR_F_SetGeometryDirectly", i, [p, p]),
        ("CPLGetLastErrorMsg", s, []),
        ("CPLSetConfigOption", None, [s, s]),
    ):
        f = getattr(lib, fn)
        f.restype, f.argtypes = res, args
    return lib


class _Writer:
    def __init__(self, lib, dataset):
        self.lib, self.ds = lib, dataset
        self.next_rcid = {RCNM_VI: 1, RCNM_VC: 1, RCNM_VE: 1, 100: 1}

    def _rcid(self, rcnm: int) -> int:
        rcid = self.next_rcid[rcnm]
        self.next_rcid[rcnm] += 1
        return rcid

    def _feature(self, layer_name: str, geometry=None, **values):
        lib = self.lib
        layer = lib.GDALDatasetGetLayerByName(self.ds, layer_name.encode())
        if not layer:
            raise ValueError(f"GDAL's S-57 writer has no layer {layer_name!r}")
        defn = lib.OGR_L_GetLayerDefn(layer)
        feature = lib.OGR_F_Create(defn)
        try:
            for key, value in values.items():
                index = lib.OGR_FD_GetFieldIndex(defn, key.encode())
                if index < 0:
                    raise ValueError(f"S-57 class {layer_name} has no attribute {key!r}")
                if isinstance(value, (list, tuple)):
                    lib.OGR_F_SetFieldIntegerList(feature, index, len(value), (ctypes.c_int * len(value))(*value))
                elif isinstance(value, bool) or isinstance(value, int):
                    lib.OGR_F_SetFieldInteger(feature, index, int(value))
                elif isinstance(value, float):
                    lib.OGR_F_SetFieldDouble(feature, index, value)
                else:
                    lib.OGR_F_SetFieldString(feature, index, str(value).encode())
            if geometry is not None:
                wkb = shapely.to_wkb(geometry, output_dimension=2)
                handle = ctypes.c_void_p()
                if lib.OGR_G_CreateFromWkb(wkb, None, ctypes.byref(handle), len(wkb)) != 0:
                    raise ValueError(f"GDAL cannot take the geometry {geometry.wkt[:60]}")
                lib.OGR_F_SetGeometryDirectly(feature, handle)
            if lib.OGR_L_CreateFeature(layer, feature) != 0:
                raise RuntimeError(f"GDAL's S-57 writer failed on {layer_name}: {lib.CPLGetLastErrorMsg().decode()}")
        finally:
            lib.OGR_F_Destroy(feature)

    def node(self, rcnm: int, point) -> int:
        rcid = self._rcid(rcnm)
        self._feature("IsolatedNode" if rcnm == RCNM_VI else "ConnectedNode", shapely.Point(point),
                      RCNM=rcnm, RCID=rcid)
        return rcid

    def edge(self, coords) -> int:
        """An edge along `coords` (first and last are its nodes; a closed ring starts and ends at one)."""
        start = self.node(RCNM_VC, coords[0])
        end = start if tuple(coords[0]) == tuple(coords[-1]) else self.node(RCNM_VC, coords[-1])
        rcid = self._rcid(RCNM_VE)
        inner = coords[1:-1]
        # the edge's own record holds only its inner vertices; the reader adds the nodes at the ends
        self._feature("Edge", shapely.LineString(inner) if len(inner) >= 2 else None, RCNM=RCNM_VE, RCID=rcid,
                      NAME_RCNM_0=RCNM_VC, NAME_RCID_0=start, ORNT_0=NULL_CODE, USAG_0=NULL_CODE, TOPI_0=1,
                      MASK_0=NULL_CODE, NAME_RCNM_1=RCNM_VC, NAME_RCID_1=end, ORNT_1=NULL_CODE,
                      USAG_1=NULL_CODE, TOPI_1=2, MASK_1=NULL_CODE)
        if len(inner) == 1:
            raise ValueError("an edge needs 0 or at least 2 inner vertices here; densify the line")
        return rcid

    def write(self, feature: EncFeature, objl: int, fidn: int) -> None:
        geometry = feature.geometry
        kind = shapely.get_type_id(geometry)
        if kind == shapely.GeometryType.POINT:
            prim, pointers = PRIM_POINT, [(RCNM_VI, self.node(RCNM_VI, geometry.coords[0]), NULL_CODE,
                                            NULL_CODE, NULL_CODE)]
        elif kind in (shapely.GeometryType.LINESTRING, shapely.GeometryType.MULTILINESTRING):
            prim = PRIM_LINE
            pointers = [(RCNM_VE, self.edge(_densified(list(line.coords))), ORNT_FORWARD, NULL_CODE, NULL_CODE)
                        for line in shapely.get_parts(geometry)]
        elif kind in (shapely.GeometryType.POLYGON, shapely.GeometryType.MULTIPOLYGON):
            prim, pointers = PRIM_AREA, []
            for polygon in shapely.get_parts(shapely.normalize(geometry)):
                # S-57 areas: exterior rings clockwise, holes anticlockwise, with the area on the right
                polygon = shapely.geometry.polygon.orient(polygon, sign=-1.0)
                pointers.append((RCNM_VE, self.edge(_densified(list(polygon.exterior.coords))), ORNT_FORWARD,
                                 USAG_EXTERIOR, MASK_SHOW))
                for hole in polygon.interiors:
                    pointers.append((RCNM_VE, self.edge(_densified(list(hole.coords))), ORNT_FORWARD,
                                     USAG_INTERIOR, MASK_SHOW))
        else:
            raise ValueError(f"{feature.acronym}: cannot write a {geometry.geom_type}")
        rcnm, rcid, ornt, usag, mask = (list(column) for column in zip(*pointers))
        group = GRUP_SKIN_OF_EARTH if feature.acronym in SKIN_OF_EARTH else GRUP_OTHER
        self._feature(feature.acronym, RCID=self._rcid(100), PRIM=prim, GRUP=group, OBJL=objl, AGEN=550,
                      FIDN=fidn, FIDS=1, NAME_RCNM=rcnm, NAME_RCID=rcid, ORNT=ornt, USAG=usag, MASK=mask,
                      **feature.attributes)


def _densified(coords):
    """At least 2 inner vertices (a closed triangle has exactly 2; a straight 2-point line gets midpoints)."""
    if len(coords) - 2 in (0, 1):
        (x0, y0), (x1, y1) = coords[0], coords[-1]
        coords = [coords[0], ((2 * x0 + x1) / 3, (2 * y0 + y1) / 3), ((x0 + 2 * x1) / 3, (y0 + 2 * y1) / 3),
                  coords[-1]] if len(coords) == 2 else coords[:1] + [coords[1], coords[1]] + coords[-1:]
    return coords


def write_enc(path: str | Path, features: list[EncFeature], *, comment: str = "",
              issue_date: str = "20250101", update: int = 0) -> Path:
    """Write `features` (lon/lat) as an S-57 cell at `path` (ending .000), replacing any file there.

    `update` = N > 0 writes the cell's update file N instead (`path` ending .00N, beside the base cell): its
    features are inserted into the base cell's when GDAL reads it (record update instruction "insert", the
    only one GDAL's writer writes), with record ids of their own. Deterministic: the same features give the
    same bytes (the issue date is an argument, not today).
    """
    path = Path(path)
    lib = _libgdal()
    lib.GDALAllRegister()
    codes = object_class_codes()
    for feature in features:
        if feature.acronym not in codes:
            raise ValueError(f"{feature.acronym!r} is not an S-57 object class")
    driver = lib.GDALGetDriverByName(b"S57")
    if path.exists():
        path.unlink()
    # exchange purpose 1 = new data set, 2 = revision (an update)
    options = [f"S57_EXPP={2 if update else 1}", "S57_INTU=5", "S57_EDTN=1", f"S57_UPDN={update}",
               f"S57_ISDT={issue_date}",
               f"S57_UADT={issue_date}", "S57_STED=03.1", "S57_AGEN=550", f"S57_COMF={COMF}", f"S57_SOMF={SOMF}",
               "S57_HDAT=2", "S57_VDAT=17", "S57_SDAT=23", "S57_CSCL=20000"]
    if comment:
        options.append(f"S57_COMT={comment}")
    c_options = (ctypes.c_char_p * (len(options) + 1))(*[o.encode() for o in options], None)
    dataset = lib.GDALCreate(driver, str(path).encode(), 0, 0, 0, 0, c_options)
    if not dataset:
        raise RuntimeError(f"GDAL cannot create {path}: {lib.CPLGetLastErrorMsg().decode()}")
    try:
        writer = _Writer(lib, dataset)
        # an update's records must not take the ids of the base cell's (or an earlier update's)
        first = 1 + update * UPDATE_RCID_STRIDE
        writer.next_rcid = {rcnm: first for rcnm in writer.next_rcid}
        for fidn, feature in enumerate(features, start=first):
            writer.write(feature, codes[feature.acronym], fidn)
    finally:
        lib.GDALClose(dataset)
    return path
