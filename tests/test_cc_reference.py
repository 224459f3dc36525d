"""CC-POMCP against exact constrained optima (issue 9, item 1; issue 20, item 2; docs/DESIGN.md, "The exact reference").

The references are `w2l_mission.problems.cmdp_reference`'s. The stochastic one: three legs, each a safe DETOUR
or a SHORTCUT that fails (cost 1, the run ends, reward -10) with probability 0.2 from BEHIND (+12) and 0.1
once AHEAD (+10); detours pay +1 BEHIND and +3 AHEAD. Two deterministic ones, where no return has any
variance: three legs, each SAFE (+1) or a RUSH that finishes at once with a sure violation (cost 1), paying
20, 12, 6 on legs 0, 1, 2 (`EARLY_RUSH`: the budget is best spent at once) or 8, 9, 12 (`LATE_RUSH`: best
spent on the last leg). With a failure budget c_hat = 0.1 every optimum is a mixture.
"""

import math

import numpy as np
import pytest

from w2l_mission.params import default_params
from w2l_mission.problems.cmdp_reference import (
    AHEAD, BEHIND, DETOUR, EARLY_RUSH, LATE_RUSH, SHORTCUT, action_values, best_deterministic, deterministic_cmdp,
    evaluate, initial_state, model_params, occupancy_lp, planner_carry, reference_cmdp, reference_step,
    replanning_value, run_episodes, transition,
)
from w2l_mission.solver.search import seed_numba

C_HAT = 0.1
CMDP = reference_cmdp()
EARLY = deterministic_cmdp(EARLY_RUSH)
LATE = deterministic_cmdp(LATE_RUSH)
SAFE, RUSH = 0, 1

# CC-POMCP at the product's defaults (undiscounted, the budget charged with the belief's expected cost and
# divided by the survival, the harmonic lambda step, the stderr tolerance, greedy root values, 2000
# simulations, a depth beyond the three legs). Only kappa is the problem's: it is given on the rewards'
# scale, and a reference's is the spread of a run's return (the POMCP rule of thumb R_hi - R_lo, Silver &
# Veness 2010): -10 to +32 on the stochastic reference, 3 to 20 on the deterministic ones.
PARAMS = default_params("cc-pomcp").with_changes(c_hat=C_HAT, kappa=40.0)
DETERMINISTIC_PARAMS = PARAMS.with_changes(kappa=20.0)
# Return SD of the optimal policy is about 10.6 (1.4 V*) on the stochastic reference: 8000 runs give a standard
# error of 1.5 % of V*, three times inside the 5 % tolerance. On the deterministic ones it is 5.1 (1.1 V*,
# EARLY) and 3.3 (0.8 V*, LATE): 4000 runs give 1.7 % and 1.3 %.
EPISODES = 8000
DETERMINISTIC_EPISODES = 4000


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


def test_the_budget_after_a_mixed_step_holds_when_the_played_actions_estimate_is_exploratory():
    """The same exact re-planning, but the search's estimate of the cheaper action's cost is its exploration's,
    0.02 to 0.05 above what it is (the leaves' random rollouts in its subtree), and the mixture is computed
    from it. The budget after the mixed step comes from the mixture's equation with the other action's
    estimate, so the two branches together still spend exactly c_hat: the cheaper one is handed what it was
    estimated to spend (0.02 for a SAFE that spends nothing), which the re-planning spends, on legs that buy
    less per unit of risk (the value lost: 1-3 % of V* on the stochastic reference, 3-7 % on EARLY). Carrying
    the budget as if the step had not been mixed ((c_hat - c_t) / (1 - c_t)) spends 50-156 % too much."""
    def unmixed_carry(budget, action, a_lo, a_hi, p_lo, q_c, c_t):
        return 0.0 if c_t >= 1.0 else max(budget - c_t, 0.0) / (1.0 - c_t)

    for cmdp in (CMDP, EARLY):
        opt = occupancy_lp(cmdp, C_HAT)
        for explore in (0.02, 0.05):
            value, cost = replanning_value(cmdp, C_HAT, planner_carry(PARAMS, cmdp), explore=explore)
            assert cost == pytest.approx(C_HAT, abs=1e-9), (explore, cost)
            assert value >= 0.9 * opt.value, (explore, value, opt.value)
            assert replanning_value(cmdp, C_HAT, unmixed_carry, explore=explore)[1] > 1.4 * C_HAT


def test_deterministic_optima_by_hand():
    """RUSH on leg t returns t + rush[t] against three SAFE legs' 3: EARLY buys 17, 10, 5 per unit of risk on
    legs 0, 1, 2, so the LP spends the whole budget on leg 0, V* = 3 + 0.1 * 17 = 4.7; LATE buys 5, 7, 11:
    two SAFE legs, then RUSH with probability 0.1 on the last, V* = 3 + 0.1 * 11 = 4.1. Every deterministic
    policy within the budget is all SAFE (3.0: 36 % and 27 % below V*), so passing
    `test_cc_pomcp_reaches_the_constrained_optimum_within_5_percent` on them takes a mixture."""
    for cmdp, leg, gain in ((EARLY, 0, 17.0), (LATE, 2, 11.0)):
        opt = occupancy_lp(cmdp, C_HAT)
        assert opt.value == pytest.approx(3.0 + C_HAT * gain, abs=1e-9)
        assert opt.cost == pytest.approx(C_HAT, abs=1e-9)
        assert opt.x[leg, leg, RUSH] == pytest.approx(C_HAT, abs=1e-9)      # the position is the leg
        assert opt.x[:, :, RUSH].sum() == pytest.approx(C_HAT, abs=1e-9)    # and nowhere else
        assert evaluate(cmdp, opt.policy) == pytest.approx((opt.value, opt.cost), abs=1e-9)
        assert best_deterministic(cmdp, C_HAT)[:2] == pytest.approx((3.0, 0.0))
        assert 3.0 < 0.95 * opt.value


@pytest.mark.parametrize("cmdp", [EARLY, LATE], ids=["early", "late"])
def test_the_deterministic_models_returns_have_no_variance(cmdp):
    """Whatever the draw, every sequence of actions through the compiled model gives one return and one cost:
    the first RUSH, on leg t, ends the run with t + rush[t] and cost 1; all SAFE gives 3 at cost 0."""
    import itertools

    mi, mf = model_params(cmdp)
    rush = cmdp.fail_reward[:, RUSH]
    for actions in itertools.product((SAFE, RUSH), repeat=cmdp.horizon):
        outcomes = set()
        for u in (0.0, 0.37, 1.0 - 1e-12):
            state, g_r, g_c, terminal = initial_state(cmdp), 0.0, 0.0, False
            for a in actions:
                r, c, _, terminal = transition(state, a, u, mi, mf)
                g_r, g_c = g_r + r, g_c + c
                if terminal:
                    break
            outcomes.add((g_r, g_c, terminal))
        first = actions.index(RUSH) if RUSH in actions else None
        assert outcomes == {(3.0, 0.0, True) if first is None else (first + rush[first], 1.0, True)}, actions


REFERENCES = {
    "stochastic": (CMDP, PARAMS, EPISODES),
    "early": (EARLY, DETERMINISTIC_PARAMS, DETERMINISTIC_EPISODES),
    "late": (LATE, DETERMINISTIC_PARAMS, DETERMINISTIC_EPISODES),
}


@pytest.fixture(scope="module")
def planner_runs():
    """Seeded runs of the planner on a reference, by name, each run once for the module."""
    done = {}

    def runs(name):
        if name not in done:
            cmdp, params, episodes = REFERENCES[name]
            done[name] = run_episodes(params, episodes, seed=2024, cmdp=cmdp)
        return done[name]

    return runs


def _report(name, stats):
    cmdp = REFERENCES[name][0]
    return (f"{name}: V* {occupancy_lp(cmdp, C_HAT).value:.3f} (best deterministic "
            f"{best_deterministic(cmdp, C_HAT)[0]:.1f}), c_hat {C_HAT}\n" + stats.report())


def test_cc_pomcp_keeps_the_budget_mixes_and_beats_every_deterministic_policy(planner_runs):
    """Seeded runs of the planner on the stochastic reference: mean failure rate under c_hat within its 99 %
    Clopper-Pearson interval, the root policy mixed in at least 10 % of the decisions (the optimum mixes at
    every first leg, about 35 % of its decisions), and a mean return far above the best deterministic policy
    within the budget (3.0): at least 80 % of V*. Reported together, with the per-leg breakdown."""
    stats = planner_runs("stochastic")
    opt = occupancy_lp(CMDP, C_HAT)
    lo, hi = stats.cost_interval(0.99)
    problems = []
    if lo > C_HAT:
        problems.append(f"failure rate {stats.mean_cost:.4f} above c_hat (99 % interval {lo:.4f}-{hi:.4f})")
    if stats.mixed_share < 0.10:
        problems.append(f"root policy mixed in {stats.mixed_share:.3f} of the decisions")
    if stats.mean_return < 0.80 * opt.value:
        problems.append(f"return {stats.mean_return:.3f} below 80 % of V* {opt.value:.3f}")
    assert not problems, "; ".join(problems) + "\n" + _report("stochastic", stats)


@pytest.mark.parametrize("name", list(REFERENCES))
def test_cc_pomcp_reaches_the_constrained_optimum_within_5_percent(planner_runs, name):
    """The mean return within 5 % of the LP's V*, and the mean cost (the failure rate) at most c_hat + 2
    standard errors of the mean."""
    stats = planner_runs(name)
    opt = occupancy_lp(REFERENCES[name][0], C_HAT)
    cost_se = stats.costs.std(ddof=1) / math.sqrt(len(stats.costs))
    assert abs(stats.mean_return - opt.value) <= 0.05 * opt.value, _report(name, stats)
    assert stats.mean_cost <= C_HAT + 2 * cost_se, f"cost SE {cost_se:.4f}\n" + _report(name, stats)


def test_early_rush_spends_the_budget_at_once_by_a_mixture(planner_runs):
    """On EARLY the root mixes on leg 0, RUSH in a share c_hat of the runs (within 3 binomial standard
    errors), and the SAFE branch is handed what its estimate spends, next to nothing: the later legs, which
    buy less per unit of risk, RUSH in under 1 % of their decisions. A root that plays whichever action one
    step of lambda favours RUSHes in every run or in none."""
    stats = planner_runs("early")
    first = stats.decision_t == 0
    share = stats.decision_action[first].mean()
    assert stats.decision_mixed[first].mean() > 0.9, _report("early", stats)
    assert abs(share - C_HAT) <= 3 * math.sqrt(C_HAT * (1 - C_HAT) / first.sum()), _report("early", stats)
    assert stats.decision_action[~first].mean() < 0.01, _report("early", stats)


def test_late_rush_carries_the_budget_untouched_to_the_last_leg(planner_runs):
    """On LATE the first two legs are SAFE and unmixed in every run, so the last leg is planned under the whole
    budget, and there the root mixes with RUSH in a share c_hat (within 3 binomial standard errors)."""
    stats = planner_runs("late")
    last = stats.decision_t == 2
    assert stats.decision_action[~last].sum() == 0 and not stats.decision_mixed[~last].any(), _report("late", stats)
    np.testing.assert_allclose(stats.decision_c_hat[last], C_HAT, rtol=1e-12)
    assert stats.decision_mixed[last].mean() > 0.9, _report("late", stats)
    share = stats.decision_action[last].mean()
    assert abs(share - C_HAT) <= 3 * math.sqrt(C_HAT * (1 - C_HAT) / last.sum()), _report("late", stats)


def test_the_searchs_lambda_settles_at_a_one_leg_multiplier():
    """One leg, SAFE (+1) or RUSH (+6 and a sure violation): with no subtree the root's running means are the
    exact values, so the search's own lambda, stepped from the greedy root action's cost, must settle within
    a couple of its last steps of the multiplier 5 that makes the two equal (the policy's bracket would find
    5 from anywhere; the tree below the root is explored under the search's lambda, so it must be right)."""
    from w2l_mission.problems.cmdp_reference import reference_problem
    from w2l_mission.solver.planner import OnlinePlanner

    one_leg = deterministic_cmdp((6.0,))
    planner = OnlinePlanner(reference_problem(one_leg), DETERMINISTIC_PARAMS)
    last_step = planner.lam_max / (DETERMINISTIC_PARAMS.search.simulations + 1)
    seed_numba(5)
    for _ in range(3):
        planner.lam = 0.0
        d = planner.decide(np.tile(initial_state(one_leg), (10, 1)))
        assert abs(d.lam - 5.0) <= 2 * last_step, (d.lam, last_step)
        assert d.mixed and d.p_lo == pytest.approx(1.0 - C_HAT)
