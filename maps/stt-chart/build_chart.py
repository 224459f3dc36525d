"""Build the example chart of `missions/stt-chart.toml`: an S-57 ENC cell and a bathymetry GeoTIFF.

MADE FOR THE EXAMPLE, NOT A CHART: no ENC or bathymetry of St. Thomas is available offline, so this script
makes them. What is real: the land and coastline (GSHHG, `maps/stt/gshhg_f_land_stt.geojson`, with the
airport landfill `maps/stt/runway_landfill.geojson`) and the anchorages (33 CFR 110.250,
`maps/stt/anchorages_no_surface.geojson`). What is made up: every depth (depth areas in bands of distance
from the coast, a shoal on the route, the bathymetry raster) and the rock, wreck and obstruction.

    python maps/stt-chart/build_chart.py     # rewrites US5STTEX.000 and bathymetry_made_up.tif

Deterministic: the same inputs give the same bytes.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import rasterio
import shapely
from affine import Affine
from pyproj import Transformer

from w2l_mission.geo.enc_write import EncFeature, write_enc

HERE = Path(__file__).resolve().parent
STT = HERE.parent / "stt"
CELL = HERE / "US5STTEX.000"
BATHYMETRY = HERE / "bathymetry_made_up.tif"
# The cell's extent: the mission's bounds and a margin (lon_min, lat_min, lon_max, lat_max).
EXTENT = (-65.010, 18.305, -64.945, 18.357)
UTM = "EPSG:32620"
# Made-up depth areas: (DRVAL1, DRVAL2, metres from the coast where the band ends).
DEPTH_BANDS = [(0.0, 2.0, 30.0), (2.0, 5.0, 70.0), (5.0, 10.0, 250.0), (10.0, 20.0, 700.0), (20.0, 50.0, None)]
# A made-up shoal on the route south of the airport (centre lon, lat; radius m; least depth m).
SHOAL = (-64.9800, 18.3305, 100.0, 2.0)
# Made-up point hazards: (class, lon, lat, VALSOU or None = depth unknown).
POINTS = [("WRECKS", -64.9705, 18.3280, 3.0), ("OBSTRN", -64.9855, 18.3335, None),
          ("UWTROC", -64.9905, 18.3400, 1.5)]
# Made-up bathymetry: depth = 1 m + 5 % of the distance from the coast, at most 60 m; land +3 m.
# 0.0002 degrees is about 21 m. Elevations (positive up, as GEBCO), to show the mission stating it.
STEP_DEG = 0.0002


def _features(path: Path):
    return [shapely.geometry.shape(f["geometry"]) for f in json.loads(path.read_text())["features"]]


def main() -> None:
    to_utm = Transformer.from_crs(4326, UTM, always_xy=True)
    to_lonlat = Transformer.from_crs(UTM, 4326, always_xy=True)
    extent = shapely.box(*EXTENT)
    land_ll = shapely.union_all(_features(STT / "gshhg_f_land_stt.geojson") + _features(STT / "runway_landfill.geojson"))
    land_ll = shapely.intersection(land_ll, extent)
    land = shapely.transform(land_ll, lambda x, y: to_utm.transform(x, y), interleaved=False)
    box_utm = shapely.transform(extent, lambda x, y: to_utm.transform(x, y), interleaved=False)
    sea = box_utm.difference(land)

    def lonlat(geometry):
        return shapely.transform(geometry, lambda x, y: to_lonlat.transform(x, y), interleaved=False)

    features = [EncFeature("M_COVR", extent, {"CATCOV": 1})]
    for polygon in shapely.get_parts(land_ll):
        features.append(EncFeature("LNDARE", polygon))
    for line in shapely.get_parts(shapely.intersection(land_ll.boundary, extent.buffer(-1e-6))):
        if line.length > 0:
            features.append(EncFeature("COALNE", line))
    inner = shapely.Polygon()
    for drval1, drval2, outer in DEPTH_BANDS:
        reach = sea if outer is None else sea.intersection(land.buffer(outer, quad_segs=4))
        band = reach.difference(inner)
        inner = inner.union(reach)
        for polygon in shapely.get_parts(lonlat(band.simplify(2.0))):
            if polygon.area > 0:
                features.append(EncFeature("DEPARE", polygon, {"DRVAL1": drval1, "DRVAL2": drval2}))
    lon, lat, radius, least = SHOAL
    centre = shapely.Point(to_utm.transform(lon, lat))
    features.append(EncFeature("DEPARE", lonlat(centre.buffer(radius, quad_segs=8)), {"DRVAL1": least, "DRVAL2": 5.0}))
    for acronym, lon, lat, valsou in POINTS:
        features.append(EncFeature(acronym, shapely.Point(lon, lat), {} if valsou is None else {"VALSOU": valsou}))
    for anchorage in _features(STT / "anchorages_no_surface.geojson"):
        if anchorage.intersects(extent):
            features.append(EncFeature("ACHARE", anchorage.intersection(extent)))
    write_enc(CELL, features, comment="MADE FOR THE w2l-mission EXAMPLE, NOT FOR NAVIGATION: depths made up")
    print(f"wrote {CELL.name}: {len(features)} features")

    width = round((EXTENT[2] - EXTENT[0]) / STEP_DEG)
    height = round((EXTENT[3] - EXTENT[1]) / STEP_DEG)
    lons = EXTENT[0] + (np.arange(width) + 0.5) * STEP_DEG
    lats = EXTENT[3] - (np.arange(height) + 0.5) * STEP_DEG
    lon_grid, lat_grid = np.meshgrid(lons, lats)
    x, y = to_utm.transform(lon_grid, lat_grid)
    points = shapely.points(x, y)
    distance = shapely.distance(points, land.boundary)
    on_land = shapely.contains_xy(land, x, y)
    depth = np.minimum(1.0 + 0.05 * distance, 60.0)
    shoal_distance = np.hypot(x - centre.x, y - centre.y)
    depth = np.where(shoal_distance < radius, np.minimum(depth, least + shoal_distance / radius * 3.0), depth)
    elevation = np.where(on_land, 3.0, -depth).astype("float32")
    with rasterio.open(BATHYMETRY, "w", driver="GTiff", width=width, height=height, count=1, dtype="float32",
                       crs="EPSG:4326", transform=Affine(STEP_DEG, 0, EXTENT[0], 0, -STEP_DEG, EXTENT[3]),
                       nodata=-32768.0, compress="deflate") as dst:
        dst.write(elevation, 1)
        dst.update_tags(NOTE="MADE UP for the w2l-mission example, not a survey: elevation = -(1 m + 5 % of "
                             "the distance from the GSHHG coast), a made-up shoal; land +3 m",
                        UNITS="metres, positive up")
    print(f"wrote {BATHYMETRY.name}: {width} x {height}")


if __name__ == "__main__":
    main()
