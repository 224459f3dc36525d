"""The re-planning baseline (docs/DESIGN.md, "The re-planning baseline"): the optimal fixed schedule solved again
after every fix with the budget left."""

import itertools
import math

import numpy as np
import pytest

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
