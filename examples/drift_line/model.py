"""The drift-line model as the run and the plan see it (`w2l_mission.problems.auv.contract.AuvModel`), and its
builder from a scenario."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drift_line.kernels import (
    ERROR, MF_FIX_OUTSIDE_NS, MF_HALF_WIDTH, MF_HEADER, MF_R_FAIL, MF_R_GOAL, MF_R_LOC, MF_R_MOVE, MF_SIGMA_RATE,
    MF_CELL, POINT, RATE, STATE_DIM, belief_fix, belief_move, drift_legal, drift_progress, drift_rollout,
    drift_sim_step, drift_step, fix_risk, initial_particles, move_available, place, share_vehicle, transition,
)
from w2l_mission.errors import input_error
from w2l_mission.geo.path import route_indices
from w2l_mission.problems.auv.builders import reward_bounds, with_route_horizon
from w2l_mission.problems.auv.layout import ACTIVE, DC, DR, FIXED, HORIZON_ACTIONS, N_ACTIONS, STATUS, TC, TR
from w2l_mission.solver.interface import STATE_DTYPE, Problem

NAME = "drift-line"


@dataclass(frozen=True)
class DriftLineModel:
    mi: np.ndarray
    mf: np.ndarray
    path: np.ndarray = field(repr=False)   # (N, 2) the path's cells: the decision points
    cell_size: float
    r_min: float
    r_max: float
    kind: str = NAME
    state_dim: int = STATE_DIM
    min_depth: int = 0

    @property
    def n_points(self) -> int:
        return len(self.path)

    @property
    def route_length_m(self) -> float:
        return float(self.mf[MF_HEADER + 2 * self.n_points:].sum())

    @property
    def start_cell(self) -> tuple[int, int]:
        return int(self.path[0, 0]), int(self.path[0, 1])

    @property
    def goal_cell(self) -> tuple[int, int]:
        return int(self.path[-1, 0]), int(self.path[-1, 1])

    # the compiled functions (numba's dispatchers bind as methods: kept static)
    sim_step = staticmethod(drift_sim_step)
    search_sim_step = sim_step   # its search plans on the simulator's own step
    legal = staticmethod(drift_legal)
    progress = staticmethod(drift_progress)

    def problem(self) -> Problem:
        return Problem(step=drift_step, rollout=drift_rollout, legal=drift_legal, mi=self.mi, mf=self.mf,
                       n_actions=N_ACTIONS, r_min=self.r_min, r_max=self.r_max, horizon_actions=HORIZON_ACTIONS,
                       min_depth=self.min_depth)

    def initial_state(self, rng=None) -> np.ndarray:
        state = np.zeros(STATE_DIM, STATE_DTYPE)
        state[STATUS] = ACTIVE
        if rng is not None:
            state[RATE] = self.mf[MF_SIGMA_RATE] * rng.standard_normal()
        place(state, 0, self.mi, self.mf)
        return state

    def initial_states(self, n: int, rng) -> np.ndarray:
        return np.array([self.initial_state(rng) for _ in range(int(n))]).reshape(int(n), STATE_DIM)

    def fixed_at(self, states, index: int) -> np.ndarray:
        out = np.array(states, STATE_DTYPE)
        rows = out.reshape(-1, STATE_DIM)
        for row in rows:
            row[ERROR], row[STATUS], row[FIXED] = 0.0, ACTIVE, 1.0
            place(row, int(index), self.mi, self.mf)
        return out

    def draws(self, rng) -> np.ndarray:
        return rng.standard_normal(1)

    def nominal_draws(self) -> np.ndarray:
        return np.zeros(1)

    def true_step(self, state, action, draws):
        return transition(state, action, draws[0], self.mi, self.mf)

    def can_move(self, state) -> bool:
        return bool(move_available(state, self.mi))

    def command(self, state) -> int:
        """The path cell the move heads for."""
        return int(state[POINT]) + 1

    def cells(self, state):
        true = tuple(int(v) for v in np.floor(np.array([state[TR], state[TC]]) + 0.5))
        return true, (int(state[DR]), int(state[DC]))

    def positions_m(self, state):
        cs = self.cell_size
        return (((state[TR] + 0.5) * cs, (state[TC] + 0.5) * cs), ((state[DR] + 0.5) * cs, (state[DC] + 0.5) * cs))

    def initial_belief(self, n: int, rng=None) -> np.ndarray:
        return initial_particles(int(n), self.mi, self.mf)

    def root_states(self, belief, state, out) -> None:
        out[:] = belief
        share_vehicle(out, state, self.mi, self.mf)

    def belief_move(self, belief, state):
        return belief_move(belief, state, self.mi, self.mf)

    def fix_risk(self, belief, state) -> float:
        return float(fix_risk(belief, self.mi))

    def belief_fix(self, belief, state) -> None:
        belief_fix(belief, state, self.mi, self.mf)

    def belief_cells(self, belief) -> np.ndarray:
        return belief[:, [TR, TC]].astype(np.float32)

    def slot_cells(self, values) -> np.ndarray:
        return np.asarray(values, dtype=np.float64)

    def point_cells(self, indices) -> np.ndarray:
        return self.path[np.asarray(list(indices), np.int64)].astype(float).reshape(-1, 2)

    def path_waypoints(self, indices) -> list[int]:
        return [int(i) for i in indices]

    def mission_points(self, grid, schedule) -> list[int]:
        return route_indices(grid, self.path, schedule)


def build(scenario, params) -> DriftLineModel:
    """The drift-line model along the scenario's path: the cross-track drift's 1-sigma rate is the mission's
    `[vehicle.navigation] cross_track_pct`, the corridor's half-width its route clearance `clearance_m` (one cell
    where that is 0)."""
    grid = scenario.grid
    cell = float(grid.cell_size)
    nav = scenario.navigation
    mission = getattr(scenario, "mission", None)
    half_width = float(mission.clearance_m) if mission is not None and mission.clearance_m > 0 else cell
    path = np.asarray(scenario.path, np.int64)
    if len(path) < 2:
        raise input_error("vehicle.navigation", "model", f"{NAME} needs a route of at least two cells")
    steps = np.diff(path, axis=0).astype(np.float64)
    lengths = np.concatenate([[0.0], np.hypot(steps[:, 0], steps[:, 1]) * cell])
    heading = steps / np.hypot(steps[:, 0], steps[:, 1])[:, None]
    heading = np.vstack([heading[:1], heading])
    normals = np.column_stack([-heading[:, 1], heading[:, 0]])   # left of the direction of travel, (row, col)
    scalars = np.zeros(MF_HEADER)
    rewards = params.rewards
    scalars[MF_R_MOVE], scalars[MF_R_LOC] = rewards.r_move, rewards.r_localize
    scalars[MF_R_GOAL], scalars[MF_R_FAIL] = rewards.r_goal, rewards.r_fail
    scalars[MF_CELL], scalars[MF_HALF_WIDTH] = cell, half_width
    scalars[MF_SIGMA_RATE] = nav.cross_track_pct / 100.0
    scalars[MF_FIX_OUTSIDE_NS] = float(rewards.fix_outside_no_surface)
    h, w = grid.classes.shape
    mi = np.concatenate([np.array([h, w, len(path)], np.int64), grid.classes.astype(np.int64).ravel(), path.ravel()])
    mf = np.concatenate([scalars, normals.ravel(), lengths])
    r_min, r_max = reward_bounds(rewards)
    model = DriftLineModel(mi=mi, mf=mf, path=path, cell_size=cell, r_min=r_min, r_max=r_max)
    return with_route_horizon(model, grid.classes, 1.0)
