"""The tree search's pieces against the formulas of docs/DESIGN.md, "The planners", on hand-made node statistics, and
the search as a whole on a small AUV grid (lambda bounds, CC-POMCP with an unlimited budget = POMCP, determinism)."""

import math
from dataclasses import replace

import numpy as np
import pytest
from numba import njit

from w2l_mission.geo.grid import LAND, GridMap
from w2l_mission.geo.path import astar_path, direction_field
from w2l_mission.params import ModelParams, default_params, paper_params
from w2l_mission.problems.auv.grid.builder import build_grid_model
from w2l_mission.problems.auv.grid.kernels import STATE_DIM, initial_state
from w2l_mission.problems.auv.layout import LOCALIZE, MOVE
from w2l_mission.solver.interface import LEGAL_SIG, NO_OBSERVATION, ROLLOUT_SIG, STEP_SIG, Decision, Outcome, Problem
from w2l_mission.solver.planner import NoDecision, OnlinePlanner, lambda_max
from w2l_mission.solver.search import (
    LAMBDA_CONSTANT, LAMBDA_HARMONIC, NOT_SIMULATED, SETTINGS_T, TOLERANCE_STDERR, _child_slot, bracket_multiplier,
    child_table_size, draw_from_mixture, greedy_root_values, new_tree, pack_settings, root_mixture, root_std_errs,
    seed_numba, ucb_select, ucb_tables, update_c_hat, update_lambda,
)

ALL = 0b111


def arr(*values, dtype=np.float64):
    return np.array(values, dtype=dtype)


def mix(n, q_r, q_c, mask, lam, c_hat, nu, se=None, cost_se=None, lam_width=0.0):
    """root_mixture with the standard errors given, 0 (exact estimates) where not, and lambda known exactly
    unless a bracket's width is given."""
    zeros = np.zeros(len(n))
    return root_mixture(n, q_r, q_c, mask, lam, c_hat, nu, zeros if se is None else se,
                        zeros if cost_se is None else cost_se, lam_width)


@pytest.mark.parametrize("max_nodes", [1, 2, 9, 2001, 4096, 10_001])
def test_the_child_table_is_at_most_half_full_and_its_slots_lie_in_it(max_nodes):
    size, shift = child_table_size(max_nodes)
    assert size & (size - 1) == 0 and size >= 2 * max_nodes and 2 ** (64 - shift) == size
    slots = {_child_slot(key, obs, shift) for key in range(0, 3 * max_nodes, 7) for obs in (-1, 0, 5, 2**40)}
    assert min(slots) >= 0 and max(slots) < size
    assert len(slots) > min(size, 3 * max_nodes // 7 * 4) // 4   # spread, not a few slots


# --- in-tree UCB --------------------------------------------------------------------------------------
TABLES = ucb_tables(100)


def test_ucb_tables_are_the_bonus_factors():
    sqrt_log, inv_sqrt = TABLES
    for n in (1, 2, 7, 101):
        assert sqrt_log[n] == pytest.approx(math.sqrt(math.log(n + 1)), rel=1e-15)
        assert inv_sqrt[n] == pytest.approx(1 / math.sqrt(n), rel=1e-15)
    assert len(sqrt_log) == len(inv_sqrt) == 102   # every count up to simulations + 1


def test_ucb_tries_unvisited_legal_actions_first():
    n_ha = arr(5, 0, 0, dtype=np.int64)
    assert ucb_select(5, n_ha, arr(9.0, 0, 0), arr(0.0, 0, 0), ALL, 0.0, 1.0, *TABLES) == 1
    # action 1 illegal: the next unvisited legal one
    assert ucb_select(5, n_ha, arr(9.0, 0, 0), arr(0.0, 0, 0), 0b101, 0.0, 1.0, *TABLES) == 2


def test_ucb_maximises_the_lagrangian_plus_exploration():
    n_h, n_ha = 30, arr(10, 15, 5, dtype=np.int64)
    q_r, q_c = arr(1.0, 2.0, 0.5), arr(0.0, 0.8, 0.1)
    for lam, kappa in [(0.0, 0.0), (2.0, 0.0), (0.0, 5.0), (3.0, 1.5)]:
        expected = [q_r[a] - lam * q_c[a] + kappa * math.sqrt(math.log(n_h + 1) / n_ha[a]) for a in range(3)]
        assert ucb_select(n_h, n_ha, q_r, q_c, ALL, lam, kappa, *TABLES) == int(np.argmax(expected))
    # illegal actions are never chosen, whatever their value
    assert ucb_select(n_h, n_ha, arr(100.0, 0, 0), q_c, 0b110, 0.0, 0.0, *TABLES) != 0


SE = arr(0.1, 0.1)  # standard errors that make a difference of 0.05 a near-tie at nu = 1


# --- root mixture ---------------------------------------------------------------------------------------
def test_mixture_plays_the_costlier_action_when_it_fits_the_budget():
    # Two near-tied actions (within the tolerance); the costlier one is under the budget: play it.
    n, q_r, q_c = arr(1000, 1000, dtype=np.int64), arr(5.0, 5.05), arr(0.02, 0.08)
    a_lo, a_hi, p_lo = mix(n, q_r, q_c, 0b11, 0.0, 0.10, 1.0, SE)
    assert (a_lo, a_hi, p_lo) == (0, 1, 0.0)
    assert draw_from_mixture(a_lo, a_hi, p_lo) == 1


def test_mixture_falls_back_to_the_safest_action_when_the_budget_is_unreachable():
    n, q_r, q_c = arr(1000, 1000, dtype=np.int64), arr(5.0, 5.05), arr(0.30, 0.50)
    a_lo, a_hi, p_lo = mix(n, q_r, q_c, 0b11, 0.0, 0.10, 1.0, SE)
    assert (a_lo, a_hi, p_lo) == (0, 1, 1.0)
    assert draw_from_mixture(a_lo, a_hi, p_lo) == 0


@pytest.mark.parametrize("c_hat", [0.05, 0.1, 0.25])
def test_mixture_probability_makes_the_expected_cost_equal_the_budget(c_hat):
    n, q_r, q_c = arr(1000, 1000, dtype=np.int64), arr(5.05, 5.0), arr(0.30, 0.02)
    a_lo, a_hi, p_lo = mix(n, q_r, q_c, 0b11, 0.0, c_hat, 1.0, SE)
    assert (a_lo, a_hi) == (1, 0)  # lo = lower cost, hi = higher cost (not inverted)
    assert p_lo == pytest.approx((c_hat - q_c[a_hi]) / (q_c[a_lo] - q_c[a_hi]))
    assert 0 < p_lo < 1
    assert p_lo * q_c[a_lo] + (1 - p_lo) * q_c[a_hi] == pytest.approx(c_hat)


def test_mixture_tolerance_is_nu_standard_errors():
    # Best action 0; action 1 exactly at / just beyond the tolerance nu*(s(a)+s(a*)), s the standard errors.
    n = arr(400, 100, dtype=np.int64)
    se = arr(0.4, 1.1)
    tol = 0.5 * (se[0] + se[1])
    q_c = arr(0.5, 0.0)  # action 1 is the cheap one: it is a_lo only when inside the tolerance
    inside = mix(n, arr(3.0, 3.0 - tol * 0.999), q_c, 0b11, 0.0, 0.1, 0.5, se)
    outside = mix(n, arr(3.0, 3.0 - tol * 1.001), q_c, 0b11, 0.0, 0.1, 0.5, se)
    assert inside[:2] == (1, 0)
    assert outside[:2] == (0, 0) and outside[2] == 1.0  # only the best remains, and it is over budget
    # the same values on a scale 100 times larger, with errors to match: the same policy
    assert mix(n, arr(300.0, 300.0 - 100 * tol * 0.999), q_c, 0b11, 0.0, 0.1, 0.5, 100 * se) == inside


def test_mixture_tolerance_counts_the_multipliers_bracket_for_a_dearer_action():
    """Exact estimates (no variance): SAFE (3 at cost 0) and RUSH (20 at cost 1) tie at lambda 17. At the top
    of a bracket lambda 17.5, RUSH is 0.5 below; it is near-best exactly when the bracket reaches down past 17,
    and then the root mixes so that the expected cost is c_hat. Without the bracket the tolerance is 0 and the
    root plays SAFE for ever."""
    n, q_r, q_c = arr(1000, 1000, dtype=np.int64), arr(3.0, 20.0), arr(0.0, 1.0)
    inside = mix(n, q_r, q_c, 0b11, 17.5, 0.1, 1.0, lam_width=0.5 * 1.001)
    assert inside[:2] == (0, 1) and inside[2] == pytest.approx(0.9)
    assert mix(n, q_r, q_c, 0b11, 17.5, 0.1, 1.0, lam_width=0.5 * 0.999) == (0, 0, 0.0)
    assert mix(n, q_r, q_c, 0b11, 17.5, 0.1, 1.0) == (0, 0, 0.0)
    # the width is in lambda: on costs 10 times smaller a tenth of the value gap is let in by the same width
    assert mix(n, q_r, q_c / 10, 0b11, 175.0, 0.01, 1.0, lam_width=5.0 * 1.001)[:2] == (0, 1)
    # a cheaper action only loses ground as lambda falls: no width lets it in
    assert mix(n, q_r, q_c, 0b11, 16.5, 0.1, 1.0, lam_width=100.0) == (1, 1, 1.0)


def _hand_tree(node_n, n_ha, q_r, q_c, edge_head, edge_child, edge_next, legal_mask=0b11):
    """A search tree (`new_tree`) holding the given node statistics and children's lists."""
    tree = new_tree(len(node_n), n_ha.shape[1])
    for name, values in (("node_n", node_n), ("n_ha", n_ha), ("q_r", q_r), ("q_c", q_c), ("edge_head", edge_head)):
        getattr(tree, name)[:] = values
    tree.edge_child[:len(edge_child)] = edge_child
    tree.edge_next[:len(edge_next)] = edge_next
    tree.node_legal[0] = legal_mask
    return tree


def _settings(**changes):
    """CC-POMCP's packed settings with greedy root values, `changes` applied."""
    fields = dict(n_actions=2, horizon_mask=0b11, simulations=10, depth=8, gamma=1.0, kappa=0.0, kappa_lambda=0.0,
                  constrained=True, lam_max=1000.0, alpha=1.0, schedule=LAMBDA_HARMONIC, nu=1.0,
                  tolerance=TOLERANCE_STDERR, greedy=True)
    return pack_settings(**{**fields, **changes})


def test_the_packed_settings_have_the_compiled_searchs_types_whatever_numbers_they_are_given():
    from numba import typeof

    assert typeof(_settings(gamma=1, lam_max=np.float32(3.0), simulations=np.int64(5), greedy=1)) == SETTINGS_T
    with pytest.raises(TypeError):
        _settings(lambda_max=3.0)   # a misspelt field is refused, not ignored


def _bracket(c_hat, lam, tree, resolution=1.0, lam_max=1000.0):
    *arrays, horizon_mask, gamma = tree
    out_r, out_c = np.zeros(arrays[1].shape[1]), np.zeros(arrays[1].shape[1])
    hi, width = bracket_multiplier(_hand_tree(*arrays), len(arrays[0]), _settings(lam_max=lam_max,
                                   horizon_mask=horizon_mask, gamma=gamma), lam, resolution, c_hat, out_r, out_c)
    return hi, width, out_r, out_c


def _greedy_cost(tree, lam):
    """Q_C of the root's best action when the tree is valued greedily under `lam`, and those values."""
    *arrays, horizon_mask, gamma = tree
    out_r, out_c = np.zeros(arrays[1].shape[1]), np.zeros(arrays[1].shape[1])
    greedy_root_values(_hand_tree(*arrays), len(arrays[0]), horizon_mask, gamma, lam, out_r, out_c)
    return out_c[int(np.argmax(out_r - lam * out_c))], out_r, out_c


ROOT_ONLY = (arr(2000, dtype=np.int64), np.array([[1000, 1000]], np.int64), np.array([[3.0, 20.0]]),
             np.array([[0.0, 1.0]]), np.full((1, 2), -1, np.int64), np.zeros(1, np.int64), np.zeros(1, np.int64),
             0b11, 1.0)


@pytest.mark.parametrize("start", [0.0, 16.9, 17.2, 40.0, 999.0])
def test_the_bracket_holds_the_multiplier_of_the_greedy_values_wherever_the_search_left_lambda(start):
    """SAFE (3, cost 0) and RUSH (20, cost 1) at the root: the best action's cost falls below c_hat = 0.1 as
    lambda passes 17, from wherever the search's lambda is (its running means can leave it many steps off):
    the bracket ends within one resolution below the top, the cost above c_hat at its bottom and within it
    at its top, and the root's values left are those at the top."""
    hi, width, out_r, out_c = _bracket(0.1, start, ROOT_ONLY)
    assert 17.0 <= hi <= 18.0 and 0.0 < width <= 1.0 and hi - width < 17.0
    np.testing.assert_array_equal(out_r, [3.0, 20.0])
    np.testing.assert_array_equal(out_c, [0.0, 1.0])


def test_the_bracket_is_empty_where_the_budget_is_slack_or_cannot_be_met():
    assert _bracket(1.0, 40.0, ROOT_ONLY)[:2] == (0.0, 0.0)
    assert _bracket(1.0, 0.0, ROOT_ONLY)[:2] == (0.0, 0.0)
    tree = list(ROOT_ONLY)
    tree[3] = np.array([[0.01, 1.0]])   # no action meets c_hat = 0
    assert _bracket(0.0, 40.0, tuple(tree))[:2] == (1000.0, 0.0)
    assert _bracket(0.0, 1000.0, tuple(tree))[:2] == (1000.0, 0.0)


def _two_level_tree():
    """The hand-made tree of `test_greedy_root_values_replace_the_subtrees_exploration_by_its_best_action_under_
    lambda`: root action 0 leads to a child whose best action switches at lambda 100, from (50, 0.5) to
    (10, 0.1); root action 1 is (4, 0.05)."""
    gamma = 0.5
    conts_r, conts_c = [10, 10, 10, 50, 6], [0.1, 0.1, 0.1, 0.5, 0.2]
    q_r = np.array([[np.mean([2 + gamma * g for g in conts_r]), 4.0], [10.0, 50.0]])
    q_c = np.array([[np.mean([gamma * g for g in conts_c]), 0.05], [0.1, 0.5]])
    return (arr(7, 4, dtype=np.int64), np.array([[5, 2], [3, 1]], np.int64), q_r, q_c,
            np.array([[0, -1], [-1, -1]], np.int64), arr(1, dtype=np.int64), arr(-1, dtype=np.int64), 0b01, gamma)


@pytest.mark.parametrize("start", [0.0, 50.0, 150.0, 900.0])
def test_the_bracket_finds_a_multiplier_set_below_the_root(start):
    """Root action 0 is best on both sides of lambda 100, where its subtree switches: at cost 0.22 below, 0.06
    above. With c_hat = 0.1 the multiplier is 100, and at the bracket's top the root plays action 0 unmixed
    (its cost fits; action 1, cheaper, is not near-best) and hands the budget on: the budget is best spent
    below the root."""
    tree = _two_level_tree()
    hi, width, out_r, out_c = _bracket(0.1, start, tree, resolution=2.0)
    assert 100.0 <= hi <= 102.0 and hi - width < 100.0 and width <= 2.0
    cost, greedy_r, greedy_c = _greedy_cost(tree, hi)
    assert cost == pytest.approx(0.06) and _greedy_cost(tree, hi - width)[0] == pytest.approx(0.22)
    np.testing.assert_allclose(out_r, greedy_r)
    np.testing.assert_allclose(out_c, greedy_c)
    n = tree[1][0]
    assert mix(n, out_r, out_c, 0b11, hi, 0.1, 1.0, lam_width=width) == (0, 0, 0.0)


def test_costs_within_their_standard_errors_are_not_told_apart():
    # Both over budget; the cheaper-looking action is cheaper only by noise: the better reward is played,
    # not the one the noise favours (with a large lambda it would otherwise be played for ever).
    n = arr(1000, 1000, dtype=np.int64)
    q_r, q_c = arr(-15.0, -18.0), arr(0.057, 0.044)
    se, cost_se = arr(500.0, 400.0), arr(0.007, 0.007)
    assert mix(n, q_r, q_c, 0b11, 60000.0, 0.03, 1.0, se, cost_se) == (0, 0, 1.0)
    # a difference the estimates do show: the cheaper action is the safe one
    assert mix(n, q_r, q_c, 0b11, 60000.0, 0.03, 1.0, se, cost_se / 10)[:2] == (1, 0)


def test_root_standard_errors_are_those_of_the_returns():
    rng = np.random.default_rng(0)
    g_r = rng.normal(5.0, 3.0, size=(2, 50))
    g_c = (rng.random((2, 50)) < 0.2).astype(float)
    lam = 7.0
    n = arr(50, 50, dtype=np.int64)
    out, out_cost = np.zeros(2), np.zeros(2)
    root_std_errs(n, g_r.mean(1), g_c.mean(1), (g_r ** 2).sum(1), (g_r * g_c).sum(1), (g_c ** 2).sum(1), lam,
                  out, out_cost)
    np.testing.assert_allclose(out, (g_r - lam * g_c).std(1, ddof=1) / math.sqrt(50))
    np.testing.assert_allclose(out_cost, g_c.std(1, ddof=1) / math.sqrt(50))


def test_mixture_uses_the_lagrangian_value_to_pick_the_best():
    # With lambda large the cheap action becomes the best even though its Q_R is lower.
    n = arr(500, 500, dtype=np.int64)
    q_r, q_c = arr(10.0, 8.0), arr(0.5, 0.0)
    assert mix(n, q_r, q_c, 0b11, 0.0, 1.0, 0.0)[:2] == (0, 0)
    assert mix(n, q_r, q_c, 0b11, 10.0, 1.0, 0.0)[:2] == (1, 1)


def test_mixture_ignores_unvisited_and_illegal_actions():
    n = arr(0, 50, 50, dtype=np.int64)
    q_r, q_c = arr(0.0, 1.0, 1.0), arr(0.0, 0.9, 0.0)
    a_lo, a_hi, _ = mix(n, q_r, q_c, ALL, 0.0, 0.1, 1.0)
    assert 0 not in (a_lo, a_hi)
    assert mix(n, q_r, q_c, 0b010, 0.0, 0.1, 1.0)[:2] == (1, 1)
    assert mix(arr(0, 0, dtype=np.int64), arr(0.0, 0.0), arr(0.0, 0.0), 0b10, 0.0, 0.1, 1.0) == (1, 1, 1.0)


def test_draw_from_mixture_follows_the_mixture_and_only_draws_when_mixing():
    seed_numba(3)
    draws = np.array([draw_from_mixture(0, 1, 0.3) for _ in range(20000)])
    # Binomial(20000, 0.3): sd = 64.8; 5 sd gives a false-alarm rate below 1e-6.
    assert abs(np.sum(draws == 0) - 6000) < 5 * math.sqrt(20000 * 0.3 * 0.7)
    # A deterministic policy consumes no random number: the stream is where it was.
    seed_numba(4)
    first = [draw_from_mixture(0, 1, 0.5) for _ in range(5)]
    seed_numba(4)
    for _ in range(7):
        draw_from_mixture(0, 1, 1.0)
        draw_from_mixture(0, 1, 0.0)
    assert [draw_from_mixture(0, 1, 0.5) for _ in range(5)] == first


# --- lambda and budget updates --------------------------------------------------------------------------
def test_constant_lambda_step_is_the_papers_and_is_clipped():
    assert update_lambda(1.0, 0.3, 0.1, 0.5, 10.0, LAMBDA_CONSTANT, 1) == pytest.approx(1.0 + 0.5 * 0.2)
    assert update_lambda(0.01, 0.0, 0.1, 1.0, 10.0, LAMBDA_CONSTANT, 1) == 0.0
    assert update_lambda(9.99, 1.0, 0.1, 1.0, 10.0, LAMBDA_CONSTANT, 1) == 10.0


def test_harmonic_lambda_step_goes_by_the_sign_with_a_shrinking_step():
    # alpha * lambda_max / (n + 1), up when the greedy action is over budget, down when under, clipped
    assert update_lambda(50.0, 0.3, 0.1, 1.0, 100.0, LAMBDA_HARMONIC, 3) == pytest.approx(75.0)
    assert update_lambda(50.0, 0.3001, 0.1, 1.0, 100.0, LAMBDA_HARMONIC, 3) == pytest.approx(75.0)  # sign only
    assert update_lambda(50.0, 0.05, 0.1, 0.5, 100.0, LAMBDA_HARMONIC, 9) == pytest.approx(45.0)
    assert update_lambda(50.0, 0.1, 0.1, 1.0, 100.0, LAMBDA_HARMONIC, 9) == 50.0
    assert update_lambda(90.0, 1.0, 0.1, 1.0, 100.0, LAMBDA_HARMONIC, 1) == 100.0
    # the steps add up to any distance (sum 1/n diverges) but each gets small: from lambda_max to a
    # multiplier of 3 and back within 2000 simulations, ending within a step of 100/2001 of it
    lam, target = 100.0, 3.0
    for n in range(1, 2001):
        lam = update_lambda(lam, 0.3 if lam < target else 0.0, 0.1, 1.0, 100.0, LAMBDA_HARMONIC, n)
    assert abs(lam - target) <= 100.0 / 2001 + 1e-9


def test_lambda_max_formula():
    # the return's range over a simulation (depth discounted horizon steps, 2 depth + 1 others) over tau
    p = paper_params("cc-pomcp")  # tau = 0 -> c_hat; depth 8, gamma 0.9
    discounted = (1 - 0.9 ** 8) / (1 - 0.9)
    assert lambda_max(p, -103.0, 100.0) == pytest.approx(203.0 * (discounted + 17) / 0.1)
    assert lambda_max(p.with_changes(tau=0.5), -103.0, 100.0) == pytest.approx(203.0 * (discounted + 17) / 0.5)
    # finite for gamma = 1: the horizon bounds the return
    assert lambda_max(p.with_changes(gamma=1.0), -1.0, 1.0) == pytest.approx(2.0 * (8 + 17) / 0.1)
    assert lambda_max(p.with_changes(c_hat=math.inf), -1.0, 1.0) == 0.0


def test_budget_update_deterministic_and_mixed():
    assert update_c_hat(0.1, 0.0, 0.9, False, 1.0, 0.0) == pytest.approx(0.1 / 0.9)
    assert update_c_hat(0.1, 1.0, 0.9, False, 1.0, 0.0) == 0.0  # never negative
    # a step that fails with probability c_t: the run that goes on has the rest, over its survival
    assert update_c_hat(0.1, 0.04, 1.0, False, 1.0, 0.0) == pytest.approx(0.06 / 0.96)
    c_hat, c_t, gamma, p, q_other = 0.1, 0.02, 0.9, 0.4, 0.05
    expected = (c_hat - p * c_t - (1 - p) * q_other) / (gamma * p * (1 - c_t))
    assert update_c_hat(c_hat, c_t, gamma, True, p, q_other) == pytest.approx(expected)
    # the played action's cost and its surviving budget plus the other's expected cost give back c_hat
    assert p * (c_t + (1 - c_t) * gamma * expected) + (1 - p) * q_other == pytest.approx(c_hat)


def test_planner_budget_update_uses_the_played_actions_probability_and_the_other_actions_cost():
    problem = _small_model().problem()
    planner = OnlinePlanner(problem, paper_params("cc-pomcp").with_changes(simulations=10))
    q_c = np.array([0.3, 0.02])
    d = Decision(action=MOVE, a_lo=LOCALIZE, a_hi=MOVE, p_lo=0.25, lam=0.0, c_hat=0.1, nodes=1,
                 root_n=np.array([10, 10]), root_qr=np.zeros(2), root_qc=q_c, root_se=np.zeros(2),
                 root_qc_cautious=q_c, root_cost_se=np.zeros(2))
    assert d.mixed and d.p_played == 0.75 and d.other == LOCALIZE
    planner.observe(d, Outcome(0.0, 0.0))
    assert planner.c_hat == pytest.approx((0.1 - 0.25 * 0.02) / (0.9 * 0.75))


# --- the search as a whole ------------------------------------------------------------------------------
def _small_model(params=None):
    classes = np.zeros((9, 14), np.int8)
    classes[0, :] = LAND
    classes[4, 3:11] = LAND
    grid = GridMap.synthetic(classes)
    path = astar_path(grid, (2, 0), (2, 13))
    direction = direction_field(classes, path)
    return build_grid_model(classes, direction, tuple(path[-1]), ModelParams(), params or paper_params("cc-pomcp"))


def _roots(cell=(2, 5), n=200):
    return np.tile(initial_state(cell), (n, 1))


def test_lambda_stays_within_bounds_and_saturates_when_the_budget_is_infeasible():
    params = paper_params("cc-pomcp").with_changes(simulations=300, alpha=1.0)
    problem = _small_model(params).problem()
    planner = OnlinePlanner(problem, params)
    # a budget of 0 is refused as a parameter (no schedule can promise it), but the running budget reaches 0
    planner.c_hat = 0.0
    planner.settings = planner.settings._replace(lam_max=2.0)  # a small bound to reach quickly
    seed_numba(11)
    # Start next to land with a spread belief: every action has a positive failure cost > c_hat = 0.
    roots = _roots()
    roots[:100, 0] = 3
    for _ in range(5):
        d = planner.decide(roots)
        assert 0.0 <= d.lam <= 2.0
    assert d.lam == 2.0
    # a feasible budget lets lambda fall back to zero
    planner.c_hat = 10.0
    for _ in range(5):
        d = planner.decide(roots)
        assert 0.0 <= d.lam <= 2.0
    assert d.lam == 0.0


def test_cc_pomcp_with_an_unlimited_budget_is_pomcp():
    """lambda stays 0, the root policy never mixes (so no extra random draws) and, with nu = 0, it plays the
    same argmax as POMCP: the two searches must agree exactly, statistic for statistic. A budget of 1 is
    unlimited: no cost return (a probability of failure) exceeds it."""
    base = paper_params("cc-pomcp").with_changes(simulations=400, c_hat=1.0, nu=0.0)
    problem = _small_model(base).problem()
    roots = _roots()
    roots[::3, 1] = 6
    out = {}
    for name in ("cc-pomcp", "pomcp"):
        planner = OnlinePlanner(problem, replace(base, name=name))
        seed_numba(5)
        out[name] = [planner.decide(roots) for _ in range(3)]
    for cc, po in zip(out["cc-pomcp"], out["pomcp"]):
        assert cc.action == po.action
        assert cc.lam == 0.0
        np.testing.assert_array_equal(cc.root_n, po.root_n)
        np.testing.assert_allclose(cc.root_qr, po.root_qr)
        np.testing.assert_allclose(cc.root_qc, po.root_qc)


def test_same_seed_same_search():
    params = paper_params("cc-pomcp").with_changes(simulations=300)
    problem = _small_model(params).problem()
    results = []
    for _ in range(2):
        planner = OnlinePlanner(problem, params)
        seed_numba(99)
        d = planner.decide(_roots())
        results.append((d.action, d.lam, d.nodes, d.root_n.tolist(), d.root_qr.tolist(), d.root_qc.tolist()))
    assert results[0] == results[1]


def test_search_never_plays_an_illegal_action():
    # The dead-reckoned cell is the goal: move is unavailable, whatever the tree would like.
    model = _small_model()
    problem = model.problem()
    planner = OnlinePlanner(problem, paper_params("pomcp").with_changes(simulations=100))
    roots = np.tile(np.array([2, 12, model.goal[0], model.goal[1], 0, 0], np.float64), (50, 1))
    assert roots.shape[1] == STATE_DIM
    d = planner.decide(roots)
    assert d.action == LOCALIZE and d.root_n[MOVE] == 0


# --- the horizon and lambda's updates in the search -----------------------------------------------------
def _wall_corridor(params):
    """1 x 6 corridor heading right, LAND at col 4, goal behind it; exact motion."""
    from w2l_mission.geo.grid import NO_DIRECTION, RIGHT

    classes = np.zeros((1, 6), np.int8)
    classes[0, 4] = LAND
    direction = np.full(classes.shape, RIGHT, np.int8)
    direction[0, 4:] = NO_DIRECTION
    exact = ModelParams(p_move_ok=1.0, p_overshoot=0.0, p_undershoot=0.0, reinvigoration=0.0)
    return build_grid_model(classes, direction, (0, 5), exact, params)


@pytest.mark.parametrize("root_values", ["mean", "greedy"])
@pytest.mark.parametrize("name", ["cc-pomcp", "pomcp"])
def test_cost_is_discounted_per_move_and_fixes_do_not_shorten_the_horizon(name, root_values):
    """The vehicle is one cell ahead of where it believes: whatever it does, its third move grounds it, so
    every simulation's discounted cost is gamma^2 -- fixes in between change neither the discount nor the
    horizon, and a depth of exactly 3 moves must still see that move (tree and rollout together)."""
    params = paper_params("cc-pomcp").with_changes(name=name, horizon="moves", gamma=0.8, depth=3, simulations=400,
                                                   c_hat=math.inf if name == "pomcp" else 0.1, root_values=root_values)
    model = _wall_corridor(params)
    planner = OnlinePlanner(model.problem(), params)
    state = initial_state((0, 0))
    state[1] = 1  # true col 1, dead-reckoned col 0
    seed_numba(7)
    d = planner.decide(np.tile(state, (20, 1)))
    assert d.root_n.sum() == 400 and d.root_n.min() > 0
    np.testing.assert_allclose(d.root_qc, 0.8 ** 2)
    # the paper's horizon in steps: the fixes the tree tries end the window before the grounding move, and
    # both actions look far safer than they are
    paper = params.with_changes(horizon="steps")
    planner = OnlinePlanner(_wall_corridor(paper).problem(), paper)
    seed_numba(7)
    d = planner.decide(np.tile(state, (20, 1)))
    assert (d.root_qc < 0.8 ** 2 / 2).all()


def test_greedy_root_values_replace_the_subtrees_exploration_by_its_best_action_under_lambda():
    """A hand-made tree: root action 0 (a horizon step, gamma = 0.5, immediate reward 2 and cost 0) ran 5
    simulations, 4 of them into child node 1 and 1 ending in a leaf of 6 (cost 0.2); the child played
    action 0 three times (return 10, cost 0.1) and action 1 once (return 50, cost 0.5). Every continuation
    through the child is replaced by the child's best action under Q_R - lam Q_C: action 1 (50 > 10) with
    lambda = 0, action 0 (10 - 20 > 50 - 100) with lambda = 200, whatever the visits; the running means
    average the two."""
    gamma = 0.5
    conts_r, conts_c = [10, 10, 10, 50, 6], [0.1, 0.1, 0.1, 0.5, 0.2]
    node_n = arr(5 + 2, 4, dtype=np.int64)
    n_ha = np.array([[5, 2], [3, 1]], np.int64)
    q_r = np.array([[np.mean([2 + gamma * g for g in conts_r]), 4.0], [10.0, 50.0]])
    q_c = np.array([[np.mean([gamma * g for g in conts_c]), 0.05], [0.1, 0.5]])
    edge_head = np.array([[0, -1], [-1, -1]], np.int64)
    edge_child, edge_next = arr(1, dtype=np.int64), arr(-1, dtype=np.int64)
    out_r, out_c = np.zeros(2), np.zeros(2)
    tree = _hand_tree(node_n, n_ha, q_r, q_c, edge_head, edge_child, edge_next)
    for lam, (child_r, child_c) in ((0.0, (50, 0.5)), (200.0, (10, 0.1))):
        greedy_root_values(tree, 2, 0b01, gamma, lam, out_r, out_c)
        greedy_r = np.mean([2 + gamma * g for g in [child_r] * 4 + [6]])
        greedy_c = np.mean([gamma * g for g in [child_c] * 4 + [0.2]])
        np.testing.assert_allclose(out_r, [greedy_r, 4.0], rtol=1e-12)
        np.testing.assert_allclose(out_c, [greedy_c, 0.05], rtol=1e-12)
    # action 1 does not advance the horizon: its continuations are not discounted
    q_r1 = q_r.copy()
    q_r1[0, 0] = np.mean([2 + g for g in conts_r])
    greedy_root_values(_hand_tree(node_n, n_ha, q_r1, q_c, edge_head, edge_child, edge_next), 2, 0b10, gamma, 200.0,
                       out_r, out_c)
    assert out_r[0] == pytest.approx(np.mean([2 + g for g in [10, 10, 10, 10, 6]]), rel=1e-12)


def test_the_cautious_costs_are_the_greedy_values_at_lambda_max_and_never_above_the_policys():
    """`root_qc_cautious`: each root action's Q_C with the tree below it played greedily for lambda_max. A larger
    multiplier never picks a costlier best action at any node (the Lagrangian's argmax), so these are at most
    the Q_C the policy was computed from, and less where the policy's multiplier leaves a risk that the tree
    knows a fix avoids: without a failure price (the product's rewards), a belief spread over three rows next
    to land."""
    params = default_params("cc-pomcp").with_changes(simulations=1000, c_hat=0.05, budget_allocation="whole")
    problem = _small_model(params).problem()
    lower = 0
    for seed, cell in ((3, (2, 1)), (3, (3, 2)), (4, (3, 2))):
        planner = OnlinePlanner(problem, params)
        roots = _roots(cell)
        roots[::3, 0] += 1
        roots[1::3, 0] -= 1
        seed_numba(seed)
        d = planner.decide(roots)
        visited = d.root_n > 0
        assert (d.root_qc_cautious[visited] <= d.root_qc[visited] + 1e-12).all()
        assert np.isfinite(d.root_cost_se[visited]).all() and (d.root_cost_se[visited] >= 0).all()
        lower += int((d.root_qc_cautious[visited] < d.root_qc[visited] / 2).any())
    assert lower >= 2


def test_lambda_is_not_updated_where_the_root_has_no_choice():
    # dead-reckoned at the goal: move is unavailable, localize is the only action; a budget the only action
    # meets with room to spare must not move lambda (nor would one it exceeds: the constraint cannot act)
    params = default_params("cc-pomcp").with_changes(simulations=200, c_hat=0.5, lambda_init=3.0)
    model = _small_model(params)
    planner = OnlinePlanner(model.problem(), params)
    roots = np.tile(np.array([3, 12, model.goal[0], model.goal[1], 0, 0], np.float64), (50, 1))
    roots[:25, 0] = 2
    seed_numba(1)
    d = planner.decide(roots)
    assert d.action == LOCALIZE and d.lam == 3.0
    # with a choice, the same budget with room to spare brings lambda down
    roots = _roots()
    roots[:100, 0] = 3
    d = planner.decide(roots)
    assert d.lam < 3.0


def test_lambda_is_carried_from_one_real_step_to_the_next():
    """The planner hands each search the lambda the last one ended with (docs/DESIGN.md, "The planners"), through
    `observe`: where the next root has a single legal action the search leaves lambda alone, so it comes back
    exactly as the last search left it, not as `lambda_init`."""
    params = default_params("cc-pomcp").with_changes(simulations=300, c_hat=0.001)
    model = _small_model(params)
    planner = OnlinePlanner(model.problem(), params)
    roots = _roots()
    roots[:100, 0] = 3   # half the belief a cell from land: every move risks a failure, a fix does not
    seed_numba(2)
    first = planner.decide(roots)
    assert first.lam > params.search.lambda_init   # the tight budget raised it
    planner.observe(first, Outcome(0.0, 0.0, 0.0))
    at_goal = np.tile(np.array([2, 12, model.goal[0], model.goal[1], 0, 0], np.float64), (50, 1))
    second = planner.decide(at_goal)   # dead-reckoned at the goal: only a fix
    assert second.action == LOCALIZE and second.lam == first.lam


def test_the_papers_lambda_accumulates_across_real_steps():
    """The paper's constant step moves lambda by at most alpha = 0.001 a simulation (a cost is at most 1), so a
    search of 300 moves it by at most 0.3: from a lambda of 50 carried in, two real steps end near 50, where
    a search started afresh from lambda_init (0) could not reach."""
    params = paper_params("cc-pomcp").with_changes(simulations=300)
    planner = OnlinePlanner(_small_model(params).problem(), params)
    planner.lam = 50.0
    roots = _roots()
    roots[:100, 0] = 3
    seed_numba(3)
    first = planner.decide(roots)
    assert abs(first.lam - 50.0) <= 0.3
    planner.observe(first, Outcome(0.0, 0.0))
    second = planner.decide(roots)
    assert abs(second.lam - first.lam) <= 0.3


def test_the_horizon_spans_the_routes_longest_stretch_without_a_safe_fix():
    from w2l_mission.problems.auv import build_auv_model
    from w2l_mission.scenario import builtin_scenario

    tunnel = builtin_scenario("tunnel")
    model = build_auv_model(tunnel, default_params("cc-pomcp"))
    # ENV-TUNNEL: two 6-cell lanes with a 2-cell gap, each within one cell of a lane, and one cell either side
    assert model.min_depth == 1 + 6 + 2 + 6 + 1 + 1
    planner = OnlinePlanner(model.problem(), default_params("cc-pomcp"))
    assert planner.depth == model.min_depth
    paper = OnlinePlanner(model.problem(), paper_params("cc-pomcp"))
    assert paper.depth == 8  # the paper's horizon is its own
    assert build_auv_model(builtin_scenario("training-nolanes"), default_params("cc-pomcp")).min_depth == 1


# --- no decision possible ---------------------------------------------------------------------------------
DEAD_END = 3   # the position on a line from which the dead-end problem allows nothing


@njit(STEP_SIG)
def _dead_end_step(state, action, mi, mf):
    """Action 0 goes one step along the line (reward 1), action 1 waits (reward 0)."""
    if action == 0:
        state[0] += 1.0
    return (1.0 if action == 0 else 0.0), 0.0, np.int64(NO_OBSERVATION), False


@njit(ROLLOUT_SIG)
def _dead_end_rollout(state, steps_left, gamma, mi, mf):
    return 0.0, 0.0


@njit(LEGAL_SIG)
def _dead_end_legal(state, mi, mf):
    return np.int64(0) if state[0] >= mi[0] else np.int64(0b11)


def _dead_end_planner(name):
    problem = Problem(_dead_end_step, _dead_end_rollout, _dead_end_legal, np.array([DEAD_END], np.int64),
                      np.zeros(1), n_actions=2, r_min=0.0, r_max=1.0)
    return OnlinePlanner(problem, paper_params(name).with_changes(simulations=200, depth=6))


@pytest.mark.parametrize("name", ["pomcp", "cc-pomcp"])
def test_a_root_where_the_problem_allows_nothing_is_no_decision_and_draws_nothing(name):
    """Where the root allows no action the planner raises NoDecision instead of playing an action the
    problem did not allow, and the search leaves the random stream and lambda as they were."""
    planner = _dead_end_planner(name)
    planner.lam = 2.5
    seed_numba(4)
    with pytest.raises(NoDecision, match="allows no action"):
        planner.decide(np.full((10, 1), float(DEAD_END)))
    after = _next_random()
    seed_numba(4)
    assert after == _next_random()
    assert planner.lam == 2.5


@pytest.mark.parametrize("name", ["pomcp", "cc-pomcp"])
def test_a_dead_end_below_the_root_ends_the_simulation_there(name):
    """One step from the dead end, going on reaches it inside the tree: the simulations stop there (no
    action -1 is stepped or counted) and the root still decides, between its two legal actions."""
    planner = _dead_end_planner(name)
    seed_numba(4)
    d = planner.decide(np.full((10, 1), float(DEAD_END - 1)))
    assert d.action in (0, 1) and d.root_n.sum() == 200 and d.root_n.min() > 0
    np.testing.assert_allclose(d.root_qr[0], 1.0)   # one step of reward 1, then nothing


def test_a_search_without_simulations_is_no_decision():
    """The planner refuses 0 simulations (a whole number >= 1); called directly, the search says that no
    simulation reached a legal action instead of returning one it never tried."""
    planner = _dead_end_planner("pomcp")
    settings = planner.settings._replace(simulations=0)
    status, action, *_ = planner._search(planner._model, np.zeros((1, 1)), settings, 0.0, 1.0, planner._root,
                                         planner._tree)
    assert (status, action) == (NOT_SIMULATED, -1)


@njit
def _next_random():
    return np.random.random()
