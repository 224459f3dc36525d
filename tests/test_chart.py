"""Chart-based maps (issue 12, parts 1, 2 and 4): S-57 ENC cells written with GDAL's S57 writer, a
bathymetry GeoTIFF, each S-57 class in its role, grounding hazards blocking like land in the grid and in the
metric model's collision raster, and the bad input that must stop a command with one line, exit 2."""

from pathlib import Path

import numpy as np
import pytest
import rasterio
import shapely
from affine import Affine

from w2l_mission.cli import main
from w2l_mission.geo.enc_write import EncFeature, write_enc
from w2l_mission.geo.grid import LAND, NO_DEPTH_DATA, NO_SURFACE, POINT_HAZARD, SHALLOW, WATER
from w2l_mission.scenario import load_scenario

# A 2.2 x 2.2 km sea area south of St. Thomas (UTM 20N), 50 m cells; start west, goal east.
BOUNDS = (-64.990, 18.290, -64.970, 18.310)
START, GOAL = (-64.988, 18.300), (-64.972, 18.300)
TRANSIT = 10.0          # vehicle.transit_depth_m
UKC = 2.0               # map.under_keel_clearance_m: water under 12 m is a hazard


def box(lon0, lat0, lon1, lat1):
    return shapely.box(lon0, lat0, lon1, lat1)


def deep_sea():
    """The skin of the earth: deep water over the whole area (and a margin), as a real cell tiles it."""
    return EncFeature("DEPARE", box(-64.995, 18.285, -64.965, 18.315), {"DRVAL1": 30.0, "DRVAL2": 50.0})


def mission(tmp_path: Path, map_lines: str, *, name="chart", model="metric", vehicle="") -> Path:
    text = f"""
name = "{name}"
start = [{START[0]}, {START[1]}]
goal = [{GOAL[0]}, {GOAL[1]}]
bounds = [{', '.join(map(str, BOUNDS))}]
cell_size_m = 50.0
snap_max_m = 100.0

[map]
{map_lines}

[vehicle]
transit_depth_m = {TRANSIT}
{vehicle}

[vehicle.navigation]
model = "{model}"
"""
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def cell_at(grid, lon, lat):
    row, col = grid.lonlat_to_cell(lon, lat)
    return int(row), int(col)


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


# --- every S-57 class in its role ------------------------------------------------------------------------

# (class, geometry, attributes, expected class of the cell at the point, expected hazard kind)
CLASSES = [
    ("LNDARE", box(-64.9805, 18.3060, -64.9785, 18.3080), {}, (-64.9795, 18.3070), LAND, 0),
    ("DEPARE", box(-64.9860, 18.2920, -64.9840, 18.2940), {"DRVAL1": 2.0, "DRVAL2": 5.0},
     (-64.9850, 18.2930), LAND, SHALLOW),
    ("DEPARE", box(-64.9760, 18.2920, -64.9740, 18.2940), {}, (-64.9750, 18.2930), LAND, SHALLOW),  # unknown
    ("DRGARE", box(-64.9820, 18.2920, -64.9800, 18.2940), {"DRVAL1": 8.0}, (-64.9810, 18.2930), LAND, SHALLOW),
    ("DRGARE", box(-64.9790, 18.2920, -64.9770, 18.2940), {"DRVAL1": 14.0}, (-64.9780, 18.2930), WATER, 0),
    ("OBSTRN", shapely.Point(-64.9860, 18.3070), {}, (-64.9860, 18.3070), LAND, POINT_HAZARD),  # depth unknown
    ("WRECKS", shapely.Point(-64.9840, 18.3070), {"VALSOU": 6.5}, (-64.9840, 18.3070), LAND, POINT_HAZARD),
    ("UWTROC", shapely.Point(-64.9820, 18.3070), {"VALSOU": 25.0}, (-64.9820, 18.3070), WATER, 0),  # deep
    ("ACHARE", box(-64.9880, 18.2950, -64.9865, 18.2965), {}, (-64.9872, 18.2957), NO_SURFACE, 0),
    ("FAIRWY", box(-64.9850, 18.2950, -64.9835, 18.2965), {}, (-64.9842, 18.2957), NO_SURFACE, 0),
    ("TSSLPT", box(-64.9820, 18.2950, -64.9805, 18.2965), {}, (-64.9812, 18.2957), NO_SURFACE, 0),
    ("TSEZNE", box(-64.9790, 18.2950, -64.9775, 18.2965), {}, (-64.9782, 18.2957), NO_SURFACE, 0),
    ("RESARE", box(-64.9760, 18.2950, -64.9745, 18.2965), {}, (-64.9752, 18.2957), WATER, 0),  # not in the table
]


@pytest.fixture(scope="module")
def every_class_cell(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("enc")
    features = [deep_sea()] + [EncFeature(a, g, attrs) for a, g, attrs, *_ in CLASSES]
    features.append(EncFeature("COALNE", shapely.LineString([(-64.9750, 18.3040), (-64.9750, 18.3080)])))
    return write_enc(folder / "US5TEST1.000", features)


def test_each_s57_class_lands_in_its_role(tmp_path, every_class_cell):
    scenario = load_scenario(mission(tmp_path, f'enc = ["{every_class_cell}"]\nunder_keel_clearance_m = {UKC}\n'
                                               "point_hazard_radius_m = 30.0"))
    grid = scenario.grid
    for acronym, _, attributes, point, expected, kind in CLASSES:
        cell = cell_at(grid, *point)
        assert (grid.classes[cell], grid.hazards[cell]) == (expected, kind), (acronym, attributes)
    # the coastline (a line) is burnt in as land
    assert grid.classes[cell_at(grid, -64.9750, 18.3060)] == LAND
    # the point hazard's radius: 30 m round the wreck blocks the neighbouring cells it reaches, not 100 m off
    x, y = grid.lonlat_to_xy(-64.9840, 18.3070)
    assert grid.classes[grid.xy_to_cell(x + 25, y)] == LAND
    assert grid.classes[grid.xy_to_cell(x + 100, y)] == WATER
    # the metric model's collision raster blocks the same hazards at its finer cells
    fine = scenario.hazard
    factor = fine.shape[0] // grid.height
    for acronym, _, attributes, point, expected, kind in CLASSES:
        if kind:
            row, col = grid.lonlat_to_cell(*point)
            x, y = grid.lonlat_to_xy(*point)
            t = ~Affine(grid.transform.a / factor, 0, grid.transform.c, 0, grid.transform.e / factor, grid.transform.f)
            fc, fr = (int(v) for v in t @ (x, y))
            assert fine[fr, fc] == LAND, acronym


def test_the_class_table_is_overridden_in_the_mission(tmp_path, every_class_cell):
    scenario = load_scenario(mission(tmp_path, f'enc = ["{every_class_cell}"]\n'
                                               'enc_classes = { RESARE = "no_surface", FAIRWY = "ignore", '
                                               'WRECKS = "ignore" }'))
    grid = scenario.grid
    assert grid.classes[cell_at(grid, -64.9752, 18.2957)] == NO_SURFACE     # RESARE now no-surface
    assert grid.classes[cell_at(grid, -64.9842, 18.2957)] == WATER          # FAIRWY ignored
    assert grid.classes[cell_at(grid, -64.9840, 18.3070)] == WATER          # WRECKS ignored


def test_a_deeper_transit_makes_deep_areas_shallow(tmp_path, every_class_cell):
    """DRVAL1 is compared with transit depth + clearance: at 20 m + 2 m, the 14 m dredged area blocks."""
    text = mission(tmp_path, f'enc = ["{every_class_cell}"]').read_text()
    (tmp_path / "deep.toml").write_text(text.replace(f"transit_depth_m = {TRANSIT}", "transit_depth_m = 20.0"))
    grid = load_scenario(tmp_path / "deep.toml").grid
    assert grid.hazards[cell_at(grid, -64.9780, 18.2930)] == SHALLOW
    assert grid.hazards[cell_at(grid, -64.9820, 18.3070)] == 0   # the 25 m rock is still deep enough


# --- the path goes round a shallow patch --------------------------------------------------------------------


def test_a_shallow_patch_between_start_and_goal_makes_the_path_go_round_it(tmp_path):
    patch = box(-64.9820, 18.2960, -64.9780, 18.3040)
    open_sea = load_scenario(mission(tmp_path, f'enc = ["{write_enc(tmp_path / "A.000", [deep_sea()])}"]',
                                     name="open"))
    shoal = write_enc(tmp_path / "B.000", [deep_sea(), EncFeature("DEPARE", patch, {"DRVAL1": 4.0})])
    scenario = load_scenario(mission(tmp_path, f'enc = ["{shoal}"]', name="shoal"))
    grid = scenario.grid
    lon, lat = grid.cell_to_lonlat(scenario.path[:, 0], scenario.path[:, 1])
    inside = shapely.contains_xy(patch, lon, lat)
    assert not inside.any()
    assert (grid.classes[scenario.path[:, 0], scenario.path[:, 1]] != LAND).all()
    # the straight line crosses the patch, so going round it is longer
    assert shapely.contains_xy(patch, -64.980, 18.300)
    assert scenario.path_length_m > open_sea.path_length_m + 200


# --- bathymetry ---------------------------------------------------------------------------------------------


def write_bathymetry(path: Path, *, positive="down", hole=False, shoal=True, bounds=(-64.995, 18.285, -64.965, 18.315),
                     crs="EPSG:4326", nodata=-9999.0) -> Path:
    """A made-up depth grid (0.0005 degrees, about 55 m) over the area: 40 m deep, a 5 m shoal in the middle,
    a square of no data if `hole`; in metres below the surface ("down") or as elevations ("up")."""
    step = 0.0005
    width, height = round((bounds[2] - bounds[0]) / step), round((bounds[3] - bounds[1]) / step)
    lon = bounds[0] + (np.arange(width) + 0.5) * step
    lat = bounds[3] - (np.arange(height) + 0.5) * step
    lon, lat = np.meshgrid(lon, lat)
    depth = np.full(lon.shape, 40.0)
    if shoal:
        depth[(np.abs(lon + 64.980) < 0.0015) & (np.abs(lat - 18.300) < 0.0030)] = 5.0
    values = depth if positive == "down" else -depth
    if hole:
        values[(np.abs(lon + 64.975) < 0.0010) & (np.abs(lat - 18.293) < 0.0010)] = nodata
    with rasterio.open(path, "w", driver="GTiff", width=width, height=height, count=1, dtype="float32", crs=crs,
                       transform=Affine(step, 0, bounds[0], 0, -step, bounds[3]), nodata=nodata) as dst:
        dst.write(values.astype("float32"), 1)
    return path


@pytest.mark.parametrize("positive", ["down", "up"])
def test_bathymetry_marks_the_shallow_cells_and_the_path_goes_round(tmp_path, positive):
    tif = write_bathymetry(tmp_path / "depth.tif", positive=positive)
    scenario = load_scenario(mission(tmp_path, f'depth = {{ path = "{tif.name}", positive = "{positive}" }}'))
    grid = scenario.grid
    assert grid.hazards[cell_at(grid, -64.980, 18.300)] == SHALLOW
    assert grid.classes[cell_at(grid, -64.986, 18.300)] == WATER
    rows, cols = scenario.path[:, 0], scenario.path[:, 1]
    assert (grid.classes[rows, cols] != LAND).all()
    assert scenario.hazard is not None and (scenario.hazard == LAND).any()


def test_elevations_read_as_depths_are_one_line(tmp_path, capsys):
    """Elevations read as depths put the whole sea above the surface: the line says the sign is wrong."""
    tif = write_bathymetry(tmp_path / "depth.tif", positive="up")
    code = main(["grid", str(mission(tmp_path, f'depth = {{ path = "{tif.name}", positive = "down" }}')),
                 "-o", str(tmp_path / "out")])
    line = one_error_line(capsys)
    assert code == 2 and "map.depth" in line and "likely holds elevations" in line and 'positive = "up"' in line


def test_a_bathymetry_no_data_cell_is_reported_and_planned_as_a_hazard(tmp_path, capsys):
    tif = write_bathymetry(tmp_path / "depth.tif", hole=True)
    path = mission(tmp_path, f'depth = {{ path = "{tif.name}", positive = "down" }}')
    scenario = load_scenario(path)
    grid = scenario.grid
    assert grid.hazards[cell_at(grid, -64.975, 18.293)] == NO_DEPTH_DATA
    assert grid.classes[cell_at(grid, -64.975, 18.293)] == LAND
    notes = [n for n in scenario.notes if "has no data" in n]
    assert len(notes) == 1 and "depth.tif (map.depth)" in notes[0] and "grounding hazards" in notes[0]
    assert main(["grid", str(path), "-o", str(tmp_path / "out")]) == 0
    assert "no data under" in capsys.readouterr().err


def test_bathymetry_in_another_crs_is_reprojected(tmp_path):
    """The same depths written in UTM 20N give the shoal at the same place."""
    from pyproj import Transformer

    to_utm = Transformer.from_crs(4326, 32620, always_xy=True)
    x0, y0 = to_utm.transform(-64.995, 18.285)
    x1, y1 = to_utm.transform(-64.965, 18.315)
    step = 25.0
    width, height = int((x1 - x0) / step), int((y1 - y0) / step)
    xs, ys = x0 + (np.arange(width) + 0.5) * step, y1 - (np.arange(height) + 0.5) * step
    xs, ys = np.meshgrid(xs, ys)
    lon, lat = Transformer.from_crs(32620, 4326, always_xy=True).transform(xs, ys)
    depth = np.where((np.abs(lon + 64.980) < 0.0015) & (np.abs(lat - 18.300) < 0.0030), 5.0, 40.0)
    with rasterio.open(tmp_path / "utm.tif", "w", driver="GTiff", width=width, height=height, count=1,
                       dtype="float32", crs="EPSG:32620", transform=Affine(step, 0, x0, 0, -step, y1)) as dst:
        dst.write(depth.astype("float32"), 1)
    grid = load_scenario(mission(tmp_path, 'depth = { path = "utm.tif", positive = "down" }')).grid
    assert grid.hazards[cell_at(grid, -64.980, 18.300)] == SHALLOW
    assert grid.hazards[cell_at(grid, -64.986, 18.300)] == 0


# --- bad input: one line, exit 2 --------------------------------------------------------------------------


def test_an_enc_without_the_expected_layers_is_one_line(tmp_path, capsys):
    cell = write_enc(tmp_path / "ONLYANCH.000", [EncFeature("ACHARE", box(-64.985, 18.295, -64.980, 18.300))])
    code = main(["grid", str(mission(tmp_path, f'enc = ["{cell.name}"]')), "-o", str(tmp_path / "out")])
    line = one_error_line(capsys)
    assert code == 2
    assert "ONLYANCH.000" in line and "map.enc[0]" in line and "DEPARE" in line and "LNDARE" in line
    assert "enc_classes" in line
    assert not (tmp_path / "out").exists()


def test_a_file_that_is_no_enc_is_one_line(tmp_path, capsys):
    (tmp_path / "fake.000").write_text("not an ISO 8211 file\n")
    code = main(["grid", str(mission(tmp_path, 'enc = ["fake.000"]')), "-o", str(tmp_path / "out")])
    line = one_error_line(capsys)
    assert code == 2 and "fake.000" in line and "map.enc[0]" in line


def test_an_enc_elsewhere_is_one_line(tmp_path, capsys):
    far = write_enc(tmp_path / "FAR.000", [EncFeature("DEPARE", box(10.0, 50.0, 10.1, 50.1), {"DRVAL1": 30.0})])
    code = main(["grid", str(mission(tmp_path, f'enc = ["{far.name}"]')), "-o", str(tmp_path / "out")])
    line = one_error_line(capsys)
    assert code == 2 and "FAR.000" in line and "no feature inside the mission area" in line


def test_an_unknown_s57_class_in_the_mapping_is_one_line(tmp_path, capsys, every_class_cell):
    path = mission(tmp_path, f'enc = ["{every_class_cell}"]\nenc_classes = {{ RESAR = "no_surface" }}')
    code = main(["grid", str(path), "-o", str(tmp_path / "out")])
    line = one_error_line(capsys)
    assert code == 2
    assert path.name in line and "map.enc_classes.RESAR" in line and "not an S-57 object class" in line
    assert "did you mean 'RESARE'?" in line


def test_an_unknown_role_in_the_mapping_is_one_line(tmp_path, capsys, every_class_cell):
    path = mission(tmp_path, f'enc = ["{every_class_cell}"]\nenc_classes = {{ RESARE = "no-surface" }}')
    assert main(["grid", str(path), "-o", str(tmp_path / "out")]) == 2
    line = one_error_line(capsys)
    assert "map.enc_classes.RESARE" in line and "'no_surface'" in line


def test_a_bathymetry_raster_that_does_not_cover_the_mission_is_one_line(tmp_path, capsys):
    tif = write_bathymetry(tmp_path / "small.tif", bounds=(-64.995, 18.285, -64.980, 18.315))
    path = mission(tmp_path, f'depth = {{ path = "{tif.name}", positive = "down" }}')
    code = main(["grid", str(path), "-o", str(tmp_path / "out")])
    line = one_error_line(capsys)
    assert code == 2
    assert path.name in line and "map.depth" in line and "small.tif does not cover the mission" in line
    assert "EPSG:4326" in line and "give a raster over the whole mission area" in line


@pytest.mark.parametrize("entry, fragment", [
    ('"depth.tif"', "say whether the raster holds depths or elevations"),
    ('{ path = "depth.tif", positive = "downwards" }', 'must be "down" (depths) or "up"'),
    ('{ path = "depth.tif", positive = "down", nodata = 0 }', "unknown key"),
    ('{ path = "missing.tif", positive = "down" }', "missing.tif not found"),
])
def test_a_bad_depth_entry_is_one_line(tmp_path, capsys, entry, fragment):
    write_bathymetry(tmp_path / "depth.tif")
    path = mission(tmp_path, f"depth = {entry}")
    assert main(["grid", str(path), "-o", str(tmp_path / "out")]) == 2
    line = one_error_line(capsys)
    assert path.name in line and "map.depth" in line and fragment in line


def test_chart_settings_without_a_chart_are_refused(tmp_path, capsys):
    land = tmp_path / "land.geojson"
    land.write_text('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": '
                    '{"type": "Polygon", "coordinates": [[[-64.98, 18.306], [-64.978, 18.306], [-64.978, 18.308], '
                    '[-64.98, 18.306]]]}}]}')
    path = mission(tmp_path, 'land = ["land.geojson"]\nenc_classes = { RESARE = "no_surface" }')
    assert main(["grid", str(path), "-o", str(tmp_path / "out")]) == 2
    assert "map.enc_classes: applies to map.enc" in one_error_line(capsys)


def test_the_default_class_table_is_the_documented_one():
    """docs/DESIGN.md, "The map from a chart" lists the table; the code's defaults must be those rows."""
    from w2l_mission.s57 import DEFAULT_CLASS_ROLES

    design = (Path(__file__).resolve().parent.parent / "docs" / "DESIGN.md").read_text()
    rows = {line.split("|")[1].strip(" `"): line.split("|")[2].strip(" `") for line in design.splitlines()
            if line.startswith("| `") and line.count("|") >= 4 and line.split("|")[1].strip(" `").isupper()}
    assert rows == dict(DEFAULT_CLASS_ROLES)


def test_the_bundled_chart_mission_grids_with_every_hazard_kind(tmp_path, capsys):
    assert main(["grid", "stt-chart", "-o", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "of the land, chart hazards: shallow water" in out
    grid = load_scenario(Path(__file__).resolve().parent.parent / "missions" / "stt-chart.toml").grid
    assert (grid.hazards == SHALLOW).sum() > 100 and (grid.hazards == POINT_HAZARD).any()
    assert (grid.classes == NO_SURFACE).any()          # the real anchorage, from the cell's ACHARE
    assert grid.hazards[cell_at(grid, -64.9800, 18.3305)] == SHALLOW   # the made-up shoal
    assert (tmp_path / "out" / "grid.png").stat().st_size > 0


def test_moved_to_water_is_said_only_of_a_point_that_moved(tmp_path, capsys):
    """The start lies in open water: its cell is kept and the summary says so (its cell centre is some metres
    off, which is not a move); the goal lies on an islet and is moved off it."""
    islet = box(GOAL[0] - 0.0008, GOAL[1] - 0.0008, GOAL[0] + 0.0008, GOAL[1] + 0.0008)
    cell = write_enc(tmp_path / "MOVE.000", [deep_sea(), EncFeature("LNDARE", islet)])
    path = mission(tmp_path, f'enc = ["{cell.name}"]')
    assert main(["grid", str(path), "-o", str(tmp_path / "out")]) == 0
    line = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("path:"))
    scenario = load_scenario(path)
    assert not scenario.moved_to_water("start") and scenario.moved_to_water("goal")
    assert f"start {scenario.start} in water where given ({scenario.start_snap_m:.0f} m from its cell's centre)" in line
    assert f"goal {scenario.goal} moved {scenario.goal_snap_m:.0f} m to water" in line
    assert "start" in line and line.count("moved") == 1
