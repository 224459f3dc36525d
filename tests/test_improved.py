"""The product's CC-POMCP against the paper's configuration (docs/THRESHOLD.md): the parameters that tell them
apart, the no-fix-in-a-lane rule, the belief's expected immediate cost C(b, a), and the budget charged with it."""


import numpy as np
import pytest

from w2l_mission.errors import W2LError
from w2l_mission.geo.grid import LAND, NO_DIRECTION, NO_SURFACE, RIGHT
from w2l_mission.params import (
    PAPER_CC_POMCP_OVERRIDES, ModelParams, PlannerParams, check_planner_params, default_params, paper_params,
)
from w2l_mission.problems.auv.grid.builder import build_grid_model
from w2l_mission.problems.auv.grid.kernels import MF_FIX_OUTSIDE_NS, auv_legal, initial_state
from w2l_mission.problems.auv.layout import LOCALIZE, MOVE
from w2l_mission.solver.interface import Decision, Outcome
from w2l_mission.solver.planner import OnlinePlanner
from w2l_mission.solver.search import seed_numba
from w2l_mission.sim.run import run_once

PAPER = paper_params("cc-pomcp")
PLUS = default_params("cc-pomcp")
# the product's search as `cc-pomcp-priced` flies it: a bare run has no optimal fixed schedule to allocate by
PRICED = PLUS.with_changes(r_fail=-200.0, budget_allocation="whole")
EXACT = ModelParams(p_move_ok=1.0, p_overshoot=0.0, p_undershoot=0.0, reinvigoration=0.0)


def lane_corridor(params=PAPER, model=EXACT):
    """1 x 8 corridor heading right, cells 3-4 a lane: start col 0, goal col 7."""
    classes = np.zeros((1, 8), np.int8)
    classes[0, 3:5] = NO_SURFACE
    direction = np.full(classes.shape, RIGHT, np.int8)
    direction[0, -1] = NO_DIRECTION
    return build_grid_model(classes, direction, (0, 7), model, params)


def state_at(true_cell, dr_cell, fixed=0):
    s = initial_state(dr_cell)
    s[0], s[1] = true_cell
    s[5] = fixed
    return s


# --- parameters ----------------------------------------------------------------------------------------
def test_defaults_are_the_whole_mission_bound_and_the_paper_is_its_own_configuration():
    assert PlannerParams() == PLUS
    assert PLUS.rewards.fix_outside_no_surface == 1 and PLUS.search.expected_cost_budget == 1
    assert PLUS.search.gamma == 1.0 and (PLUS.search.horizon, PLUS.search.lambda_step) == ("moves", "harmonic")
    assert PLUS.rewards.filter_spread_in_model == 1
    for planner in ("cc-pomcp", "pomcp"):
        p = paper_params(planner)
        assert p.rewards.fix_outside_no_surface == 0 and p.search.expected_cost_budget == 0
        assert p.search.horizon == "steps" and p.rewards.filter_spread_in_model == 0
    assert paper_params("cc-pomcp") == PLUS.with_changes(**PAPER_CC_POMCP_OVERRIDES)
    assert lane_corridor().mf[MF_FIX_OUTSIDE_NS] == 0.0
    assert lane_corridor(PLUS).mf[MF_FIX_OUTSIDE_NS] == 1.0


def test_both_configurations_are_valid_and_share_the_threshold():
    assert check_planner_params(PLUS) is PLUS
    assert check_planner_params(PAPER) is PAPER
    assert PLUS.search.c_hat == PAPER.search.c_hat == 0.10


@pytest.mark.parametrize("name", ["fix_outside_no_surface", "expected_cost_budget"])
@pytest.mark.parametrize("value", [2, -1, 0.5, "1", None])
def test_switches_must_be_0_or_1(name, value):
    with pytest.raises(W2LError, match=name):
        check_planner_params(PAPER.with_changes(**{name: value}))


@pytest.mark.parametrize("value", [0, 1, True, False])
def test_switches_accept_0_1_and_bools(value):
    check_planner_params(PAPER.with_changes(fix_outside_no_surface=value, expected_cost_budget=value))


def test_mission_file_rules_cover_the_new_fields():
    from pathlib import Path

    from w2l_mission.config import mission_from_dict

    for spelling in (0, False):
        data = {"name": "t", "cell_size_m": 50.0, "map": {"ascii": "envs/training.txt"},
                "planner": {"fix_outside_no_surface": spelling, "expected_cost_budget": spelling,
                            "horizon": "steps", "lambda_step": "constant"}}
        params = mission_from_dict(data, folder=Path(__file__).resolve().parent.parent / "missions").planners["cc-pomcp"]
        assert (params.rewards.fix_outside_no_surface, params.search.expected_cost_budget) == (0, 0)
        assert (params.search.horizon, params.search.lambda_step) == ("steps", "constant")


# --- the no-fix-in-a-lane rule -------------------------------------------------------------------------
def test_localize_is_legal_in_a_lane_at_the_papers_parameters():
    m = lane_corridor()
    assert auv_legal(state_at((0, 3), (0, 3)), m.mi, m.mf) == (1 << MOVE) | (1 << LOCALIZE)


def test_rule_removes_localize_where_the_dead_reckoned_cell_is_no_surface():
    m = lane_corridor(PLUS)
    # judged by the dead-reckoned cell (what the vehicle knows), not by the true cell
    assert auv_legal(state_at((0, 2), (0, 3)), m.mi, m.mf) == 1 << MOVE
    assert auv_legal(state_at((0, 3), (0, 2)), m.mi, m.mf) == (1 << MOVE) | (1 << LOCALIZE)
    assert auv_legal(state_at((0, 5), (0, 5)), m.mi, m.mf) == (1 << MOVE) | (1 << LOCALIZE)


def test_rule_never_leaves_no_action():
    # dead-reckoned at a goal inside a lane: move is unavailable and the rule forbids localize; localize stays
    classes = np.zeros((1, 4), np.int8)
    classes[0, 3] = NO_SURFACE
    direction = np.full(classes.shape, RIGHT, np.int8)
    direction[0, -1] = NO_DIRECTION
    m = build_grid_model(classes, direction, (0, 3), EXACT, PLUS)
    assert auv_legal(state_at((0, 2), (0, 3)), m.mi, m.mf) == 1 << LOCALIZE


def test_planner_with_the_rule_never_plans_a_fix_in_a_lane():
    m = lane_corridor(PLUS.with_changes(simulations=200), model=ModelParams())
    planner = OnlinePlanner(m.problem(), PLUS.with_changes(simulations=200))
    roots = np.tile(state_at((0, 3), (0, 3)), (50, 1))
    roots[:25, 1] = 2  # half the belief lags one cell behind, outside the lane
    seed_numba(0)
    for _ in range(20):
        assert planner.decide(roots).action == MOVE


# --- C(b, a) and the budget ----------------------------------------------------------------------------
def test_the_budgets_charge_is_the_failing_fraction_the_filter_counts():
    """C(b, a) as `sim.run` charges it: the fraction of the belief's particles that fail on the step, which the
    particle filter counts as it moves the belief or is asked what a surfacing would lose."""
    m = lane_corridor()
    belief = np.array([[0, 3]] * 3 + [[0, 2]] * 7, np.int64)   # 3 of 10 in the lane: a fix there loses them
    assert m.fix_risk(belief, state_at((0, 2), (0, 2))) == pytest.approx(0.3)
    # exact motion, a wall one cell ahead of 4 of 10 particles: a move grounds exactly those
    classes = np.zeros((1, 6), np.int8)
    classes[0, 4] = LAND
    direction = np.full(classes.shape, RIGHT, np.int8)
    direction[0, 4:] = NO_DIRECTION
    wall = build_grid_model(classes, direction, (0, 5), EXACT, PAPER)
    belief = np.array([[0, 3]] * 4 + [[0, 1]] * 6, np.int64)
    seed_numba(0)
    failed, _reached, _deprived = wall.belief_move(belief, state_at((0, 1), (0, 1)))
    assert failed == 4


def _decision(action, a_lo, a_hi, p_lo, qc):
    return Decision(action=action, a_lo=a_lo, a_hi=a_hi, p_lo=p_lo, lam=0.0, c_hat=0.1, nodes=1,
                    root_n=np.array([10, 10]), root_qr=np.zeros(2), root_qc=np.asarray(qc, float),
                    root_se=np.zeros(2), root_qc_cautious=np.asarray(qc, float),
                    root_cost_se=np.zeros(2))


def test_budget_charged_with_the_expected_cost_deterministic_and_mixed():
    problem = lane_corridor(PLUS).problem()
    planner = OnlinePlanner(problem, PLUS.with_changes(simulations=10))
    planner.observe(_decision(MOVE, MOVE, MOVE, 1.0, [0.05, 0.0]), Outcome(0.0, 0.0, 0.03))   # the vehicle paid 0
    assert planner.c_hat == pytest.approx((0.10 - 0.03) / 0.97)
    before = planner.c_hat
    d = _decision(MOVE, LOCALIZE, MOVE, 0.25, [0.3, 0.02])
    planner.observe(d, Outcome(0.0, 0.0, 0.01))
    assert planner.c_hat == pytest.approx((before - 0.75 * 0.01 - 0.25 * 0.02) / (1.0 * 0.75 * 0.99))
    planner.observe(_decision(MOVE, MOVE, MOVE, 1.0, [0.5, 0.0]), Outcome(0.0, 0.0, 0.5))
    assert planner.c_hat == 0.0  # never below 0
    with pytest.raises(ValueError, match="expected cost"):
        planner.observe(_decision(MOVE, MOVE, MOVE, 1.0, [0.05, 0.0]), Outcome(0.0, 0.0))   # charged with what, then?


def test_paper_budget_ignores_the_expected_cost():
    m = lane_corridor(PAPER.with_changes(simulations=50), model=ModelParams())
    planner = OnlinePlanner(m.problem(), PAPER.with_changes(simulations=50))
    planner.observe(_decision(MOVE, MOVE, MOVE, 1.0, [0.05, 0.0]), Outcome(0.0, 0.0, 0.03))
    assert planner.c_hat == pytest.approx(0.10 / 0.9)


# --- whole runs ----------------------------------------------------------------------------------------
def test_paper_budget_divides_by_gamma_and_the_products_spends_the_expected_cost(lanes_grid):
    classes, path, direction = lanes_grid
    base = PAPER.with_changes(simulations=300, particles=300)
    a = run_once(classes, path, direction, planner="cc-pomcp", params=base, seed=3)
    # the paper's budget update: a deterministic, cost-free step divides by gamma
    checked = 0
    for t in range(1, a.steps):
        if a.p_lo[t - 1] in (0.0, 1.0):
            assert a.c_hat[t] == pytest.approx(a.c_hat[t - 1] / base.search.gamma)
            checked += 1
    assert checked > 10
    switched = run_once(classes, path, direction, planner="cc-pomcp",
                        params=base.with_changes(expected_cost_budget=1), seed=3)
    assert switched.c_hat != a.c_hat


def test_improved_run_never_fixes_in_a_lane_and_its_budget_tracks_the_belief(lanes_grid):
    classes, path, direction = lanes_grid
    params = PRICED.with_changes(simulations=300, particles=300)
    for seed in range(3):
        rec = run_once(classes, path, direction, planner="cc-pomcp", params=params, seed=seed)
        # (a fix just outside a lane may still find the vehicle inside it: the rule is about what it knows)
        for t, action in enumerate(rec.actions):
            if action == "localize":
                assert classes[tuple(rec.dr_cells[t])] != NO_SURFACE
        # gamma = 1 and deterministic play: the budget only ever goes down, by the belief's failed fraction
        for t in range(1, rec.steps):
            if rec.p_lo[t - 1] in (0.0, 1.0):
                assert rec.c_hat[t] <= rec.c_hat[t - 1] + 1e-12
                f = rec.failed_fraction[t - 1]
                expected = 0.0 if f >= 1.0 else max(0.0, (rec.c_hat[t - 1] - f) / (1.0 - f))
                assert rec.c_hat[t] == pytest.approx(expected, abs=1e-12)
