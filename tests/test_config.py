"""The mission file: defaults, overrides and every kind of mistake, each naming file, field and value."""

from pathlib import Path

import pytest

from w2l_mission.config import (
    DEFAULT_MAX_CELLS,
    load_mission,
    mission_from_dict,
    rules_cover_params,
    utm_crs,
)
from w2l_mission.errors import W2LError
from w2l_mission.params import PLANNERS, default_params, paper_params

REPO = Path(__file__).resolve().parent.parent


def real(**changes) -> dict:
    data = {"name": "t", "start": [-64.978, 18.343], "goal": [-64.963, 18.333], "map": {"land": ["land.geojson"]}}
    data.update(changes)
    return data


def fails(data: dict, *fragments: str) -> str:
    with pytest.raises(W2LError) as info:
        mission_from_dict(data, source=Path("m.toml"), folder=Path("/tmp"))
    message = str(info.value)
    assert message.startswith("m.toml: "), message
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, message
    return message


def test_bundled_missions_load():
    stt = load_mission(REPO / "missions" / "stt.toml")
    assert stt.crs == "EPSG:32620"  # the UTM zone of St. Thomas
    assert stt.cell_size_m == 50.0 and stt.start == (-64.978, 18.343)
    assert [ref.path.name for ref in stt.land] == ["gshhg_f_land_stt.geojson", "runway_landfill.geojson"]
    assert all(ref.path.is_file() for ref in stt.land + stt.no_surface)  # resolved against the mission file
    for name in ("training", "training-nolanes", "tunnel"):
        mission = load_mission(REPO / "missions" / f"{name}.toml")
        assert mission.synthetic and mission.ascii.is_file() and mission.crs is None


def test_defaults_are_the_products_planner_and_the_papers_pomcp():
    mission = mission_from_dict(real(), folder=Path("/tmp"))
    assert set(mission.planners) == set(PLANNERS)
    assert mission.planners["cc-pomcp"] == default_params("cc-pomcp") != paper_params("cc-pomcp")
    assert mission.planners["pomcp"] == paper_params("pomcp")
    assert mission.max_cells == DEFAULT_MAX_CELLS and mission.margin_m > 0
    assert mission.crs == "EPSG:32620"


def test_planner_overrides_common_then_own():
    data = real(planner={"particles": 500, "cc-pomcp": {"gamma": 0.95, "c_hat": 0.05}, "pomcp": {"c_hat": float("inf")}})
    mission = mission_from_dict(data, folder=Path("/tmp"))
    assert mission.planners["pomcp"].belief.particles == 500 and mission.planners["m1"].belief.particles == 500
    assert mission.planners["cc-pomcp"].search.gamma == 0.95 and mission.planners["cc-pomcp"].search.c_hat == 0.05
    assert mission.planners["pomcp"].search.gamma == paper_params("pomcp").search.gamma


def test_vehicle_and_model_sections():
    data = real(vehicle={"speed_m_s": 1.5}, model={"p_move_ok": 0.9, "p_overshoot": 0.05, "p_undershoot": 0.05})
    mission = mission_from_dict(data, folder=Path("/tmp"))
    assert mission.vehicle.speed_m_s == 1.5 and mission.model.p_move_ok == 0.9


def test_every_parameter_has_a_validation_rule():
    assert rules_cover_params()


def test_layer_entries_strings_and_tables():
    data = real(map={"land": ["a.shp", {"path": "b.gpkg", "layer": "coast"}], "no_surface": "c.geojson"})
    mission = mission_from_dict(data, source=Path("/tmp/m.toml"), folder=Path("/tmp/x"))
    assert mission.land[0].path == Path("/tmp/x/a.shp")
    assert mission.land[1].layer == "coast" and mission.land[1].field == "map.land[1]"
    assert mission.no_surface[0].path == Path("/tmp/x/c.geojson")


def test_utm_zone():
    assert utm_crs(-64.97, 18.33) == "EPSG:32620"
    assert utm_crs(151.2, -33.9) == "EPSG:32756"
    assert utm_crs(180.0, 0.0) == "EPSG:32660"


@pytest.mark.parametrize("data, fragments", [
    (real(cel_size_m=50), ["cel_size_m", "unknown key", "did you mean 'cell_size_m'", "allowed keys here"]),
    (real(map={"land": ["a.geojson"], "lnd": []}), ["map.lnd", "unknown key", "no_surface"]),
    (real(planner={"cc-pomcp": {"gama": 0.9}}), ["planner.cc-pomcp.gama", "unknown key", "gamma"]),
    (real(planner={"pomcpp": {}}), ["planner.pomcpp", "unknown key", "cc-pomcp"]),
    (real(vehicle={"speed": 1}), ["vehicle.speed", "speed_m_s"]),
    (real(map={"land": [{"path": "a.gpkg", "layr": "x"}]}), ["map.land[0].layr", "allowed keys here: path, layer, crs"]),
])
def test_unknown_keys_are_refused(data, fragments):
    fails(data, *fragments)


@pytest.mark.parametrize("data, fragments", [
    (real(cell_size_m=0), ["cell_size_m", "> 0 m", "got 0"]),
    (real(cell_size_m=-5), ["cell_size_m", "got -5"]),
    (real(cell_size_m="50"), ["cell_size_m", "must be a number", "'50'"]),
    (real(clearance_m=-1), ["clearance_m", ">= 0 m"]),
    (real(max_cells=0), ["max_cells", ">= 1"]),
    (real(planner={"cc-pomcp": {"gamma": 0}}), ["planner.cc-pomcp.gamma", "(0, 1]", "got 0"]),
    (real(planner={"gamma": 1.5}), ["planner.gamma", "got 1.5"]),
    (real(planner={"particles": 0}), ["planner.particles", ">= 1", "got 0"]),
    (real(planner={"particles": 10.5}), ["planner.particles", "whole number", "10.5"]),
    (real(planner={"depth": True}), ["planner.depth", "whole number", "True"]),
    (real(planner={"c_hat": -0.1}), ["planner.c_hat", "in [0, 1]"]),
    (real(model={"p_move_ok": 0.9}), ["model.p_move_ok + p_overshoot + p_undershoot", "sum to 1", "= 0.96"]),
    (real(model={"p_overshoot": 1.2}), ["model.p_overshoot", "[0, 1]"]),
    (real(vehicle={"speed_m_s": 0}), ["vehicle.speed_m_s", "in [0.05, 20] m/s"]),
    (real(start=[-200, 18]), ["start[0] (lon)", "[-180, 180]", "-200"]),
    (real(goal=[-64.9, 95]), ["goal[1] (lat)", "[-90, 90]"]),
    (real(start=[18.3, -64.9, 0]), ["start", "[lon, lat]"]),
    (real(bounds=[-64.9, 18.3, -65.0, 18.4]), ["bounds", "lon_min < lon_max"]),
    (real(bounds=[-65.0, 18.3, -64.99, 18.4]), ["start", "outside bounds"]),
    (real(bounds=[-65.0, 18.3, -64.9, 18.4], margin_m=100), ["bounds", "either bounds or margin_m"]),
    (real(crs="EPSG:4326"), ["crs", "not a projected CRS in metres"]),
    (real(crs="EPSG:999999"), ["crs", "not a CRS pyproj knows"]),
    ({"name": "t", "map": {"land": ["a.geojson"]}}, ["start", "missing"]),
    (real(map={}), ["map", "names no layer"]),
    ({"name": "t", "start": [0, 0], "goal": [0, 0]}, ["map", "missing"]),
    (real(map={"ascii": "e.txt"}), ["start", "does not apply to an ASCII map"]),
    ({"map": {"ascii": "e.txt", "land": ["a.geojson"]}}, ["map.land", "cannot be combined with map.ascii"]),
    (real(map={"land": [3]}), ["map.land[0]", "file path or a table"]),
    (real(vehicle=3), ["vehicle", "must be a table"]),
])
def test_bad_values_name_field_value_and_allowed(data, fragments):
    fails(data, *fragments)


def test_broken_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \"x\"\ncell_size_m = \n")
    with pytest.raises(W2LError, match="bad.toml: not valid TOML"):
        load_mission(bad)
    with pytest.raises(W2LError, match="mission file not found"):
        load_mission(tmp_path / "nope.toml")


def test_planner_switches_take_toml_booleans():
    data = real(planner={"cc-pomcp": {"expected_cost_budget": True, "fix_outside_no_surface": False,
                                      "filter_spread_in_model": False}})
    params = mission_from_dict(data, folder=Path("/tmp")).planners["cc-pomcp"]
    assert params.search.expected_cost_budget == 1 and params.rewards.fix_outside_no_surface == 0
    assert params.rewards.filter_spread_in_model == 0
    fails(real(planner={"expected_cost_budget": 2}), "planner.expected_cost_budget", "true or false", "got 2")
    fails(real(planner={"fix_outside_no_surface": "yes"}), "planner.fix_outside_no_surface", "got 'yes'")
    fails(real(planner={"filter_spread_in_model": 1.5}), "planner.filter_spread_in_model", "got 1.5")


def test_a_zero_gps_hold_is_refused():
    # No time at the surface is no fix; ArduSub's hold counter is 16 bits of seconds.
    fails(real(vehicle={"gps_fix_hold_s": 0}), "vehicle.gps_fix_hold_s", "got 0")
    fails(real(vehicle={"gps_fix_hold_s": 70000}), "vehicle.gps_fix_hold_s", "got 70000")


def test_surfacing_hold_depth_and_final_surfacing():
    defaults = mission_from_dict(real(), folder=Path("/tmp")).vehicle
    assert (defaults.surface_hold_depth_m, defaults.final_surfacing) == (0.1, 1)
    mission = mission_from_dict(real(vehicle={"surface_hold_depth_m": 0.3, "final_surfacing": False}),
                                folder=Path("/tmp"))
    assert (mission.vehicle.surface_hold_depth_m, mission.vehicle.final_surfacing) == (0.3, 0)
    # 0 is ArduSub's "current altitude", not the surface (docs/ARDUSUB.md); 2 m is not at the surface.
    fails(real(vehicle={"surface_hold_depth_m": 0}), "vehicle.surface_hold_depth_m", "got 0")
    fails(real(vehicle={"surface_hold_depth_m": 2}), "vehicle.surface_hold_depth_m", "got 2")
    fails(real(vehicle={"final_surfacing": "yes"}), "vehicle.final_surfacing", "got 'yes'")


def test_a_crs_meant_for_another_part_of_the_world_is_refused():
    message = fails(real(crs="EPSG:32601"), "crs", "EPSG:32601", "EPSG:32620")
    assert "not this mission's area" in message
    assert mission_from_dict(real(crs="EPSG:32620"), folder=Path("/tmp")).crs == "EPSG:32620"
