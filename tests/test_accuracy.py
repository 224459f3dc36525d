"""The map's own accuracy in the collision check (docs/DESIGN.md, "`metric`: the vehicle's navigation in metres"): a
layer's uncertainty_m and a chart's M_QUAL/CATZOC zones grow land in the metric model's collision raster, so risk and
fixes rise with them."""

import numpy as np
import pytest
import shapely

from test_bounds import STT, one_error, stt_mission
from test_chart import box, deep_sea, mission
from w2l_mission.cli import main
from w2l_mission.geo.accuracy import CATZOC_ACCURACY_M, catzoc_zones, grow_by_accuracy
from w2l_mission.geo.enc_write import EncFeature, write_enc
from w2l_mission.geo.grid import LAND
from w2l_mission.params import paper_params
from w2l_mission.plan.optimal import find_optimum
from w2l_mission.plan.schedule import estimate_risk
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.scenario import load_scenario
from w2l_mission.sim.run import default_max_steps

GSHHG_LINE = '"../maps/stt/gshhg_f_land_stt.geojson",   # GSHHG coastline (LGPL-3.0)'


def stt_with_coast_uncertainty(tmp_path, metres):
    assert GSHHG_LINE in STT, "missions/stt.toml's GSHHG land line changed"
    text = STT.replace(GSHHG_LINE, f'{{ path = "../maps/stt/gshhg_f_land_stt.geojson", uncertainty_m = {metres} }},')
    return stt_mission(tmp_path, text, name=f"stt-{metres}.toml")


def test_a_larger_coastline_uncertainty_raises_the_risk_and_the_fixes(tmp_path):
    cc = paper_params("cc-pomcp")
    outcome = {}
    for metres in (0.0, 40.0):
        scenario = load_scenario(stt_with_coast_uncertainty(tmp_path, metres))
        auv = build_auv_model(scenario, cc)
        n = auv.n_points
        steps = default_max_steps(n, scenario.model)
        never = estimate_risk(auv, n, policy="never", schedule=[], runs=2000, seed=1, max_steps=steps).p_fail
        optimum = find_optimum(scenario, auv, n, cc.search.c_hat, runs=1000, max_runs=16_000, seed=1, leg_runs=1000,
                               max_steps=steps)
        outcome[metres] = (never, optimum.fixes, int(np.count_nonzero(scenario.hazard == LAND)))
    (p0, k0, land0), (p1, k1, land1) = outcome[0.0], outcome[40.0]
    assert land1 > land0                      # the coast grew in the collision raster
    assert p1 > p0 + 0.02, outcome            # without a fix, clearly riskier
    assert k1 is not None and k0 is not None and k1 > k0, outcome


def test_a_negative_uncertainty_is_one_line_and_exit_2(tmp_path, capsys):
    path = stt_with_coast_uncertainty(tmp_path, -5)
    out = tmp_path / "out"
    assert main(["grid", str(path), "-o", str(out)]) == 2
    line = one_error(capsys)
    assert "map.land[0].uncertainty_m" in line and ">= 0" in line and "-5" in line
    assert not out.exists()


def test_growing_stops_at_each_cells_accuracy_and_spares_the_kept_cells():
    blocked = np.zeros((40, 40), bool)
    blocked[18:22, 5:35] = True
    accuracy = np.where(np.arange(40)[None, :] < 20, 10.0, 50.0) * np.ones((40, 1))   # west 10 m, east 50 m
    keep = np.zeros_like(blocked)
    keep[:, 30:] = True
    grown = grow_by_accuracy(blocked, accuracy, 10.0, keep)
    assert grown[17, 10] and not grown[16, 10]            # one cell (10 m) on the west
    assert grown[14, 25] and not grown[12, 25]            # five cells (50 m) on the east
    assert not grown[17, 32] and grown[18, 32]            # kept cells stay as they were


@pytest.fixture()
def catzoc_cell(tmp_path):
    """An island north of the route: the west half of the cell in zone A1 (5 m), the east half in zone B (50 m)."""
    island = box(-64.984, 18.3020, -64.976, 18.3045)
    features = [deep_sea(), EncFeature("LNDARE", island),
                EncFeature("M_QUAL", box(-64.995, 18.285, -64.980, 18.315), {"CATZOC": 1}),
                EncFeature("M_QUAL", box(-64.980, 18.285, -64.965, 18.315), {"CATZOC": 3})]
    for folder in ("plain", "zoned"):
        (tmp_path / folder).mkdir()
    return (write_enc(tmp_path / "plain" / "US5TEST1.000", features[:2]),
            write_enc(tmp_path / "zoned" / "US5TEST1.000", features))


def test_catzoc_zones_are_read_and_grow_the_chart_where_they_should(tmp_path, catzoc_cell):
    plain, zoned = catzoc_cell
    scenarios = {}
    for name, cell in (("plain", plain), ("zoned", zoned)):
        path = mission(tmp_path, f'enc = ["{cell.as_posix()}"]', name=name)
        scenarios[name] = load_scenario(path)
    grid = scenarios["zoned"].grid
    zones = catzoc_zones(zoned, grid.crs, shapely.box(-1e9, -1e9, 1e9, 1e9))
    assert sorted(a for _z, a, _n in zones) == [CATZOC_ACCURACY_M[1], CATZOC_ACCURACY_M[3]]
    assert catzoc_zones(plain, grid.crs, shapely.box(-1e9, -1e9, 1e9, 1e9)) == []
    before, after = (scenarios[k].hazard == LAND for k in ("plain", "zoned"))
    assert np.all(after >= before)
    grown = after & ~before
    # the fine raster's columns west and east of the zones' border (lon -64.980)
    fine = scenarios["zoned"].hazard.shape[0] // grid.height
    x, _y = grid.lonlat_to_xy(-64.980, 18.30)
    border = int((x - grid.transform.c) / (grid.cell_size / fine))
    west, east = grown[:, :border].sum(), grown[:, border:].sum()
    assert east > 5 * west > 0, (west, east)


def test_the_report_names_the_maps_accuracy_or_says_none_was_stated(tmp_path):
    """The collision check's assumption reaches the report: the stated figure and its source where the mission
    gives one, and where it gives none, that the map was taken as exact."""
    from w2l_mission.plan.report import _map_accuracy_line

    stated = load_scenario(stt_with_coast_uncertainty(tmp_path, 25))
    assert [m for _what, m in stated.map_accuracy] == [25.0]
    assert "gshhg_f_land_stt.geojson" in stated.map_accuracy[0][0]
    exact = load_scenario(stt_with_coast_uncertainty(tmp_path, 0))
    assert exact.map_accuracy == ()
    line = _map_accuracy_line({"map_accuracy": {"model": "metric", "stated": [
        {"source": what, "uncertainty_m": m} for what, m in stated.map_accuracy]}})
    assert "25 m" in line and "gshhg_f_land_stt.geojson" in line
    assert "taken as exact" in _map_accuracy_line({"map_accuracy": {"model": "metric", "stated": []}})
