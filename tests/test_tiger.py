"""POMCP through the generic search on the Tiger problem (listen -1, treasure +10, tiger -100, hearing right
with 0.85), checked against the exact finite-horizon value computed by belief-space recursion."""

import math

import numpy as np
import pytest

from w2l_mission.params import PlannerParams
from w2l_mission.solver.planner import OnlinePlanner
from w2l_mission.solver.search import seed_numba
from w2l_mission.problems.tiger import LISTEN, OPEN_LEFT, exact_value, tiger_problem, transition

GAMMA = 0.95
HORIZON = 5


def test_exact_value_by_hand_for_short_horizons():
    # One decision: opening blind is worth 0.5*10 - 0.5*100 = -45, listening -1: listen.
    assert exact_value(1, GAMMA) == (pytest.approx(-1.0), LISTEN)
    # Two: listen, then open the door away from the sound: 0.85*10 - 0.15*100 = -6.5 < -1, so listen again.
    assert exact_value(2, GAMMA)[0] == pytest.approx(-1 - GAMMA)
    # Three: listen twice and open if the two agree (p = 0.85^2 + 0.15^2 = 0.745, belief 0.9698).
    agree = 0.85 ** 2 + 0.15 ** 2
    b = 0.85 ** 2 / agree
    open_value = b * 10 - (1 - b) * 100
    expected = -1 - GAMMA + GAMMA ** 2 * (agree * open_value + (1 - agree) * -1)
    assert exact_value(3, GAMMA)[0] == pytest.approx(expected)


def _planner(depth, simulations):
    params = PlannerParams.of(name="pomcp", simulations=simulations, depth=depth, gamma=GAMMA, kappa=110.0,
                              c_hat=math.inf, particles=1000)
    return OnlinePlanner(tiger_problem(), params)


def _particles(b_left, n=1000):
    parts = np.ones((n, 1), np.float64)
    parts[: int(round(b_left * n))] = 0
    return parts


def test_pomcp_listens_before_opening():
    seed_numba(2)
    d = _planner(HORIZON, 2000).decide(_particles(0.5))
    assert d.action == LISTEN
    # and, once confident the tiger is right, it opens the left door
    seed_numba(2)
    assert _planner(HORIZON, 2000).decide(_particles(0.01)).action == OPEN_LEFT


def test_pomcp_return_is_close_to_the_exact_finite_horizon_value():
    """Episodes of HORIZON decisions; at decision t the search plans HORIZON - t steps ahead from the exact
    Bayes belief (as 1000 particles), which is the problem `exact_value` solves.

    Tolerance: the sample mean has standard error SE = sd/sqrt(M) (about 0.6 here); a planner can only lose
    value in expectation, so we allow 3 SE above V* (noise alone) and 3 SE + 0.75 below (noise plus a
    small search suboptimality, ~25 % of V* = 3.27). The nearest poor policies sit well outside: never
    opening is worth -4.5, opening after one listen -7.2, after two listens whatever was heard -7.8.
    """
    v_star, first = exact_value(HORIZON, GAMMA)
    assert first == LISTEN
    seed_numba(17)
    rng = np.random.default_rng(23)
    problem = tiger_problem()
    returns = []
    episodes = 600
    for _ in range(episodes):
        side = np.array([rng.integers(2)], np.float64)
        b_left, ret, discount = 0.5, 0.0, 1.0
        for t in range(HORIZON):
            action = _planner(HORIZON - t, 3000).decide(_particles(b_left)).action
            reward, _cost, obs, terminal = transition(side, action, rng.random(), problem.mf)
            ret += discount * reward
            discount *= GAMMA
            if terminal:
                break
            like_left = 0.85 if obs == 0 else 0.15
            b_left = b_left * like_left / (b_left * like_left + (1 - b_left) * (1 - like_left))
        returns.append(ret)
    returns = np.array(returns)
    se = returns.std(ddof=1) / math.sqrt(episodes)
    mean = returns.mean()
    print(f"Tiger: mean {mean:.3f}, V* {v_star:.3f}, SE {se:.3f}")
    assert mean <= v_star + 3 * se, (mean, v_star, se)
    assert mean >= v_star - 3 * se - 0.75, (mean, v_star, se)
