"""One run (Algorithm 1): the record, determinism, the paper's qualitative findings on a small ENV-TRAINING-like
grid, and parameter checking (in Python, before compiled code) through the API and the `w2l run` command."""

import json
import math

import numpy as np
import pytest

from w2l_mission.cli import main
from w2l_mission.errors import W2LError
from w2l_mission.geo.grid import LAND, NO_SURFACE, GridMap
from w2l_mission.geo.path import astar_path, direction_field
from w2l_mission.params import PlannerParams, paper_params
from w2l_mission.sim.run import RunOptions, run_once

FAST = {"simulations": 300, "particles": 300}


def fast(planner, **changes):
    return paper_params(planner).with_changes(**{**FAST, **changes})


def test_record_is_complete_and_consistent(lanes_grid):
    classes, path, direction = lanes_grid
    rec = run_once(classes, path, direction, planner="cc-pomcp", params=fast("cc-pomcp"), seed=3,
                   options=RunOptions(keep_particles=True, name="mini"))
    assert rec.outcome in ("goal", "failed", "timeout")
    assert (rec.failure_cause is None) == (rec.outcome != "failed")
    n = rec.steps
    for name in ("actions", "commands", "failed_fraction", "lam", "c_hat", "rewards", "planning_time_s", "p_lo"):
        assert len(getattr(rec, name)) == n, name
    assert rec.true_cells.shape == rec.dr_cells.shape == (n + 1, 2)
    assert tuple(rec.true_cells[0]) == tuple(path[0]) == rec.start
    assert rec.localizations == rec.actions.count("localize")
    assert rec.cumulative_collision_pct == pytest.approx(100 * sum(rec.failed_fraction))
    assert rec.total_return == pytest.approx(sum(rec.rewards))
    assert all(0.0 <= f <= 1.0 for f in rec.failed_fraction)
    assert all(lam >= 0 for lam in rec.lam) and rec.c_hat[0] == pytest.approx(0.1)
    assert len(rec.particles) == n + 1 and rec.particles[0].shape == (300, 2)
    if rec.outcome == "goal":
        assert tuple(rec.true_cells[-1]) == rec.goal
    # a localize resets dead reckoning to the true cell (exact fixes)
    for t, action in enumerate(rec.actions):
        if action == "localize" and not (rec.outcome == "failed" and t == n - 1):
            assert tuple(rec.dr_cells[t + 1]) == tuple(rec.true_cells[t + 1])
    data = json.loads(json.dumps(rec.to_json()))
    assert data["outcome"] == rec.outcome and len(data["true_cells"]) == n + 1
    assert len(data["particles"]) == n + 1


@pytest.mark.parametrize("planner", ["cc-pomcp", "m2"])
def test_same_seed_same_run(lanes_grid, planner):
    classes, path, direction = lanes_grid
    a = run_once(classes, path, direction, planner=planner, params=fast(planner), seed=42).to_json()
    b = run_once(classes, path, direction, planner=planner, params=fast(planner), seed=42).to_json()
    for record in (a, b):
        record.pop("planning_time_s")  # wall-clock, the one thing that may differ
    assert a == b


def test_different_seeds_differ(lanes_grid):
    classes, path, direction = lanes_grid
    runs = [run_once(classes, path, direction, planner="m3", params=fast("m3"), seed=s).true_cells.tolist()
            for s in range(4)]
    assert len({json.dumps(r) for r in runs}) > 1


@pytest.mark.parametrize("planner", ["m1", "m2", "m3"])
def test_static_policies_fail_by_surfacing_in_a_lane(lanes_grid, planner):
    classes, path, direction = lanes_grid
    for seed in range(3):
        rec = run_once(classes, path, direction, planner=planner, params=fast(planner), seed=seed)
        assert rec.outcome == "failed" and rec.failure_cause == "no-surface", (seed, rec.outcome)
        assert classes[tuple(rec.true_cells[-1])] == NO_SURFACE


@pytest.mark.parametrize("planner", ["cc-pomcp", "pomcp"])
def test_online_planners_never_surface_in_a_lane(lanes_grid, planner):
    classes, path, direction = lanes_grid
    for seed in range(3):
        rec = run_once(classes, path, direction, planner=planner, params=fast(planner), seed=seed)
        assert rec.failure_cause != "no-surface", seed
        surfaced = rec.localize_cells
        assert not np.any(classes[surfaced[:, 0], surfaced[:, 1]] == NO_SURFACE) if len(surfaced) else True
        assert rec.outcome != "timeout", seed


def test_cc_pomcp_localizes_where_the_belief_spreads_near_land():
    """A long corridor between two land walls with the path along its middle: without fixes the along-track
    error would eventually ground it at the corridor's bend, so CC-POMCP must surface at least once, while a
    static M1 surfaces after every move."""
    classes = np.full((9, 30), LAND, np.int8)
    classes[3:6, 0:25] = 0
    classes[3:9, 24:27] = 0
    grid = GridMap.synthetic(classes)
    path = astar_path(grid, (4, 0), (8, 25))
    direction = direction_field(classes, path)
    rec = run_once(classes, path, direction, planner="cc-pomcp", params=fast("cc-pomcp"), seed=1)
    m1 = run_once(classes, path, direction, planner="m1", params=fast("m1"), seed=1)
    assert rec.outcome == "goal" and rec.localizations >= 1
    assert m1.localizations > rec.localizations


# --- parameter checks ---------------------------------------------------------------------------------
@pytest.mark.parametrize("changes, message", [
    ({"particles": -1}, "particles"),
    ({"particles": 0}, "particles"),
    ({"simulations": -5}, "simulations"),
    ({"depth": 0}, "depth"),
    ({"gamma": 0.0}, "gamma"),
    ({"gamma": 1.5}, "gamma"),
    ({"c_hat": -0.1}, "c_hat"),
    ({"c_hat": math.nan}, "c_hat"),
    ({"kappa": -1.0}, "kappa"),
    ({"particles": 2.5}, "particles"),
])
def test_bad_params_raise_one_line_errors(lanes_grid, changes, message):
    classes, path, direction = lanes_grid
    with pytest.raises(W2LError, match=message) as info:
        run_once(classes, path, direction, planner="cc-pomcp", params=PlannerParams().with_changes(**changes))
    assert "\n" not in str(info.value)


def test_unknown_planner_and_bad_seed(lanes_grid):
    classes, path, direction = lanes_grid
    with pytest.raises(W2LError, match="unknown planner 'm9'"):
        run_once(classes, path, direction, planner="m9")
    with pytest.raises(W2LError, match="seed"):
        run_once(classes, path, direction, planner="m1", seed=-1)


@pytest.mark.parametrize("argv, message", [
    (["--planner", "bogus"], "unknown planner"),
    (["--particles", "-3"], "--particles"),
    (["--simulations", "0"], "--simulations"),
    (["--c-hat", "-1"], "--c-hat"),
    (["--seed", "abc"], "--seed"),
])
def test_cli_rejects_bad_options_in_one_line(capsys, argv, message):
    assert main(["run", "training", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_cli_runs_a_builtin_mission_as_json(capsys):
    assert main(["run", "training", "--planner", "cc-pomcp", "--seed", "5", "--simulations", "200",
                 "--particles", "200", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["planner"] == "cc-pomcp" and record["seed"] == 5 and record["scenario"] == "training"
    assert record["outcome"] in ("goal", "failed", "timeout") and record["steps"] == len(record["actions"])


def test_cli_summary(capsys):
    assert main(["run", "training", "--planner", "m1", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "m1 on training (seed 1)" in out and "cumulative collision percentage" in out


def test_gps_noise_run_keeps_dead_reckoning_on_the_fix(lanes_grid):
    from w2l_mission.params import ModelParams

    classes, path, direction = lanes_grid
    rec = run_once(classes, path, direction, planner="m3", params=fast("m3"), seed=2,
                   model=ModelParams(gps_noise_m=1.0), options=RunOptions(keep_particles=True))
    assert rec.outcome in ("goal", "failed", "timeout") and rec.localizations >= 1
    for t, action in enumerate(rec.actions[:-1]):
        if action == "localize":
            # the fix is the true cell plus noise: within a few cells of it, and the particles around it
            assert np.abs(rec.dr_cells[t + 1] - rec.true_cells[t + 1]).max() <= 5
            assert np.abs(rec.particles[t + 1] - rec.dr_cells[t + 1]).max() <= 6


def test_timeout_and_lambda_bounds_over_a_run(lanes_grid):
    from w2l_mission.solver.planner import lambda_max

    classes, path, direction = lanes_grid
    rec = run_once(classes, path, direction, planner="m2", params=fast("m2"), seed=0, max_steps=3)
    assert (rec.outcome, rec.steps, rec.failure_cause) == ("timeout", 3, None)
    # A budget the run cannot meet (1e-9; 0 itself is refused) drives lambda up to its bound; a large Slater
    # margin tau makes that small.
    params = fast("cc-pomcp", alpha=5.0, c_hat=1e-9, tau=1e4)
    rec = run_once(classes, path, direction, planner="cc-pomcp", params=params, seed=0, max_steps=15)
    bound = lambda_max(params, -103.0, 100.0)
    discounted = (1 - params.search.gamma ** params.search.depth) / (1 - params.search.gamma)
    assert bound == pytest.approx(203.0 * (discounted + 2 * params.search.depth + 1) / 1e4)
    assert all(0.0 <= lam <= bound for lam in rec.lam)
    assert max(rec.lam) == pytest.approx(bound)


def _grid_model(lanes_grid, planner, model):
    from w2l_mission.problems.auv.builders import with_route_horizon
    from w2l_mission.problems.auv.grid.builder import build_grid_model

    classes, path, direction = lanes_grid
    path = np.asarray(path, np.int64)
    return with_route_horizon(build_grid_model(classes, direction, path[-1], model, fast(planner), 1.0, path=path),
                              classes, 1.0)


def test_the_true_vehicle_is_chosen_apart_from_the_planners_model(lanes_grid):
    """As pomdp_py's Agent and Environment: the belief is the planner's model's, the steps the true vehicle's.
    m3 decides from what the vehicle knows of itself (its moves since the fix), not from the belief, so with a
    rougher true vehicle it flies the track the rough model flies on both sides, while its belief moves as
    the planner's model says."""
    from w2l_mission.params import ModelParams
    from w2l_mission.sim.run import run_model

    planner_model = _grid_model(lanes_grid, "m3", ModelParams())
    rough = _grid_model(lanes_grid, "m3", ModelParams(p_move_ok=0.5, p_overshoot=0.25, p_undershoot=0.25))
    kw = dict(planner="m3", params=fast("m3"), seed=4, max_steps=60, options=RunOptions(keep_particles=True))
    mixed = run_model(planner_model, vehicle=rough, **kw)
    rough_both = run_model(rough, **kw)
    default = run_model(planner_model, **kw)
    assert mixed.actions == rough_both.actions and np.array_equal(mixed.true_cells, rough_both.true_cells)
    assert not np.array_equal(mixed.true_cells[:len(default.true_cells)], default.true_cells[:len(mixed.true_cells)])
    assert any(not np.array_equal(a, b) for a, b in zip(mixed.particles, rough_both.particles))
    # by default the vehicle is the model itself
    same = run_model(planner_model, vehicle=planner_model, **kw).to_json()
    expected = default.to_json()
    for record in (same, expected):
        record.pop("planning_time_s")
    assert same == expected


class _Watching:
    """A policy written outside the package against `solver.interface.Policy`: it moves while it may, and
    keeps what it was shown."""

    depth = 0

    def __init__(self):
        self.shown, self.told = [], []

    def decide(self, belief, state):
        from w2l_mission.problems.auv.layout import LOCALIZE, MOVE
        from w2l_mission.solver.interface import Decision

        self.shown.append((belief.copy(), state))
        return Decision.only(MOVE if state.can_move else LOCALIZE)

    def observe(self, decision, outcome):
        self.told.append((decision.action, outcome))


def test_a_policy_sees_the_belief_and_what_the_vehicle_knows_never_its_true_position(lanes_grid):
    from w2l_mission.params import ModelParams
    from w2l_mission.problems.auv.layout import DC, DR, TC, TR
    from w2l_mission.sim.run import run_model

    policy = _Watching()
    rec = run_model(_grid_model(lanes_grid, "m1", ModelParams()), planner="watching", params=fast("m1"), seed=1,
                    max_steps=40, policy=policy)
    assert rec.steps == len(policy.shown) == len(policy.told) > 1 and rec.planner == "watching"
    for t, (belief, view) in enumerate(policy.shown):
        assert np.isnan(view.state[TR]) and np.isnan(view.state[TC])
        # the belief: the particles' cells, each with the vehicle's own dead-reckoned cell
        assert (belief[:, DR] == view.state[DR]).all() and (belief[:, DC] == view.state[DC]).all()
        assert np.isfinite(belief[:, [TR, TC]]).all()
        assert view.progress == rec.progress[t] and tuple(view.state[[DR, DC]]) == tuple(rec.dr_cells[t])
    for t, (action, outcome) in enumerate(policy.told):
        assert rec.actions[t] == ("move", "localize")[action]
        assert outcome.reward == rec.rewards[t] and outcome.expected_cost == rec.failed_fraction[t]
        assert np.isnan(outcome.state.state[TR])
        assert outcome.terminal == (t == rec.steps - 1 and rec.outcome != "timeout")
