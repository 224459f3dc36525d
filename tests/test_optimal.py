"""The optimal fixed schedule against brute force, the certified risk, and the repair of a schedule over budget
(docs/DESIGN.md, "The optimal fixed schedule")."""

import itertools
import json
import math

import numpy as np
import pytest

from test_navigation import channel
from test_schedule import corner_grid, exact_failure_probability
from w2l_mission.cli import main
from w2l_mission.errors import NoSchedule
from w2l_mission.params import NavigationParams, paper_params
from w2l_mission.plan import optimal, pipeline
from w2l_mission.plan.optimal import (
    OVER, UNDECIDED, WITHIN, LegRisks, certify, estimated_success, find_optimum, leg_risks, optimal_schedules,
)
from w2l_mission.plan.pipeline import Certifier, make_plan, tighten
from w2l_mission.plan.schedule import estimate_risk
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.scenario import scenario_from_grid

CC = paper_params("cc-pomcp")


@pytest.fixture(scope="module")
def corner():
    """The paper-grid L-shaped channel of test_schedule, whose failure probability is computed exactly."""
    grid, path, _direction = corner_grid()
    scenario = scenario_from_grid("corner", grid, tuple(path[0]), tuple(path[-1]))
    return scenario, build_auv_model(scenario, CC)


@pytest.fixture(scope="module")
def metric_channel():
    """A 700 m channel 100 m wide in the metric model, with a large cross-track error: 8 stations, 6 of them
    fix candidates, so brute force over all 64 subsets is quick."""
    nav = NavigationParams(model="metric", velocity_reference="ground", along_track_pct=2.0, cross_track_pct=6.0)
    scenario = channel(nav, width_cells=2, length_cells=14, cell=50.0)
    auv = build_auv_model(scenario, CC)
    assert auv.kind == "metric" and auv.n_stations == 8
    return scenario, auv


def test_the_dp_is_the_best_subset_for_its_leg_risks():
    """The DP against brute force over every subset of candidates, on made-up leg risks."""
    rng = np.random.default_rng(4)
    n = 9
    risk = np.full((n, n), np.nan)
    for i in range(n):
        for j in range(i + 1, n):
            risk[i, j] = 1 - np.exp(-rng.uniform(0.01, 0.05) * (j - i) ** 1.5)   # longer legs riskier
    candidates = [1, 2, 4, 5, 6, 7]        # 3 left out: as a no-surface point would be
    legs = LegRisks(risk=risk, candidates=candidates, runs=1, seed=0)
    dp = optimal_schedules(legs)
    assert len(dp) == len(candidates) + 1
    for k, (schedule, p) in enumerate(dp):
        assert len(schedule) == k and set(schedule) <= set(candidates) and schedule == sorted(schedule)
        best = max(itertools.combinations(candidates, k), key=lambda s: estimated_success(legs, s))
        assert estimated_success(legs, schedule) == pytest.approx(estimated_success(legs, best), rel=1e-12)
        assert p == pytest.approx(1 - estimated_success(legs, schedule), rel=1e-12)


def test_the_dp_stopped_past_the_budget_is_the_full_dp_up_to_there():
    """Stopping `beyond` fixes past the first k within the budget keeps every schedule before it as the full
    DP's; without a k within the budget it is the full DP."""
    rng = np.random.default_rng(7)
    n = 40
    risk = np.full((n, n), np.nan)
    for i in range(n):
        for j in range(i + 1, n):
            risk[i, j] = 1 - np.exp(-rng.uniform(0.002, 0.01) * (j - i) ** 1.5)
    legs = LegRisks(risk=risk, candidates=list(range(1, n - 1)), runs=1, seed=0)
    full = optimal_schedules(legs)
    for budget in (0.3, 0.2, 0.18):
        first = next(k for k, (_s, p) in enumerate(full) if p <= budget)
        stopped = optimal_schedules(legs, budget=budget, beyond=3)
        assert len(stopped) == first + 4 < len(full)
        assert stopped == full[:len(stopped)]
    assert optimal_schedules(legs, budget=-1.0, beyond=3) == full


@pytest.mark.parametrize("c_hat", [0.13, 0.2])
def test_the_optimum_matches_brute_force_on_the_exact_paper_grid_risk(corner, c_hat):
    """Every subset of the fix points, scored by the exact forward propagation of test_schedule: the optimum
    has the fewest fixes of any subset within the budget, and nearly the least risk for that count."""
    scenario, auv = corner
    n = len(scenario.path)
    optimum = find_optimum(scenario, auv, n, c_hat, runs=2000, max_runs=64_000, seed=5)
    candidates = optimum.legs.candidates

    def exact(s):
        return exact_failure_probability(scenario.grid.classes, scenario.path, scenario.direction, list(s))[0]

    best = {}
    for k in range(len(candidates) + 1):   # up to the fewest fixes within the budget: the propagation is slow
        best[k] = min(exact(s) for s in itertools.combinations(candidates, k))
        if best[k] <= c_hat:
            break
    fewest = k
    assert optimum.fixes == fewest, (optimum.tried, best)
    assert exact(optimum.schedule) <= c_hat
    assert exact(optimum.schedule) <= best[fewest] + 0.01
    assert optimum.certified.verdict == WITHIN and optimum.certified.risk.p_fail_ci95[1] <= c_hat


@pytest.mark.parametrize("c_hat", [0.13, 0.2])
def test_the_optimum_matches_brute_force_in_the_metric_model(metric_channel, c_hat):
    """Brute force over every subset of stations with the full Monte-Carlo (8,000 executions, one seed)."""
    scenario, auv = metric_channel
    n = auv.n_stations
    optimum = find_optimum(scenario, auv, n, c_hat, runs=2000, max_runs=64_000, seed=2)
    candidates = optimum.legs.candidates
    assert candidates == list(range(1, n - 1))

    def mc(s):
        return estimate_risk(auv, n, policy="brute", schedule=list(s), runs=8000, seed=9).p_fail

    scores = {s: mc(s) for k in range(len(candidates) + 1) for s in itertools.combinations(candidates, k)}
    best = {k: min(p for s, p in scores.items() if len(s) == k) for k in range(len(candidates) + 1)}
    fewest = min(k for k, p in best.items() if p <= c_hat)
    # the budgets are chosen off the knife's edge: the fewest count's best is clearly in, one fewer clearly out
    assert best[fewest] < c_hat - 0.02 and best[fewest - 1] > c_hat + 0.02, best
    assert optimum.fixes == fewest, (optimum.tried, best)
    assert scores[tuple(optimum.schedule)] <= best[fewest] + 0.015


def test_leg_risks_start_after_a_fix_and_grow_with_the_leg(metric_channel):
    scenario, auv = metric_channel
    legs = leg_risks(scenario, auv, auv.n_stations, runs=2000, seed=1)
    risk = legs.risk
    assert np.isnan(risk[3, 2]) and np.isnan(risk[3, 3])
    for i in [0, *legs.candidates]:
        row = risk[i, i + 1:]
        assert np.all((row >= 0) & (row <= 1))
        # a longer leg from the same fix fails at least as often, up to the noise of the surfacing probes
        assert np.all(np.diff(row[:-1]) >= -0.02), (i, row)
    # the whole mission without a fix, from the leg pass, agrees with the full Monte-Carlo
    never = estimate_risk(auv, auv.n_stations, policy="never", schedule=[], runs=4000, seed=3)
    assert abs(risk[0, -1] - never.p_fail) <= 4 * math.sqrt(never.p_fail * (1 - never.p_fail) / 2000)


def test_a_refinement_trial_stops_counting_where_it_cannot_beat_the_best(metric_channel):
    """`_segment_failures` with a limit counts as without one, up to the limit: below it the count is exact,
    so a trial cut there decides `trial < best` as the full count does."""
    _scenario, auv = metric_channel
    simulator, starts = optimal.simulator_of(auv), optimal._start_states(auv, 2000, 3)
    schedule = np.array([3], np.int64)

    def count(limit):
        segment = optimal.Segment(1, 10_000, 3, 0, limit)
        return int(optimal._segment(simulator, starts, schedule, segment))

    exact = count(optimal.NO_LIMIT)
    assert exact > 2
    for limit in (0, 1, exact // 2, exact, exact + 1):
        assert count(limit) == min(exact, limit)


def _refined_one_trial_at_a_time(auv, n, schedule, candidates, *, runs, seed, window):
    """`refine`'s moves as first written: every trial flown afresh, one after the other, each counted up to
    the best so far."""
    simulator, from_start = optimal.simulator_of(auv), optimal._start_states(auv, runs, seed)
    max_steps = optimal.step_limit(n, 0)

    def count(start, fixes, stop_after, limit):
        starts = from_start if start == 0 else np.ascontiguousarray(auv.fixed_at(from_start, start))
        segment = optimal.Segment(stop_after, max_steps, seed, int(start > 0), limit)
        return min(int(optimal._segment(simulator, starts, np.array(fixes, np.int64), segment)), limit)

    schedule = sorted(schedule)
    for _ in range(4):
        changed = False
        for here in list(schedule):
            rest = [x for x in schedule if x != here]
            start = max([x for x in rest if x < here - window], default=0)
            after = [x for x in rest if x > here + window]
            inside = [x for x in rest if start < x <= (after[0] if after else n)]

            def trial(c, limit):
                fixes = sorted([*inside, c])
                return count(start, fixes, fixes.index(after[0]) if after else len(fixes), limit)

            best = trial(here, optimal.NO_LIMIT)
            for c in range(here - window, here + window + 1):
                if c != here and c in candidates and c not in rest and trial(c, best) < best:
                    schedule, best, changed = sorted([*rest, c]), trial(c, best), True
        if not changed:
            break
    return schedule


def test_the_refinement_is_the_same_with_its_counts_shared_and_flown_side_by_side(metric_channel):
    """`refine` with one `SegmentCounts` for several schedules (as `find_optimum` refines every k it tries),
    flown on threads, moves every fix as the refinement that flies each trial afresh, one at a time, counted
    up to the best so far: a count is seeded and kept only where it is exact, and a fix's moves counted at once
    up to its own count pick the move counted one by one picks."""
    from concurrent.futures import ThreadPoolExecutor

    scenario, auv = metric_channel
    n = auv.n_stations
    candidates = optimal.fix_candidates(scenario, auv, n)
    starts = [[1], [6], [2, 6], [1, 3], [3, 5], [1, 4, 6]]
    expected = [_refined_one_trial_at_a_time(auv, n, s, candidates, runs=500, seed=4, window=2) for s in starts]
    assert expected != starts   # some fix moves: the comparison says something
    assert [optimal.refine(auv, n, s, candidates, runs=500, seed=4, window=2) for s in starts] == expected
    with ThreadPoolExecutor(4) as pool:
        counts = optimal.SegmentCounts(auv, n, runs=500, seed=4, pool=pool)
        shared = [optimal.refine(auv, n, s, candidates, runs=500, seed=4, window=2, counts=counts) for s in starts]
    assert shared == expected


def test_certification_doubles_the_executions_until_decided(corner):
    scenario, auv = corner
    n = len(scenario.path)
    p = estimate_risk(auv, n, policy="x", schedule=[5], runs=64_000, seed=1).p_fail
    within = certify(auv, n, [5], p + 0.05, policy="x", runs=500, max_runs=64_000, seed=1)
    assert within.verdict == WITHIN and within.risk.p_fail_ci95[1] <= p + 0.05
    over = certify(auv, n, [5], p - 0.05, policy="x", runs=500, max_runs=64_000, seed=1)
    assert over.verdict == OVER and over.risk.p_fail_ci95[0] > p - 0.05
    # the budget at the true value: no number of executions decides it, the maximum is reached
    undecided = certify(auv, n, [5], p, policy="x", runs=500, max_runs=4000, seed=1)
    assert undecided.verdict == UNDECIDED and undecided.runs_tried == [500, 1000, 2000, 4000]
    assert "still contains the budget" in undecided.why and "--max-runs" in undecided.why
    # doubling only adds executions: the first 500 of 1000 are the 500 estimate's
    a = estimate_risk(auv, n, policy="x", schedule=[5], runs=500, seed=1)
    b = estimate_risk(auv, n, policy="x", schedule=[5], runs=1000, seed=1)
    assert b.failures >= a.failures


def test_a_schedule_over_budget_is_repaired_not_exported(corner):
    scenario, auv = corner
    n = len(scenario.path)
    optimum = find_optimum(scenario, auv, n, 0.13, runs=2000, max_runs=64_000, seed=5)
    certifier = Certifier(auv, n, 0.13, runs=2000, max_runs=64_000, seed=5, max_steps=0)
    schedule, cert, repair = tighten(certifier, "test", [], optimum)
    assert repair["planned_risk"]["verdict"] == OVER and repair["actions"]
    assert all(a.startswith("added a fix") for a in repair["actions"])
    assert cert.verdict == WITHIN and cert.risk.p_fail_ci95[1] <= 0.13
    assert len(schedule) <= optimum.fixes + 1 and schedule
    # one within the budget with more fixes than the optimum + 1 is pruned to it, still within
    many, cert, repair = tighten(certifier, "test", [1, 2, 5, 6], optimum)
    assert optimum.fixes == 2 and repair["planned_risk"]["verdict"] == WITHIN
    assert len(many) <= optimum.fixes + 1 and cert.verdict == WITHIN and repair["actions"]
    # one over it with more than the optimum + 1 (a fix at every candidate, each surfacing a risk of its own) is
    # left as planned, not flown to the budget and back, and the optimum is exported in its place
    every, cert, repair = tighten(certifier, "test", optimum.legs.candidates, optimum)
    assert every == optimum.legs.candidates and cert.verdict == OVER and not repair["actions"]
    assert repair["note"].startswith("not repaired: over the budget with 8 fixes")
    exported, exported_cert, export = pipeline.best_certified(certifier, "test", every, cert, optimum)
    assert exported == optimum.schedule and exported_cert.verdict == WITHIN and export["source"] == "optimum"


def test_make_plan_repairs_an_over_budget_schedule_and_the_report_says_so(tmp_path, monkeypatch):
    """CC-POMCP's schedule replaced by no fix at all (88 % on St. Thomas): what is exported is certified
    within the budget, and report.json says what was done."""
    monkeypatch.setattr(pipeline, "schedule_from_record", lambda record: [])
    out = tmp_path / "repaired"
    assert main(["plan", "stt", "-o", str(out), "--runs", "300", "--simulations", "100", "--particles", "100",
                 "--rerun", "none", "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["repair"]["planned"] == [] and report["repair"]["planned_risk"]["verdict"] == OVER
    assert report["repair"]["actions"] and report["schedule"]["decision_points"]
    cert = report["certification"]
    assert cert["verdict"] == "within" and cert["p_fail_ci95"][1] <= report["budget"]["c_hat"]
    assert report["budget"]["within"] is True
    assert len(report["schedule"]["decision_points"]) <= report["optimum"]["fixes"] + 1
    md = (out / "report.md").read_text()
    assert "Repair of the planner's schedule" in md and "added a fix" in md


def test_the_optimal_planner_writes_its_schedule_and_report(tmp_path, capsys):
    out = tmp_path / "optimal"
    assert main(["plan", "stt", "-o", str(out), "--planner", "optimal", "--runs", "300", "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["planner"]["name"] == "optimal" and report["planner"]["nominal_run"] is None
    assert report["schedule"]["decision_points"] == report["optimum"]["schedule"]
    assert report["optimum"]["certified"]["verdict"] == "within"
    for key in ("verdict", "p_fail_ci95", "runs", "runs_tried", "max_runs"):
        assert key in report["certification"]
    curve = report["optimum"]["curve"]
    assert [row["fixes"] for row in curve] == list(range(len(curve))) and curve[0]["schedule"] == []
    assert report["reference"].startswith(f"exported (optimum): {report['optimum']['fixes']} fixes, P = ")
    assert not (out / "review.rrd").exists() and (out / "tradeoff.png").stat().st_size > 0
    md = (out / "report.md").read_text()
    assert "optimum for this budget" in md and "## Trade-off" in md and "| optimum" in md
    assert "optimum for this budget" in capsys.readouterr().out


def test_no_schedule_within_the_budget_is_one_clear_error(corner):
    scenario, _auv = corner
    params = paper_params("cc-pomcp")

    with pytest.raises(NoSchedule, match="optimal: no fixed schedule .* certifies within the budget c_hat = 0.001"):
        make_plan(scenario, planner="optimal", runs=500, params=params.with_changes(c_hat=0.001), max_runs=4000)
