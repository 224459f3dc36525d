"""One run: the paper's Algorithm 1 (DESIGN §4).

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
from w2l_mission.geo.grid import NO_SURFACE
from w2l_mission.params import ONLINE_PLANNERS, PLANNERS, STATIC_PLANNERS, ModelParams, PlannerParams, paper_params
from w2l_mission.pomdp import belief as bel
from w2l_mission.pomdp.model import (
    ACTION_NAMES, CAUSE_NAMES, DC, DR, FAILED, FIXED, GOAL, LOCALIZE, MF_GPS_SIGMA, MOVE, STATE_DIM, STATUS, TC, TR,
    auv_problem, build_model, cell_direction, initial_state, move_available, true_step,
)
from w2l_mission.pomdp.planner import OnlinePlanner, check_planner_params
from w2l_mission.pomdp.search import seed_numba
from w2l_mission.pomdp.static import StaticPlanner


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
    commands: list[int] = field(default_factory=list)            # LLP command of a move; -1 for localize
    true_cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    dr_cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    failed_fraction: list[float] = field(default_factory=list)   # of the belief's particles, at that step
    lam: list[float] = field(default_factory=list)               # lambda after the step's search
    c_hat: list[float] = field(default_factory=list)             # the budget the step was planned under
    rewards: list[float] = field(default_factory=list)
    planning_time_s: list[float] = field(default_factory=list)
    p_lo: list[float] = field(default_factory=list)              # root mixture weight of a_lo (1 = no mix)
    deprived_steps: list[int] = field(default_factory=list)      # steps where no particle survived
    particles: list[np.ndarray] | None = None                    # (N, 2) belief before each step + final

    @property
    def localize_cells(self) -> np.ndarray:
        """The true cells where the vehicle surfaced."""
        idx = [t for t, a in enumerate(self.actions) if a == "localize"]
        return self.true_cells[idx] if idx else np.zeros((0, 2), np.int64)

    def to_json(self) -> dict:
        """A dict of plain Python values (json.dumps-able; inf/nan become None)."""
        return to_json_value(asdict(self))


def default_max_steps(path_length: int, model: ModelParams) -> int:
    return int(model.max_steps) if model.max_steps > 0 else 4 * int(path_length) + 50


def resolve_params(planner: str, params: PlannerParams | None, source: str = "planner") -> PlannerParams:
    """The parameters a planner runs with: the given ones (renamed to the planner) or the paper's."""
    if planner not in PLANNERS:
        raise input_error(source, "planner", f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}")
    params = paper_params(planner) if params is None else replace(params, name=planner)
    return check_planner_params(params, source)


def run_once(classes: np.ndarray, path: np.ndarray, direction: np.ndarray, *, planner: str = "cc-pomcp",
             params: PlannerParams | None = None, model: ModelParams | None = None, seed: int = 0,
             keep_particles: bool = False, cell_size: float = 1.0, name: str = "",
             max_steps: int | None = None, nominal: bool = False, progress=None) -> RunRecord:
    """Simulate one run of `planner` along `path` (start = path[0], goal = path[-1]) on the grid `classes`
    with the LLP's `direction` field. Static planners use `params` only for rewards and belief size.

    `nominal=True` runs the true vehicle without motion or GPS noise (every move goes exactly as commanded,
    every fix finds it where it believes it is) while the planner still plans under the noisy model: the
    run that turns a planner into a fixed surfacing schedule (DESIGN §7). `progress(step, limit)` is called
    after every step."""
    model = model or ModelParams()
    params = resolve_params(planner, params)
    check_whole(seed, "run", 0, field="seed")
    path = np.asarray(path, dtype=np.int64)
    if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2:
        raise input_error("run", "path", "needs at least two waypoints as an (N, 2) array of (row, col)")
    start = (int(path[0, 0]), int(path[0, 1]))
    goal = (int(path[-1, 0]), int(path[-1, 1]))
    auv = build_model(classes, direction, goal, model, params, cell_size)
    limit = default_max_steps(len(path), model) if max_steps is None else int(max_steps)
    if nominal and not model.p_move_ok > 0:
        raise input_error("model", "p_move_ok", "must be > 0 for a nominal run (the exactly commanded move)")

    planner_seq, vehicle_seq = np.random.SeedSequence(int(seed)).spawn(2)
    seed_numba(int(planner_seq.generate_state(1)[0]))
    vehicle_rng = np.random.default_rng(vehicle_seq)

    online = planner in ONLINE_PLANNERS
    hlp = OnlinePlanner(auv_problem(auv), params) if online else StaticPlanner(planner)
    n = int(params.particles)
    cells = bel.initial_belief(start, n)
    roots = np.empty((n, STATE_DIM), np.int64)
    state = initial_state(start)
    sigma = float(auv.mf[MF_GPS_SIGMA])
    mi, mf = auv.mi, auv.mf

    rec = RunRecord(planner=planner, seed=int(seed), scenario=name, outcome="timeout", failure_cause=None,
                    steps=0, localizations=0, cumulative_collision_pct=0.0, total_return=0.0,
                    discounted_return=0.0, start=start, goal=goal,
                    particles=[] if keep_particles else None)
    true_cells = [(state[TR], state[TC])]
    dr_cells = [(state[DR], state[DC])]
    discount = 1.0
    for t in range(limit):
        if keep_particles:
            rec.particles.append(cells.astype(np.int32))
        budget = hlp.c_hat if online else math.nan
        t0 = time.perf_counter()
        if online:
            bel.root_states(cells, state[DR], state[DC], state[FIXED], roots)
            decision = hlp.decide(roots)
            action = decision.action
        else:
            action = hlp.decide(bool(move_available(state, mi)))
        planning = time.perf_counter() - t0

        command = -1
        if action == MOVE:
            command = int(cell_direction(mi, state[DR], state[DC]))
            failed, _reached, deprived = bel.belief_move(cells, state[DR], state[DC], mi, mf,
                                                         float(model.reinvigoration))
            fraction = failed / n
            if deprived:
                rec.deprived_steps.append(t)
        else:
            fraction = float(bel.fraction_in_class(cells, NO_SURFACE, mi))
        u = vehicle_rng.random()
        z_row, z_col = vehicle_rng.standard_normal(2)
        if nominal:
            u, z_row, z_col = 0.0, 0.0, 0.0  # u = 0 falls in the exact-move band: p_move_ok > 0 is checked
        reward, cost, _obs, terminal, cause = true_step(state, action, u, z_row, z_col, mi, mf)
        if action == LOCALIZE and not terminal:
            bel.belief_localize(cells, state[DR], state[DC], sigma, mi)
        if online:
            hlp.observe(decision, cost)
        else:
            hlp.observe(action)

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
        discount *= float(params.gamma)
        rec.localizations += int(action == LOCALIZE)
        rec.steps = t + 1
        true_cells.append((state[TR], state[TC]))
        dr_cells.append((state[DR], state[DC]))
        if progress is not None:
            progress(t + 1, limit)
        if terminal:
            rec.outcome = "goal" if state[STATUS] == GOAL else "failed"
            rec.failure_cause = CAUSE_NAMES[int(cause)] if state[STATUS] == FAILED else None
            break
    if keep_particles:
        rec.particles.append(cells.astype(np.int32))
    rec.true_cells = np.array(true_cells, dtype=np.int64)
    rec.dr_cells = np.array(dr_cells, dtype=np.int64)
    rec.cumulative_collision_pct = 100.0 * float(np.sum(rec.failed_fraction))
    return rec


def run_scenario(scenario, planner: str = "cc-pomcp", seed: int = 0, params: PlannerParams | None = None,
                 keep_particles: bool = False, max_steps: int | None = None, nominal: bool = False,
                 progress=None) -> RunRecord:
    """`run_once` on a `w2l_mission.scenario.Scenario`, with the mission's parameters for `planner` unless
    `params` is given (the paper's where the mission has none)."""
    if params is None:
        mission_params = getattr(scenario, "planners", None) or {}
        params = mission_params.get(planner) if isinstance(mission_params, Mapping) else None
    return run_once(scenario.grid.classes, scenario.path, scenario.direction, planner=planner, params=params,
                    model=getattr(scenario, "model", None) or ModelParams(), seed=seed,
                    keep_particles=keep_particles, cell_size=float(scenario.grid.cell_size),
                    name=getattr(scenario, "name", ""), max_steps=max_steps, nominal=nominal, progress=progress)


__all__ = ["RunRecord", "run_once", "run_scenario", "resolve_params", "default_max_steps", "STATIC_PLANNERS"]
