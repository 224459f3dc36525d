#!/usr/bin/env python3
"""Build the derived St. Thomas layers from the source files beside this script.

    python maps/stt/build_layers.py

writes
- runway_landfill.geojson: the Cyril E. King airport (TIST) runway landfill as a land polygon, from the
  OurAirports runway centreline in ourairports_runways_TIST.csv, buffered by HALF_WIDTH_M with square ends;
- anchorages_no_surface.geojson: the Polygon features of anchorages_33cfr110_250.geojson (the
  33 CFR 110.250 anchorages) as no-surface zones. The outer harbor anchorage (a)(2) is only a LineString
  (its closing legs follow shoreline landmarks without coordinates), so it has no inside to rasterize: it is
  dropped, and the script says so.

Both outputs are committed; rerun this script after changing a source file or HALF_WIDTH_M. See README.md.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import shapely
from pyproj import Transformer
from shapely.geometry import LineString, mapping, shape

HERE = Path(__file__).resolve().parent
RUNWAYS_CSV = HERE / "ourairports_runways_TIST.csv"
ANCHORAGES = HERE / "anchorages_33cfr110_250.geojson"
RUNWAY_OUT = HERE / "runway_landfill.geojson"
ANCHORAGES_OUT = HERE / "anchorages_no_surface.geojson"

# Half-width of the landfill polygon about the runway centreline, and its extension past each runway end
# (square buffer caps). The runway is 150 ft (46 m) wide, so its own half-width is 23 m; the fill also
# carries the parallel taxiway on the north side (centreline roughly 120-130 m from the runway's), and a
# runway safety area of at least 76 m half-width on the south side, with the fill's rock slope beyond. 150 m
# covers all of that, and also the ~100 m uncertainty of a 1:250k coastline next to it: conservative, since
# a path that hugs the real fill edge is a path that runs aground.
HALF_WIDTH_M = 150.0
UTM = "EPSG:32620"   # UTM zone 20N: metric buffers for St. Thomas
DECIMALS = 7         # ~1 cm in lon/lat


def _round(geometry: dict) -> dict:
    def walk(value):
        if isinstance(value, (list, tuple)):
            if value and isinstance(value[0], float):
                return [round(v, DECIMALS) for v in value]
            return [walk(v) for v in value]
        return value

    return {"type": geometry["type"], "coordinates": walk(geometry["coordinates"])}


def _write(path: Path, features: list[dict]) -> None:
    collection = {"type": "FeatureCollection", "features": features}
    path.write_text(json.dumps(collection, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    print(f"wrote {path.name}: {len(features)} feature(s)")


def build_runway() -> None:
    with RUNWAYS_CSV.open(newline="", encoding="utf-8") as f:
        rows = [r for r in csv.DictReader(f) if r["airport_ident"] == "TIST"]
    if len(rows) != 1:
        raise SystemExit(f"{RUNWAYS_CSV.name}: expected one TIST runway row, found {len(rows)}")
    row = rows[0]
    ends = [(float(row["le_longitude_deg"]), float(row["le_latitude_deg"])),
            (float(row["he_longitude_deg"]), float(row["he_latitude_deg"]))]
    to_utm = Transformer.from_crs(4326, UTM, always_xy=True)
    to_lonlat = Transformer.from_crs(UTM, 4326, always_xy=True)
    centreline = shapely.transform(LineString(ends), to_utm.transform, interleaved=False)
    fill = centreline.buffer(HALF_WIDTH_M, cap_style="square", join_style="mitre")
    polygon = shapely.transform(fill, to_lonlat.transform, interleaved=False)
    length_ft = centreline.length / 0.3048
    print(f"runway {row['le_ident']}/{row['he_ident']}: centreline {centreline.length:.0f} m "
          f"({length_ft:.0f} ft; the CSV says {row['length_ft']} ft), landfill {fill.area / 1e6:.3f} km2")
    _write(RUNWAY_OUT, [{
        "type": "Feature",
        "properties": {
            "name": "Cyril E. King Airport (TIST) runway landfill",
            "kind": "land",
            "source": f"OurAirports runways.csv row {row['id']} (public domain): runway "
                      f"{row['le_ident']}/{row['he_ident']}, {row['length_ft']} x {row['width_ft']} ft",
            "method": f"centreline between the runway ends buffered by {HALF_WIDTH_M:g} m in {UTM}, square ends "
                      f"(extending {HALF_WIDTH_M:g} m past each end)",
        },
        "geometry": _round(mapping(polygon)),
    }])


def build_anchorages() -> None:
    source = json.loads(ANCHORAGES.read_text(encoding="utf-8"))
    kept = []
    for feature in source["features"]:
        geometry = shape(feature["geometry"])
        label = feature["properties"].get("source", "?")
        if geometry.geom_type in ("Polygon", "MultiPolygon"):
            kept.append(feature)
        else:
            print(f"dropped {label}: a {geometry.geom_type}, not an area (the regulation closes it along "
                  "shoreline landmarks without coordinates)")
    _write(ANCHORAGES_OUT, kept)


if __name__ == "__main__":
    build_runway()
    build_anchorages()
