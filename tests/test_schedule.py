"""The Monte-Carlo risk of a fixed schedule against an exact computation on a tiny grid."""

from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from w2l_mission.geo.grid import LAND, NO_DIRECTION, NO_SURFACE, STEPS, GridMap
from w2l_mission.geo.path import astar_path, direction_field
from w2l_mission.params import ModelParams, paper_params
from w2l_mission.plan.schedule import GrowingEstimate, clopper_pearson, estimate_risk
from w2l_mission.problems.auv.grid.builder import build_grid_model

MISSIONS = Path(__file__).resolve().parents[1] / "missions"


def corner_grid():
    """An L-shaped channel: east along row 1, then south down column 5, with a lane across each leg.
    Overshooting the corner runs into land, so grounding, lane and success all have real probability."""
    classes = np.full((8, 8), LAND, dtype=np.int8)
    classes[1, 0:6] = 0
    classes[1:8, 5] = 0
    classes[1, 3] = NO_SURFACE
    classes[4, 5] = NO_SURFACE
    grid = GridMap.synthetic(classes)
    path = astar_path(grid, (1, 0), (7, 5))
    return grid, path, direction_field(classes, path)


def exact_failure_probability(classes, path, direction, schedule, p_ok=0.94, p_over=0.03, p_under=0.03,
                              max_steps=200):
    """Forward propagation of the exact distribution over (true, dead-reckoned, next scheduled index,
    furthest waypoint) under the schedule policy, written from the spec independently of the compiled code."""
    h, w = classes.shape
    goal = tuple(path[-1])
    index = {tuple(c): i for i, c in enumerate(path.tolist())}
    schedule = sorted(schedule)
    start = tuple(path[0])
    dist = {(start, start, 0, 0): 1.0}
    p_fail = p_goal = 0.0
    for _ in range(max_steps):
        nxt = defaultdict(float)
        for (true, dr, k, furthest), p in dist.items():
            here = index.get(dr, -1)
            command = direction[dr]
            movable = dr != goal and command != NO_DIRECTION
            if movable and not (k < len(schedule) and here >= schedule[k]):
                step = STEPS[command]
                new_dr = (dr[0] + int(step[0]), dr[1] + int(step[1]))
                for cells, q in ((1, p_ok), (2, p_over), (0, p_under)):
                    pos, outcome = true, None
                    for _ in range(cells):
                        pos = (pos[0] + int(step[0]), pos[1] + int(step[1]))
                        if not (0 <= pos[0] < h and 0 <= pos[1] < w) or classes[pos] == LAND:
                            outcome = "fail"
                            break
                        if pos == goal:
                            outcome = "goal"
                            break
                    if outcome == "fail":
                        p_fail += p * q
                    elif outcome == "goal":
                        p_goal += p * q
                    else:
                        nxt[(pos, new_dr, k, max(furthest, index.get(new_dr, -1)))] += p * q
            else:
                if classes[true] == NO_SURFACE:
                    p_fail += p
                    continue
                here = index.get(true, -1)
                reach = max(here, furthest)
                while k < len(schedule) and schedule[k] <= reach:
                    k += 1
                nxt[(true, true, k, reach)] += p
        dist = nxt
        if not dist:
            break
    return p_fail, p_goal


@pytest.mark.parametrize("schedule", [[], [5], [2, 8], [1, 4, 6, 9]])
def test_monte_carlo_risk_agrees_with_the_exact_failure_probability(schedule):
    grid, path, direction = corner_grid()
    exact_fail, exact_goal = exact_failure_probability(grid.classes, path, direction, schedule)
    assert exact_fail + exact_goal == pytest.approx(1.0, abs=1e-9)
    auv = build_grid_model(grid.classes, direction, tuple(path[-1]), ModelParams(), paper_params("cc-pomcp"), path=path)
    runs = 20_000
    risk = estimate_risk(auv, len(path), policy="test", schedule=schedule, runs=runs, seed=7)
    # Four binomial standard errors: a false alarm about once in 16,000 runs of this test.
    tolerance = 4 * np.sqrt(exact_fail * (1 - exact_fail) / runs) + 1e-9
    assert abs(risk.p_fail - exact_fail) <= tolerance
    lo, hi = risk.p_fail_ci95
    assert lo <= risk.p_fail <= hi
    assert risk.failures + risk.successes + risk.timeouts == runs
    assert sum(risk.by_cause.values()) == risk.failures
    assert np.all(np.diff(risk.cumulative_risk) >= 0) and risk.cumulative_risk[-1] == pytest.approx(risk.p_fail)


def test_surfacing_in_a_lane_is_counted_as_its_own_cause():
    grid, path, direction = corner_grid()
    lane_index = [i for i, c in enumerate(path.tolist()) if grid.classes[tuple(c)] == NO_SURFACE][0]
    auv = build_grid_model(grid.classes, direction, tuple(path[-1]), ModelParams(), paper_params("cc-pomcp"), path=path)
    risk = estimate_risk(auv, len(path), policy="lane", schedule=[lane_index], runs=2000, seed=1)
    # The lane is waypoint 3: the vehicle surfaces after three moves, and is really in the lane when those
    # moves add up to three cells: 0.94^3 (1+1+1) + 6 * 0.94 * 0.03 * 0.03 (0+1+2 in any order) = 0.8357.
    expected = 0.94**3 + 6 * 0.94 * 0.03 * 0.03
    assert lane_index == 3
    assert abs(risk.by_cause["no-surface"] / risk.runs - expected) <= 4 * np.sqrt(expected * (1 - expected) / risk.runs)


def test_same_seed_same_estimate_and_every_k_policy_surfaces_more_often():
    grid, path, direction = corner_grid()
    auv = build_grid_model(grid.classes, direction, tuple(path[-1]), ModelParams(), paper_params("cc-pomcp"), path=path)
    a = estimate_risk(auv, len(path), policy="m1", every_k=1, runs=500, seed=3)
    b = estimate_risk(auv, len(path), policy="m1", every_k=1, runs=500, seed=3)
    assert a.to_json() == b.to_json()
    m3 = estimate_risk(auv, len(path), policy="m3", every_k=3, runs=500, seed=3)
    assert a.surfacings_mean > m3.surfacings_mean > 0


def _same_estimate(a, b) -> bool:
    return a.to_json() == b.to_json() and np.array_equal(a.cumulative_risk, b.cumulative_risk)


@pytest.mark.parametrize("model", ["paper-grid", "metric"])
def test_a_growing_estimate_flies_only_the_added_runs_and_gives_estimate_risks_numbers(model):
    """A certification doubles its runs: each estimate is `estimate_risk`'s at that count bit for bit, flying
    only the runs past the last one (all again where fewer are asked)."""
    if model == "metric":
        from w2l_mission.problems.auv import build_auv_model
        from w2l_mission.scenario import load_scenario
        from w2l_mission.sim.configs import scenario_params

        scenario = load_scenario(MISSIONS / "stt.toml")
        auv = build_auv_model(scenario, scenario_params(scenario, "cc-pomcp")[1])
        n_points, schedule = auv.n_points, [10, 25, 38]
    else:
        grid, path, direction = corner_grid()
        auv = build_grid_model(grid.classes, direction, tuple(path[-1]), ModelParams(), paper_params("cc-pomcp"),
                               path=path)
        n_points, schedule = len(path), [3]
    growing = GrowingEstimate(auv, n_points, policy="fixed", schedule=schedule, seed=4)
    for runs, calls in ((100, 1), (200, 2), (400, 3), (400, 3), (150, 1), (300, 2)):
        grown = growing.estimate(runs)
        assert _same_estimate(grown, estimate_risk(auv, n_points, policy="fixed", schedule=schedule, runs=runs,
                                                   seed=4)), runs
        assert len(growing.flown) == calls and sum(len(f[0]) for f in growing.flown) == runs


def test_clopper_pearson_bounds():
    assert clopper_pearson(0, 100)[0] == 0.0
    assert clopper_pearson(100, 100)[1] == 1.0
    lo, hi = clopper_pearson(10, 100)
    # Known values of the exact interval for 10/100.
    assert lo == pytest.approx(0.04900, abs=1e-4) and hi == pytest.approx(0.17622, abs=1e-4)


def test_a_run_flying_a_fixed_schedule_fails_as_the_schedules_simulator_says():
    """`SchedulePolicy` in a run (the belief's prediction flies it, plan.pipeline.belief_prediction) is the
    schedule simulator's rule: on the corner channel, many seeded runs fail and surface as the simulator's
    executions do, within sampling error, and a run's fixes are the scheduled points when nothing goes wrong."""
    from w2l_mission.problems.auv.policies import SchedulePolicy
    from w2l_mission.sim.run import RunOptions, run_model

    grid, path, direction = corner_grid()
    params = paper_params("cc-pomcp")
    auv = build_grid_model(grid.classes, direction, path[-1], ModelParams(), params, path=path)
    schedule = [2, 6]
    runs = 600
    params = params.with_changes(particles=50)   # the belief is carried but not asked here
    records = [run_model(auv, planner="schedule", params=params, seed=s, max_steps=60,
                         policy=SchedulePolicy(schedule)) for s in range(runs)]
    failed = sum(r.outcome == "failed" for r in records)
    simulated = estimate_risk(auv, len(path), policy="s", schedule=schedule, runs=20000, seed=3, max_steps=60)
    lo, hi = clopper_pearson(failed, runs, level=0.999)
    assert lo <= simulated.p_fail <= hi, (failed / runs, simulated.p_fail)
    nominal = run_model(auv, planner="schedule", params=params, seed=0, max_steps=60, options=RunOptions(nominal=True),
                        policy=SchedulePolicy(schedule))
    fixed_at = [p for p, a in zip(nominal.progress, nominal.actions) if a == "localize"]
    assert fixed_at[:2] == schedule
