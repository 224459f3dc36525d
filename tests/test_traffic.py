"""Traffic as a graded surfacing risk (docs/DESIGN.md, "Traffic: a graded surfacing risk"): the density from AIS
(CSV and NMEA alike) and from a raster, the conversion to a surfacing's risk, that risk in both models' Monte-Carlo
counted by cause, nothing changed where there is no risk, and bad traffic input refused in one line."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine

from w2l_mission.cli import main
from w2l_mission.geo.grid import GridMap
from w2l_mission.geo.traffic import (
    MAX_REPORT_GAP_S, Positions, TrafficLayer, read_ais, surfacing_risk, vessel_hours_density,
)
from w2l_mission.params import ModelParams, NavigationParams, paper_params
from w2l_mission.plan.schedule import estimate_risk
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.problems.auv.metric.kernels import MI_OFF_TRAFFIC
from w2l_mission.scenario import load_scenario, scenario_from_grid

REPO = Path(__file__).resolve().parent.parent
EXAMPLE = REPO / "maps" / "stt-chart"
CC = paper_params("cc-pomcp")
DAY = 1709251200.0   # 2024-03-01T00:00:00Z, the example's window


def utm_grid(shape=(40, 50), cell=50.0):
    """A grid in UTM 20N from the north-west corner of the St. Thomas mission (where the example's AIS is)."""
    from pyproj import Transformer

    x, y = Transformer.from_crs(4326, 32620, always_xy=True).transform(-65.005, 18.352)
    transform = Affine(cell, 0.0, x, 0.0, -cell, y)
    return GridMap(classes=np.zeros(shape, np.int8), transform=transform, crs="EPSG:32620", cell_size=cell)


# --- density ------------------------------------------------------------------------------------------------


def test_ais_vessel_hours_hold_each_report_until_the_next_capped_and_clipped_to_the_window():
    grid = utm_grid()
    lon, lat = grid.cell_to_lonlat(np.array([10, 10, 10, 20]), np.array([5, 5, 6, 30]))
    # vessel 1: reports at 0 s and 100 s in cell (10, 5), then 2,000 s in (10, 6): held 100, 600 (the cap) and
    # until the window's end; vessel 2: one report in (20, 30), held up to the cap
    positions = Positions(mmsi=np.array([1, 1, 1, 2]), time=DAY + np.array([0.0, 100.0, 2000.0, 50.0]),
                          lon=np.asarray(lon), lat=np.asarray(lat))
    end = DAY + 2400.0
    density, used = vessel_hours_density(positions, grid, DAY, end)
    assert used == 4
    per_s = 1.0 / (end - DAY) / (0.05 * 0.05)   # one vessel-second, as vessels per km2 over the window
    assert density[10, 5] == pytest.approx((100.0 + MAX_REPORT_GAP_S) * per_s)
    assert density[10, 6] == pytest.approx(400.0 * per_s)
    assert density[20, 30] == pytest.approx(MAX_REPORT_GAP_S * per_s)
    assert np.count_nonzero(density) == 3


def test_ais_positions_from_csv_and_from_nmea_give_the_same_density():
    grid = utm_grid((120, 140))
    csv_positions = read_ais(EXAMPLE / "ais_example.csv", "csv").positions
    nmea_positions = read_ais(EXAMPLE / "ais_example.nmea", "nmea").positions
    assert csv_positions.time.size == nmea_positions.time.size > 1000
    from_csv, used_csv = vessel_hours_density(csv_positions, grid, DAY, DAY + 86400)
    from_nmea, used_nmea = vessel_hours_density(nmea_positions, grid, DAY, DAY + 86400)
    assert used_csv == used_nmea > 1000
    assert from_csv.max() > 0.5                      # the lanes are on this grid
    np.testing.assert_array_equal(from_csv, from_nmea)


def test_the_conversion_is_the_stated_poisson_encounter_model():
    # 10 vessels per km2, a 25 m encounter radius, 5 m/s, 120 s at the surface: 1 - exp(-1e-5 * 250 * 120)
    assert surfacing_risk(np.array([10.0]), 120.0, 25.0, 5.0)[0] == pytest.approx(1 - math.exp(-0.3), rel=1e-12)
    assert surfacing_risk(np.array([0.0]), 120.0, 25.0, 5.0)[0] == 0.0


def test_a_density_raster_in_another_crs_is_averaged_onto_the_grid(tmp_path):
    density_tif(tmp_path / "density.tif", value=4.0)
    scenario = load_scenario(write_mission(tmp_path, 'raster = "density.tif"\nscale = 0.5'))
    water = scenario.grid.classes == 0
    assert np.allclose(scenario.traffic.density[water], 2.0)
    assert np.allclose(scenario.traffic.risk, surfacing_risk(2.0, 120.0, 25.0, 5.0))


# --- the risk in the models -------------------------------------------------------------------------------


def open_water(navigation, *, risk=0.0, block=None):
    """A 20 x 60 open-water grid of 50 m cells, the route straight along row 10; the traffic's risk `risk` in
    the cells `block` (rows, cols slices) and 0 elsewhere."""
    grid = GridMap.synthetic(np.zeros((20, 60), np.int8), name="open", cell_size=50.0)
    exact = ModelParams(p_move_ok=1.0, p_overshoot=0.0, p_undershoot=0.0)
    scenario = scenario_from_grid("open", grid, (10, 2), (10, 57), navigation=navigation, model=exact)
    p = np.zeros(grid.shape)
    if block is not None:
        p[block] = risk
    return replace(scenario, traffic=TrafficLayer(density=p, risk=p, source="test"))


# exact navigation: one surfacing per run, the planned one, so the traffic's share is exactly its p
EXACT_METRIC = NavigationParams(along_track_pct=0.0, cross_track_pct=0.0, current_sigma_m_s=0.0)
MODELS = {"paper-grid": NavigationParams(model="paper-grid"), "metric": EXACT_METRIC}


@pytest.mark.parametrize("kind", MODELS)
def test_a_surfacing_in_a_busy_cell_fails_with_the_configured_risk_counted_as_traffic(kind):
    p = float(surfacing_risk(20.0, 120.0, 25.0, 5.0))   # 20 vessels per km2: 0.45
    scenario = open_water(MODELS[kind], risk=p, block=(slice(5, 15), slice(25, 35)))
    auv = build_auv_model(scenario, CC)
    cells = np.floor(auv.point_cells(range(auv.n_points)) + 0.5).astype(int)
    fix = int(np.flatnonzero(cells[:, 1] == 30)[0])   # the decision point in the middle of the busy block
    runs = 4000
    risk = estimate_risk(auv, auv.n_points, policy="one fix", schedule=[fix], runs=runs, seed=3)
    assert risk.surfacings_mean == 1.0
    assert risk.by_cause["traffic"] == risk.failures   # nothing else can fail in open water
    sigma = math.sqrt(p * (1 - p) / runs)
    assert abs(risk.p_fail - p) < 4.5 * sigma, (risk.p_fail, p)
    # the belief's fix risk says the same, in expectation (no draw): every particle at the fix point
    state = auv.fixed_at(auv.initial_state(None), fix)
    if kind == "metric":
        belief = auv.initial_belief(200)
        belief[:, :2] = auv.stations[fix]
    else:
        belief = np.tile(cells[fix], (200, 1)).astype(np.int64)
    assert auv.fix_risk(belief, state) == pytest.approx(p, rel=1e-12)


@pytest.mark.parametrize("kind", MODELS)
def test_risk_where_the_vehicle_never_surfaces_changes_no_draw(kind):
    """A traffic layer whose risk lies only where no fix is taken gives exactly the results without one: the
    models draw for the traffic only where 0 < p < 1 (so every stream is as before without traffic)."""
    navigation = NavigationParams(model="paper-grid") if kind == "paper-grid" else NavigationParams()
    far = open_water(navigation, risk=0.3, block=(slice(0, 2), slice(0, 60)))
    none = replace(far, traffic=None)
    zero = open_water(navigation, risk=0.0, block=(slice(0, 20), slice(0, 60)))
    results = []
    for scenario in (none, zero, far):
        auv = build_auv_model(scenario, CC)
        if kind == "metric":
            assert (auv.mi[MI_OFF_TRAFFIC] >= 0) == (scenario is far)   # the layer is really there
        results.append(estimate_risk(auv, auv.n_points, policy="m2", every_k=2, runs=500, seed=5))
    for other in results[1:]:
        assert other.to_json() == results[0].to_json()
        np.testing.assert_array_equal(other.cumulative_risk, results[0].cumulative_risk)


# --- end to end and bad input -------------------------------------------------------------------------------


def write_mission(tmp_path: Path, traffic: str) -> Path:
    """missions/stt-traffic.toml with its [map.traffic] table replaced by `traffic`, paths made absolute."""
    text = (REPO / "missions" / "stt-traffic.toml").read_text().replace("../maps/", str(REPO / "maps") + "/")
    head, _sep, tail = text.partition("[map.traffic]")
    _table, _sep, rest = tail.partition("\n[vehicle.navigation]")
    path = tmp_path / "m.toml"
    path.write_text(head + "[map.traffic]\n" + traffic + "\n\n[vehicle.navigation]" + rest)
    return path


def density_tif(path: Path, value=1.0, bounds=(-65.1, 18.2, -64.8, 18.5)) -> Path:
    x0, y0, x1, y1 = bounds
    with rasterio.open(path, "w", driver="GTiff", width=30, height=30, count=1, dtype="float32", crs="EPSG:4326",
                       transform=Affine((x1 - x0) / 30, 0, x0, 0, -(y1 - y0) / 30, y1)) as dst:
        dst.write(np.full((30, 30), value, np.float32), 1)
    return path


def test_the_example_mission_plans_with_traffic_failures_in_the_report(tmp_path, capsys):
    out = tmp_path / "out"
    mission = REPO / "missions" / "stt-traffic.toml"
    assert main(["grid", str(mission), "-o", str(tmp_path / "grid")]) == 0
    assert "traffic: AIS ais_example.csv" in capsys.readouterr().out
    assert main(["plan", str(mission), "-o", str(out), "--rerun", "none", "--quiet", "--runs", "500"]) == 0
    import json

    report = json.loads((out / "report.json").read_text())
    assert report["traffic"]["risk_max"] > 0.05
    assert "traffic" in report["risk"]["by_cause"]
    # m1 surfaces at every station, busy or not: traffic must show among its failures
    m1 = next(r for r in report["comparison"] if r["policy"] == "m1")
    assert m1["by_cause"]["traffic"] > 0
    assert "| traffic |" in (out / "report.md").read_text()


BAD = [
    ('ais = ["{csv}"]\nstart = "2023-01-01T00:00:00Z"\nend = "2023-01-02T00:00:00Z"',
     ["map.traffic.ais", "no AIS position on the map in the window", "2024-03-01", "start and end"]),
    ('ais = ["{bad_csv}"]\nstart = "2024-03-01T00:00:00Z"\nend = "2024-03-02T00:00:00Z"',
     ["map.traffic.ais[0]", "bad.csv line 3", "fix or remove the line"]),
    ('ais = ["{no_column}"]\nstart = "2024-03-01T00:00:00Z"\nend = "2024-03-02T00:00:00Z"',
     ["map.traffic.ais[0]", "nolat.csv has no LAT column", "MMSI, BaseDateTime, LAT, LON"]),
    ('ais = ["{garbage_nmea}"]\nstart = "2024-03-01T00:00:00Z"\nend = "2024-03-02T00:00:00Z"',
     ["map.traffic.ais[0]", "garbage.nmea is neither NMEA AIS", "'this is not AIS'"]),
    ('ais = ["{untimed_nmea}"]\nstart = "2024-03-01T00:00:00Z"\nend = "2024-03-02T00:00:00Z"',
     ["map.traffic.ais[0]", "untimed.nmea line 1 has no time", "\\c:"]),
    ('raster = "{small_tif}"', ["map.traffic.raster", "small.tif does not cover the mission", "whole map"]),
    ('ais = ["{csv}"]', ["map.traffic.start", "missing", "ISO 8601"]),
    ('ais = ["{csv}"]\nstart = "yesterday"\nend = "2024-03-02T00:00:00Z"', ["map.traffic.start", "not an ISO 8601"]),
    ('ais = ["{csv}"]\nstart = "2024-03-02T00:00:00Z"\nend = "2024-03-01T00:00:00Z"', ["map.traffic.end", "not after"]),
    ('raster = "{small_tif}"\nais = ["{csv}"]', ["map.traffic", "one density source"]),
    ('ais = ["{csv}"]\nstart = "2024-03-01T00:00:00Z"\nend = "2024-03-02T00:00:00Z"\nencounter_m = 0',
     ["map.traffic.encounter_m", "(0, 10000] m"]),
    ('ais = ["gone.csv"]\nstart = "2024-03-01T00:00:00Z"\nend = "2024-03-02T00:00:00Z"',
     ["map.traffic.ais[0]", "does not exist"]),
]


@pytest.mark.parametrize("traffic, fragments", BAD)
def test_bad_traffic_input_is_one_line_naming_the_file_and_field_exit_2(tmp_path, capsys, traffic, fragments):
    csv_lines = (EXAMPLE / "ais_example.csv").read_text().splitlines()
    files = {"csv": EXAMPLE / "ais_example.csv", "bad_csv": tmp_path / "bad.csv", "no_column": tmp_path / "nolat.csv",
             "garbage_nmea": tmp_path / "garbage.nmea", "untimed_nmea": tmp_path / "untimed.nmea",
             "small_tif": tmp_path / "small.tif"}
    files["bad_csv"].write_text("\n".join([csv_lines[0], csv_lines[1], csv_lines[2].replace("2024-03-01T", "not a time ")]))
    files["no_column"].write_text(csv_lines[0].replace("LAT,", "LATITUDE_DEG,") + "\n" + csv_lines[1] + "\n")
    nmea = (EXAMPLE / "ais_example.nmea").read_text().splitlines()
    files["garbage_nmea"].write_text("this is not AIS\nnor is this\n")
    files["untimed_nmea"].write_text(nmea[0].rsplit("\\", 1)[1] + "\n")
    density_tif(files["small_tif"], bounds=(-64.99, 18.32, -64.97, 18.34))
    mission = write_mission(tmp_path, traffic.format(**{k: str(v) for k, v in files.items()}))
    assert main(["grid", str(mission), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    assert "m.toml" in err, err
    for fragment in fragments:
        assert fragment in err, err
