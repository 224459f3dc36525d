"""The model contract, checked over every problem: the solver's check problems (Tiger, the CMDP references)
through `solver.interface.Problem`, and the AUV models (paper-grid, metric, metric with a learning navigator)
through `problems.auv.contract.AuvModel`, on small maps.

Every problem: the legal mask is never empty on a state an episode reaches, a rollout is bounded by its steps,
the same seed gives the same result, and a step from a terminal state is a no-op: it ends at once, pays and
costs nothing and leaves the state as it was (the AUV models' status, Tiger's open door, the CMDP's failure
position or its horizon record the end). Every episode of a check problem also reports its end within its bound.
"""

from dataclasses import replace

import numpy as np
import pytest

from w2l_mission.geo.grid import LAND, NO_SURFACE, GridMap
from w2l_mission.params import NavigationParams, default_params
from w2l_mission.problems import cmdp_reference, tiger
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.problems.auv.contract import AuvModel
from w2l_mission.problems.auv.layout import ACTIVE, FAILED, GOAL, LOCALIZE, MOVE, STATUS
from w2l_mission.scenario import scenario_from_grid
from w2l_mission.solver.interface import STATE_DTYPE
from w2l_mission.solver.search import seed_numba

# the whole budget in every look-ahead: a bare run has no optimal fixed schedule to allocate it by
PARAMS = default_params("cc-pomcp").with_changes(simulations=60, particles=60, budget_allocation="whole")


def check_problems():
    """(name, Problem, start state, the most steps an episode takes) of the solver's check problems."""
    stochastic = cmdp_reference.reference_cmdp()
    rush = cmdp_reference.deterministic_cmdp((6.0, 1.0))
    return [
        ("tiger", tiger.tiger_problem(), np.zeros(1), None),
        ("cmdp", cmdp_reference.reference_problem(stochastic), cmdp_reference.initial_state(stochastic),
         stochastic.horizon),
        ("cmdp-deterministic", cmdp_reference.reference_problem(rush), cmdp_reference.initial_state(rush),
         rush.horizon),
    ]


def small_map() -> GridMap:
    """20 x 30 cells of 50 m: land in two tongues across the way, a no-surface lane between them."""
    classes = np.zeros((20, 30), np.int8)
    classes[0:11, 8:11] = LAND
    classes[9:20, 19:22] = LAND
    band = classes[:, 13:16]
    band[band == 0] = NO_SURFACE
    classes[0, :] = classes[-1, :] = LAND
    return GridMap.synthetic(classes, name="contract", cell_size=50.0)


def auv_models():
    grid = small_map()
    ends = ((15, 2), (3, 27))
    grid_scenario = scenario_from_grid("contract", grid, *ends)
    metric = NavigationParams(model="metric", decision_spacing_m=150.0)
    out = {"paper-grid": build_auv_model(grid_scenario, PARAMS)}
    for name, nav in (("metric", metric), ("metric-learning", replace(metric, learn_from_fixes=1))):
        scenario = scenario_from_grid("contract", grid, *ends, navigation=nav, any_angle=True)
        out[name] = build_auv_model(scenario, PARAMS)
    return out


AUV = auv_models()
PROBLEMS = check_problems() + [(name, auv.problem(), auv.initial_state(None), 4 * auv.n_points + 50)
                               for name, auv in AUV.items()]


def episode(problem, start, seed: int, limit: int):
    """One episode of uniformly random legal actions from `start` (numba's stream seeded by `seed`, the
    actions by a numpy generator of the same seed): the states before each step, the steps' results, and
    whether it ended."""
    seed_numba(seed)
    rng = np.random.default_rng(seed)
    state = np.array(start, STATE_DTYPE)
    states, results = [], []
    for _ in range(limit):
        mask = int(problem.legal(state, problem.mi, problem.mf))
        states.append((state.copy(), mask))
        allowed = [a for a in range(problem.n_actions) if mask >> a & 1]
        if not allowed:
            break
        result = problem.step(state, int(rng.choice(allowed)), problem.mi, problem.mf)
        results.append(tuple(result))
        if result[3]:
            return states, results, True
    return states, results, False


@pytest.mark.parametrize("name, problem, start, bound", PROBLEMS, ids=[p[0] for p in PROBLEMS])
def test_the_legal_mask_is_never_empty_on_a_state_an_episode_reaches(name, problem, start, bound):
    every = (1 << problem.n_actions) - 1
    for seed in range(20):
        states, _results, _ended = episode(problem, start, seed, bound or 50)
        for state, mask in states:
            assert mask & every, (name, seed, state)


@pytest.mark.parametrize("name, problem, start, bound", PROBLEMS, ids=[p[0] for p in PROBLEMS])
def test_the_same_seed_gives_the_same_episode(name, problem, start, bound):
    runs = [episode(problem, start, 7, bound or 50) for _ in range(2)]
    other = episode(problem, start, 8, bound or 50)
    (states_a, results_a, _), (states_b, results_b, _) = runs
    assert results_a == results_b
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(states_a, states_b))
    if name != "cmdp-deterministic":   # a deterministic problem is meant to repeat itself on any seed
        episodes = [episode(problem, start, seed, bound or 50)[1] for seed in range(8, 16)]
        assert any(e != results_a for e in episodes) or other[1] != results_a


@pytest.mark.parametrize("name, problem, start, bound", PROBLEMS, ids=[p[0] for p in PROBLEMS])
def test_a_rollout_is_bounded_by_its_steps(name, problem, start, bound):
    scale = max(abs(problem.r_min), abs(problem.r_max))
    for steps in (0, 1, 5, 200):
        for seed in range(10):
            seed_numba(seed)
            state = np.array(start, STATE_DTYPE)
            g_r, g_c = problem.rollout(state, steps, 1.0, problem.mi, problem.mf)
            assert np.isfinite(g_r) and np.isfinite(g_c)
            assert abs(g_r) <= steps * scale + 1e-9, (name, steps, g_r)
            assert 0.0 <= g_c <= steps * problem.c_max + 1e-12, (name, steps, g_c)
            # the state the rollout leaves says how far it went: at most one decision point (one leg) a step
            if name in AUV:
                auv = AUV[name]
                assert auv.progress(state, auv.mi, auv.mf) <= auv.progress(np.array(start), auv.mi, auv.mf) + steps
                assert g_c in (0.0, 1.0), (name, g_c)   # a failure ends the run: its cost is 0 or 1
            elif name.startswith("cmdp"):
                assert state[cmdp_reference.T] <= steps


@pytest.mark.parametrize("name, problem, start, bound", [p for p in PROBLEMS if p[3] is not None and p[0] not in AUV],
                         ids=[p[0] for p in PROBLEMS if p[3] is not None and p[0] not in AUV])
def test_an_episode_of_a_check_problem_reports_its_end_within_its_bound(name, problem, start, bound):
    for seed in range(20):
        _states, results, ended = episode(problem, start, seed, bound)
        assert ended and len(results) <= bound, (name, seed)


@pytest.mark.parametrize("name, problem, start, bound", check_problems(), ids=[p[0] for p in check_problems()])
def test_a_step_from_a_check_problems_terminal_state_is_a_no_op(name, problem, start, bound):
    for seed in range(20):
        seed_numba(seed)
        rng = np.random.default_rng(seed)
        state = np.array(start, STATE_DTYPE)
        while not problem.step(state, int(rng.integers(problem.n_actions)), problem.mi, problem.mf)[3]:
            pass
        for action in range(problem.n_actions):
            before = state.copy()
            reward, cost, _observation, terminal = problem.step(state, action, problem.mi, problem.mf)
            assert (reward, cost, terminal) == (0.0, 0.0, True), (name, seed, action)
            assert np.array_equal(state, before), (name, seed, action)
            g_r, g_c = problem.rollout(state, 10, 1.0, problem.mi, problem.mf)
            assert (g_r, g_c) == (0.0, 0.0) and np.array_equal(state, before), (name, seed, action)


def test_tiger_ends_when_a_door_opens():
    for seed in range(20):
        _states, results, ended = episode(tiger.tiger_problem(), np.zeros(1), seed, 200)
        assert ended and results[-1][2] == -1   # an opened door observes nothing


# --- the AUV models, through the protocol ---------------------------------------------------------------
def protocol_members() -> list[str]:
    names = set(getattr(AuvModel, "__annotations__", {}))
    names |= {k for k, v in vars(AuvModel).items()
              if not k.startswith("_") and (callable(v) or isinstance(v, property))}
    return sorted(names)


@pytest.mark.parametrize("name", list(AUV))
def test_the_models_implement_every_member_of_the_protocol(name):
    auv = AUV[name]
    assert isinstance(auv, AuvModel)
    missing = [m for m in protocol_members() if not hasattr(auv, m)]
    assert not missing, missing
    assert len(protocol_members()) >= 30
    assert auv.kind == name.split("-learning")[0]
    assert auv.state_dim == auv.initial_state(None).shape[0] >= 6


@pytest.mark.parametrize("name", list(AUV))
def test_a_step_from_a_terminal_state_is_a_no_op(name):
    auv = AUV[name]
    seen = set()
    for seed in range(40):
        end = _last_state(auv, seed)
        if end[STATUS] == ACTIVE:
            continue
        seen.add(int(end[STATUS]))
        for action in (MOVE, LOCALIZE):
            for step in (auv.problem().step, auv.sim_step):
                before = end.copy()
                result = step(end, action, auv.mi, auv.mf)
                assert result[0] == 0.0 and result[1] == 0.0 and result[3], (name, result)
                assert np.array_equal(before, end)
            before = end.copy()
            result = auv.true_step(end, action, auv.draws(np.random.default_rng(seed)))
            assert result[:2] == (0.0, 0.0) and result[3] and np.array_equal(before, end)
    assert seen <= {GOAL, FAILED} and seen, f"{name}: no episode ended"


def _last_state(auv, seed: int) -> np.ndarray:
    """The state the `episode` of `seed` ends in (or is in after its steps)."""
    problem = auv.problem()
    seed_numba(seed)
    rng = np.random.default_rng(seed)
    state = auv.initial_state(None)
    for _ in range(4 * auv.n_points + 50):
        mask = int(problem.legal(state, problem.mi, problem.mf))
        allowed = [a for a in range(problem.n_actions) if mask >> a & 1]
        if problem.step(state, int(rng.choice(allowed)), problem.mi, problem.mf)[3]:
            break
    return state


@pytest.mark.parametrize("name", list(AUV))
def test_a_run_of_the_model_ends_within_its_max_steps_and_repeats_on_its_seed(name):
    from w2l_mission.sim.run import run_model

    auv = AUV[name]
    limit = 4 * auv.n_points + 50
    records = [run_model(auv, planner="cc-pomcp", params=PARAMS, seed=3, max_steps=limit) for _ in range(2)]
    short = run_model(auv, planner="cc-pomcp", params=PARAMS, seed=3, max_steps=3)
    assert records[0].steps <= limit and short.steps <= 3
    assert records[0].outcome in ("goal", "failed", "timeout")
    a, b = (r.to_json() for r in records)
    a.pop("planning_time_s"), b.pop("planning_time_s")
    assert a == b


@pytest.mark.parametrize("name", list(AUV))
def test_the_schedule_monte_carlo_repeats_on_its_seed_and_its_states_are_the_models(name):
    from w2l_mission.plan.schedule import estimate_risk, sample_executions

    auv = AUV[name]
    schedule = [auv.n_points // 3, 2 * auv.n_points // 3]
    risks = [estimate_risk(auv, auv.n_points, policy="contract", schedule=schedule, runs=200, seed=11)
             for _ in range(2)]
    assert risks[0].to_json() == risks[1].to_json()
    starts = auv.initial_states(5, np.random.default_rng(1))
    assert starts.shape == (5, auv.state_dim) and (starts[:, STATUS] == ACTIVE).all()
    moved = auv.fixed_at(starts, schedule[0])
    assert moved.shape == starts.shape and int(auv.progress(np.ascontiguousarray(moved[0]), auv.mi, auv.mf)) >= 0
    for execution in sample_executions(auv, auv.n_points, schedule, runs=50, seed=11):
        cells = auv.slot_cells(execution.true)
        assert cells.shape[1] == 2 and np.isfinite(cells).all()


@pytest.mark.parametrize("name", list(AUV))
def test_the_belief_operations_keep_their_shapes(name):
    auv = AUV[name]
    seed_numba(5)
    belief = auv.initial_belief(40)
    state = auv.initial_state(np.random.default_rng(5))
    roots = np.empty((40, auv.state_dim), STATE_DTYPE)
    auv.root_states(belief, state, roots)
    assert (roots[:, STATUS] == ACTIVE).all()
    assert auv.belief_cells(belief).shape == (40, 2)
    assert 0.0 <= auv.fix_risk(belief, state) <= 1.0
    failed, reached, deprived = auv.belief_move(belief, state)
    assert 0 <= failed + reached <= 40 and isinstance(bool(deprived), bool)
    cells = auv.point_cells(range(auv.n_points))
    assert cells.shape == (auv.n_points, 2)
    assert auv.mission_points(small_map(), [1])[0] == 0
    assert len(auv.path_waypoints([0, auv.n_points - 1])) == 2
    assert auv.route_length_m > 0
