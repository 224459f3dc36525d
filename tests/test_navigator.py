"""The navigator that learns (docs/DESIGN.md, "`metric`: the vehicle's navigation in metres"): its Kalman filter of the
current and the error rates, run by the metric model's own transition, converges on a constant current and is consistent
(the normalized estimation error squared within its chi-square bounds over many runs); the vehicle that applies its
estimate is safer on the same schedule; what the optimal schedule's legs assume is what one fix teaches; learning off
is the model as it was; an error scale known only as a range is drawn once per run and carried by the state
and the particles; bad settings are refused in one line."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import chi2

from w2l_mission.cli import main
from w2l_mission.geo.grid import LAND, GridMap
from w2l_mission.params import NavigationParams, paper_params
from w2l_mission.plan.pipeline import make_plan
from w2l_mission.plan.schedule import estimate_risk
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.problems.auv.layout import ACTIVE, DC, DR, GOAL, LOCALIZE, MOVE, STATUS, TC, TR
from w2l_mission.problems.auv.metric.kernels import (
    CUR_E, CUR_N, ERROR_SCALE, FIX_BINS, RATE_ALONG, RATE_CROSS, SCALED_STATE_DIM, STATE_DIM,
)
from w2l_mission.problems.auv.metric.navigator import EST_ALONG, EST_CROSS, EST_E, EST_N, covariance_of
from w2l_mission.scenario import scenario_from_grid

from test_navigation import channel, every_metres, refused_in_one_line, stt_at, write_mission

CC = paper_params("cc-pomcp")
LEARNING = NavigationParams(model="metric", learn_from_fixes=1)


def open_sea(nav: NavigationParams, rows: int = 80, cols: int = 140, cell: float = 50.0):
    """Open water 4 x 7 km with a shore only at the map's edge: a run never fails, so every fix is seen."""
    classes = np.zeros((rows, cols), np.int8)
    classes[0, :] = classes[-1, :] = LAND
    classes[:, 0] = classes[:, -1] = LAND
    grid = GridMap.synthetic(classes, name="sea", cell_size=cell)
    return scenario_from_grid("sea", grid, (rows // 2, 5), (rows // 2 - 20, cols - 6), navigation=nav)


def errors(state) -> np.ndarray:
    """The filter's error vector: truth less estimate (position, current east/north, rates along/across)."""
    return np.array([state[TR] - state[DR], state[TC] - state[DC], state[CUR_E] - state[EST_E],
                     state[CUR_N] - state[EST_N], state[RATE_ALONG] - state[EST_ALONG],
                     state[RATE_CROSS] - state[EST_CROSS]])


def fixes_every(auv, stations: int, runs: int, seed: int):
    """Runs of the vehicle (the model's true step) with a fix every `stations` stations: per fix number, the
    errors after it and the filter's covariances (each run's own: the leg after a fix starts where the fix
    put the vehicle, so its length, and the covariance, differ by a little)."""
    rng = np.random.default_rng(seed)
    found: dict[int, list] = {}
    covariance: dict[int, list] = {}
    for _run in range(runs):
        state = auv.initial_state(rng)
        moved = fixes = 0
        while state[STATUS] == ACTIVE:
            if not auv.can_move(state):
                auv.true_step(state, LOCALIZE, auv.draws(rng))
                continue
            auv.true_step(state, MOVE, auv.draws(rng))
            moved += 1
            if moved % stations == 0 and state[STATUS] == ACTIVE:
                auv.true_step(state, LOCALIZE, auv.draws(rng))
                fixes += 1
                found.setdefault(fixes, []).append(errors(state))
                covariance.setdefault(fixes, []).append(covariance_of(state))
        assert state[STATUS] == GOAL
    return {k: (np.array(v), np.array(covariance[k])) for k, v in found.items()}


@pytest.mark.parametrize("navigation", [
    {},
    {"current_correlation_time_s": 1800.0, "random_walk_m_per_sqrt_m": 0.5, "error_rates_persist": 1},
    {"velocity_reference": "ground", "current_correlation_time_s": 3000.0, "along_track_pct": 0.5,
     "error_spec": "CEP50"},
], ids=["constant current", "Gauss-Markov current, random walk, persistent rates", "DVL over ground"])
def test_the_kalman_filter_is_consistent(navigation):
    """Average NEES over 600 runs at each fix within its two-sided 99.5 % chi-square bounds (6 errors)."""
    auv = build_auv_model(open_sea(replace(LEARNING, **navigation)), CC)
    runs = 600
    seen = fixes_every(auv, 8, runs, seed=5)
    assert len(seen) >= 8
    low, high = chi2.ppf([0.0025, 0.9975], runs * 6) / runs
    for k, (x, p) in seen.items():
        nees = np.einsum("ni,nij,nj->n", x, np.linalg.inv(p), x)
        assert low <= nees.mean() <= high, (k, nees.mean(), low, high)


def test_the_estimate_of_a_constant_current_converges_over_successive_fixes():
    auv = build_auv_model(open_sea(LEARNING), CC)
    seen = fixes_every(auv, 8, 400, seed=6)
    sigma = LEARNING.current_sigma_m_s
    rms = [float(np.sqrt((x[:, 2:4] ** 2).mean())) for x, _p in seen.values()]
    predicted = [float(np.sqrt(p[:, [2, 3], [2, 3]].mean())) for _x, p in seen.values()]
    # the filter's own uncertainty falls at every fix, and the errors follow it down
    assert all(b < a for a, b in zip(predicted, predicted[1:])), predicted
    assert rms[0] < 0.5 * sigma and rms[-1] < 0.2 * sigma, rms
    assert rms[-1] < 0.5 * rms[0], rms
    for r, p in zip(rms, predicted):
        assert 0.85 < r / p < 1.15, (rms, predicted)


def test_a_current_that_ages_keeps_the_filter_from_trusting_old_fixes():
    """With a correlation time the current keeps changing, so the uncertainty levels off above zero instead
    of falling as 1 / sqrt(fixes)."""
    constant = fixes_every(build_auv_model(open_sea(LEARNING), CC), 8, 1, seed=7)
    ageing = fixes_every(build_auv_model(open_sea(replace(LEARNING, current_correlation_time_s=1200.0)), CC), 8,
                         1, seed=7)
    last = max(constant)
    sd_constant = np.sqrt(constant[last][1][0, 2, 2])
    sd_ageing = [float(np.sqrt(p[0, 2, 2])) for _x, p in ageing.values()]
    assert sd_ageing[-1] > 2 * sd_constant
    assert abs(sd_ageing[-1] - sd_ageing[-2]) < 0.05 * sd_ageing[-1]   # a steady state


def test_learning_off_is_the_model_as_it_was():
    """Learning off keeps the state of 12 slots and its draws; on, the start is the same vehicle with the
    navigator's prior after it, and the same stream draws the same true errors (common random numbers)."""
    off = build_auv_model(open_sea(NavigationParams(model="metric")), CC)
    on = build_auv_model(open_sea(LEARNING), CC)
    assert off.state_dim == STATE_DIM and not off.learns and on.learns
    a = off.initial_states(50, np.random.default_rng(3))
    b = on.initial_states(50, np.random.default_rng(3))
    assert a.shape[1] == STATE_DIM and np.array_equal(a, b[:, :STATE_DIM])
    # before the first fix nothing is learnt: the same draws move both vehicles the same way
    rng_a, rng_b = np.random.default_rng(4), np.random.default_rng(4)
    for _ in range(10):
        off.true_step(a[0], MOVE, off.draws(rng_a))
        on.true_step(b[0], MOVE, on.draws(rng_b))
    assert np.array_equal(a[0], b[0, :STATE_DIM])


def test_the_belief_after_a_fix_is_the_kalman_posterior():
    auv = build_auv_model(open_sea(LEARNING), CC)
    state = auv.initial_state(np.random.default_rng(8))
    rng = np.random.default_rng(9)
    for _ in range(12):
        auv.true_step(state, MOVE, auv.draws(rng))
    auv.true_step(state, LOCALIZE, auv.draws(rng))
    belief = auv.initial_belief(20000)
    auv.belief_fix(belief, state)
    hypotheses = belief[:, [TR, TC, CUR_E, CUR_N, RATE_ALONG, RATE_CROSS]]
    estimate = np.array([state[DR], state[DC], state[EST_E], state[EST_N], state[EST_ALONG], state[EST_CROSS]])
    p = covariance_of(state)
    sd = np.sqrt(np.diag(p))
    # sampling error of 20,000 draws: a mean within 4 of its standard errors, a covariance within 4 of its
    # (about sd_i sd_j / sqrt(n) off the diagonal, sqrt(2) times that on it)
    assert np.all(np.abs(hypotheses.mean(axis=0) - estimate) < 4 * sd / np.sqrt(len(belief)))
    assert np.all(np.abs(np.cov(hypotheses.T) - p) < 4 * np.sqrt(2.0 / len(belief)) * np.outer(sd, sd))
    assert np.array_equal(belief[:, EST_E:], np.broadcast_to(state[EST_E:], belief[:, EST_E:].shape))


def test_a_legs_start_knows_what_one_fix_there_teaches():
    """`fixed_at` (the optimal schedule's legs): the truth less the estimates is drawn from the covariance a
    first fix at that station leaves, and the pass's own fix then gives the filter's posterior."""
    auv = build_auv_model(open_sea(replace(LEARNING, error_rates_persist=1)), CC)
    index = 30
    starts = auv.fixed_at(auv.initial_states(20000, np.random.default_rng(10)), index)
    x = np.array([errors(s) for s in starts])
    posterior = auv.learnt_covariance([index])
    assert np.allclose(x[:, :2], 0.0)
    sd = np.sqrt(np.diag(posterior)[2:])
    assert np.all(np.abs(np.cov(x[:, 2:].T) - posterior[2:, 2:]) < 4 * np.sqrt(2.0 / len(x)) * np.outer(sd, sd))
    prior = auv.learnt_covariance([0])
    assert posterior[2, 2] < 0.5 * prior[2, 2]   # a fix 3 km on has learnt most of the current


def test_what_fixes_before_a_leg_teach_depends_on_the_surface_drift():
    """Without drift on the surface every extra fix is one more measurement of the same errors (up to the
    surface time it adds, which moves what the later fixes measure a little), so the covariance after more
    fixes is not wider (the difference is positive semi-definite to a part in 10^4) and one fix after the
    start, what the optimal schedule's legs assume by default, is about the least a schedule with a fix
    there knows. The wind's drift adds noise at every surfacing: with persistent rates eight fixes then teach less
    than three (docs/DESIGN.md, "`metric`: the vehicle's navigation in metres"). `fixed_at` takes a known history where
    a caller has one."""
    histories = ([40], [25, 40], [10, 25, 40], [5, 10, 15, 20, 25, 30, 35, 40])
    calm = build_auv_model(open_sea(replace(LEARNING, error_rates_persist=1, surface_drift_sigma_m_s=0.0)), CC)
    covariances = [calm.learnt_covariance(h)[2:, 2:] for h in histories]
    for wider, narrower in zip(covariances, covariances[1:]):
        assert np.linalg.eigvalsh(wider - narrower).min() > -1e-4 * np.abs(wider).max()
        assert np.trace(narrower) < np.trace(wider)
    windy = build_auv_model(open_sea(replace(LEARNING, error_rates_persist=1)), CC)
    eight, three = (np.trace(windy.learnt_covariance(histories[k])[2:, 2:]) for k in (3, 2))
    assert eight > three
    starts = windy.fixed_at(windy.initial_states(20000, np.random.default_rng(15)), 40, earlier=[10, 25])
    x = np.array([errors(s) for s in starts])[:, 2:]
    expected = windy.learnt_covariance(histories[2])[2:, 2:]
    sd = np.sqrt(np.diag(expected))
    assert np.all(np.abs(np.cov(x.T) - expected) < 4 * np.sqrt(2.0 / len(x)) * np.outer(sd, sd))


def test_a_vehicle_that_applies_its_estimate_is_safer_on_the_same_schedule():
    """St. Thomas with a fix about every 1 km: the same executions (common random numbers), learning off and
    on. The current's error is most of the risk; learnt at the first fix, it is mostly gone after it."""
    off = build_auv_model(stt_at(50.0), CC)
    on = build_auv_model(stt_at(50.0, learn_from_fixes=True), CC)
    schedule = every_metres(off, 1000.0)
    risk = {name: estimate_risk(auv, auv.n_stations, policy="every 1 km", schedule=schedule, runs=2000, seed=3)
            for name, auv in (("off", off), ("on", on))}
    assert risk["on"].p_fail_ci95[1] < risk["off"].p_fail_ci95[0], (risk["on"].p_fail, risk["off"].p_fail)
    assert risk["on"].p_fail < 0.5 * risk["off"].p_fail


@pytest.mark.parametrize("navigation, fragments", [
    ("current_correlation_time_s = 0.0", ["vehicle.navigation.current_correlation_time_s", "> 0", "got 0"]),
    ("current_correlation_time_s = -600.0", ["vehicle.navigation.current_correlation_time_s", "> 0", "got -600"]),
    ('learn_from_fixes = "yes"', ["vehicle.navigation.learn_from_fixes", "true or false"]),
    ("error_rates_persist = 2", ["vehicle.navigation.error_rates_persist", "true or false"]),
])
def test_bad_learning_settings_give_one_line_and_exit_2(tmp_path, capsys, navigation, fragments):
    refused_in_one_line(tmp_path, capsys, navigation, fragments)


def test_a_constant_current_may_be_written_inf(tmp_path):
    mission = write_mission(tmp_path, "current_correlation_time_s = inf\nlearn_from_fixes = true")
    assert main(["grid", str(mission), "-o", str(tmp_path / "out")]) == 0


# --- an error scale known only as a range ----------------------------------------------------------------


def test_an_error_scale_known_as_a_range_is_drawn_once_per_run_and_carried():
    """Each run draws its factor on the % errors uniformly from the range, after the errors' normals (the same
    seed draws the same normals as without the range); every fix draws the rates anew with the run's own
    factor, and the belief's particles carry one each."""
    plain = build_auv_model(open_sea(NavigationParams(model="metric")), CC)
    ranged = build_auv_model(open_sea(NavigationParams(model="metric", error_scale_range=(0.5, 2.0))), CC)
    a = plain.initial_states(4000, np.random.default_rng(12))
    b = ranged.initial_states(4000, np.random.default_rng(12))
    scale = b[:, ERROR_SCALE]
    assert scale.min() >= 0.5 and scale.max() <= 2.0 and abs(scale.mean() - 1.25) < 0.03
    assert np.allclose(b[:, RATE_ALONG], a[:, RATE_ALONG] * scale)
    # a fix draws the next rates with the run's factor: rate / (sigma * factor) is standard normal
    sigma = LEARNING.along_track_pct / 100.0
    rng = np.random.default_rng(13)
    z = []
    for state in b[:2000]:
        ranged.true_step(state, MOVE, ranged.draws(rng))
        ranged.true_step(state, LOCALIZE, ranged.draws(rng))
        z.append(state[RATE_ALONG] / (sigma * state[ERROR_SCALE]))
    assert abs(np.std(z) - 1.0) < 0.05
    belief = ranged.initial_belief(2000)
    assert belief.shape[1] == SCALED_STATE_DIM and 0.5 <= belief[:, ERROR_SCALE].min()
    vehicle = ranged.initial_state(None)
    ranged.belief_move(belief, vehicle)
    ranged.true_step(vehicle, MOVE, ranged.nominal_draws())
    ranged.true_step(vehicle, LOCALIZE, ranged.nominal_draws())
    ranged.belief_fix(belief, vehicle)
    assert belief[:, ERROR_SCALE].std() > 0.3   # each particle keeps its own scale: one short leg tells little
    scaled_rates = belief[:, RATE_ALONG] / (sigma * belief[:, ERROR_SCALE])
    assert abs(np.std(scaled_rates) - 1.0) < 0.06


def _fly_and_fix(auv, legs: int, seed: int, particles: int):
    """The vehicle flies `legs` legs from the start and takes a fix, the belief following it; (vehicle, belief)."""
    rng = np.random.default_rng(seed)
    vehicle = auv.initial_state(rng)
    belief = auv.initial_belief(particles)
    for _ in range(legs):
        auv.belief_move(belief, vehicle)
        auv.true_step(vehicle, MOVE, auv.draws(rng))
    auv.true_step(vehicle, LOCALIZE, auv.draws(rng))
    auv.belief_fix(belief, vehicle)
    return vehicle, belief


def test_a_weighed_fix_on_a_linear_gaussian_case_is_the_kalman_posterior():
    """A scale known exactly ([2, 2]) keeps the errors linear-Gaussian, so the learning navigator's Kalman
    posterior is the exact posterior; the belief's weighed, resampled and shrunk particles (`weigh_fix`, which
    knows nothing of the filter) must match it: the position and the current, mean and covariance."""
    auv = build_auv_model(open_sea(replace(LEARNING, error_scale_range=(2.0, 2.0))), CC)
    np.random.seed(21)
    vehicle, belief = _fly_and_fix(auv, legs=3, seed=20, particles=40000)
    slots = [TR, TC, CUR_E, CUR_N]
    hypotheses = belief[:, slots]
    estimate = np.array([vehicle[DR], vehicle[DC], vehicle[EST_E], vehicle[EST_N]])
    p = covariance_of(vehicle)[:4, :4]
    sd = np.sqrt(np.diag(p))
    distinct = len(np.unique(belief[:, CUR_E]))
    assert distinct == len(belief)   # the shrinkage parts every copy
    # the weights leave fewer effective draws than particles: a loose but failing-where-wrong tolerance
    assert np.all(np.abs(hypotheses.mean(axis=0) - estimate) < 0.1 * sd), (hypotheses.mean(axis=0), estimate)
    ratio = np.sqrt(np.diag(np.cov(hypotheses.T))) / sd
    assert np.all(np.abs(ratio - 1.0) < 0.08), ratio
    correlation = np.corrcoef(hypotheses.T)
    kalman = p / np.outer(sd, sd)
    assert np.all(np.abs(correlation - kalman) < 0.08), (correlation, kalman)
    # the prior was wider: the fix taught the current
    assert np.all(np.sqrt(np.diag(p))[2:] < 0.9 * LEARNING.current_sigma_m_s)


def test_a_scale_range_of_one_value_is_that_many_times_the_errors():
    """[2, 2] is the vehicle with twice the % errors: the same executions fail the same way."""
    base = NavigationParams(model="metric")
    twice = build_auv_model(open_sea(replace(base, along_track_pct=4.0, cross_track_pct=4.0)), CC)
    ranged = build_auv_model(open_sea(replace(base, error_scale_range=(2.0, 2.0))), CC)
    assert not build_auv_model(open_sea(base), CC).state_dim > STATE_DIM
    for auv in (twice, ranged):
        auv_risk = estimate_risk(auv, auv.n_stations, policy="never", schedule=[], runs=500, seed=14)
        if auv is twice:
            expected = auv_risk
    assert auv_risk.failures == expected.failures and auv_risk.p_fail > 0.0


@pytest.mark.parametrize("navigation, fragments", [
    ("error_scale_range = [4.0, 1.0]", ["vehicle.navigation.error_scale_range", "low end 4 exceeds the high end 1"]),
    ("error_scale_range = 2.0", ["vehicle.navigation.error_scale_range", "[low, high]"]),
    ("error_scale_range = [1.0, -2.0]", ["vehicle.navigation.error_scale_range[1] (high)", "got -2"]),
])
def test_bad_scale_ranges_give_one_line_and_exit_2(tmp_path, capsys, navigation, fragments):
    refused_in_one_line(tmp_path, capsys, navigation, fragments)


def test_with_learning_the_optimal_schedule_of_st_thomas_needs_fewer_fixes():
    """`w2l plan stt --planner optimal`: 4 fixes without learning (its report's optimum), fewer with it, each
    certified within the budget on the full Monte-Carlo."""
    fixes = {}
    for name, navigation in (("off", {}), ("on", {"learn_from_fixes": True})):
        result = make_plan(stt_at(50.0, **navigation), planner="optimal", seed=0, runs=1000, keep_particles=False)
        assert result.optimum.certified.verdict == "within"
        fixes[name] = len(result.optimum.schedule)
    assert fixes["on"] < fixes["off"] <= 4, fixes   # 4: the optimum before learning and the any-angle route


# --- what a fix shows: the tree's observation and the online policy ---------------------------------------


def test_a_fix_that_can_teach_is_observed_as_its_innovations_bin():
    """Where the scale is a range, a fix's observation is the bin of its normalized innovation: about equally
    likely bins at the range's root mean square scale, low bins for a small scale, high for a large one (what
    lets the tree's children after a fix hold different plans). Without a range a fix is one symbol."""
    nav = NavigationParams(model="metric", velocity_reference="ground", along_track_pct=1.0, cross_track_pct=1.0)
    ranged = build_auv_model(open_sea(replace(nav, error_scale_range=(1.0, 4.0))), CC)
    plain = build_auv_model(open_sea(nav), CC)
    rms = np.sqrt((1.0 + 4.0 + 16.0) / 3.0)
    counts = {}
    for scale in (1.0, rms, 4.0):
        rng = np.random.default_rng(30)
        states = ranged.initial_states(3000, rng)
        seen = np.zeros(FIX_BINS, np.int64)
        for state in states:
            state[ERROR_SCALE] = scale
            state[RATE_ALONG], state[RATE_CROSS] = rng.standard_normal(2) * 0.01 * scale
            for _ in range(8):
                ranged.true_step(state, MOVE, ranged.draws(rng))
            seen[ranged.true_step(state, LOCALIZE, ranged.draws(rng))[2]] += 1
        counts[scale] = seen / len(states)
    assert np.all(np.abs(counts[rms] - 1.0 / FIX_BINS) < 0.05), counts[rms]
    assert counts[1.0][0] > 0.7 and counts[4.0][-1] > 0.5, counts
    state = plain.initial_state(np.random.default_rng(31))
    plain.true_step(state, MOVE, plain.nominal_draws())
    assert plain.true_step(state, LOCALIZE, plain.draws(np.random.default_rng(32)))[2] == 0


def test_what_a_fix_revealed_changes_the_online_policys_next_fixes():
    """The planner knows the cross-track drift only as [1, 4] x 1 %, in a 150 m channel 6 km long; the same
    seeds flown by a vehicle whose scale is 1 and by one whose scale is 4 take their first fix at the same
    station (nothing told them apart before it), and after it the small revealed error calls for its next fix
    later than the large one, and for fewer fixes. Without weighing the fix both would fly the same decisions."""
    from w2l_mission.sim.run import default_max_steps, run_model

    nav = NavigationParams(model="metric", velocity_reference="ground", along_track_pct=1.0, cross_track_pct=1.0)
    scene = channel(replace(nav, error_scale_range=(1.0, 4.0)), width_cells=3, length_cells=120)
    planner = build_auv_model(scene, CC)
    fixes = {}
    for name, scale in (("small", (1.0, 1.01)), ("large", (3.95, 4.0))):
        vehicle = build_auv_model(channel(replace(nav, error_scale_range=scale), width_cells=3, length_cells=120), CC)
        runs = [run_model(planner, planner="cc-pomcp", params=CC, seed=seed, vehicle=vehicle,
                          max_steps=default_max_steps(planner.n_points, scene.model)) for seed in range(6)]
        fixes[name] = [[k for k, a in enumerate(r.actions) if a == "localize"] for r in runs]
    pairs = [(a, b) for a, b in zip(fixes["small"], fixes["large"]) if len(a) >= 2 and len(b) >= 2]
    assert len(pairs) >= 3, fixes
    assert all(a[0] == b[0] for a, b in pairs), fixes
    assert np.mean([a[1] - a[0] for a, _ in pairs]) > 1.3 * np.mean([b[1] - b[0] for _, b in pairs]), fixes
    assert np.mean([len(a) for a, _ in pairs]) + 1.5 <= np.mean([len(b) for _, b in pairs]), fixes


# --- a current forecast that may be wrong in kind ---------------------------------------------------------

FLOOD_OR_EBB = ((0.15, 0.0, 0.7), (-0.15, 0.0, 0.3))


def test_a_current_that_may_be_flood_or_ebb_is_drawn_by_weight_and_a_fix_tells_which():
    """Each run's current is one of the forecasts, drawn by weight, plus its error; the belief starts with the
    mixture and, after one fix, puts nearly all its particles on the vehicle's own kind; the tree sees which
    side of the mixture's mean the fix fell on."""
    nav = NavigationParams(model="metric", current_sigma_m_s=0.02, current_mixture=FLOOD_OR_EBB)
    auv = build_auv_model(open_sea(nav), CC)
    states = auv.initial_states(4000, np.random.default_rng(40))
    east = states[:, CUR_E] + 0.15 * 0.7 - 0.15 * 0.3   # the mean forecast is the constant one
    assert abs(np.mean(east > 0.0) - 0.7) < 0.03 and abs(np.std(east[east > 0.0]) - 0.02) < 0.002
    right = 0
    sides = []
    for seed in range(12):
        np.random.seed(seed)
        vehicle, belief = _fly_and_fix(auv, legs=5, seed=100 + seed, particles=1000)
        flood = vehicle[CUR_E] > 0.0
        right += np.mean((belief[:, CUR_E] > 0.0) == flood) > 0.95
    assert right >= 11
    for seed, flood in ((1, True), (2, False)):
        state = auv.initial_state(None)
        state[CUR_E] = 0.09 if flood else -0.21   # flood and ebb about the mean forecast of 0.06 m/s
        rng = np.random.default_rng(seed)
        for _ in range(5):
            auv.true_step(state, MOVE, auv.draws(rng))
        sides.append(auv.true_step(state, LOCALIZE, auv.draws(rng))[2] >= FIX_BINS)
    assert sides[0] != sides[1]


@pytest.mark.parametrize("navigation, fragments", [
    ("current_mixture = [{ east_m_s = 0.2, weight = 0.6 }, { east_m_s = -0.2, weight = 0.3 }]",
     ["vehicle.navigation.current_mixture[*].weight", "must sum to 1", "0.6 + 0.3 = 0.9"]),
    ("current_mixture = [{ east_m_s = 0.2, weight = 1.0 }]", ["vehicle.navigation.current_mixture", "2 to 4"]),
    ("current_east_m_s = 0.1\ncurrent_mixture = [{ east_m_s = 0.2, weight = 0.5 }, { weight = 0.5 }]",
     ["vehicle.navigation.current_mixture", "remove current_east_m_s"]),
    ("current_mixture = [{ east_m_s = 0.2, weight = 0.5 }, { eest_m_s = 0.1, weight = 0.5 }]",
     ["vehicle.navigation.current_mixture[1]", "eest_m_s"]),
])
def test_bad_current_mixtures_give_one_line_and_exit_2(tmp_path, capsys, navigation, fragments):
    refused_in_one_line(tmp_path, capsys, navigation, fragments)


def test_a_mission_may_give_a_current_mixture(tmp_path):
    mission = write_mission(tmp_path, "current_mixture = [{ east_m_s = 0.1, weight = 0.5 }, "
                                      "{ east_m_s = -0.1, weight = 0.5 }]\nlearn_from_fixes = true")
    assert main(["grid", str(mission), "-o", str(tmp_path / "out")]) == 0
