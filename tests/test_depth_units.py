"""Bathymetry units (issue 21, docs/DESIGN.md, "The map from a chart"): `[map] depth = { ..., units = "m" | "ft" |
"fathom" }`, the raster's own unit read from its metadata, feet and fathoms giving the same hazards as metres, and the
errors where the unit cannot be known or is contradicted: one line each, no WKT, extents in degrees."""

import numpy as np
import pytest
import rasterio

from test_chart import mission, one_error_line, write_bathymetry
from w2l_mission.cli import main
from w2l_mission.scenario import load_scenario

FT, FATHOM = 0.3048, 1.8288


def rescale(path, metres_per_unit: float, *, unit: str = "", crs=None):
    """The raster's depths in another unit (no-data kept), with band 1's unit type `unit` and, if given,
    another CRS label (the same coordinates)."""
    with rasterio.open(path, "r+") as dst:
        values = dst.read(1, masked=True)
        dst.write(np.ma.filled(values / metres_per_unit, dst.nodata).astype("float32"), 1)
        if unit:
            dst.units = (unit,)
        if crs is not None:
            dst.crs = crs
    return path


def hazards_of(tmp_path, entry: str, name: str):
    grid = load_scenario(mission(tmp_path, f"depth = {entry}", name=name)).grid
    return grid.classes, grid.hazards


@pytest.fixture
def metric(tmp_path):
    write_bathymetry(tmp_path / "m.tif")
    return hazards_of(tmp_path, '{ path = "m.tif", positive = "down" }', "metres")


@pytest.mark.parametrize("case", ["ft stated", "ft in the band's metadata", "fathom stated",
                                  "ft stated, elevations", "US survey feet in the vertical CRS"])
def test_feet_and_fathoms_give_the_same_hazards_as_metres(tmp_path, metric, case):
    classes, hazards = metric
    assert (hazards != 0).sum() > 10   # the shoal is there to be found
    positive = "up" if "elevations" in case else "down"
    tif = write_bathymetry(tmp_path / "other.tif", positive=positive)
    if case == "ft stated" or case == "ft stated, elevations":
        rescale(tif, FT)
        entry = f'{{ path = "other.tif", positive = "{positive}", units = "ft" }}'
    elif case == "ft in the band's metadata":
        rescale(tif, FT, unit="ft")
        entry = '{ path = "other.tif", positive = "down" }'
    elif case == "fathom stated":
        rescale(tif, FATHOM)
        entry = '{ path = "other.tif", positive = "down", units = "fathom" }'
    else:
        # WGS 84 + NAVD88 height (ftUS): the unit is the vertical CRS's axis
        rescale(tif, 1200 / 3937, crs=rasterio.crs.CRS.from_user_input("EPSG:4326+6360"))
        entry = f'{{ path = "other.tif", positive = "{positive}" }}'
    other_classes, other_hazards = hazards_of(tmp_path, entry, "other")
    np.testing.assert_array_equal(other_hazards, hazards)
    np.testing.assert_array_equal(other_classes, classes)


def test_feet_read_as_metres_would_lose_the_shoal(tmp_path, metric):
    """The check has teeth: the same feet raster without its unit is read as metres, and the 5 m shoal (16 ft)
    becomes deep enough at 12 m."""
    _classes, hazards = metric
    rescale(write_bathymetry(tmp_path / "ft.tif"), FT)
    _, unstated = hazards_of(tmp_path, '{ path = "ft.tif", positive = "down" }', "unstated")
    assert (unstated != 0).sum() < (hazards != 0).sum()


BAD = [
    ("a contradiction", lambda t: rescale(t, FT, unit="ft"), ', units = "m"',
     ['is in ft by its band unit', 'map.depth.units = "m"']),
    ("an unknown band unit", lambda t: rescale(t, 1.0, unit="furlong"), "",
     ["says its values are in 'furlong'", "none of m, ft, fathom"]),
    ("an unknown units value", lambda t: t, ', units = "yards"', ["map.depth.units", "'m', 'ft', 'fathom'"]),
    ("values off with no unit", lambda t: _undeclared_nodata(t), "",
     ["states no unit", "-32768", "beyond any sea's depth", "map.depth.units"]),
    ("a CRS in feet without units", lambda t: _feet_crs(t), "",
     ["is in a CRS of feet", 'map.depth.units = "ft"']),
]


def _undeclared_nodata(path):
    """A raster whose no-data value (-32768) is not declared as such: read as depths it is 32 km deep."""
    with rasterio.open(path, "r+") as dst:
        values = dst.read(1)
        rows, cols = values.shape
        values[rows // 2:rows // 2 + 5, cols // 3:cols // 3 + 5] = -32768   # inside the mission
        dst.write(values, 1)
        dst.nodata = None
    return path


def _feet_crs(path):
    """The same depths on a grid of UTM 20N in feet (the corners' footprint): a raster of a feet CRS that
    does not say its values' unit."""
    from pyproj import CRS, Transformer

    feet = CRS.from_proj4("+proj=utm +zone=20 +datum=WGS84 +units=ft +no_defs")
    to_feet = Transformer.from_crs(4326, feet, always_xy=True)
    with rasterio.open(path) as src:
        data, b, nodata = src.read(1), src.bounds, src.nodata
    x0, y0 = to_feet.transform(b.left, b.bottom)
    x1, y1 = to_feet.transform(b.right, b.top)
    from affine import Affine

    height, width = data.shape
    with rasterio.open(path, "w", driver="GTiff", width=width, height=height, count=1, dtype="float32",
                       crs=rasterio.crs.CRS.from_wkt(feet.to_wkt()), nodata=nodata,
                       transform=Affine((x1 - x0) / width, 0, x0, 0, -(y1 - y0) / height, y1)) as dst:
        dst.write(data, 1)
    return path


@pytest.mark.parametrize("name, damage, extra, fragments", BAD, ids=[b[0] for b in BAD])
def test_a_unit_that_cannot_be_known_or_is_contradicted_is_one_line(tmp_path, capsys, name, damage, extra, fragments):
    damage(write_bathymetry(tmp_path / "d.tif"))
    path = mission(tmp_path, f'depth = {{ path = "d.tif", positive = "down"{extra} }}')
    out = tmp_path / "out"
    assert main(["grid", str(path), "-o", str(out)]) == 2
    line = one_error_line(capsys)
    assert path.name in line and "map.depth" in line, line
    for fragment in fragments:
        assert fragment in line, line
    assert not out.exists()


def test_a_compound_crs_raster_that_does_not_cover_is_one_short_line_in_degrees(tmp_path, capsys):
    """The issue's case: the compound CRS was printed as ~900 characters of WKT, northings as 4.4951e+06."""
    from pyproj import Transformer

    to_utm = Transformer.from_crs(4326, 32620, always_xy=True)
    x0, y0 = to_utm.transform(-64.995, 18.285)
    x1, y1 = to_utm.transform(-64.980, 18.315)   # the western half only
    from affine import Affine

    with rasterio.open(tmp_path / "half.tif", "w", driver="GTiff", width=40, height=60, count=1, dtype="float32",
                       crs=rasterio.crs.CRS.from_user_input("EPSG:32620+5703"),
                       transform=Affine((x1 - x0) / 40, 0, x0, 0, -(y1 - y0) / 60, y1)) as dst:
        dst.write(np.full((60, 40), -40.0, np.float32), 1)
    path = mission(tmp_path, 'depth = { path = "half.tif", positive = "up" }')
    assert main(["grid", str(path), "-o", str(tmp_path / "out")]) == 2
    line = one_error_line(capsys)
    assert "half.tif does not cover the mission" in line and "lon -64.99" in line and "lat 18.2" in line
    assert "WGS 84 / UTM zone 20N + NAVD88 height" in line
    message = line.split("does not cover the mission")[1]
    assert "e+0" not in line and "COMPOUNDCRS" not in line and "PROJCRS" not in line and len(message) < 250, line
