"""One run: the paper's Algorithm 1 (docs/DESIGN.md §4).

While not terminal: the high-level planner picks move or localize from the belief; move: the LLP's command
from the direction field, the true vehicle moves (its own random stream), the belief is propagated; localize:
the fix, the belief and the dead-reckoned cell reset to it. Every step is recorded in a `RunRecord`.

Random streams: the seed is split by numpy's SeedSequence into one stream for compiled code (the planner's
simulations and the particle filter, via numba's generator) and one for the true vehicle (a numpy
Generator). The true vehicle's draws therefore do not depend on how many simulations the planner ran, and
two planners given the same seed face the same sequence of motion noise (common random numbers).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from w2l_mission.errors import check_whole, input_error
from w2l_mission.outputs import to_json_value
from w2l_mission.params import ONLINE_PLANNERS, PLANNERS, STATIC_PLANNERS, ModelParams, PlannerParams, default_params
from w2l_mission.problems.auv.layout import ACTION_NAMES, CAUSE_NAMES, FAILED, GOAL, LOCALIZE, MOVE, STATUS
from w2l_mission.problems.auv.policies import StaticPlanner
from w2l_mission.solver.interface import STATE_DTYPE
from w2l_mission.solver.planner import OnlinePlanner, check_planner_params
from w2l_mission.solver.search import seed_numba


@dataclass
class RunRecord:
    """Everything about one run. Cell arrays have steps + 1 rows: row t is the state before step t, the last
    row the final state; per-step lists have `steps` entries."""

    planner: str
    seed: int
    scenario: str
    outcome: str                       # "goal" | "failed" | "timeout"
    failure_cause: str | None          # "grounding" | "left-map" | "no-surface" | None
    steps: int
    localizations: int
    cumulative_collision_pct: float    # 100 * sum over steps of the failed-particle fraction
    total_return: float                # sum of rewards
    discounted_return: float           # sum of gamma^t r_t with the planner's gamma
    start: tuple[int, int]
    goal: tuple[int, int]
    actions: list[str] = field(default_factory=list)             # "move" | "localize"
    commands: list[int] = field(default_factory=list)            # a move's command (paper-grid) or target
                                                                 # station (metric); -1 for localize
    true_cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    dr_cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    # positions in metres from the grid's north-west corner (row direction, col direction); cell centres
    # for the paper-grid model
    true_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    dr_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    model: str = "paper-grid"
    search_depth: int = 0              # the online planner's horizon (its depth or the route's, docs/DESIGN.md §3)
    progress: list[int] = field(default_factory=list)           # waypoint / station index before each step
    failed_fraction: list[float] = field(default_factory=list)   # of the belief's particles, at that step
    lam: list[float] = field(default_factory=list)               # lambda after the step's search
    c_hat: list[float] = field(default_factory=list)             # the budget the step was planned under
    rewards: list[float] = field(default_factory=list)
    planning_time_s: list[float] = field(default_factory=list)
    p_lo: list[float] = field(default_factory=list)              # root mixture weight of a_lo (1 = no mix)
    deprived_steps: list[int] = field(default_factory=list)      # steps where no particle survived
    particles: list[np.ndarray] | None = None                    # (N, 2) belief before each step + final,
                                                                 # (row, col) cell coordinates, float32

    @property
    def predicted_risk(self) -> float:
        """The belief's probability of failing before the end of the run: 1 - prod(1 - failed fraction)."""
        return 1.0 - float(np.prod(1.0 - np.asarray(self.failed_fraction, float))) if self.failed_fraction else 0.0

    @property
    def localize_cells(self) -> np.ndarray:
        """The true cells where the vehicle surfaced."""
        idx = [t for t, a in enumerate(self.actions) if a == "localize"]
        return self.true_cells[idx] if idx else np.zeros((0, 2), np.int64)

    def to_json(self) -> dict:
        """A dict of plain Python values (json.dumps-able; inf/nan become None)."""
        return to_json_value(asdict(self))


def default_max_steps(decision_points: int, model: ModelParams) -> int:
    """A bound on a run that goes round in circles: 4 x the decision points on the route + 50."""
    return int(model.max_steps) if model.max_steps > 0 else 4 * int(decision_points) + 50


def resolve_params(planner: str, params: PlannerParams | None, source: str = "planner") -> PlannerParams:
    """The parameters a planner runs with: the given ones (renamed to the planner) or the defaults."""
    if planner not in PLANNERS:
        raise input_error(source, "planner", f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}")
    params = default_params(planner) if params is None else replace(params, name=planner)
    return check_planner_params(params, source)


def run_once(classes: np.ndarray, path: np.ndarray, direction: np.ndarray, *, planner: str = "cc-pomcp",
             params: PlannerParams | None = None, model: ModelParams | None = None, seed: int = 0,
             keep_particles: bool = False, cell_size: float = 1.0, name: str = "",
             max_steps: int | None = None, nominal: bool = False, progress=None) -> RunRecord:
    """Simulate one run of `planner` along `path` (start = path[0], goal = path[-1]) on the grid `classes`
    with the LLP's `direction` field, under the paper-grid model (`run_model` for any model)."""
    from w2l_mission.problems.auv.builders import with_route_horizon
    from w2l_mission.problems.auv.grid.builder import build_grid_model

    model = model or ModelParams()
    params = resolve_params(planner, params)
    path = np.asarray(path, dtype=np.int64)
    if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2:
        raise input_error("run", "path", "needs at least two waypoints as an (N, 2) array of (row, col)")
    auv = with_route_horizon(build_grid_model(classes, direction, path[-1], model, params, cell_size, path=path),
                             classes, 1.0)
    limit = default_max_steps(len(path), model) if max_steps is None else int(max_steps)
    return run_model(auv, planner=planner, params=params, seed=seed, keep_particles=keep_particles,
                     name=name, max_steps=limit, nominal=nominal, progress=progress)


def run_model(auv, *, planner: str, params: PlannerParams, seed: int, max_steps: int, keep_particles: bool = False,
              name: str = "", nominal: bool = False, progress=None, policy=None) -> RunRecord:
    """One run of `planner` on a built AUV model (`w2l_mission.problems.auv`).

    `nominal=True` runs the true vehicle without noise (every move goes as commanded, every draw of the
    vehicle's errors is its mean) while the planner still plans under the noisy model: the run that turns a
    planner into a fixed surfacing schedule (docs/DESIGN.md §7). `progress(step, limit)` is called after every step.
    `policy` (a `problems.auv.policies` policy, e.g. a `SchedulePolicy`) replaces the named static planner."""
    check_whole(seed, "run", 0, field="seed")
    planner_seq, vehicle_seq = np.random.SeedSequence(int(seed)).spawn(2)
    seed_numba(int(planner_seq.generate_state(1)[0]))
    vehicle_rng = np.random.default_rng(vehicle_seq)
    nominal_draws = auv.nominal_draws() if nominal else None

    online = policy is None and planner in ONLINE_PLANNERS
    hlp = OnlinePlanner(auv.problem(), params) if online else policy or StaticPlanner(planner)
    n = int(params.belief.particles)
    belief = auv.initial_belief(n)
    roots = np.empty((n, auv.state_dim), STATE_DTYPE)
    state = auv.initial_state(None if nominal else vehicle_rng)
    progress_of = auv.progress

    true_cell, dr_cell = auv.cells(state)
    rec = RunRecord(planner=planner, seed=int(seed), scenario=name, outcome="timeout", failure_cause=None,
                    steps=0, localizations=0, cumulative_collision_pct=0.0, total_return=0.0,
                    discounted_return=0.0, start=auv.start_cell, goal=auv.goal_cell, model=auv.kind,
                    search_depth=hlp.depth if online else 0,
                    particles=[] if keep_particles else None)
    true_cells, dr_cells = [true_cell], [dr_cell]
    position, dead_reckoned = auv.positions_m(state)
    true_m, dr_m = [position], [dead_reckoned]
    discount = 1.0
    for t in range(max_steps):
        if keep_particles:
            rec.particles.append(auv.belief_cells(belief))
        rec.progress.append(int(progress_of(state, auv.mi, auv.mf)))
        budget = hlp.c_hat if online else math.nan
        t0 = time.perf_counter()
        if online:
            auv.root_states(belief, state, roots)
            decision = hlp.decide(roots)
            action = decision.action
        else:
            action = hlp.decide(auv.can_move(state), rec.progress[-1])
        planning = time.perf_counter() - t0

        command = -1
        if action == MOVE:
            command = auv.command(state)
            failed, _reached, deprived = auv.belief_move(belief, state)
            fraction = failed / n
            if deprived:
                rec.deprived_steps.append(t)
        else:
            fraction = auv.fix_risk(belief, state)
        draws = auv.draws(vehicle_rng)
        if nominal:
            draws = nominal_draws
        reward, cost, _obs, terminal, cause = auv.true_step(state, action, draws)
        if action == LOCALIZE and not terminal:
            auv.belief_fix(belief, state)
        if online:
            hlp.observe(decision, cost, fraction)   # the belief's failed fraction is C(b, a)
        else:
            hlp.observe(action, int(progress_of(state, auv.mi, auv.mf)), bool(state[STATUS] != FAILED))

        rec.actions.append(ACTION_NAMES[action])
        rec.commands.append(command)
        rec.failed_fraction.append(float(fraction))
        rec.lam.append(float(decision.lam) if online else 0.0)
        rec.c_hat.append(float(budget))
        rec.p_lo.append(float(decision.p_lo) if online else 1.0)
        rec.rewards.append(float(reward))
        rec.planning_time_s.append(planning)
        rec.total_return += float(reward)
        rec.discounted_return += discount * float(reward)
        discount *= float(params.search.gamma)
        rec.localizations += int(action == LOCALIZE)
        rec.steps = t + 1
        true_cell, dr_cell = auv.cells(state)
        true_cells.append(true_cell)
        dr_cells.append(dr_cell)
        position, dead_reckoned = auv.positions_m(state)
        true_m.append(position)
        dr_m.append(dead_reckoned)
        if progress is not None:
            progress(t + 1, max_steps)
        if terminal:
            rec.outcome = "goal" if state[STATUS] == GOAL else "failed"
            rec.failure_cause = CAUSE_NAMES[int(cause)] if state[STATUS] == FAILED else None
            break
    if keep_particles:
        rec.particles.append(auv.belief_cells(belief))
    rec.true_cells = np.array(true_cells, dtype=np.int64)
    rec.dr_cells = np.array(dr_cells, dtype=np.int64)
    rec.true_m = np.array(true_m, dtype=np.float64)
    rec.dr_m = np.array(dr_m, dtype=np.float64)
    rec.cumulative_collision_pct = 100.0 * float(np.sum(rec.failed_fraction))
    return rec


def run_scenario(scenario, planner: str = "cc-pomcp", seed: int = 0, params: PlannerParams | None = None,
                 keep_particles: bool = False, max_steps: int | None = None, nominal: bool = False,
                 progress=None) -> RunRecord:
    """One run on a `w2l_mission.scenario.Scenario` under its navigation model, with the mission's
    parameters for `planner` unless `params` is given (the paper's where the mission has none)."""
    from w2l_mission.problems.auv import build_auv_model

    if params is None:
        mission_params = getattr(scenario, "planners", None) or {}
        params = mission_params.get(planner) if isinstance(mission_params, Mapping) else None
    params = resolve_params(planner, params)
    auv = build_auv_model(scenario, params)
    model = getattr(scenario, "model", None) or ModelParams()
    limit = default_max_steps(auv.n_points, model) if max_steps is None else int(max_steps)
    return run_model(auv, planner=planner, params=params, seed=seed, keep_particles=keep_particles,
                     name=getattr(scenario, "name", ""), max_steps=limit, nominal=nominal, progress=progress)


__all__ = ["RunRecord", "run_once", "run_model", "run_scenario", "resolve_params", "default_max_steps", "STATIC_PLANNERS"]
