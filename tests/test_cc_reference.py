"""CC-POMCP against an exact constrained optimum (issue 9, item 1; docs/DESIGN.md §3.2).

The reference is `w2l_mission.problems.cmdp_reference`: three legs, each a safe DETOUR or a SHORTCUT that
fails (cost 1, the run ends, reward -10) with probability 0.2 from BEHIND (+12) and 0.1 once AHEAD (+10);
detours pay +1 BEHIND and +3 AHEAD. With a failure budget c_hat = 0.1 the optimum is a mixture.
"""

import math

import numpy as np
import pytest

from w2l_mission.params import PlannerParams
from w2l_mission.problems.cmdp_reference import (
    AHEAD, BEHIND, DETOUR, SHORTCUT, action_values, best_deterministic, evaluate, initial_state, model_params,
    occupancy_lp, planner_carry, reference_cmdp, reference_step, replanning_value, run_episodes, transition,
)
from w2l_mission.solver.search import seed_numba

C_HAT = 0.1
CMDP = reference_cmdp()

# CC-POMCP as issue 9 wants it: undiscounted (the cost return is the run's failure probability), the budget
# charged with the belief's expected cost; the depth is the whole horizon, so nothing is cut off. kappa is
# the spread of a run's return (-10 to +32, the POMCP rule of thumb R_hi - R_lo, Silver & Veness 2010).
# Every other field (alpha, nu, tau, lambda_init) is the planner's default: the test measures the default.
PARAMS = PlannerParams(name="cc-pomcp", gamma=1.0, expected_cost_budget=1, c_hat=C_HAT, depth=CMDP.horizon,
                       simulations=2000, kappa=40.0)
# Return SD of the optimal policy is about 10.6 (1.4 V*): 8000 runs give a standard error of 1.5 % of V*,
# three times inside the 5 % tolerance (about 20 s on one core).
EPISODES = 8000


def test_lp_optimum_by_hand_and_by_its_own_policy():
    """By hand: from BEHIND the first shortcut is worth Q_R = 0.8*12 - 0.2*10 + 0.8*(3 + (0.9*10 - 0.1*10))
    = 16.4 at Q_C = 0.2 + 0.8*0.1 = 0.28 (AHEAD: detour, then the last shortcut), three detours 3 at cost 0;
    spending the whole budget on it, p = 0.1/0.28, gives V* = 3 + p*13.4. A delayed shortcut buys less
    reward per unit of risk, so the LP puts all its randomisation on the first leg."""
    opt = occupancy_lp(CMDP, C_HAT)
    p = C_HAT / 0.28
    assert opt.value == pytest.approx(3.0 + p * 13.4, abs=1e-9)
    assert opt.cost == pytest.approx(C_HAT, abs=1e-9)              # the budget binds
    assert opt.policy[0, BEHIND, SHORTCUT] == pytest.approx(p, abs=1e-9)
    assert opt.policy[1, AHEAD, DETOUR] == pytest.approx(1.0) and opt.policy[2, AHEAD, SHORTCUT] == pytest.approx(1.0)
    # the LP's value and cost are those of the policy it yields, evaluated by backward recursion
    assert evaluate(CMDP, opt.policy) == pytest.approx((opt.value, opt.cost), abs=1e-9)
    q_r, q_c = action_values(CMDP, opt.policy)
    assert (q_r[0, BEHIND, SHORTCUT], q_c[0, BEHIND, SHORTCUT]) == pytest.approx((16.4, 0.28))


def test_the_optimum_needs_a_mixture():
    """Every deterministic policy that takes a shortcut from BEHIND spends 0.2 > c_hat, so the best one within
    budget detours three times (3.0): 61 % below V*, far outside the 5 % CC-POMCP is allowed below it, so
    passing `test_cc_pomcp_reaches_the_constrained_optimum` takes mixing, not luck."""
    opt = occupancy_lp(CMDP, C_HAT)
    value, cost, policy = best_deterministic(CMDP, C_HAT)
    assert (value, cost) == pytest.approx((3.0, 0.0))
    assert value <= 0.5 * opt.value
    assert 0.0 < opt.policy[0, BEHIND, SHORTCUT] < 1.0
    # and with a budget of 0.28 the deterministic "first shortcut" policy is optimal: the enumeration sees it
    assert best_deterministic(CMDP, 0.28)[0] == pytest.approx(occupancy_lp(CMDP, 0.28).value)


def test_compiled_model_is_the_lps_tables():
    """The planner's compiled step draws from the same tables the LP reads: failure frequency within 4 SE of
    q(s, a), the reward, next position and observation of a success, the run's end at the horizon."""
    mi, mf = model_params(CMDP)
    seed_numba(3)
    n = 20000
    for s in (BEHIND, AHEAD):
        for a in (DETOUR, SHORTCUT):
            fails = 0
            for _ in range(n):
                state = np.array([1.0, float(s)])
                r, c, obs, terminal = reference_step(state, a, mi, mf)
                if c == 1.0:
                    fails += 1
                    assert (r, terminal) == (CMDP.r_fail, True)
                else:
                    assert (r, obs, state[1], terminal) == (CMDP.r[s, a], CMDP.next[s, a], CMDP.next[s, a], False)
            q = CMDP.q[s, a]
            assert abs(fails / n - q) <= 4 * math.sqrt(max(q * (1 - q), 1e-12) / n) + 1e-12, (s, a, fails / n)
    state = np.array([float(CMDP.horizon - 1), float(AHEAD)])
    assert transition(state, DETOUR, 0.5, mi, mf)[3]                    # the last leg ends the run


def test_lp_policy_by_monte_carlo_through_the_compiled_model():
    """The LP's mixed policy played through the compiled transition: return and failure rate within 4 SE of
    the exact evaluation (links the LP's arithmetic to the model the planner searches)."""
    opt = occupancy_lp(CMDP, C_HAT)
    mi, mf = model_params(CMDP)
    rng = np.random.default_rng(11)
    n = 20000
    returns, costs = np.zeros(n), np.zeros(n)
    for i in range(n):
        state, terminal = initial_state(CMDP), False
        while not terminal:
            a = SHORTCUT if rng.random() < opt.policy[int(state[0]), int(state[1]), SHORTCUT] else DETOUR
            r, c, _, terminal = transition(state, a, rng.random(), mi, mf)
            returns[i] += r
            costs[i] += c
    assert abs(returns.mean() - opt.value) <= 4 * returns.std() / math.sqrt(n)
    assert abs(costs.mean() - opt.cost) <= 4 * math.sqrt(C_HAT * (1 - C_HAT) / n)


def _conditional_carry(budget, action, a_lo, a_hi, p_lo, q_c, c_t):
    """The budget for the rest of the run given the leg did not fail: the played branch's share of the budget
    (the mixture's equation p Q_C(a) + (1 - p) Q_C(a') = c_hat), less the leg's expected cost, divided by the
    probability of surviving the leg (a failure ends the run and spends nothing after it)."""
    if a_lo == a_hi:
        branch = budget
    else:
        p = p_lo if action == a_lo else 1.0 - p_lo
        branch = (budget - (1.0 - p) * q_c[a_hi if action == a_lo else a_lo]) / p
    return max(branch - c_t, 0.0) / (1.0 - c_t)


def test_the_planners_budget_rule_with_exact_values_reaches_the_optimum():
    """CC-POMCP's scheme with the search replaced by the exact LP at every real step: only the budget carried
    between steps (`OnlinePlanner.observe`) can lose value here. The conditional rule above shows the optimum
    is reachable this way; the planner's rule must reach it too and keep within the budget."""
    opt = occupancy_lp(CMDP, C_HAT)
    assert replanning_value(CMDP, C_HAT, _conditional_carry) == pytest.approx((opt.value, opt.cost), abs=1e-9)
    value, cost = replanning_value(CMDP, C_HAT, planner_carry(PARAMS, CMDP))
    print(f"exact re-planning with the planner's budget rule: return {value:.4f} (V* {opt.value:.4f}), cost {cost:.4f}")
    assert cost <= C_HAT + 1e-9, cost
    assert value >= opt.value - 1e-6, (value, opt.value)


@pytest.fixture(scope="module")
def planner_stats():
    return run_episodes(PARAMS, EPISODES, seed=2024)


def _report(stats):
    return f"V* {occupancy_lp(CMDP, C_HAT).value:.3f} (best deterministic 3.0), c_hat {C_HAT}\n" + stats.report()


def test_cc_pomcp_keeps_the_budget_mixes_and_beats_every_deterministic_policy(planner_stats):
    """Seeded runs of the planner on the reference: mean failure rate under c_hat within its 99 %
    Clopper-Pearson interval, the root policy mixed in at least 10 % of the decisions (the optimum mixes at
    every first leg, about 35 % of its decisions), and a mean return far above the best deterministic policy
    within the budget (3.0): at least 80 % of V*. Reported together, with the per-leg breakdown."""
    stats = planner_stats
    opt = occupancy_lp(CMDP, C_HAT)
    lo, hi = stats.cost_interval(0.99)
    problems = []
    if lo > C_HAT:
        problems.append(f"failure rate {stats.mean_cost:.4f} above c_hat (99 % interval {lo:.4f}-{hi:.4f})")
    if stats.mixed_share < 0.10:
        problems.append(f"root policy mixed in {stats.mixed_share:.3f} of the decisions")
    if stats.mean_return < 0.80 * opt.value:
        problems.append(f"return {stats.mean_return:.3f} below 80 % of V* {opt.value:.3f}")
    assert not problems, "; ".join(problems) + "\n" + _report(stats)


def test_cc_pomcp_reaches_the_constrained_optimum_within_5_percent(planner_stats):
    opt = occupancy_lp(CMDP, C_HAT)
    assert abs(planner_stats.mean_return - opt.value) <= 0.05 * opt.value, _report(planner_stats)
