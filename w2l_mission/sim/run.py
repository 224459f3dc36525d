"""One run: the paper's Algorithm 1 (docs/DESIGN.md, "One run").

While not terminal: the policy (the online planner, a static baseline or a fixed schedule, all behind the
protocol of `solver.interface.Policy`) decides from the belief and what the vehicle knows of itself; the
planner's model moves the belief (move) or resets it to the fix (localize); the true vehicle takes the step
with its own random stream. Every step is recorded in a `RunRecord` (`sim.record`).

The planner's model and the true vehicle are two arguments, as pomdp_py's Agent and Environment: the belief,
the policy's view of the vehicle and its commands come from the model, the steps, the track and the outcome
from the vehicle. By default they are the same object. They must be models of one kind (one state layout),
since the model reads the vehicle's state.

Random streams: the seed is split by numpy's SeedSequence into one stream for compiled code (the planner's
simulations and the particle filter, via numba's generator) and one for the true vehicle (a numpy
Generator). The true vehicle's draws therefore do not depend on how many simulations the planner ran, and
two planners given the same seed face the same sequence of motion noise (common random numbers).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from w2l_mission.errors import check_whole, input_error
from w2l_mission.params import (
    ONLINE_PLANNERS, PLANNERS, ModelParams, PlannerParams, allocates_budget, default_params,
)
from w2l_mission.problems.auv.layout import ACTION_NAMES, CAUSE_NAMES, FAILED, GOAL, LOCALIZE, MOVE, STATUS
from w2l_mission.problems.auv.policies import StaticPlanner, view_of
from w2l_mission.sim.record import RunRecord, step_limit
from w2l_mission.solver.interface import STATE_DTYPE, Outcome, Policy
from w2l_mission.solver.planner import OnlinePlanner, check_planner_params
from w2l_mission.solver.search import seed_numba


@dataclass(frozen=True)
class RunOptions:
    """How a run is flown and recorded, apart from who decides and on what model."""

    # the true vehicle without noise (every move goes as commanded, every draw of its errors is its mean)
    # while the planner still plans under the noisy model: the run that turns a planner into a fixed
    # surfacing schedule (docs/DESIGN.md, "The schedule, its risk and the mission files")
    nominal: bool = False
    keep_particles: bool = False                       # the belief before every step, for the review
    name: str = ""                                     # the scenario's, for the record
    progress: Callable[[int, int], None] | None = None   # called with (steps done, step limit) after a step


def default_max_steps(decision_points: int, model: ModelParams) -> int:
    """A run's step limit: the mission's `model.max_steps`, else `sim.record.step_limit`'s bound."""
    return step_limit(decision_points, int(model.max_steps))


def resolve_params(planner: str, params: PlannerParams | None, source: str = "planner") -> PlannerParams:
    """The parameters a planner runs with: the given ones (renamed to the planner) or the defaults."""
    if planner not in PLANNERS:
        raise input_error(source, "planner", f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}")
    params = default_params(planner) if params is None else replace(params, name=planner)
    return check_planner_params(params, source)


def named_policy(planner: str, params: PlannerParams, model) -> Policy:
    """The policy a planner's name stands for, on the planner's `model`. A CC-POMCP that allocates its budget
    by the optimal fixed schedule needs that schedule, which `w2l plan`, `w2l run` and the study compute
    (`plan.allocation.mission_optimum`, `run_allocated`): asked for here, where there is none, it is refused
    rather than run with the whole budget in every look-ahead."""
    if planner in ONLINE_PLANNERS:
        if allocates_budget(planner, params):
            raise input_error("planner", "budget_allocation",
                              "'reference' allocates the budget by the mission's optimal fixed schedule, which "
                              "this run was not given: fly it with w2l_mission.plan.allocation.run_allocated, "
                              "or set budget_allocation = 'whole'")
        return OnlinePlanner(model.problem(), params)
    return StaticPlanner(planner)


def run_once(classes: np.ndarray, path: np.ndarray, direction: np.ndarray, *, planner: str = "cc-pomcp",
             params: PlannerParams | None = None, model: ModelParams | None = None, seed: int = 0,
             cell_size: float = 1.0, max_steps: int | None = None, options: RunOptions = RunOptions()) -> RunRecord:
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
    return run_model(auv, planner=planner, params=params, seed=seed, max_steps=limit, options=options)


@dataclass
class _Flight:
    """A run in progress: the planner's side (model, policy, belief) and the true vehicle's (state, stream)."""

    model: object                    # the planner's model: belief, commands, the policy's view
    vehicle: object                  # the true vehicle: steps, track, outcome
    policy: Policy
    belief: np.ndarray               # the particle filter's array, as the model keeps it
    roots: np.ndarray                # the belief as the model's states, (N, state_dim), refilled every step
    state: np.ndarray                # the true vehicle's state
    rng: np.random.Generator         # the true vehicle's stream
    nominal_draws: np.ndarray | None
    gamma: float
    record: RunRecord
    discount: float = 1.0
    track: dict = field(default_factory=lambda: {"true_cells": [], "dr_cells": [], "true_m": [], "dr_m": []})


def run_model(model, *, planner: str, params: PlannerParams, seed: int, max_steps: int, policy: Policy | None = None,
              vehicle=None, options: RunOptions = RunOptions()) -> RunRecord:
    """One run of `planner` (or of `policy`, which replaces the named planner, e.g. a `SchedulePolicy`) with
    the planner's `model` (a built AUV model, `w2l_mission.problems.auv`) and the true `vehicle` (another
    model of the same kind; None: `model` itself), at most `max_steps` steps."""
    flight = _take_off(model, model if vehicle is None else vehicle, planner, params, seed, policy, options)
    for t in range(max_steps):
        terminal = _step(flight, t, options)
        if options.progress is not None:
            options.progress(t + 1, max_steps)
        if terminal:
            break
    return _land(flight, options)


def _take_off(model, vehicle, planner: str, params: PlannerParams, seed: int, policy: Policy | None,
              options: RunOptions) -> _Flight:
    """The streams seeded, the policy made, the belief and the vehicle at the start, the record opened."""
    check_whole(seed, "run", 0, field="seed")
    planner_seq, vehicle_seq = np.random.SeedSequence(int(seed)).spawn(2)
    seed_numba(int(planner_seq.generate_state(1)[0]))
    rng = np.random.default_rng(vehicle_seq)
    nominal_draws = vehicle.nominal_draws() if options.nominal else None
    policy = named_policy(planner, params, model) if policy is None else policy
    n = int(params.belief.particles)
    belief = model.initial_belief(n)
    roots = np.empty((n, model.state_dim), STATE_DTYPE)
    state = vehicle.initial_state(None if options.nominal else rng)
    record = RunRecord(planner=planner, seed=int(seed), scenario=options.name, outcome="timeout",
                       failure_cause=None, steps=0, localizations=0, cumulative_collision_pct=0.0, total_return=0.0,
                       discounted_return=0.0, start=vehicle.start_cell, goal=vehicle.goal_cell, model=vehicle.kind,
                       search_depth=int(policy.depth), particles=[] if options.keep_particles else None)
    flight = _Flight(model, vehicle, policy, belief, roots, state, rng, nominal_draws, float(params.search.gamma), record)
    _track(flight)
    return flight


def _step(f: _Flight, t: int, options: RunOptions) -> bool:
    """Step t: the policy decides, the belief follows the action, the true vehicle takes it; True when the
    run has ended."""
    rec, model = f.record, f.model
    view = view_of(model, f.state)
    if options.keep_particles:
        rec.particles.append(model.belief_cells(f.belief))
    rec.progress.append(view.progress)
    t0 = time.perf_counter()
    model.root_states(f.belief, view.state, f.roots)
    decision = f.policy.decide(f.roots, view)
    planning = time.perf_counter() - t0
    action, command = decision.action, -1
    if action == MOVE:
        command = model.command(view.state)
        failed, _reached, deprived = model.belief_move(f.belief, view.state)
        fraction = failed / f.belief.shape[0]
        if deprived:
            rec.deprived_steps.append(t)
    else:
        fraction = model.fix_risk(f.belief, view.state)
    draws = f.vehicle.draws(f.rng)   # drawn even for a nominal run: the stream stays the noisy run's
    if f.nominal_draws is not None:
        draws = f.nominal_draws
    reward, cost, _obs, terminal, cause = f.vehicle.true_step(f.state, action, draws)
    after = view_of(model, f.state)
    if action == LOCALIZE and not terminal:
        model.belief_fix(f.belief, after.state)
    # the belief's failed fraction is C(b, a), the step's expected cost
    f.policy.observe(decision, Outcome(float(reward), float(cost), float(fraction), bool(terminal), after))
    _record_step(f, decision, command, float(fraction), float(reward), planning)
    if terminal:
        rec.outcome = "goal" if f.state[STATUS] == GOAL else "failed"
        rec.failure_cause = CAUSE_NAMES[int(cause)] if f.state[STATUS] == FAILED else None
    return bool(terminal)


def _record_step(f: _Flight, decision, command: int, fraction: float, reward: float, planning: float) -> None:
    rec = f.record
    rec.actions.append(ACTION_NAMES[decision.action])
    rec.commands.append(command)
    rec.failed_fraction.append(fraction)
    rec.lam.append(float(decision.lam))
    rec.c_hat.append(float(decision.c_hat))
    rec.p_lo.append(float(decision.p_lo))
    rec.rewards.append(reward)
    rec.planning_time_s.append(planning)
    rec.total_return += reward
    rec.discounted_return += f.discount * reward
    f.discount *= f.gamma
    rec.localizations += int(decision.action == LOCALIZE)
    rec.steps += 1
    _track(f)


def _track(f: _Flight) -> None:
    """The true vehicle's cells and positions now (true and dead-reckoned)."""
    (true_cell, dr_cell), (true_m, dr_m) = f.vehicle.cells(f.state), f.vehicle.positions_m(f.state)
    for name, value in (("true_cells", true_cell), ("dr_cells", dr_cell), ("true_m", true_m), ("dr_m", dr_m)):
        f.track[name].append(value)


def _land(f: _Flight, options: RunOptions) -> RunRecord:
    """The record closed: the final belief, the track as arrays, the cumulative collision."""
    rec = f.record
    if options.keep_particles:
        rec.particles.append(f.model.belief_cells(f.belief))
    rec.true_cells = np.array(f.track["true_cells"], dtype=np.int64)
    rec.dr_cells = np.array(f.track["dr_cells"], dtype=np.int64)
    rec.true_m = np.array(f.track["true_m"], dtype=np.float64)
    rec.dr_m = np.array(f.track["dr_m"], dtype=np.float64)
    rec.cumulative_collision_pct = 100.0 * float(np.sum(rec.failed_fraction))
    return rec


def run_scenario(scenario, planner: str = "cc-pomcp", seed: int = 0, params: PlannerParams | None = None,
                 keep_particles: bool = False, max_steps: int | None = None, nominal: bool = False,
                 progress=None, auv=None, policy: Policy | None = None) -> RunRecord:
    """One run on a `w2l_mission.scenario.Scenario` under its navigation model, with the mission's
    parameters for `planner` unless `params` is given (the paper's where the mission has none), on `auv`
    (the scenario's model built for the parameters where None) and by `policy` where one is given (as
    `run_model`)."""
    from w2l_mission.problems.auv import build_auv_model

    if params is None:
        mission_params = getattr(scenario, "planners", None) or {}
        params = mission_params.get(planner) if isinstance(mission_params, Mapping) else None
    params = resolve_params(planner, params)
    auv = build_auv_model(scenario, params) if auv is None else auv
    model = getattr(scenario, "model", None) or ModelParams()
    limit = default_max_steps(auv.n_points, model) if max_steps is None else int(max_steps)
    options = RunOptions(nominal=nominal, keep_particles=keep_particles, name=getattr(scenario, "name", ""),
                         progress=progress)
    return run_model(auv, planner=planner, params=params, seed=seed, max_steps=limit, policy=policy,
                     options=options)


__all__ = ["RunRecord", "RunOptions", "run_once", "run_model", "run_scenario", "resolve_params",
           "default_max_steps", "named_policy"]
