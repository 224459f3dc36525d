"""The bounded leg passes of the optimum (docs/DESIGN.md, "The optimal fixed schedule"): exact where the DP needs them,
a lower bound past their window, and each pass no longer than its risk takes to saturate."""

import math

import numpy as np
import pytest

from w2l_mission.geo.grid import LAND, GridMap
from w2l_mission.params import NavigationParams, paper_params
from w2l_mission.plan.optimal import FIRST_WINDOW, WINDOW_STEP, leg_risks, optimal_schedules
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.scenario import scenario_from_grid

SATURATION = 0.2


@pytest.fixture(scope="module")
def coast():
    """An 8 km route along a coast with a headland every 1 km reaching to 100 m of it: long enough that a
    leg's risk saturates well before the route ends."""
    classes = np.zeros((40, 180), np.int8)
    classes[:8, :] = LAND
    for centre in range(10, 180, 20):
        for k in range(-4, 5):
            classes[:18 - abs(k), centre + k] = LAND
    grid = GridMap.synthetic(classes, name="coast", cell_size=50.0)
    scenario = scenario_from_grid("coast", grid, (20, 5), (20, 165), clearance_m=100.0, any_angle=True,
                                  navigation=NavigationParams(model="metric"))
    auv = build_auv_model(scenario, paper_params("cc-pomcp"))
    n = auv.n_points
    full = leg_risks(scenario, auv, n, runs=2000, seed=3)
    bounded = leg_risks(scenario, auv, n, runs=2000, seed=3, saturation=SATURATION)
    return n, full, bounded


def _noise(p, runs=2000):
    return 4 * math.sqrt(max(p * (1 - p), 1e-3) / runs) * math.sqrt(2)


def test_passes_stop_where_the_risk_saturates(coast):
    n, full, bounded = coast
    assert set(full.reach.values()) == {n - 1}              # unbounded: every pass to the end
    stopped = [i for i, e in bounded.reach.items() if e < n - 1]
    assert len(stopped) >= n // 3, bounded.reach               # a long route: most early passes stop short
    for i in stopped:
        e = bounded.reach[i]
        assert e - i <= FIRST_WINDOW + 2 * WINDOW_STEP           # headlands every 1 km: saturated within 6 km
        assert full.risk[i, e] >= SATURATION - _noise(SATURATION)
        # up to the stop, the same estimate as the unbounded pass (other draws, as many executions)
        for j in range(i + 1, e + 1):
            assert abs(bounded.risk[i, j] - full.risk[i, j]) <= _noise(full.risk[i, j]), (i, j)
        # past it, a lower bound that is at least the saturation
        tail = bounded.risk[i, e + 1:]
        assert np.all(tail >= SATURATION) and np.all(tail == tail[0])
        assert np.all(tail <= full.risk[i, e + 1:] + _noise(0.5))


def test_the_dp_under_the_saturation_is_the_unbounded_dp(coast):
    _n, full, bounded = coast
    exact = optimal_schedules(full)
    fast = optimal_schedules(bounded)
    compared = 0
    for (s_full, p_full), (s_fast, p_fast) in zip(exact, fast):
        if p_full < SATURATION - 0.05:
            compared += 1
            assert abs(p_fast - p_full) <= 0.03, (s_full, s_fast)
        if p_fast < SATURATION - 0.05:
            assert p_full <= p_fast + 0.03                    # never an estimate the unbounded passes beat
    assert compared >= 3
