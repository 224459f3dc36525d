"""The re-planning baseline (docs/DESIGN.md, "The re-planning baseline"): the optimal fixed schedule solved again
after every fix with the budget left."""

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from test_optimal import metric_channel  # noqa: F401  (a module fixture: the 700 m metric channel)
from test_schedule import corner_grid
from w2l_mission.params import paper_params
from w2l_mission.plan.optimal import LegRisks, find_optimum
from w2l_mission.plan.replan import ReplanPolicy, best_tail, budget_after, tail_risk
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.problems.auv.policies import SchedulePolicy
from w2l_mission.scenario import scenario_from_grid
from w2l_mission.sim.run import run_model

CC = paper_params("cc-pomcp")
# the belief is carried but no policy here reads it
FEW_PARTICLES = CC.with_changes(particles=20)


@pytest.fixture(scope="module")
def corner():
    """test_schedule's paper-grid corner: the state after a fix is known exactly (true and dead-reckoned cell the
    fix's), so a re-solve from where the fix put the vehicle plans on the exact posterior; the cells over- and
    undershoot, so fixes fall off the planned points and a re-solve has something to answer."""
    grid, path, _direction = corner_grid()
    scenario = scenario_from_grid("corner", grid, tuple(path[0]), tuple(path[-1]))
    return scenario, build_auv_model(scenario, CC)


def fly(auv, make_policy, seeds):
    return [run_model(auv, planner="cc-pomcp", params=FEW_PARTICLES, seed=s, max_steps=60, policy=make_policy())
            for s in seeds]


def made_up_risks(n, of_length):
    """r(i -> j) = of_length(j - i) for every j > i of n decision points, NaN elsewhere."""
    risk = np.full((n, n), np.nan)
    i, j = np.triu_indices(n, 1)
    risk[i, j] = of_length((j - i).astype(float))
    return risk


def test_budget_after_a_leg_is_cc_pomcps_rule():
    assert budget_after(0.1, 0.02) == pytest.approx(0.08 / 0.98)
    assert budget_after(0.1, 0.0) == 0.1
    assert budget_after(0.1, 0.3) == 0.0          # never below 0
    assert budget_after(0.1, 1.0) == 0.0


def test_the_best_tail_is_the_fewest_fixes_within_the_budget_left():
    """`best_tail` from every start against brute force over the candidates after it, on made-up leg risks."""
    rng = np.random.default_rng(3)
    risk = made_up_risks(10, lambda legs: 1 - np.exp(-rng.uniform(0.01, 0.04, legs.size) * legs ** 1.5))
    candidates = [1, 2, 3, 5, 6, 7, 8]
    legs = LegRisks(risk=risk, candidates=candidates, runs=1, seed=0)
    for start in [0, 2, 5, 7]:
        after = [c for c in candidates if c > start]
        for budget in (0.02, 0.05, 0.1, 0.3):
            found = best_tail(legs, start, budget)
            fits = [(len(s), tail_risk(legs, start, s), list(s)) for k in range(len(after) + 1)
                    for s in itertools.combinations(after, k) if tail_risk(legs, start, s) <= budget]
            if not fits:
                assert found is None
                continue
            fewest, least, _ = min(fits)
            assert found is not None and len(found[0]) == fewest, (start, budget, found, fits)
            assert found[1] == pytest.approx(least, rel=1e-12) == pytest.approx(tail_risk(legs, start, found[0]))


def test_it_is_not_worse_than_the_fixed_schedule_it_starts_from(corner):
    """3,000 runs of each on the same seeds: no more failures than the fixed schedule (within the sampling error of
    the runs where the two differ) and within the budget; fixes within a hundredth of a fix, every one it adds
    added where the rest of its schedule no longer fitted the budget left (CC-POMCP's rule holds the budget on
    every branch, the fixed schedule only over the whole mission)."""
    scenario, auv = corner
    c_hat = 0.13
    optimum = find_optimum(scenario, auv, len(scenario.path), c_hat, runs=2000, max_runs=64_000, seed=5)
    seeds = range(3000)
    fixed = fly(auv, lambda: SchedulePolicy(optimum.schedule), seeds)
    policies = []

    def replanner():
        policies.append(ReplanPolicy(optimum.legs, optimum.schedule, c_hat))
        return policies[-1]

    replanned = fly(auv, replanner, seeds)
    failed_fixed = np.array([r.outcome == "failed" for r in fixed])
    failed_replan = np.array([r.outcome == "failed" for r in replanned])
    discordant = int((failed_fixed != failed_replan).sum())
    assert failed_replan.sum() <= failed_fixed.sum() + 2 * math.sqrt(discordant)
    assert failed_replan.mean() <= c_hat
    extra = np.mean([b.localizations - a.localizations for a, b in zip(fixed, replanned)])
    assert extra <= 0.01, extra
    for policy in policies:
        for step in policy.resolves:
            if len(step["after"]) > len(step["before"]):
                assert tail_risk(policy.legs, step["at"], step["before"]) > step["budget"]


def test_the_same_seed_gives_the_same_run(corner):
    scenario, auv = corner
    optimum = find_optimum(scenario, auv, len(scenario.path), 0.13, runs=2000, max_runs=64_000, seed=5)
    runs = []
    for seed in (11, 11, 12):
        policy = ReplanPolicy(optimum.legs, optimum.schedule, 0.13)
        record = run_model(auv, planner="cc-pomcp", params=FEW_PARTICLES, seed=seed, max_steps=60, policy=policy)
        runs.append((record.actions, record.true_cells.tolist(), policy.resolves))
    assert runs[0] == runs[1]
    assert runs[0][:2] != runs[2][:2]


def test_it_re_solves_after_a_fix(corner):
    """Started from a schedule that surfaces at every candidate, the first fix's re-solve drops the fixes the
    budget does not need: the runs surface far less often than that schedule, which a policy that flew its
    schedule without re-solving would."""
    scenario, auv = corner
    c_hat = 0.2
    optimum = find_optimum(scenario, auv, len(scenario.path), c_hat, runs=2000, max_runs=64_000, seed=5)
    wasteful = optimum.legs.candidates
    policies = []

    def replanner():
        policies.append(ReplanPolicy(optimum.legs, wasteful, c_hat))
        return policies[-1]

    seeds = range(200)
    replanned = fly(auv, replanner, seeds)
    flown = fly(auv, lambda: SchedulePolicy(wasteful), seeds)
    assert np.mean([r.localizations for r in flown]) >= len(wasteful) - 1
    assert np.mean([r.localizations for r in replanned]) <= 3
    first = [p.resolves[0] for p in policies if p.resolves]
    assert len(first) >= 190 and all(len(step["after"]) < len(step["before"]) for step in first)


def test_each_fix_charges_the_leg_it_ends_and_re_solves_from_where_it_put_the_vehicle():
    """Driven by hand on made-up leg risks, r(i -> j) = 0.01 (j - i)^2: a fix taken where the dead-reckoned position
    reached point 3 charges r(0 -> 3) = 0.09, leaving (0.15 - 0.09) / 0.91 = 0.066; the fix put the vehicle at 4,
    from where the rest of its schedule, [6], is estimated at 0.078 and no longer fits, so it re-solves to the two
    fixes that do (0.059); the next fix charges the leg from 4."""
    from w2l_mission.problems.auv.layout import ACTIVE, LOCALIZE, MOVE, STATUS
    from w2l_mission.problems.auv.policies import VehicleView
    from w2l_mission.solver.interface import Outcome

    risk = made_up_risks(9, lambda legs: 0.01 * legs ** 2)
    legs = LegRisks(risk=risk, candidates=list(range(1, 8)), runs=1, seed=0)
    policy = ReplanPolicy(legs, [3, 6], 0.15)

    def view(progress):
        state = np.zeros(12)
        state[STATUS] = ACTIVE
        return VehicleView(state, True, progress)

    def fix_at(surfaced, put_at):
        decision = policy.decide(None, view(surfaced))
        assert decision.action == LOCALIZE
        policy.observe(decision, Outcome(-3.0, 0.0, 0.0, False, view(put_at)))
        policy.decide(None, view(put_at))   # the re-solve waits for the belief after the fix, which decide brings

    assert policy.decide(None, view(2)).action == MOVE
    fix_at(3, 4)
    assert policy.budget == pytest.approx(0.06 / 0.91)
    step = policy.resolves[-1]
    assert step["at"] == 4 and step["before"] == [6] and len(step["after"]) == 2
    assert step["risk"] == pytest.approx(1 - 0.99 * 0.99 * 0.96) and step["risk"] <= policy.budget
    budget, next_fix = policy.budget, step["after"][0]
    assert policy.decide(None, view(next_fix - 1)).action == MOVE
    fix_at(next_fix, next_fix)
    assert policy.budget == pytest.approx(budget_after(budget, risk[4, next_fix]))


@pytest.fixture(scope="module")
def scale_channel():
    """A 2 km metric channel 100 m wide with a DVL over ground (no current to learn), its cross-track drift known
    only as [1, 4] x 0.5 %: the belief after a fix knows the run's scale better than the prior, and the optimum
    for 10 % has 3 fixes, the first at point 2."""
    from test_navigation import channel
    from w2l_mission.params import NavigationParams

    nav = NavigationParams(model="metric", velocity_reference="ground", along_track_pct=1.0, cross_track_pct=0.5,
                           error_scale_range=(1.0, 4.0))
    scenario = channel(nav, width_cells=2, length_cells=40, cell=50.0)
    auv = build_auv_model(scenario, CC)
    optimum = find_optimum(scenario, auv, auv.n_points, 0.1, runs=1000, max_runs=8000, seed=1)
    assert optimum.schedule is not None and len(optimum.schedule) == 3
    return auv, optimum


def particles_of_scale(auv, scale, n=1000, seed=0):
    """A belief whose every particle has the error scale `scale` (the rest drawn from the prior)."""
    from w2l_mission.problems.auv.metric.kernels import ERROR_SCALE

    particles = auv.initial_states(n, np.random.default_rng(seed))
    if scale is not None:
        particles[:, ERROR_SCALE] = scale
    return particles


def test_where_a_fix_teaches_nothing_the_posterior_legs_are_the_prior_legs(corner, metric_channel):  # noqa: F811
    """The paper-grid corner and a metric channel without a scale range or a mixture: the legs carry no model to
    re-simulate with, so every re-solve is on the prior's legs, the numbers of before."""
    from w2l_mission.plan.optimal import leg_risks

    for scenario, auv in (corner, metric_channel):
        legs = leg_risks(scenario, auv, len(scenario.path) if auv.kind == "paper-grid" else auv.n_points, runs=500,
                         seed=2)
        assert legs.model is None
        assert legs.posterior(np.zeros((50, 12)), 2) is legs


def test_legs_re_simulated_from_the_prior_are_the_prior_legs(scale_channel):
    """Particles drawn from the prior give the leg passes' risks again, within the sampling error of two sets of
    2,000 executions (5 standard errors at every entry), and no bias over the table; the same belief gives the
    same legs."""
    auv, optimum = scale_channel
    legs, here = optimum.legs, optimum.schedule[0]
    prior_particles = particles_of_scale(auv, None)
    post = legs.posterior(prior_particles, here)
    rows = [here, *(c for c in legs.candidates if c > here)]
    a, b = post.risk[rows], legs.risk[rows]
    finite = np.isfinite(a) & np.isfinite(b)
    assert finite.sum() > 50
    pooled = 0.5 * (a[finite] + b[finite])
    se = np.sqrt(2 * pooled * (1 - pooled) / legs.runs) + 1.0 / legs.runs
    assert np.all(np.abs(a[finite] - b[finite]) <= 5 * se)
    assert abs(np.mean(a[finite] - b[finite])) < 0.005
    assert np.all(np.isnan(post.risk[:here]))
    assert np.array_equal(legs.posterior(prior_particles, here).risk, post.risk, equal_nan=True)


def test_after_a_fix_that_says_small_scale_it_drops_fixes_and_for_a_large_scale_it_keeps_them(scale_channel):
    """Driven by hand, under a budget of 5 %: the first fix of the optimum [2, 7, 15] taken where planned. On the
    prior's legs the re-solve needs two more fixes; a belief whose particles say the scale is 1 re-solves to fewer
    fixes, one that says 4 to more, each within the budget left."""
    from w2l_mission.problems.auv.layout import ACTIVE, LOCALIZE, STATUS
    from w2l_mission.problems.auv.policies import VehicleView
    from w2l_mission.solver.interface import Outcome

    auv, optimum = scale_channel
    first = optimum.schedule[0]
    legs = replace(optimum.legs, optimism=1.0)   # the budget on the legs' own scale

    def view(progress):
        state = np.zeros(auv.state_dim)
        state[STATUS] = ACTIVE
        return VehicleView(state, True, progress)

    def after_first_fix(belief):
        policy = ReplanPolicy(legs, optimum.schedule, 0.05)
        decision = policy.decide(None, view(first))
        assert decision.action == LOCALIZE
        policy.observe(decision, Outcome(-3.0, 0.0, 0.0, False, view(first)))
        policy.decide(belief, view(first))
        return policy.resolves[-1]

    ahead = optimum.schedule[1:]
    prior = after_first_fix(None)
    assert prior["before"] == ahead and len(prior["after"]) == len(ahead) == 2
    small, large = after_first_fix(particles_of_scale(auv, 1.0)), after_first_fix(particles_of_scale(auv, 4.0))
    assert len(small["after"]) < len(ahead) < len(large["after"])
    for step in (prior, small, large):
        assert step["risk"] <= step["budget"]


def test_the_allocations_reference_is_re_planned_on_the_belief_after_a_fix(scale_channel):
    """`ReferenceAllocation` (cc-pomcp's reference) after the same first fix: a belief that says scale 1 plans
    fewer fixes than one that says 4, on the same budget; before any fix it plans on the prior's legs, its budget
    on their scale (over their optimism), as the re-planner's."""
    from w2l_mission.plan.allocation import ReferenceAllocation, schedule_from
    from w2l_mission.problems.auv.layout import ACTIVE, FIXED, STATUS
    from w2l_mission.problems.auv.policies import VehicleView

    auv, optimum = scale_channel
    first = optimum.schedule[0]

    def view(progress, fixed):
        state = np.zeros(auv.state_dim)
        state[STATUS], state[FIXED] = ACTIVE, float(fixed)
        return VehicleView(state, True, progress)

    planned = []
    for scale in (1.0, 4.0):
        allocation = ReferenceAllocation(optimum.legs)
        belief = particles_of_scale(auv, scale)
        allocation.share(belief, view(0, False), 8, 0.05)
        # the start: the prior's legs
        assert allocation.schedule == schedule_from(optimum.legs, 0, 0.05 / optimum.legs.optimism)
        allocation.share(belief, view(first, True), 8, 0.05)
        assert allocation.replanned_at == first
        planned.append(allocation.schedule)
    assert len(planned[0]) < len(planned[1])


def test_its_budget_is_on_the_legs_scale(scale_channel):
    """The legs' optimism is the optimum's certified risk over their own estimate of its schedule (at least 1), and
    the re-planner compares its tails with c_hat over it: the certified schedule's own estimate fits that budget,
    so where its fixes fall as planned it keeps them, and the legs' optimism drops none of them."""
    from w2l_mission.plan.optimal import estimated_success

    _auv, optimum = scale_channel
    legs = optimum.legs
    estimate = 1.0 - estimated_success(legs, optimum.schedule)
    assert legs.optimism == pytest.approx(max(1.0, optimum.certified.risk.p_fail / estimate))
    assert legs.optimism > 1.0            # independent legs from the decision points are optimistic in a channel
    policy = ReplanPolicy(legs, optimum.schedule, 0.1)
    assert policy.budget == pytest.approx(0.1 / legs.optimism)
    assert estimate <= policy.budget
