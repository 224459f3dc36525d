"""The files of `w2l grid`: the planning grid as a GeoTIFF that GIS software names the classes of, and the
waypoint path as GeoJSON.

Each is written atomically (`w2l_mission.outputs`): an interrupted write leaves the previous file.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import rasterio

from w2l_mission.geo.grid import CLASS_NAMES, GridMap
from w2l_mission.constants import CLASS_COLOURS
from w2l_mission.outputs import atomic_path, write_text_atomic


def _category_names_aux_xml() -> str:
    """GDAL's PAM sidecar (`grid.tif.aux.xml`) with the band's category names: entry i names pixel value i.
    A GeoTIFF has no place of its own for them, so GDAL, and QGIS through it, reads them from here."""
    root = ET.Element("PAMDataset")
    band = ET.SubElement(root, "PAMRasterBand", band="1")
    names = ET.SubElement(band, "CategoryNames")
    for value in range(max(CLASS_NAMES) + 1):
        ET.SubElement(names, "Category").text = CLASS_NAMES.get(value, "")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


def _qgis_style_qml() -> str:
    """A QGIS layer style (`grid.qml`): the paletted renderer with each class's value, colour and name. QGIS
    loads a .qml with the raster's name as the layer's default style, so the legend reads water / land /
    no-surface rather than 0 / 1 / 2."""
    root = ET.Element("qgis", version="3.28.0", styleCategories="Symbology")
    pipe = ET.SubElement(root, "pipe")
    renderer = ET.SubElement(pipe, "rasterrenderer", type="paletted", band="1", opacity="1",
                             alphaBand="-1", nodataColor="")
    palette = ET.SubElement(renderer, "colorPalette")
    for value, name in CLASS_NAMES.items():
        r, g, b = CLASS_COLOURS[value]
        ET.SubElement(palette, "paletteEntry", value=str(value), color=f"#{r:02x}{g:02x}{b:02x}", alpha="255",
                      label=name)
    ET.indent(root)
    return "<!DOCTYPE qgis PUBLIC 'http://mrcc.com/qgis.dtd' 'SYSTEM'>\n" + ET.tostring(root, encoding="unicode") + "\n"


def write_geotiff(grid: GridMap, destination: str | Path) -> Path:
    """The classes as a one-band uint8 GeoTIFF with CRS, transform, a colour table and the class names.

    The class names are where GIS software shows them: GDAL category names in `<name>.aux.xml` (read by any
    GDAL-based tool), a QGIS style `<stem>.qml` beside it (QGIS's legend), and the band's metadata (CLASS_0 =
    water, ...) and description inside the file.
    """
    destination = Path(destination)
    profile = dict(driver="GTiff", height=grid.height, width=grid.width, count=1, dtype="uint8",
                   transform=grid.transform, compress="deflate")
    if grid.crs is not None:
        profile["crs"] = rasterio.crs.CRS.from_wkt(grid.crs.to_wkt())
    with atomic_path(destination) as tmp:
        with rasterio.open(tmp, "w", **profile) as dst:
            dst.write(grid.classes.astype(np.uint8), 1)
            dst.write_colormap(1, {value: (*rgb, 255) for value, rgb in CLASS_COLOURS.items()})
            dst.set_band_description(1, "class: " + ", ".join(f"{v}={n}" for v, n in CLASS_NAMES.items()))
            dst.update_tags(1, **{f"CLASS_{v}": n for v, n in CLASS_NAMES.items()})
            dst.update_tags(GRID_NAME=grid.name, CELL_SIZE_M=f"{grid.cell_size:g}",
                            CLASSES=", ".join(f"{v}={n}" for v, n in CLASS_NAMES.items()),
                            SOFTWARE="w2l-mission")
    write_text_atomic(destination.with_name(destination.name + ".aux.xml"), _category_names_aux_xml())
    write_text_atomic(destination.with_suffix(".qml"), _qgis_style_qml())
    return destination


def path_geojson(grid: GridMap, path: np.ndarray, name: str, start_snap_m: float = 0.0,
                 goal_snap_m: float = 0.0) -> dict:
    """The path as GeoJSON: a LineString of cell centres and Points for start and goal.

    Georeferenced grids give RFC 7946 lon/lat. Synthetic grids have no place on Earth: their coordinates are
    the grid's own x/y (those of grid.tif), said so in the collection's `crs_note`.
    """
    rows, cols = path[:, 0], path[:, 1]
    if grid.crs is not None:
        x, y = grid.cell_to_lonlat(rows, cols)
        digits = 7
    else:
        x, y = grid.cell_to_xy(rows, cols)
        digits = 3
    coords = [[round(float(a), digits), round(float(b), digits)] for a, b in zip(x, y)]
    length_m = float(len(path) - 1) * grid.cell_size
    features = [
        {"type": "Feature",
         "properties": {"name": f"{name} path", "kind": "path", "cells": int(len(path)),
                        "length_m": length_m, "cell_size_m": grid.cell_size},
         "geometry": {"type": "LineString", "coordinates": coords}},
    ]
    for kind, index, snap in (("start", 0, start_snap_m), ("goal", -1, goal_snap_m)):
        features.append({
            "type": "Feature",
            "properties": {"name": f"{name} {kind}", "kind": kind, "row": int(rows[index]), "col": int(cols[index]),
                           "snapped_m": round(float(snap), 1)},
            "geometry": {"type": "Point", "coordinates": coords[index]},
        })
    collection = {"type": "FeatureCollection", "name": f"{name} path", "features": features}
    if grid.crs is None:
        collection["crs_note"] = "synthetic grid: coordinates are grid units (x = col, y = -row, times the cell size), not lon/lat"
    return collection


def write_path_geojson(destination: str | Path, scenario) -> Path:
    """`path_geojson` of the scenario's path, written atomically."""
    collection = path_geojson(scenario.grid, scenario.path, scenario.name, scenario.start_snap_m,
                              scenario.goal_snap_m)
    write_text_atomic(destination, json.dumps(collection, indent=1) + "\n")
    return Path(destination)
