"""The AUV model of docs/DESIGN.md, "The model" on hand-made grids: motion noise, every traversed cell checked, goal in
passing, move availability, localize, rewards and costs, and the particle belief."""

import math

import numpy as np
import pytest
from scipy import stats

from w2l_mission.errors import W2LError
from w2l_mission.geo.grid import DOWN, LAND, NO_DIRECTION, NO_SURFACE, RIGHT, UP
from w2l_mission.params import ModelParams, default_params, paper_params
from w2l_mission.problems.auv.grid import belief as bel
from w2l_mission.problems.auv.grid.builder import build_grid_model
from w2l_mission.problems.auv.grid.kernels import auv_legal, auv_rollout, auv_step, initial_state, true_step
from w2l_mission.problems.auv.layout import (
    ACTIVE, CAUSE_GROUNDING, CAUSE_LEFT_MAP, CAUSE_NO_SURFACE, CAUSE_NONE, FAILED, GOAL, LOCALIZE, MOVE,
)
from w2l_mission.solver.search import seed_numba

P = paper_params("cc-pomcp")
M = ModelParams()
# u values that select each motion outcome (p_ok = 0.94, then 0.03 overshoot, then 0.03 undershoot)
U_ONE, U_TWO, U_NONE = 0.5, 0.95, 0.99


def corridor(length=12, row_classes=None):
    """A 1-row corridor heading right: start at col 0, goal at the last col, direction RIGHT everywhere."""
    classes = np.zeros((1, length), np.int8) if row_classes is None else np.array([row_classes], np.int8)
    direction = np.full(classes.shape, RIGHT, np.int8)
    direction[0, -1] = NO_DIRECTION
    direction[classes == LAND] = NO_DIRECTION
    return classes, direction


def model_on(classes, direction, goal=None, model=M, params=P):
    goal = goal if goal is not None else (0, classes.shape[1] - 1)
    return build_grid_model(classes, direction, goal, model, params)


def step(m, state, action, u=U_ONE):
    return true_step(state, action, np.array([u, 0.0, 0.0]), m.mi, m.mf)


def state_at(true_cell, dr_cell=None):
    dr_cell = true_cell if dr_cell is None else dr_cell
    return np.array([true_cell[0], true_cell[1], dr_cell[0], dr_cell[1], ACTIVE, 0], np.float64)


def test_move_outcomes_one_two_none():
    m = model_on(*corridor())
    for u, expected_col in ((U_ONE, 4), (U_TWO, 5), (U_NONE, 3)):
        s = state_at((0, 3))
        r, c, obs, terminal, cause = step(m, s, MOVE, u)
        assert (s[1], s[3]) == (expected_col, 4)  # the dead-reckoned cell always advances one cell
        assert (r, c, obs, terminal, cause) == (P.rewards.r_move, 0.0, -1, False, CAUSE_NONE)


def test_motion_noise_is_94_3_3():
    """Chi-square goodness of fit of 30,000 draws of the compiled generative step. With a fixed seed the
    test is deterministic; for a random seed its false-alarm rate would be the threshold, 1e-4."""
    m = model_on(*corridor(6))
    seed_numba(1234)
    counts = np.zeros(3, np.int64)
    n = 30000
    for _ in range(n):
        s = state_at((0, 1))
        auv_step(s, MOVE, m.mi, m.mf)
        counts[int(s[1]) - 1] += 1
    expected = n * np.array([M.p_undershoot, M.p_move_ok, M.p_overshoot])
    assert stats.chisquare(counts, expected).pvalue > 1e-4, counts


def test_overshoot_cannot_jump_over_land():
    # water, water, LAND, water: from col 1 an overshoot would end on col 3, but it crosses the land at col 2.
    classes, direction = corridor(row_classes=[0, 0, LAND, 0, 0])
    direction[0, 1] = RIGHT
    m = model_on(classes, direction)
    s = state_at((0, 1))
    r, c, _obs, terminal, cause = step(m, s, MOVE, U_TWO)
    assert terminal and cause == CAUSE_GROUNDING and s[4] == FAILED
    assert (s[0], s[1]) == (0, 2)  # stopped on the land cell it struck
    assert r == P.rewards.r_move + P.rewards.r_fail and c == 1.0


def test_overshoot_second_cell_checked():
    classes, direction = corridor(row_classes=[0, 0, 0, LAND, 0])
    m = model_on(classes, direction)
    s = state_at((0, 1))
    assert step(m, s, MOVE, U_TWO)[4] == CAUSE_GROUNDING
    s = state_at((0, 1))
    assert step(m, s, MOVE, U_ONE)[3] is False  # one cell is fine


def test_leaving_the_map_fails_with_its_own_cause():
    classes, direction = corridor(5)
    direction[0, 3] = UP  # a command off the top edge
    m = model_on(classes, direction)
    s = state_at((0, 3))
    r, c, _obs, terminal, cause = step(m, s, MOVE)
    assert terminal and cause == CAUSE_LEFT_MAP and c == 1.0
    assert (s[0], s[1]) == (0, 3)  # the last cell on the grid


def test_goal_reached_in_passing_on_the_first_cell_of_an_overshoot():
    # The goal at col 3 with water beyond it: an overshoot from col 2 stops at the goal.
    classes, direction = corridor(6)
    direction[0, 3] = RIGHT
    m = model_on(classes, direction, goal=(0, 3))
    s = state_at((0, 2))
    r, c, _obs, terminal, cause = step(m, s, MOVE, U_TWO)
    assert terminal and s[4] == GOAL and (s[0], s[1]) == (0, 3)
    assert r == P.rewards.r_move + P.rewards.r_goal and c == 0.0 and cause == CAUSE_NONE


def test_move_unavailable_when_dead_reckoning_says_goal_but_vehicle_is_short():
    m = model_on(*corridor(6))
    s = state_at((0, 3), dr_cell=(0, 5))
    assert auv_legal(s, m.mi, m.mf) == 1 << LOCALIZE
    r, c, obs, terminal, cause = step(m, s, LOCALIZE)
    assert not terminal and obs == 0 * 6 + 3 and (s[2], s[3]) == (0, 3)  # the fix resets dead reckoning
    assert r == P.rewards.r_localize and c == 0.0
    # after the exact fix a second fix is pointless: only move is offered
    assert auv_legal(s, m.mi, m.mf) == 1 << MOVE
    step(m, s, MOVE)
    assert auv_legal(s, m.mi, m.mf) == (1 << MOVE) | (1 << LOCALIZE)


def test_a_second_exact_fix_is_not_offered_under_either_horizon():
    """It leaves the state as it is at the cost of a fix: dominated whatever lambda (grid.py's docstring)."""
    for params in (P, default_params("cc-pomcp")):
        m = model_on(*corridor(6), params=params)
        s = state_at((0, 2))
        step(m, s, LOCALIZE)
        assert auv_legal(s, m.mi, m.mf) == 1 << MOVE, params.search.horizon


def test_repeated_fix_stays_available_with_gps_noise():
    m = model_on(*corridor(6), model=ModelParams(gps_noise_m=5.0))
    s = state_at((0, 2))
    step(m, s, LOCALIZE)
    assert auv_legal(s, m.mi, m.mf) == (1 << MOVE) | (1 << LOCALIZE)


def test_localize_in_a_no_surface_zone_fails():
    classes, direction = corridor(row_classes=[0, NO_SURFACE, NO_SURFACE, 0, 0])
    m = model_on(classes, direction)
    s = state_at((0, 1))
    assert step(m, s, MOVE)[3] is False  # a lane may be crossed underwater
    r, c, _obs, terminal, cause = step(m, s, LOCALIZE)
    assert terminal and cause == CAUSE_NO_SURFACE and s[4] == FAILED
    assert r == P.rewards.r_localize + P.rewards.r_fail and c == 1.0


def test_rollout_moves_to_the_goal_and_discounts():
    m = model_on(*corridor(4))
    seed_numba(0)
    # From col 0 with no noise draws the rollout reaches col 3 in about 3 moves: the return is the goal
    # reward discounted by gamma^(k-1) for some k in 2..6 (overshoots / undershoots), and no cost.
    g_r, g_c = auv_rollout(initial_state((0, 0)), 8, 0.9, m.mi, m.mf)
    assert g_c == 0.0
    assert any(g_r == pytest.approx(100 * 0.9 ** k) for k in range(1, 6))


def test_build_model_checks_probabilities():
    classes, direction = corridor()
    with pytest.raises(W2LError, match="sum to 1"):
        model_on(classes, direction, model=ModelParams(p_move_ok=0.9))
    with pytest.raises(W2LError, match="p_overshoot"):
        model_on(classes, direction, model=ModelParams(p_move_ok=0.98, p_overshoot=-0.01))
    with pytest.raises(W2LError, match="goal"):
        model_on(classes, direction, goal=(5, 5))


# --- the particle belief --------------------------------------------------------------------------------
def open_area():
    classes = np.zeros((7, 12), np.int8)
    classes[:, 0] = LAND
    direction = np.full(classes.shape, RIGHT, np.int8)
    direction[:, -1] = NO_DIRECTION
    direction[classes == LAND] = NO_DIRECTION
    return classes, direction


def test_belief_move_counts_failures_and_keeps_n_particles():
    classes, direction = corridor(row_classes=[0, 0, 0, LAND, 0, 0])
    m = model_on(classes, direction)
    seed_numba(8)
    cells = bel.initial_belief((0, 1), 2000)
    failed, reached, deprived = bel.belief_move(cells, 0, 1, m.mi, m.mf, 0.0)
    # only the 3 % overshoot from col 1 reaches the land at col 3
    assert not deprived and reached == 0
    assert abs(failed - 60) < 5 * math.sqrt(2000 * 0.03 * 0.97)
    assert cells.shape == (2000, 2)
    assert set(np.unique(cells[:, 1])) <= {1, 2}  # undershoot stays, one cell advances; nobody on land


def test_belief_deprivation_resets_to_the_dead_reckoned_cell():
    classes, direction = corridor(row_classes=[0, 0, LAND, 0, 0])
    direction[0, 1] = RIGHT
    cells = bel.initial_belief((0, 1), 100)
    # every particle at col 1 heading into the land at col 2, with a noise-free model so that all fail
    sure = model_on(classes, direction, model=ModelParams(p_move_ok=1.0, p_overshoot=0.0, p_undershoot=0.0))
    failed, reached, deprived = bel.belief_move(cells, 0, 1, sure.mi, sure.mf, 0.0)
    assert failed == 100 and deprived
    assert np.all(cells == [0, 2])  # the new dead-reckoned cell


def test_reinvigoration_moves_a_fraction_onto_navigable_cells_only():
    classes, direction = open_area()
    m = model_on(classes, direction, goal=(3, 11))
    seed_numba(21)
    cells = bel.initial_belief((3, 1), 5000)
    sure = model_on(classes, direction, goal=(3, 11),
                    model=ModelParams(p_move_ok=1.0, p_overshoot=0.0, p_undershoot=0.0))
    bel.belief_move(cells, 3, 1, sure.mi, sure.mf, 0.2)
    moved = np.any(cells != [3, 2], axis=1)
    # 20 % are moved one cell, in a random direction: all four neighbours of (3, 2) are water
    assert abs(moved.sum() - 1000) < 5 * math.sqrt(5000 * 0.2 * 0.8)
    assert np.all(np.abs(cells - [3, 2]).sum(axis=1) <= 1)
    assert not np.any(classes[cells[:, 0], cells[:, 1]] == LAND)
    # next to land nobody is pushed onto it
    cells = bel.initial_belief((3, 1), 5000)
    bel._reinvigorate(cells, 1.0, m.mi)
    assert not np.any(classes[cells[:, 0], cells[:, 1]] == LAND)


def test_the_search_model_spreads_the_position_as_the_filter_does_with_the_same_draws():
    """The product's search sees the filter's reinvigoration (`filter_spread_in_model`): after a move the true
    cell moves one cell, in one of the four directions, with the filter's probability -- decided by the move's
    own draw, so that draw for draw the motion is exactly the plain model's and the spread is independent of it."""
    from w2l_mission.problems.auv.grid.kernels import auv_spread_step

    classes, direction = open_area()
    model = ModelParams(reinvigoration=0.2)
    product = model_on(classes, direction, goal=(3, 11), model=model, params=default_params("cc-pomcp"))
    assert product.problem().step is auv_spread_step
    # the paper's planners, and the product's with the switch off, plan on the plain model
    assert model_on(classes, direction, goal=(3, 11), model=model).problem().step is auv_step
    off = model_on(classes, direction, goal=(3, 11), model=model,
                   params=default_params("cc-pomcp").with_changes(filter_spread_in_model=0))
    assert off.problem().step is auv_step
    n = 20000
    ends = {}
    for name, f in (("plain", auv_step), ("spread", auv_spread_step)):
        seed_numba(5)
        out = np.empty((n, 2))
        for i in range(n):
            s = state_at((3, 2))
            f(s, MOVE, product.mi, product.mf)
            out[i] = s[0], s[1]
        ends[name] = out
    offset = ends["spread"] - ends["plain"]
    moved = np.abs(offset).sum(axis=1) > 0
    assert np.all(np.abs(offset).sum(axis=1) <= 1)           # one cell at most, along a grid axis
    assert abs(moved.mean() - 0.2) < 5 * math.sqrt(0.2 * 0.8 / n)
    # independent of the motion's outcome (1, 2 or 0 cells) and uniform over the four directions
    for advance in (1, 2, 0):
        sel = ends["plain"][:, 1] - 2 == advance
        assert sel.sum() > 300 and abs(moved[sel].mean() - 0.2) < 5 * math.sqrt(0.2 * 0.8 / sel.sum())
    counts = [int(np.sum(np.all(offset == d, axis=1))) for d in ([-1, 0], [1, 0], [0, -1], [0, 1])]
    assert stats.chisquare(counts).pvalue > 1e-4, counts


def test_the_spread_keeps_off_land_and_the_goal():
    from w2l_mission.problems.auv.grid.kernels import spread_cell

    classes, direction = corridor(row_classes=[0, 0, LAND, 0, 0])
    m = model_on(classes, direction, goal=(0, 4))
    assert tuple(spread_cell(m.mi, 0, 1, 3)) == (0, 1)   # onto the land: stays
    assert tuple(spread_cell(m.mi, 0, 1, 0)) == (0, 1)   # off the grid: stays
    assert tuple(spread_cell(m.mi, 0, 3, 3)) == (0, 3)   # onto the goal: stays
    assert tuple(spread_cell(m.mi, 0, 1, 2)) == (0, 0)


def test_localize_puts_every_particle_at_the_fix_and_no_surface_fraction():
    classes, direction = open_area()
    classes[2:5, 5:7] = NO_SURFACE
    m = model_on(classes, direction, goal=(3, 11))
    cells = np.array([[3, 5], [3, 6], [3, 7], [1, 1]], np.int64)
    assert bel.surfacing_loss(cells, m.mi, m.mf) == 0.5
    bel.belief_localize(cells, 3, 8, 0.0, m.mi)
    assert np.all(cells == [3, 8])


def test_direction_constants_match_steps():
    # the model indexes STEPS by the direction constants: guard the convention it relies on
    from w2l_mission.geo.grid import STEPS
    assert STEPS[UP].tolist() == [-1, 0] and STEPS[DOWN].tolist() == [1, 0] and STEPS[RIGHT].tolist() == [0, 1]


def test_particles_reaching_the_goal_are_not_counted_as_all_failed():
    # Half the particles one cell short of a land cell, half one cell short of the goal, all heading right
    # without noise: nothing survives, but only half failed, so this is no deprivation of the belief.
    classes = np.zeros((2, 4), np.int8)
    classes[0, 3] = LAND
    direction = np.full(classes.shape, RIGHT, np.int8)
    direction[1, 3] = NO_DIRECTION
    sure = build_grid_model(classes, direction, (1, 3), ModelParams(p_move_ok=1.0, p_overshoot=0.0, p_undershoot=0.0), P)
    cells = np.array([[0, 2]] * 50 + [[1, 2]] * 50, np.int64)
    failed, reached, deprived = bel.belief_move(cells, 1, 1, sure.mi, sure.mf, 0.0)
    assert (failed, reached, deprived) == (50, 50, False)
    assert np.all(cells == [1, 2])  # reset to the new dead-reckoned cell all the same


def test_a_noisy_fix_never_puts_the_dead_reckoned_cell_on_land():
    # A 1-row corridor of water between land rows: a GPS error of many cells would usually land on land.
    classes = np.full((9, 9), LAND, np.int8)
    classes[4, :] = 0
    direction = np.full(classes.shape, NO_DIRECTION, np.int8)
    direction[4, :-1] = RIGHT
    noisy = build_grid_model(classes, direction, (4, 8), ModelParams(gps_noise_m=3.0), P)
    rng = np.random.default_rng(0)
    for _ in range(500):
        s = state_at((4, 3))
        true_step(s, LOCALIZE, np.array([0.5, *rng.standard_normal(2)]), noisy.mi, noisy.mf)
        assert classes[int(s[2]), int(s[3])] != LAND
