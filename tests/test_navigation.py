"""The metric navigation model (docs/DESIGN.md, "`metric`: the vehicle's navigation in metres") against what a mariner
expects of it: risk that does not depend on the planning cell, cross-track drift in a narrow channel that the paper's
cell model cannot see, a cross current that sets the vehicle ashore, the planner's own belief agreeing with the
schedule's Monte-Carlo, and bad navigation settings refused in one line."""

import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine

from w2l_mission.cli import main
from w2l_mission.config import mission_from_dict
from w2l_mission.errors import W2LError
from w2l_mission.geo.grid import LAND, GridMap
from w2l_mission.params import NavigationParams, paper_params
from w2l_mission.plan.pipeline import make_plan
from w2l_mission.plan.report import predicted_agrees
from w2l_mission.plan.schedule import estimate_risk
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.problems.auv.metric.model import MetricModel
from w2l_mission.scenario import build_scenario, builtin_scenario, scenario_from_grid

REPO = Path(__file__).resolve().parent.parent
MISSIONS = REPO / "missions"
CC = paper_params("cc-pomcp")


def stt_at(cell_size_m: float, **navigation):
    data = tomllib.loads((MISSIONS / "stt.toml").read_text())
    data["cell_size_m"] = cell_size_m
    data["vehicle"] = {**data.get("vehicle", {}), "navigation": {**data["vehicle"]["navigation"], **navigation}}
    return build_scenario(mission_from_dict(data, source=MISSIONS / "stt.toml", folder=MISSIONS))


def every_metres(auv: MetricModel, metres: float) -> list[int]:
    """Stations about every `metres` along the route: a fixed-interval schedule in physical units."""
    legs = np.hypot(*np.diff(auv.stations, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(legs)])
    marks = np.arange(metres, along[-1] - metres / 2, metres)
    return sorted({int(np.argmin(np.abs(along - m))) for m in marks})


def overlap(a, b) -> bool:
    return a[0] <= b[1] and b[0] <= a[1]


@pytest.fixture(scope="module")
def stt_two_resolutions():
    return {cs: stt_at(cs) for cs in (25.0, 50.0)}


def test_risk_of_a_policy_does_not_depend_on_the_cell_size(stt_two_resolutions):
    estimates = {}
    for cs, scenario in stt_two_resolutions.items():
        auv = build_auv_model(scenario, CC)
        assert auv.kind == "metric"
        never = estimate_risk(auv, auv.n_stations, policy="never", schedule=[], runs=2000, seed=3)
        interval = estimate_risk(auv, auv.n_stations, policy="every 1 km", schedule=every_metres(auv, 1000.0),
                                 runs=2000, seed=3)
        estimates[cs] = (never, interval)
    (never25, every25), (never50, every50) = estimates[25.0], estimates[50.0]
    assert overlap(never25.p_fail_ci95, never50.p_fail_ci95), (never25.p_fail, never50.p_fail)
    assert overlap(every25.p_fail_ci95, every50.p_fail_ci95), (every25.p_fail, every50.p_fail)
    # and the policies are not trivially safe: the comparison has something to compare
    assert never25.p_fail > 0.02 and every25.p_fail < never25.p_fail


def test_cc_pomcp_fixes_differ_by_at_most_one_between_cell_sizes(stt_two_resolutions):
    fixes = {cs: len(make_plan(scenario, seed=0, runs=200, keep_particles=False).schedule)
             for cs, scenario in stt_two_resolutions.items()}
    assert abs(fixes[25.0] - fixes[50.0]) <= 1, fixes
    assert fixes[50.0] >= 1


def channel(navigation: NavigationParams, width_cells: int = 3, length_cells: int = 60, cell: float = 50.0):
    """A straight east-west channel `width_cells` wide between two shores, 3 km long at 50 m cells."""
    classes = np.full((width_cells + 6, length_cells + 2), LAND, np.int8)
    classes[3:3 + width_cells, 1:-1] = 0
    grid = GridMap.synthetic(classes, name="channel", cell_size=cell)
    middle = 3 + width_cells // 2
    return scenario_from_grid("channel", grid, (middle, 1), (middle, length_cells), navigation=navigation)


def never_surface(scenario, runs=2000):
    auv = build_auv_model(scenario, CC)
    n = auv.n_points
    return estimate_risk(auv, n, policy="never", schedule=[], runs=runs, seed=11)


def test_cross_track_drift_grounds_in_a_narrow_channel_that_the_cell_model_sees_as_safe():
    # A DVL in bottom lock: the current does not set the vehicle off, the cross-track error is all there is.
    dvl = NavigationParams(model="metric", velocity_reference="ground", along_track_pct=1.0, cross_track_pct=2.0)
    metric = never_surface(channel(dvl))
    grid = never_surface(channel(NavigationParams(model="paper-grid")))
    assert grid.p_fail == 0.0   # the paper's noise acts along the command only: a straight channel is safe
    assert metric.p_fail > 0.05 and metric.by_cause["grounding"] == metric.failures
    # with no cross-track error the same channel is safe in metres too: the risk is the sideways drift
    along_only = never_surface(channel(replace(dvl, cross_track_pct=0.0)))
    assert along_only.p_fail < metric.p_fail / 5


def test_a_cross_current_towards_land_raises_the_risk_and_the_fixes():
    """Dead reckoning through the water in a 4 km channel 250 m wide: a current across it sets the vehicle
    towards a shore; the stronger it is, the riskier a dive without a fix and the more fixes CC-POMCP plans."""
    calm = NavigationParams(model="metric", velocity_reference="water", current_sigma_m_s=0.01,
                            cross_track_pct=0.5, along_track_pct=0.5)
    currents = {"calm": calm, "onshore": replace(calm, current_north_m_s=0.03),
                "strong onshore": replace(calm, current_north_m_s=0.05),
                "offshore": replace(calm, current_north_m_s=-0.03)}
    scenarios = {name: channel(nav, width_cells=5, length_cells=80) for name, nav in currents.items()}
    risk = {name: never_surface(scenario, runs=1000).p_fail for name, scenario in scenarios.items()}
    assert risk["calm"] < 0.1 < risk["onshore"] < risk["strong onshore"], risk
    assert risk["offshore"] > risk["calm"] + 0.1, risk   # towards the other shore: the same danger
    params = CC.with_changes(simulations=1000, particles=500)
    fixes = {name: len(make_plan(scenarios[name], seed=1, runs=100, params=params, keep_particles=False).schedule)
             for name in ("calm", "strong onshore")}
    assert fixes["strong onshore"] > fixes["calm"], fixes


@pytest.mark.parametrize("navigation", [{}, {"velocity_reference": "water"}])
def test_stt_predicted_and_monte_carlo_risk_agree(navigation):
    """The bundled mission as it is, and with dead reckoning through the water (the current's uncertainty
    then drifts the vehicle, and the risk is not zero: a handful of the 1000 executions fail, so that the two
    estimates agree on something other than 0 = 0)."""
    result = make_plan(stt_at(50.0, **navigation), seed=0, runs=1000, keep_particles=False)
    assert result.auv.kind == "metric"
    predicted = result.predicted
    assert predicted["p_fail_ci95"][0] <= predicted["p_fail"] <= predicted["p_fail_ci95"][1]
    if navigation:
        assert predicted["p_fail"] > 0.003 and result.chosen.risk.p_fail > 0.003
    assert predicted_agrees(result), (predicted, result.chosen.risk.p_fail_ci95)


def test_the_study_keeps_the_papers_cell_model_and_the_product_plans_in_metres():
    assert builtin_scenario("stt").navigation.model == "metric"
    assert builtin_scenario("stt-paper").navigation.model == "paper-grid"
    assert builtin_scenario("tunnel").navigation.model == "paper-grid"
    from w2l_mission.study import DEFAULT_ENVS

    # an environment is the mission of its name: the paper's ENV-STT is stt-paper, `stt` the product's
    assert "stt-paper" in DEFAULT_ENVS and "stt" not in DEFAULT_ENVS


def test_the_paper_grid_filter_keeps_the_papers_reinvigoration_and_the_metric_filter_adds_no_risk():
    """The metric filter adds no spread: propagating a belief through moves loses exactly the particles the
    model's own Monte-Carlo loses (same transition), within sampling error. The goal radius is made wide so
    that an arrival by dead reckoning ends the run: the filter here follows the moves only."""
    scenario = channel(NavigationParams(model="metric", velocity_reference="ground", cross_track_pct=2.0,
                                        goal_radius_m=1e6))
    auv = build_auv_model(scenario, CC)
    belief = auv.initial_belief(4000)
    state = auv.initial_state(None)
    survive = 1.0
    while auv.can_move(state):
        failed, _reached, _deprived = auv.belief_move(belief, state)
        survive *= 1.0 - failed / len(belief)
        auv.true_step(state, 0, auv.nominal_draws())
    predicted = 1.0 - survive
    mc = never_surface(scenario, runs=4000)
    assert mc.surfacings_mean == 0.0
    assert mc.p_fail_ci95[0] - 0.01 <= predicted <= mc.p_fail_ci95[1] + 0.01, (predicted, mc.p_fail_ci95)


# --- bad input --------------------------------------------------------------------------------------------


def write_mission(tmp_path: Path, navigation: str, vehicle: str = "") -> Path:
    text = (MISSIONS / "stt.toml").read_text()
    text = text.replace("../maps/", str(REPO / "maps") + "/")
    head, _sep, _tail = text.partition("\n[vehicle.navigation]")
    path = tmp_path / "m.toml"
    path.write_text(head + vehicle + "\n[vehicle.navigation]\n" + navigation + "\n")
    return path


@pytest.mark.parametrize("navigation, fragments", [
    ("along_track_pct = -1.0", ["vehicle.navigation.along_track_pct", "% of distance travelled", "-1"]),
    ("cross_track_pct = 150.0", ["vehicle.navigation.cross_track_pct", "[0, 100]", "150"]),
    ('velocity_reference = "water"\ncurrent_east_m_s = 1.2', ["current", "at or above the vehicle's speed",
                                                               "cannot make way"]),
    ("gps_error_m = 0.0", ["vehicle.navigation.gps_error_m", "(0, 1000] m", "got 0"]),
    ("gps_error_m = -3.0", ["vehicle.navigation.gps_error_m", "(0, 1000] m", "got -3"]),
    ('model = "metres"', ["vehicle.navigation.model", "'metric'", "'paper-grid'"]),
    ('error_spec = "2-sigma"', ["vehicle.navigation.error_spec", "'CEP50'"]),
    ('current_raster = "nowhere.tif"', ["vehicle.navigation.current_raster", "does not exist"]),
    ("drift_pct = 1.0", ["vehicle.navigation.drift_pct", "unknown key"]),
])
def test_bad_navigation_settings_give_one_line_and_exit_2(tmp_path, capsys, navigation, fragments):
    refused_in_one_line(tmp_path, capsys, navigation, fragments)


def refused_in_one_line(tmp_path, capsys, navigation: str, fragments) -> None:
    """`w2l grid` on St. Thomas with `navigation` as its [vehicle.navigation]: exit 2 and one line naming the
    file, with every fragment in it."""
    mission = write_mission(tmp_path, navigation)
    assert main(["grid", str(mission), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    assert str(mission.name) in err, err
    for fragment in fragments:
        assert fragment in err, err


def current_tif(path: Path, bounds, value=(0.1, 0.0)):
    """A two-band current GeoTIFF in WGS 84 over `bounds` (lon_min, lat_min, lon_max, lat_max)."""
    x0, y0, x1, y1 = bounds
    width = height = 20
    transform = Affine((x1 - x0) / width, 0, x0, 0, -(y1 - y0) / height, y1)
    with rasterio.open(path, "w", driver="GTiff", width=width, height=height, count=2, dtype="float32",
                       crs="EPSG:4326", transform=transform) as dst:
        dst.write(np.full((height, width), value[0], np.float32), 1)
        dst.write(np.full((height, width), value[1], np.float32), 2)
    return path


def test_a_current_raster_that_does_not_cover_the_mission_is_refused(tmp_path, capsys):
    current_tif(tmp_path / "small.tif", (-64.99, 18.32, -64.97, 18.34))
    mission = write_mission(tmp_path, 'velocity_reference = "water"\ncurrent_raster = "small.tif"')
    assert main(["plan", str(mission), "-o", str(tmp_path / "out"), "--rerun", "none"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "does not cover the mission" in err and "small.tif" in err, err


def test_a_covering_current_raster_drives_the_model(tmp_path):
    current_tif(tmp_path / "big.tif", (-65.1, 18.2, -64.8, 18.5), value=(0.0, 0.3))
    mission = write_mission(tmp_path, 'velocity_reference = "water"\ncurrent_sigma_m_s = 0.0\n'
                                      'current_raster = "big.tif"')
    from w2l_mission.scenario import load_scenario

    scenario = load_scenario(mission)
    assert scenario.current is not None and np.allclose(scenario.current[1], 0.3, atol=1e-4)
    auv = build_auv_model(scenario, CC)
    state = auv.initial_state(None)
    auv.true_step(state, 0, auv.nominal_draws())
    # a northward current moves the true position north (row_m decreases) of the dead-reckoned one
    assert state[0] < state[2] - 10.0


def test_a_raster_current_at_the_vehicles_speed_is_refused(tmp_path):
    current_tif(tmp_path / "fast.tif", (-65.1, 18.2, -64.8, 18.5), value=(1.5, 0.0))
    mission = write_mission(tmp_path, 'velocity_reference = "water"\ncurrent_raster = "fast.tif"')
    from w2l_mission.scenario import load_scenario

    with pytest.raises(W2LError, match="cannot make way"):
        build_auv_model(load_scenario(mission), CC)


def test_the_ziggurat_draws_are_standard_normal():
    """The metric model's compiled normal draws (w2l_mission.ziggurat) against N(0, 1): Kolmogorov-Smirnov on
    200,000 draws, and the share beyond 3.5 sigma (the ziggurat's tail branch) within its binomial error."""
    from numba import njit
    from scipy import stats

    from w2l_mission.solver.search import seed_numba
    from w2l_mission.ziggurat import standard_normal

    @njit
    def draws(n):
        out = np.empty(n)
        for i in range(n):
            out[i] = standard_normal()
        return out

    seed_numba(5)
    z = draws(200_000)
    assert stats.kstest(z, "norm").pvalue > 1e-3
    tail = 2 * stats.norm.sf(3.5)
    beyond = int(np.count_nonzero(np.abs(z) > 3.5))
    assert abs(beyond - tail * len(z)) < 5 * np.sqrt(tail * len(z)), beyond
    seed_numba(5)
    assert np.array_equal(draws(1000), z[:1000])   # seeded: the same stream gives the same draws
