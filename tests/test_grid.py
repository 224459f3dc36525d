"""The planning grid: rasterized classes against the polygons, geography, GeoTIFF, memory guard, ASCII maps."""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
import rasterio
import shapely
from pyproj import Geod

from w2l_mission.config import load_mission
from w2l_mission.errors import W2LError
from w2l_mission.geo.grid import LAND, NO_SURFACE, WATER, GridMap
from w2l_mission.geo.layers import read_area_layer
from w2l_mission.geo.picture import cells_xy, draw_map, save_map_png
from w2l_mission.export.grid_files import write_geotiff
from w2l_mission.geo.rasterize import BYTES_PER_CELL, build_grid, check_memory, grid_spec
from w2l_mission.geo.synthetic import format_ascii, load_ascii, parse_ascii
from w2l_mission.scenario import builtin_scenario

REPO = Path(__file__).resolve().parent.parent
STT = REPO / "missions" / "stt.toml"


@pytest.fixture(scope="module")
def stt_layers():
    mission = load_mission(STT)
    spec = grid_spec(mission)
    land = np.concatenate([read_area_layer(r, "land", spec.crs, spec.box).geometries for r in mission.land])
    zones = np.concatenate([read_area_layer(r, "no_surface", spec.crs, spec.box).geometries for r in mission.no_surface])
    return spec, land, zones, build_grid(spec, land, zones, "stt")


def cell_boxes(grid: GridMap, rows, cols):
    x, y = grid.cell_to_xy(rows, cols)
    h = grid.cell_size / 2
    return shapely.box(x - h, y - h, x + h, y + h)


def test_classes_agree_with_the_polygons(stt_layers):
    spec, land, zones, grid = stt_layers
    rows, cols = np.indices(grid.shape).reshape(2, -1)
    x, y = grid.cell_to_xy(rows, cols)
    centres = shapely.points(x, y)
    boxes = cell_boxes(grid, rows, cols)
    land_union, zone_union = shapely.union_all(land), shapely.union_all(zones)
    classes = grid.classes.reshape(-1)
    # Conservative: a centre in land is LAND; a LAND cell touches land (all_touched; the 1e-6 m pad only
    # absorbs float rounding on shared edges).
    assert np.all(classes[shapely.contains(land_union, centres)] == LAND)
    assert np.all(shapely.intersects(land_union, shapely.buffer(boxes[classes == LAND], 1e-6)))
    # No-surface: a centre in a zone is NO_SURFACE unless the cell touches land (land wins).
    in_zone = shapely.contains(zone_union, centres)
    assert in_zone.sum() > 100  # the deep-draft anchorage is in the grid
    assert np.all(classes[in_zone & (classes != LAND)] == NO_SURFACE)
    assert np.all(shapely.intersects(zone_union, shapely.buffer(boxes[classes == NO_SURFACE], 1e-6)))
    # Water touches neither.
    water = classes == WATER
    assert not shapely.intersects(land_union, shapely.buffer(boxes[water], -1e-6)).any()
    assert not shapely.intersects(zone_union, shapely.buffer(boxes[water], -1e-6)).any()


def test_land_wins_over_no_surface(stt_layers):
    spec, land, zones, _ = stt_layers
    both = build_grid(spec, land, list(land) + list(zones))  # every land polygon also a zone
    assert np.array_equal(both.classes == LAND, build_grid(spec, land, []).classes == LAND)


def test_grid_is_aligned_and_in_utm(stt_layers):
    spec, _, _, grid = stt_layers
    assert grid.crs.to_epsg() == 32620
    assert spec.transform.c % 50 == 0 and spec.transform.f % 50 == 0
    lon_min, lat_min, lon_max, lat_max = load_mission(STT).bounds
    for lon, lat in ((lon_min, lat_min), (lon_max, lat_max)):  # the bounds lie inside the grid
        assert bool(grid.in_bounds(*grid.lonlat_to_cell(lon, lat)))


def test_lonlat_round_trip_within_a_metre(stt_layers):
    grid = stt_layers[3]
    geod = Geod(ellps="WGS84")
    rng = np.random.default_rng(1)
    lon = rng.uniform(-65.0, -64.95, 200)
    lat = rng.uniform(18.31, 18.35, 200)
    lon2, lat2 = grid.xy_to_lonlat(*grid.lonlat_to_xy(lon, lat))
    assert np.max(geod.inv(lon, lat, lon2, lat2)[2]) < 1.0
    rows, cols = rng.integers(0, grid.height, 200), rng.integers(0, grid.width, 200)
    back = grid.lonlat_to_cell(*grid.cell_to_lonlat(rows, cols))
    assert np.array_equal(back[0], rows) and np.array_equal(back[1], cols)
    # A cell is as big on the ground as it says (UTM scale error near the zone's centre is ~0.04 %).
    a = grid.cell_to_lonlat(10, 10)
    b = grid.cell_to_lonlat(10, 30)
    assert abs(geod.inv(a[0], a[1], b[0], b[1])[2] - 20 * grid.cell_size) < 2.0


def test_geotiff_reads_back(stt_layers, tmp_path):
    grid = stt_layers[3]
    path = write_geotiff(grid, tmp_path / "grid.tif")
    with rasterio.open(path) as src:
        assert src.crs.to_epsg() == 32620
        assert src.transform == grid.transform
        assert np.array_equal(src.read(1), grid.classes)
        assert src.tags(1)["CLASS_2"] == "no-surface"
        assert src.colormap(1)[LAND][:3] != src.colormap(1)[WATER][:3]
    assert not list(tmp_path.glob("*.part"))  # written atomically


# Run in a fresh process: GDAL caches the folder's listing from when the GeoTIFF was written, before its
# .aux.xml existed, and would not see the sidecar in this one.
_GDAL_CATEGORY_NAMES = """
import ctypes, glob, os, sys
import rasterio
libs = glob.glob(os.path.join(os.path.dirname(rasterio.__file__), os.pardir, "rasterio.libs", "libgdal*.so*"))
if not libs:
    sys.exit(77)
gdal = ctypes.CDLL(libs[0])
gdal.GDALAllRegister()
gdal.GDALOpen.restype = ctypes.c_void_p
gdal.GDALOpen.argtypes = [ctypes.c_char_p, ctypes.c_int]
gdal.GDALGetRasterBand.restype = ctypes.c_void_p
gdal.GDALGetRasterBand.argtypes = [ctypes.c_void_p, ctypes.c_int]
gdal.GDALGetRasterCategoryNames.restype = ctypes.POINTER(ctypes.c_char_p)
gdal.GDALGetRasterCategoryNames.argtypes = [ctypes.c_void_p]
gdal.GDALGetDescription.restype = ctypes.c_char_p
gdal.GDALGetDescription.argtypes = [ctypes.c_void_p]
band = gdal.GDALGetRasterBand(gdal.GDALOpen(sys.argv[1].encode(), 0), 1)
# As gdalinfo does: the band's description first. GDAL 3.10's GeoTIFF driver reads the .aux.xml lazily, on
# the first metadata or description request, and GetCategoryNames alone does not trigger it.
gdal.GDALGetDescription(band)
names = gdal.GDALGetRasterCategoryNames(band)
i = 0
while names and names[i] is not None:
    print(names[i].decode())
    i += 1
"""


def test_geotiff_class_names_where_gis_tools_show_them(tmp_path):
    """GDAL's category names (what QGIS's identify tool and gdalinfo show), read by GDAL itself through the
    library rasterio bundles, and the QGIS style's legend labels."""
    import subprocess
    import sys
    import xml.etree.ElementTree as ET

    from w2l_mission.geo.grid import CLASS_NAMES
    from w2l_mission.constants import CLASS_COLOURS

    path = write_geotiff(builtin_scenario("training").grid, tmp_path / "grid.tif")
    assert (tmp_path / "grid.tif.aux.xml").is_file() and (tmp_path / "grid.qml").is_file()
    result = subprocess.run([sys.executable, "-c", _GDAL_CATEGORY_NAMES, str(path)], capture_output=True,
                            text=True, timeout=60)
    if result.returncode == 77:
        pytest.skip("rasterio here does not bundle libgdal (not a wheel install): no GDAL to ask")
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == ["water", "land", "no-surface"]

    # QGIS's paletted renderer: value, colour (the GeoTIFF's colour table) and label per class.
    renderer = ET.parse(tmp_path / "grid.qml").getroot().find("pipe/rasterrenderer")
    assert renderer.get("type") == "paletted" and renderer.get("band") == "1"
    entries = {int(e.get("value")): (e.get("label"), e.get("color")) for e in renderer.iter("paletteEntry")}
    with rasterio.open(path) as src:
        colormap = src.colormap(1)
    assert entries == {v: (name, "#%02x%02x%02x" % colormap[v][:3]) for v, name in CLASS_NAMES.items()}
    assert all(colormap[v][:3] == CLASS_COLOURS[v] for v in CLASS_NAMES)


def test_geotiff_of_a_synthetic_grid(tmp_path):
    grid = builtin_scenario("training").grid
    with rasterio.open(write_geotiff(grid, tmp_path / "grid.tif")) as src:
        assert src.crs is None and np.array_equal(src.read(1), grid.classes)


def test_memory_guard_refuses_before_allocating():
    with pytest.raises(W2LError, match=r"m.toml: cell_size_m: the grid would be 3,000 x 3,000 = 9,000,000 cells "
                                       r"\(about 4.5 GB .*more than max_cells = 4,000,000"):
        check_memory(3000, 3000, 4_000_000, "m.toml")
    with pytest.raises(W2LError, match=r"more than the 500 MB a command may take \(50 % of the 1.0 GB of memory free\)"):
        check_memory(2000, 2000, 10**9, "m.toml", available=10**9)
    assert check_memory(100, 100, 10**6, "m.toml", available=10**9) == 10_000 * BYTES_PER_CELL


def test_picture(stt_layers, tmp_path):
    grid = stt_layers[3]
    path = np.array([[40, 20], [40, 21], [41, 21]])
    fig, ax = plt.subplots()
    draw_map(ax, grid, path, title="t")
    x, y = cells_xy(grid, path)
    assert np.allclose(ax.lines[0].get_xdata(), x)  # the path is drawn in the grid's coordinates
    assert any("W" in t.get_text() for t in ax.get_xticklabels())  # lon/lat ticks
    plt.close(fig)
    out = save_map_png(grid, tmp_path / "g.png", path)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- the study's ASCII maps -------------------------------------------------------------------------------


def test_ascii_format_round_trip():
    amap = load_ascii(REPO / "missions" / "envs" / "training.txt")
    assert amap.classes.shape == (30, 30)
    again = parse_ascii(format_ascii(amap.classes, amap.start, amap.goal, header="x"))
    assert np.array_equal(again.classes, amap.classes) and again.start == amap.start and again.goal == amap.goal


@pytest.mark.parametrize("text, fragment", [
    ("..S\n..\n..G\n", "line 2: row has 2 cells but the first row has 3"),
    ("S.x\n..G\n", "line 1, column 3: unknown cell 'x'"),
    ("S.S\n..G\n", "a second S"),
    ("...\n..G\n", "marks no S"),
    ("; only a comment\n", "has no rows"),
])
def test_ascii_mistakes(text, fragment):
    with pytest.raises(W2LError, match=fragment):
        parse_ascii(text, "env.txt")


def lane_runs(classes, path):
    """Lengths of the runs of consecutive NO_SURFACE cells along the path."""
    runs, current = [], 0
    for row, col in path:
        if classes[row, col] == NO_SURFACE:
            current += 1
        elif current:
            runs.append(current)
            current = 0
    return runs + ([current] if current else [])


def test_training_layout():
    lanes, nolanes = builtin_scenario("training"), builtin_scenario("training-nolanes")
    assert lanes.grid.shape == (30, 30)
    # Same map without the lanes (the paper's ablation): every ~ became water, nothing else changed.
    assert np.array_equal(np.where(lanes.grid.classes == NO_SURFACE, WATER, lanes.grid.classes), nolanes.grid.classes)
    assert np.array_equal(lanes.path, nolanes.path)
    # Two large obstacles (4-connected land components of 100+ cells each).
    from scipy import ndimage
    labels, count = ndimage.label(lanes.grid.classes == LAND)
    assert count == 2 and min(np.bincount(labels.ravel())[1:]) >= 100
    # The obstacles force a detour: the path is much longer than the straight line from start to goal.
    assert len(lanes.path) - 1 > 1.5 * (abs(lanes.start[0] - lanes.goal[0]) + abs(lanes.start[1] - lanes.goal[1]))
    # The path crosses both lanes, each in one go.
    assert len(lane_runs(lanes.grid.classes, lanes.path)) == 2


def test_harbour_is_a_strait_a_lane_and_a_harbour_entrance():
    """The held-out map (docs/THRESHOLD.md, "The search fixed at its causes"): the path goes through the 2-cell strait,
    crosses the lane in one go of 4 cells, keeps out of the anchorage and enters the basin through its 3-cell
    entrance."""
    harbour = builtin_scenario("harbour")
    classes, path = harbour.grid.classes, harbour.path
    assert lane_runs(classes, path) == [4]
    strait = [(int(r), int(c)) for r, c in path if 8 <= c <= 13]
    assert len(strait) == 6 and all(14 <= r <= 15 for r, _ in strait)
    for r, c in strait:   # land one cell off the path, on one side or the other, all through the strait
        assert classes[r - 1, c] == LAND or classes[r + 1, c] == LAND
    assert not np.any(classes[path[:, 0], path[:, 1]] == LAND)
    entrance = [(int(r), int(c)) for r, c in path if 26 <= c <= 27]
    assert len(entrance) == 2 and all(13 <= r <= 15 for r, _ in entrance)
    assert tuple(path[-1]) == harbour.goal and classes[harbour.goal] == WATER


def test_reef_is_an_island_a_lane_a_gap_in_a_reef_and_a_headland():
    """The held-out map (docs/THRESHOLD.md, "The search fixed at its causes"): the path crosses the lane in one go of 3
    cells, goes south through the 2-cell gap of the reef that spans the map (land on one side all through it), and
    passes the headland's tip between it and the map's southern edge."""
    reef = builtin_scenario("reef")
    classes, path = reef.grid.classes, reef.path
    assert lane_runs(classes, path) == [3]
    assert all((classes[22:24, c] == LAND).all() for c in range(classes.shape[1]) if c not in (31, 32))
    gap = [(int(r), int(c)) for r, c in path if 22 <= r <= 23]
    assert len(gap) == 2 and all(c in (31, 32) for _, c in gap)
    for r, c in gap:
        assert classes[r, c - 1] == LAND or classes[r, c + 1] == LAND
    tip = [(int(r), int(c)) for r, c in path if 18 <= c <= 20 and r > 23]
    assert len(tip) == 3 and all(26 < r < 29 for r, _ in tip)   # below the headland (rows 24-26), off the edge
    assert not np.any(classes[path[:, 0], path[:, 1]] == LAND)
    assert tuple(path[-1]) == reef.goal and classes[reef.goal] == WATER


def test_tunnel_has_twelve_moves_without_surfacing():
    tunnel = builtin_scenario("tunnel")
    classes, path = tunnel.grid.classes, tunnel.path
    runs = lane_runs(classes, path)
    assert len(runs) == 2 and sum(runs) >= 12
    # Between the two lanes, the path has a gap of at most 2 cells where surfacing is allowed.
    kinds = classes[path[:, 0], path[:, 1]]
    lane_idx = np.flatnonzero(kinds == NO_SURFACE)
    first, last = lane_idx[0], lane_idx[-1]
    gap = int(np.count_nonzero(kinds[first:last + 1] == WATER))
    assert 1 <= gap <= 2
    # From the last surfacing cell before the first lane to the first after the second: 12+ moves in which
    # the vehicle can only surface in that small gap.
    assert (last + 1) - (first - 1) - gap >= 12
    # A corridor between obstacles: along the lanes, land two cells either side of the path (but where the
    # second lane starts at the bend, whose inner side opens onto the first lane's leg).
    walled = 0
    for index in lane_idx:
        row, col = path[index]
        d_row, d_col = path[index + 1] - path[index]
        left, right = (row - 2 * d_col, col + 2 * d_row), (row + 2 * d_col, col - 2 * d_row)
        walled += classes[left] == LAND and classes[right] == LAND
    assert walled >= len(lane_idx) - 1
