"""Every S-57 geometry in its role (issue 21, docs/DESIGN.md, "The map from a chart"): points and lines of land and
hazard classes buffered, unsurveyed water a hazard, the chart's own RADIUS, update files applied and a bad one refused
in one line, each with a cell written by GDAL's own S57 writer."""

from pathlib import Path

import numpy as np
import pytest
import shapely

from test_chart import GOAL, START, box, cell_at, deep_sea, mission, one_error_line
from w2l_mission.cli import main
from w2l_mission.geo.enc_write import EncFeature, write_enc
from w2l_mission.geo.grid import LAND, NO_DEPTH_DATA, NO_SURFACE, POINT_HAZARD, SHALLOW, WATER
from w2l_mission.s57 import DEFAULT_CLASS_ROLES
from w2l_mission.scenario import load_scenario

MIDDLE = ((START[0] + GOAL[0]) / 2, START[1])   # on the straight line from start to goal


def path_lonlat(scenario):
    return scenario.grid.cell_to_lonlat(scenario.path[:, 0], scenario.path[:, 1])


def straight_length(tmp_path) -> float:
    open_sea = write_enc(tmp_path / "OPEN.000", [deep_sea()])
    return load_scenario(mission(tmp_path, f'enc = ["{open_sea}"]', name="open")).path_length_m


def clearance_m(scenario, lon, lat) -> float:
    """The least distance from the path's cell centres to the point (lon, lat), metres."""
    grid = scenario.grid
    x, y = grid.lonlat_to_xy(lon, lat)
    px, py = grid.cell_to_xy(scenario.path[:, 0], scenario.path[:, 1])
    return float(np.min(np.hypot(np.asarray(px) - x, np.asarray(py) - y)))


def test_an_islet_charted_as_a_point_between_start_and_goal_makes_the_path_go_round(tmp_path):
    cell = write_enc(tmp_path / "ISLET.000", [deep_sea(), EncFeature("LNDARE", shapely.Point(*MIDDLE))])
    scenario = load_scenario(mission(tmp_path, f'enc = ["{cell.name}"]\npoint_hazard_radius_m = 150.0',
                                     name="islet"))
    grid = scenario.grid
    assert grid.classes[cell_at(grid, *MIDDLE)] == LAND
    # buffered by the radius: land 100 m off the point, water 250 m off it
    x, y = grid.lonlat_to_xy(*MIDDLE)
    assert grid.classes[grid.xy_to_cell(x, y + 100)] == LAND
    assert grid.classes[grid.xy_to_cell(x, y + 250)] == WATER
    assert (grid.classes[scenario.path[:, 0], scenario.path[:, 1]] != LAND).all()
    assert clearance_m(scenario, *MIDDLE) > 150
    assert scenario.path_length_m > straight_length(tmp_path) + 20   # a detour, of straight legs round it


def test_an_unsurveyed_patch_between_start_and_goal_makes_the_path_go_round(tmp_path):
    patch = box(MIDDLE[0] - 0.002, MIDDLE[1] - 0.004, MIDDLE[0] + 0.002, MIDDLE[1] + 0.004)
    cell = write_enc(tmp_path / "UNSURV.000", [deep_sea(), EncFeature("UNSARE", patch)])
    scenario = load_scenario(mission(tmp_path, f'enc = ["{cell.name}"]', name="unsurveyed"))
    grid = scenario.grid
    assert (grid.classes[cell_at(grid, *MIDDLE)], grid.hazards[cell_at(grid, *MIDDLE)]) == (LAND, NO_DEPTH_DATA)
    lon, lat = path_lonlat(scenario)
    assert not shapely.contains_xy(patch, lon, lat).any()
    assert scenario.path_length_m > straight_length(tmp_path) + 200
    # no bathymetry was given: nothing is blamed on one
    assert not [n for n in scenario.notes if "map.depth" in n]


# (class, geometry, attributes, point to look at, expected class, expected hazard kind)
GEOMETRIES = [
    ("LNDARE", shapely.LineString([(-64.9860, 18.3040), (-64.9840, 18.3040)]), {}, (-64.9850, 18.3040), LAND, 0),
    ("SLCONS", shapely.LineString([(-64.9820, 18.3040), (-64.9800, 18.3040)]), {}, (-64.9810, 18.3040), LAND, 0),
    ("SLCONS", shapely.Point(-64.9780, 18.3040), {}, (-64.9780, 18.3040), LAND, 0),
    ("PILPNT", shapely.Point(-64.9860, 18.2960), {}, (-64.9860, 18.2960), LAND, POINT_HAZARD),
    ("BCNLAT", shapely.Point(-64.9840, 18.2960), {}, (-64.9840, 18.2960), LAND, POINT_HAZARD),
    ("LIGHTS", shapely.Point(-64.9820, 18.2960), {}, (-64.9820, 18.2960), LAND, POINT_HAZARD),
    ("OFSPLF", box(-64.9802, 18.2958, -64.9798, 18.2962), {}, (-64.9800, 18.2960), LAND, POINT_HAZARD),
    ("MORFAC", shapely.Point(-64.9780, 18.2960), {}, (-64.9780, 18.2960), LAND, POINT_HAZARD),
    ("OBSTRN", shapely.LineString([(-64.9760, 18.2950), (-64.9760, 18.2970)]), {"VALSOU": 1.0},
     (-64.9760, 18.2960), LAND, POINT_HAZARD),
    ("UNSARE", box(-64.9870, 18.2915, -64.9850, 18.2935), {}, (-64.9860, 18.2925), LAND, NO_DEPTH_DATA),
    ("ACHARE", shapely.Point(-64.9800, 18.2925), {}, (-64.9800, 18.2925), NO_SURFACE, 0),
]


def test_each_geometry_of_each_class_is_kept_in_its_role(tmp_path):
    features = [deep_sea()] + [EncFeature(a, g, attrs) for a, g, attrs, *_ in GEOMETRIES]
    cell = write_enc(tmp_path / "SHAPES.000", features)
    grid = load_scenario(mission(tmp_path, f'enc = ["{cell.name}"]\npoint_hazard_radius_m = 20.0')).grid
    for acronym, geometry, _, point, expected, kind in GEOMETRIES:
        found = grid.classes[cell_at(grid, *point)], grid.hazards[cell_at(grid, *point)]
        assert found == (expected, kind), (acronym, geometry.geom_type)
    # the same points and lines with their classes ignored leave open water: the roles did it
    ignored = ", ".join(f'{a} = "ignore"' for a in sorted({a for a, *_ in GEOMETRIES}))
    grid = load_scenario(mission(tmp_path, f'enc = ["{cell.name}"]\nenc_classes = {{ {ignored} }}',
                                 name="ignored")).grid
    for _acronym, _geometry, _, point, _expected, _kind in GEOMETRIES:
        assert grid.classes[cell_at(grid, *point)] == WATER


def test_a_light_on_a_pile_keeps_the_path_off_by_the_radius(tmp_path):
    """The issue's case: a path 3 m from a charted light. Now the light blocks its radius."""
    cell = write_enc(tmp_path / "LIGHT.000", [deep_sea(), EncFeature("LIGHTS", shapely.Point(*MIDDLE))])
    scenario = load_scenario(mission(tmp_path, f'enc = ["{cell.name}"]\npoint_hazard_radius_m = 60.0'))
    assert scenario.grid.hazards[cell_at(scenario.grid, *MIDDLE)] == POINT_HAZARD
    assert clearance_m(scenario, *MIDDLE) > 60


def test_the_charts_own_radius_is_used_where_it_is_larger(tmp_path):
    """An anchor berth's RADIUS (300 m) is its size; the mission's 20 m radius does not shrink it."""
    berth = shapely.Point(*MIDDLE)
    cell = write_enc(tmp_path / "BERTH.000", [deep_sea(), EncFeature("ACHBRT", berth, {"RADIUS": 300.0})])
    grid = load_scenario(mission(tmp_path, f'enc = ["{cell.name}"]\npoint_hazard_radius_m = 20.0')).grid
    x, y = grid.lonlat_to_xy(*MIDDLE)
    assert grid.classes[grid.xy_to_cell(x, y + 250)] == NO_SURFACE
    assert grid.classes[grid.xy_to_cell(x, y + 400)] == WATER


def test_every_default_class_is_in_gdals_catalogue_and_a_role():
    from w2l_mission.s57 import ROLES, object_class_codes

    codes = object_class_codes()
    assert all(acronym in codes and role in ROLES for acronym, role in DEFAULT_CLASS_ROLES.items())


# --- update files ------------------------------------------------------------------------------------------

SHOAL = box(MIDDLE[0] - 0.002, MIDDLE[1] - 0.004, MIDDLE[0] + 0.002, MIDDLE[1] + 0.004)


def cell_with_update(tmp_path: Path) -> Path:
    base = write_enc(tmp_path / "UPD.000", [deep_sea()])
    write_enc(tmp_path / "UPD.001", [EncFeature("DEPARE", SHOAL, {"DRVAL1": 3.0, "DRVAL2": 5.0})], update=1)
    write_enc(tmp_path / "UPD.002", [EncFeature("WRECKS", shapely.Point(-64.9860, 18.2960), {"VALSOU": 2.0})],
              update=2)
    return base


def test_update_files_change_the_grid(tmp_path):
    base = cell_with_update(tmp_path)
    scenario = load_scenario(mission(tmp_path, f'enc = ["{base.name}"]'))
    grid = scenario.grid
    assert grid.classes[cell_at(grid, *MIDDLE)] == LAND                        # the shoal update 1 charts
    assert grid.hazards[cell_at(grid, -64.9860, 18.2960)] == POINT_HAZARD      # the wreck update 2 charts
    lon, lat = path_lonlat(scenario)
    assert not shapely.contains_xy(SHOAL, lon, lat).any()
    # without its updates the same base cell is open water there
    for name in ("UPD.001", "UPD.002"):
        (tmp_path / name).unlink()
    grid = load_scenario(mission(tmp_path, f'enc = ["{base.name}"]', name="base")).grid
    assert grid.classes[cell_at(grid, *MIDDLE)] == WATER


@pytest.mark.parametrize("damage, fragment", [
    ("truncate", "UPD.002 cannot be read as S-57"),
    ("garbage", "UPD.002 cannot be read as S-57"),
    ("renumber", "UPD.002 is not update 2 of the cell"),
    ("gap", "UPD.002 would not be applied: UPD.001 is missing"),
])
def test_a_bad_update_file_is_one_line_and_nothing_is_written(tmp_path, capsys, damage, fragment):
    base = cell_with_update(tmp_path)
    second = tmp_path / "UPD.002"
    if damage == "truncate":
        second.write_bytes(second.read_bytes()[:400])
    elif damage == "garbage":
        second.write_bytes(b"\x00\x17 not ISO 8211" * 40)
    elif damage == "renumber":
        second.write_bytes((tmp_path / "UPD.001").read_bytes())   # update 1 again, under the name of 2
    else:
        (tmp_path / "UPD.001").unlink()
    out = tmp_path / "out"
    code = main(["grid", str(mission(tmp_path, f'enc = ["{base.name}"]')), "-o", str(out)])
    line = one_error_line(capsys)
    assert code == 2 and "UPD.000" in line and "map.enc[0]" in line and fragment in line, line
    assert not out.exists()


def test_a_light_on_a_buoy_floats_with_it_and_blocks_nothing(tmp_path):
    """A lit buoy is charted as a buoy with a LIGHTS object at its position: buoys are not hazards (a channel's
    buoys would close it), and the light floats with its buoy; a light off any buoy is a hazard."""
    buoy, lone = shapely.Point(*MIDDLE), shapely.Point(-64.9860, 18.2960)
    cell = write_enc(tmp_path / "BUOY.000", [deep_sea(), EncFeature("BOYLAT", buoy, {"CATLAM": 1}),
                                            EncFeature("LIGHTS", buoy), EncFeature("LIGHTS", lone)])
    grid = load_scenario(mission(tmp_path, f'enc = ["{cell.name}"]\npoint_hazard_radius_m = 30.0')).grid
    assert grid.classes[cell_at(grid, *MIDDLE)] == WATER
    assert grid.hazards[cell_at(grid, -64.9860, 18.2960)] == POINT_HAZARD


def _primitives() -> dict[str, set[str]]:
    """Per S-57 class, the geometries GDAL's catalogue allows it (Point, Line, Area)."""
    import csv
    import os

    import pyogrio

    path = Path(pyogrio.get_gdal_data_path() or os.environ.get("GDAL_DATA", "")) / "s57objectclasses.csv"
    with open(path, newline="", encoding="latin-1") as f:
        return {row["Acronym"]: set(filter(None, row["Primitives"].split(";"))) for row in csv.DictReader(f)}


# what each role makes of a feature at the point it is charted: (class, hazard kind)
ROLE_OUTCOME = {"land": (LAND, 0), "coastline": (LAND, 0), "depth_area": (LAND, SHALLOW),
                "point_hazard": (LAND, POINT_HAZARD), "hazard": (LAND, POINT_HAZARD),
                "unsurveyed": (LAND, NO_DEPTH_DATA), "no_surface": (NO_SURFACE, 0)}
ROLE_ATTRIBUTES = {"depth_area": {"DRVAL1": 3.0}, "point_hazard": {"VALSOU": 2.0}}


@pytest.mark.parametrize("acronym", sorted(DEFAULT_CLASS_ROLES))
def test_every_class_of_the_table_plays_its_role_in_a_written_cell(tmp_path, acronym):
    """Each class of the default table, written by GDAL's S57 writer as the simplest geometry the catalogue
    allows it (a point, else a line, else an area), ends in the grid as its role says."""
    role = DEFAULT_CLASS_ROLES[acronym]
    allowed = _primitives()[acronym]
    if "Point" in allowed and role != "coastline":
        geometry = shapely.Point(*MIDDLE)
    elif "Line" in allowed:
        geometry = shapely.LineString([(MIDDLE[0] - 0.001, MIDDLE[1]), (MIDDLE[0] + 0.001, MIDDLE[1])])
    else:
        geometry = box(MIDDLE[0] - 0.0008, MIDDLE[1] - 0.0008, MIDDLE[0] + 0.0008, MIDDLE[1] + 0.0008)
    cell = write_enc(tmp_path / "ONE.000", [deep_sea(), EncFeature(acronym, geometry, ROLE_ATTRIBUTES.get(role, {}))])
    grid = load_scenario(mission(tmp_path, f'enc = ["{cell.name}"]\npoint_hazard_radius_m = 30.0')).grid
    at = cell_at(grid, *MIDDLE)
    assert (grid.classes[at], grid.hazards[at]) == ROLE_OUTCOME[role], (acronym, geometry.geom_type)
    # and only round it: 300 m off is open water
    x, y = grid.lonlat_to_xy(*MIDDLE)
    assert grid.classes[grid.xy_to_cell(x, y + 300)] == WATER
