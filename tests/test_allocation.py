"""The mission's budget allocated along the route by the re-planned optimal fixed schedule (docs/DESIGN.md, "The
budget allocated along the mission", `plan/allocation.py`)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from test_optimal import metric_channel  # noqa: F401  (a module fixture: the 700 m metric channel)
from w2l_mission.params import default_params
from w2l_mission.plan.allocation import ReferenceAllocation, allocated_planners, remaining_risk, schedule_from
from w2l_mission.plan.optimal import LegRisks, Optimum, estimated_success, leg_risks, optimal_schedules
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.problems.auv.layout import FIXED, LOCALIZE, MOVE
from w2l_mission.problems.auv.policies import VehicleView
from w2l_mission.scenario import builtin_scenario
from w2l_mission.solver.interface import Decision, Outcome
from w2l_mission.solver.planner import OnlinePlanner, guided
from w2l_mission.solver.search import seed_numba


@pytest.fixture(scope="module")
def channel_legs(metric_channel):  # noqa: F811
    scenario, auv = metric_channel
    return auv, leg_risks(scenario, auv, auv.n_stations, runs=2000, seed=1)


def _view(auv, progress: int, fixed: bool) -> VehicleView:
    state = np.zeros(auv.state_dim)
    state[FIXED] = 1.0 if fixed else 0.0
    return VehicleView(state, True, progress)


def test_the_profile_from_the_start_sums_to_the_dps_estimate_of_its_schedule(channel_legs):
    """From the mission's start the reference is the DP's fewest-fix schedule within the budget, and the risk
    profile's total is that schedule's estimated risk: the increments along each leg add up to the leg's risk,
    to first order in the risks (the DP multiplies the legs' successes, the profile adds their risks)."""
    _auv, legs = channel_legs
    budget = 0.10
    schedule = schedule_from(legs, 0, budget)
    dp = optimal_schedules(legs, budget=budget, beyond=1)
    assert schedule == next(s for s, p in dp if p <= budget)
    remaining = remaining_risk(legs, 0, schedule)
    assert remaining[-1] == 0.0 and np.all(np.diff(remaining) <= 1e-12)
    legs_sum = sum(legs.risk[a, b] for a, b in zip([0, *schedule], [*schedule, legs.risk.shape[0] - 1]))
    assert remaining[0] == pytest.approx(legs_sum, abs=1e-9)
    assert remaining[0] == pytest.approx(1.0 - estimated_success(legs, schedule), abs=0.2 * remaining[0])


def test_the_profile_does_not_count_a_surfacing_its_leg_does_not_make():
    """r(start -> p) counts a surfacing at p; inside a no-surface zone that is certain to fail, yet a leg that
    crosses the zone without surfacing takes only what it fails before its end: the profile is the least leg
    risk from p to the leg's end, not 1 before the zone."""
    risk = np.full((5, 5), np.nan)
    risk[0, 1:] = [0.01, 1.0, 1.0, 0.05]      # points 2 and 3 in a zone
    remaining = remaining_risk(LegRisks(risk=risk, candidates=[1, 2, 3], runs=100, seed=0), 0, [])
    assert remaining == pytest.approx([0.05, 0.04, 0.0, 0.0, 0.0])


def test_the_reference_counts_risk_on_the_searchs_own_model():
    """On the paper's grid the search spreads the position as its filter does, so the reference that allocates
    its budget re-plans on leg passes flown on that model (`search_sim_step`): on the same draws they are at
    least as risky as the simulator's, and riskier somewhere. In the metric model the two are one step."""
    scenario = builtin_scenario("training")
    auv = build_auv_model(scenario, default_params("cc-pomcp"))
    assert auv.search_sim_step is not auv.sim_step
    n = auv.n_points
    plain = leg_risks(scenario, auv, n, runs=400, seed=3)
    spread = leg_risks(scenario, auv, n, runs=400, seed=3, step=auv.search_sim_step)
    last = n - 1
    assert spread.risk[0, last] > plain.risk[0, last]
    assert np.nanmean(spread.risk[spread.candidates, last]) > np.nanmean(plain.risk[plain.candidates, last])
    metric = build_auv_model(builtin_scenario("stt"), default_params("cc-pomcp"))
    assert metric.search_sim_step is metric.sim_step
    # an optimum flies those passes once, when a reference first asks for them
    asked = []
    optimum = Optimum(schedule=None, certified=None, curve=[], legs=plain,
                      search_passes=lambda: asked.append(1) or spread)
    assert optimum.reference_legs is spread and optimum.reference_legs is spread and asked == [1]
    assert Optimum(schedule=None, certified=None, curve=[], legs=plain).reference_legs is plain


def test_after_a_fix_the_reference_is_solved_again_from_there_with_the_budget_left(channel_legs):
    """The allocation re-plans only after a fix, from the fix's decision point and for the budget handed in:
    between fixes the profile stays, and a smaller budget left after a fix asks for at least as many fixes."""
    auv, legs = channel_legs
    allocation = ReferenceAllocation(legs)
    allocation.share(None, _view(auv, 0, fixed=False), 3, 0.10)
    first = allocation.remaining.copy()
    allocation.share(None, _view(auv, 2, fixed=False), 3, 0.02)       # no fix: the same reference
    assert allocation.replanned_at == 0 and np.array_equal(allocation.remaining, first)
    allocation.share(None, _view(auv, 3, fixed=True), 3, 0.02)        # fixed at 3: solved from 3 for 2 %
    assert allocation.replanned_at == 3
    assert allocation.schedule == schedule_from(legs, 3, 0.02)
    assert np.array_equal(allocation.remaining, remaining_risk(legs, 3, allocation.schedule))
    assert len(schedule_from(legs, 3, 0.02)) >= len(schedule_from(legs, 3, 0.10))
    assert all(s > 3 for s in schedule_from(legs, 3, 0.02))


def test_the_share_is_the_references_risk_in_the_look_ahead_over_its_risk_to_the_end(channel_legs):
    auv, legs = channel_legs
    allocation = ReferenceAllocation(legs)
    remaining = remaining_risk(legs, 0, schedule_from(legs, 0, 0.10))
    for here, depth in [(0, 2), (1, 3), (4, 10)]:
        share = allocation.share(None, _view(auv, here, fixed=False), depth, 0.10)
        last = len(remaining) - 1
        expected = 1.0 if remaining[here] <= 0 else (
            (remaining[here] - remaining[min(here + depth, last)]) / remaining[here])
        assert share == pytest.approx(expected) and 0.0 <= share <= 1.0
    # a look-ahead that reaches the end may spend everything that is left
    assert allocation.share(None, _view(auv, 0, fixed=False), 100, 0.10) == pytest.approx(1.0)


class _Half:
    """A stand-in reference: every look-ahead may spend half of what is left; it always moves."""

    def share(self, belief, state, depth, budget):
        return 0.5

    def action(self, belief, state, budget):
        return MOVE


def test_the_planner_searches_with_its_share_and_the_mission_pays_the_steps_cost(channel_legs):
    """With an allocation the search is given share x the mission's budget (the decision records it), and
    after the step the mission's budget, not the search's, pays the step's expected cost c_t:
    (C - c_t) / (1 - c_t)."""
    auv, _legs = channel_legs
    params = default_params("cc-pomcp").with_changes(simulations=200, r_fail=0.0)
    planner = OnlinePlanner(auv.problem(), params, reference=_Half())
    belief = auv.initial_belief(200)
    seed_numba(5)
    decision = planner.decide(belief, _view(auv, 0, fixed=False))
    assert decision.c_hat == pytest.approx(0.05)
    planner.observe(decision, Outcome(0.0, 0.0, 0.01))
    assert planner.mission_c_hat == pytest.approx((0.10 - 0.01) / 0.99)
    assert planner.decide(belief, _view(auv, 0, fixed=False)).c_hat == pytest.approx(0.5 * (0.09 / 0.99))


def test_only_cc_pomcp_asking_for_it_with_a_reference_allocates(channel_legs):
    auv, legs = channel_legs

    class _Optimum:
        schedule = [3]

    _Optimum.legs = legs
    _Optimum.reference_legs = replace(legs)   # counted on the search's model: what the reference re-plans on
    asked = default_params("cc-pomcp")    # the product's default allocates
    assert asked.search.budget_allocation == "reference" and asked.rewards.r_fail == 0.0
    made = allocated_planners(auv, "cc-pomcp", asked, _Optimum())()
    assert isinstance(made.reference, ReferenceAllocation) and made.reference.legs is _Optimum.reference_legs
    whole = asked.with_changes(budget_allocation="whole")
    assert allocated_planners(auv, "cc-pomcp", whole, _Optimum()) is None
    assert allocated_planners(auv, "pomcp", asked, _Optimum()) is None
    assert allocated_planners(auv, "cc-pomcp", asked, None) is None
    assert math.isclose(made.mission_c_hat, 0.10)


def _searched(action, q_r, q_c, se, lam=10.0, cautious=None, cost_se=(0.001, 0.001)):
    return Decision(action, action, action, 1.0, lam, 0.05, 100, np.array([60, 40]), np.array(q_r, float),
                    np.array(q_c, float), np.array(se, float), np.array(q_c if cautious is None else cautious, float),
                    np.array(cost_se, float))


def test_the_reference_is_solved_again_where_the_vehicle_passed_its_fix_without_taking_it(channel_legs):
    """A vehicle that flew past the reference's next fix (the search found it over its share) re-solves the DP
    from where it is, on the legs from its belief there; on every other step the reference stays as it was."""
    auv, legs = channel_legs
    asked = []

    def departed(belief, here, current):
        asked.append(here)
        assert current is legs   # no fix yet: the legs it was solved on are the prior's
        risk = np.array(legs.risk)
        risk[here] = np.nan
        risk[here, here + 1:] = legs.risk[0, 1:legs.risk.shape[0] - here]   # as if from a fix at `here`
        return replace(legs, risk=risk)

    allocation = ReferenceAllocation(legs, departed)
    budget = 0.10
    allocation.share(None, _view(auv, 0, False), 8, budget)
    first = allocation.schedule[0]
    for p in range(1, first + 1):
        allocation.share(None, _view(auv, p, False), 8, budget)
    assert asked == []
    allocation.share(None, _view(auv, first + 1, False), 8, budget)   # past the fix, not fixed
    assert asked == [first + 1] and allocation.replanned_at == first + 1
    assert allocation.schedule and min(allocation.schedule) > first + 1
    allocation.share(None, _view(auv, first + 2, False), 8, budget)
    assert asked == [first + 1]


def test_legs_from_a_belief_without_a_fix_fly_on_from_where_it_is(channel_legs):
    """`belief_leg_risks` from the executions of the start's own pass flown on to decision point k, unfixed: its
    r(k -> end) is the start's r(0 -> end) given survival to k, within the Monte-Carlo error, and above the
    legs' r(k -> end) from a fix at k (the error carried is not reset); the other rows are kept."""
    from w2l_mission.plan.optimal import belief_leg_risks
    from w2l_mission.problems.auv.layout import ACTIVE, STATUS

    auv, legs = channel_legs
    k, last = 3, legs.risk.shape[0] - 1
    states = auv.initial_states(4000, np.random.default_rng(5))
    seed_numba(6)
    for state in states:
        while state[STATUS] == ACTIVE and auv.progress(state, auv.mi, auv.mf) < k:
            auv.sim_step(state, MOVE, auv.mi, auv.mf)
    alive = states[states[:, STATUS] == ACTIVE]
    failed_before = 1.0 - len(alive) / len(states)
    again = belief_leg_risks(auv, legs, alive, k, step=auv.search_sim_step)
    given = (legs.risk[0, last] - failed_before) / (1.0 - failed_before)
    error = 4.0 * math.sqrt(given * (1.0 - given) * (1.0 / legs.runs + 1.0 / len(states)))
    assert abs(again.risk[k, last] - given) <= error, (again.risk[k, last], given)
    assert again.risk[k, last] > legs.risk[k, last] + error
    np.testing.assert_array_equal(np.delete(again.risk, k, axis=0), np.delete(legs.risk, k, axis=0))


def test_the_reference_decides_whatever_the_search_values_within_the_look_aheads_budget():
    """`guided`: agreeing, the search's decision stands; disagreeing, the reference's action is played, outright,
    however far the search's Q_R - lambda Q_C puts its own action ahead: the look-ahead cannot see what a fix
    buys after its end (docs/DESIGN.md, "The budget allocated along the mission")."""
    agree = _searched(MOVE, [0.0, -3.0], [0.04, 0.0], [0.1, 0.1])
    assert guided(agree, MOVE, 0.05, 1.0) is agree
    # skipping the reference's fix is 3 - 10 * 0.04 = 2.6 better by the search's values, far beyond their noise
    skip = guided(_searched(MOVE, [0.0, -3.0], [0.04, 0.0], [0.5, 0.5]), LOCALIZE, 0.05, 1.0)
    assert (skip.action, skip.a_lo, skip.a_hi, skip.p_lo, skip.mixed) == (LOCALIZE, LOCALIZE, LOCALIZE, 1.0, False)
    # a fix the reference does not make, better by 10 * 0.04 - 3 = 1 with small errors: the reference's move
    assert guided(_searched(LOCALIZE, [0.0, -3.0], [0.4, 0.0], [0.1, 0.1], cautious=[0.04, 0.0]), MOVE,
                  0.05, 1.0).action == MOVE


def test_the_reference_is_not_played_where_the_search_finds_it_over_the_look_aheads_budget():
    """The constraint before the reference: where even the most cautious continuation the search knows puts the
    reference's action over the look-ahead's budget, and its own choice is cheaper, the search's choice stands."""
    over = _searched(LOCALIZE, [0.0, -3.0], [0.07, 0.03], [2.0, 2.0])
    assert guided(over, MOVE, 0.05, 1.0) is over
    # within the budget: the reference's move is played
    assert guided(_searched(LOCALIZE, [0.0, -3.0], [0.04, 0.03], [2.0, 2.0]), MOVE, 0.05, 1.0).action == MOVE
    # over the budget under the policy's multiplier, but a more cautious continuation of the reference's move (a
    # fix at the next point) keeps within it: the reference's move is played
    followed = _searched(LOCALIZE, [0.0, -3.0], [0.07, 0.03], [2.0, 2.0], cautious=[0.04, 0.03])
    assert guided(followed, MOVE, 0.05, 1.0).action == MOVE
    # a fix of the reference's whose surfacing is itself over the budget, and the search's move cheaper: the move
    assert guided(_searched(MOVE, [0.0, -3.0], [0.03, 0.08], [2.0, 2.0]), LOCALIZE, 0.05, 1.0).action == MOVE
    # over the budget within the noise of the cost's estimate (a share the legs put at 0, a risk of 1 in 1,000
    # particles): the reference's move
    assert guided(_searched(LOCALIZE, [0.0, -3.0], [0.07, 0.0], [2.0, 2.0], cautious=[0.001, 0.0],
                            cost_se=(0.001, 0.0)), MOVE, 0.0, 1.0).action == MOVE
    assert guided(_searched(LOCALIZE, [0.0, -3.0], [0.07, 0.0], [2.0, 2.0], cautious=[0.005, 0.0],
                            cost_se=(0.002, 0.0)), MOVE, 0.0, 1.0).action == LOCALIZE
    # over the budget but no cheaper than the reference's action: nothing to gain, the reference decides
    dear = guided(_searched(MOVE, [0.0, -3.0], [0.09, 0.08], [2.0, 2.0]), LOCALIZE, 0.05, 1.0)
    assert dear.action == LOCALIZE


def test_a_run_without_the_missions_schedule_refuses_to_allocate_and_w2l_run_plans_it():
    """A bare run has no optimal fixed schedule to allocate by: one line naming the field. `w2l run` plans the
    schedule first, on the run's seed, so the same seed flies the same run, allocated."""
    from w2l_mission.app.run import RunRequest, simulate_run
    from w2l_mission.errors import W2LError
    from w2l_mission.sim.run import run_scenario

    stt = builtin_scenario("stt")
    small = {"simulations": 200, "particles": 200}
    with pytest.raises(W2LError) as refused:
        run_scenario(stt, "cc-pomcp", params=default_params("cc-pomcp").with_changes(**small))
    assert len(str(refused.value).splitlines()) == 1 and "budget_allocation" in str(refused.value)
    first = simulate_run(RunRequest("stt", seed=2, changes=small)).record
    again = simulate_run(RunRequest("stt", seed=2, changes=small)).record
    untimed = [{k: v for k, v in r.to_json().items() if k != "planning_time_s"} for r in (first, again)]
    assert first.outcome in ("goal", "failed") and untimed[0] == untimed[1]
    # the searches were given their look-ahead's share, never more than the mission's budget left
    assert all(0.0 <= c <= 0.10 + 1e-12 for c in first.c_hat)


def test_the_study_replays_an_allocated_run_through_its_schedule():
    from w2l_mission.study.spec import make_spec, replay_command, schedule_seed

    spec = make_spec(envs=["stt"], configs=["cc-pomcp", "optimal"], runs=1)
    line = {"env": "stt", "config": "cc-pomcp", "run": 0, "seed": 5}
    assert replay_command(line, spec) == (f"w2l run stt --planner cc-pomcp --seed 5 --reference-seed "
                                          f"{schedule_seed(spec.seed, 'stt')}")
    assert "study import replay" in replay_command({**line, "config": "optimal"}, spec)
