"""The route chosen with its surfacings (docs/DESIGN.md, "`metric`: the vehicle's navigation in metres"): candidates
further offshore, scored by mission time at the budget; the offshore route wins where it saves fixes, the direct one
where the detour costs more."""

import math

import numpy as np
import pytest

from test_bounds import STT, one_error, stt_mission
from w2l_mission.cli import main
from w2l_mission.errors import W2LError
from w2l_mission.geo.grid import LAND, GridMap
from w2l_mission.params import NavigationParams, paper_params
from w2l_mission.plan.candidates import candidate_clearances, candidates_markdown, choose_route
from w2l_mission.plan.pipeline import make_plan
from w2l_mission.scenario import scenario_from_grid

CC = paper_params("cc-pomcp")
METRIC = NavigationParams(model="metric")
QUICK = dict(runs=500, max_runs=8000, seed=1, leg_runs=500)


def rocks():
    """Open water with a line of single-cell rocks 100 m off the straight line from start to goal (6 km)."""
    classes = np.zeros((50, 130), np.int8)
    classes[28, 15:116:10] = LAND
    grid = GridMap.synthetic(classes, name="rocks", cell_size=50.0)
    return scenario_from_grid("rocks", grid, (30, 5), (30, 125), clearance_m=50.0, any_angle=True, navigation=METRIC)


def channel():
    """A 300 m channel, 1 km long, through a block of land that open water goes round (1.3 km each side)."""
    classes = np.zeros((60, 60), np.int8)
    classes[17:43, 20:40] = LAND
    classes[27:33, 20:40] = 0
    grid = GridMap.synthetic(classes, name="channel", cell_size=50.0)
    return scenario_from_grid("channel", grid, (30, 5), (30, 55), clearance_m=100.0, any_angle=True,
                              navigation=METRIC)


def test_in_open_water_the_offshore_route_wins_by_needing_fewer_fixes():
    choice = choose_route(rocks(), CC, count=3, clearance_m=50.0, **QUICK)
    direct, chosen = choice.candidates[0], choice.candidates[choice.chosen]
    assert choice.chosen != 0
    assert chosen.clearance_m > direct.clearance_m and chosen.length_m > direct.length_m
    assert chosen.fixes < direct.fixes
    assert chosen.mission_time_s < direct.mission_time_s
    assert choice.scenario is chosen.scenario and choice.optimum is chosen.optimum
    table = "\n".join(candidates_markdown(choice.to_json()))
    assert f"Chosen: route {choice.chosen + 1}" in table and "| chosen |" in table


def test_in_a_narrow_channel_the_direct_route_is_kept():
    choice = choose_route(channel(), CC, count=3, clearance_m=100.0, **QUICK)
    assert choice.chosen == 0
    direct = choice.candidates[0]
    assert direct.fixes is not None and math.isfinite(direct.mission_time_s)
    # the candidates further offshore go round the land: longer than the channel's whole mission
    detours = choice.candidates[1:]
    assert detours and all(c.length_m > direct.length_m + 500 for c in detours)
    assert all(c.transit_s >= direct.mission_time_s or c.mission_time_s > direct.mission_time_s for c in detours)


def test_the_plan_flies_the_chosen_route_with_its_optimum():
    scenario = channel()
    result = make_plan(scenario, planner="optimal", runs=500, leg_runs=500)
    choice = result.route_choice
    assert choice is not None and result.optimum is choice.optimum
    assert np.array_equal(result.scenario.route, choice.scenario.route)
    assert "route_choice_s" in result.timings_s


def test_clearances_double_from_the_missions():
    assert candidate_clearances(100.0, 50.0, 3) == [100.0, 200.0, 400.0]
    assert candidate_clearances(0.0, 50.0, 3) == [0.0, 100.0, 200.0]
    with pytest.raises(W2LError, match="route_candidates: must be at least 1"):
        candidate_clearances(100.0, 50.0, 0)


def test_a_candidate_count_of_zero_is_one_line_and_exit_2(tmp_path, capsys):
    text = STT.replace("route_candidates = 3", "route_candidates = 0")
    assert "route_candidates = 0" in text
    out = tmp_path / "out"
    assert main(["plan", str(stt_mission(tmp_path, text)), "-o", str(out)]) == 2
    line = one_error(capsys)
    assert "route_candidates" in line and ">= 1" in line and "got 0" in line
    assert not out.exists()
