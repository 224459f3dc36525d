"""The paper-grid model as the run, the plan and the review see it: `GridModel`, the compiled arrays with the
operations of the model contract (`problems/auv/contract.py`) on its state and belief."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import w2l_mission.problems.auv.grid.belief as grid_belief
from w2l_mission.errors import input_error
from w2l_mission.geo.path import path_length_m, route_indices
from w2l_mission.problems.auv.grid.kernels import (
    MF_FILTER_SPREAD, MF_GPS_SIGMA, MF_P_OK, MI_HEADER, STATE_DIM, auv_legal, auv_progress, auv_rollout,
    auv_sim_step, auv_spread_rollout, auv_spread_sim_step, auv_spread_step, auv_step, cell_direction, initial_state, move_available,
    true_step,
)
from w2l_mission.problems.auv.layout import ACTIVE, DC, DR, FIXED, HORIZON_ACTIONS, N_ACTIONS, STATUS, TC, TR
from w2l_mission.solver.interface import STATE_DTYPE, Problem


@dataclass(frozen=True)
class GridModel:
    """The paper-grid model: its compiled arrays and the run's operations on its state and belief.

    The belief is an (N, 2) array of true cells; the dead-reckoned cell, a function of the action history,
    is shared by all particles and kept in the vehicle's state (`belief.py`).
    """

    mi: np.ndarray
    mf: np.ndarray
    shape: tuple[int, int]
    goal: tuple[int, int]
    start: tuple[int, int]
    r_min: float   # the smallest and largest reward of one step, for lambda_max
    r_max: float
    cell_size: float
    reinvigoration: float
    path: np.ndarray = field(repr=False)   # (N, 2) the waypoint cells: the decision points
    kind: str = "paper-grid"
    min_depth: int = 0   # the search's shortest horizon on this route (`builders.with_route_horizon`)
    state_dim: int = STATE_DIM
    n_draws: int = 3

    # the route, as the plan, the exports and the review see it (the metric model offers the same)
    @property
    def n_points(self) -> int:
        """The decision points on the route: the path's cells."""
        return len(self.path)

    @property
    def route_length_m(self) -> float:
        return path_length_m(self.path, self.cell_size)

    def point_cells(self, indices) -> np.ndarray:
        """(n, 2) (row, col) cell coordinates of decision points."""
        return self.path[np.asarray(list(indices), np.int64)].astype(float).reshape(-1, 2)

    def path_waypoints(self, indices) -> list[int]:
        """Decision points as path waypoints: the same."""
        return [int(i) for i in indices]

    def mission_points(self, grid, schedule) -> list[int]:
        """The decision points that become mission waypoints: the path's turns, start, goal and surfacings."""
        return route_indices(grid, self.path, schedule)

    @property
    def classes(self) -> np.ndarray:
        h, w = self.shape
        return self.mi[MI_HEADER:MI_HEADER + h * w].reshape(h, w)

    @property
    def direction(self) -> np.ndarray:
        h, w = self.shape
        return self.mi[MI_HEADER + h * w:MI_HEADER + 2 * h * w].reshape(h, w)

    @property
    def start_cell(self) -> tuple[int, int]:
        return self.start

    @property
    def goal_cell(self) -> tuple[int, int]:
        return self.goal

    def problem(self) -> Problem:
        """The search's problem; where the planner sees the filter's spread (`filter_spread_in_model`), its
        model steps spread too (separate compiled functions, so that a search without it pays nothing)."""
        spread = self.mf[MF_FILTER_SPREAD] > 0.0
        return Problem(step=auv_spread_step if spread else auv_step,
                       rollout=auv_spread_rollout if spread else auv_rollout, legal=auv_legal, mi=self.mi, mf=self.mf,
                       n_actions=N_ACTIONS, r_min=self.r_min, r_max=self.r_max, horizon_actions=HORIZON_ACTIONS,
                       min_depth=self.min_depth)

    @property
    def sim_step(self):
        return auv_sim_step

    @property
    def search_sim_step(self):
        return auv_spread_sim_step if self.mf[MF_FILTER_SPREAD] > 0.0 else auv_sim_step

    @property
    def progress(self):
        return auv_progress

    @property
    def legal(self):
        return auv_legal

    def initial_state(self, rng=None) -> np.ndarray:
        return initial_state(self.start)

    def fixed_at(self, state, index: int) -> np.ndarray:
        """`state` (its run's draws kept) moved to just after a fix at path waypoint `index`: true and
        dead-reckoned cell both that waypoint, just fixed. The start of a leg of the optimal schedule
        (plan/optimal.py)."""
        h, w = self.shape
        where = np.flatnonzero(self.mi[MI_HEADER + 2 * h * w:MI_HEADER + 3 * h * w] == index)
        if where.size == 0:
            raise ValueError(f"waypoint {index} is not on the model's path")
        r, c = divmod(int(where[0]), w)
        out = np.array(state, STATE_DTYPE)   # one state, or one per row
        out[..., TR], out[..., TC], out[..., DR], out[..., DC], out[..., STATUS], out[..., FIXED] = r, c, r, c, ACTIVE, 1
        return out

    def initial_states(self, n: int, rng=None) -> np.ndarray:
        """`n` start states at once (the paper-grid start draws nothing)."""
        return np.tile(self.initial_state(rng), (int(n), 1))

    def draws(self, rng) -> np.ndarray:
        """The real vehicle's draws for one step, in the order the published study drew them."""
        u = rng.random()
        z_row, z_col = rng.standard_normal(2)
        return np.array([u, z_row, z_col])

    def nominal_draws(self) -> np.ndarray:
        if not self.mf[MF_P_OK] > 0:
            raise input_error("model", "p_move_ok", "must be > 0 for a nominal run (the exactly commanded move)")
        return np.zeros(3)  # u = 0 falls in the exact-move band

    def true_step(self, state, action, draws):
        return true_step(state, action, draws, self.mi, self.mf)

    def can_move(self, state) -> bool:
        return bool(move_available(state, self.mi))

    def command(self, state) -> int:
        return int(cell_direction(self.mi, state[DR], state[DC]))

    def cells(self, state) -> tuple[tuple[int, int], tuple[int, int]]:
        """(true cell, dead-reckoned cell)."""
        return (int(state[TR]), int(state[TC])), (int(state[DR]), int(state[DC]))

    def positions_m(self, state):
        """Cell centres in metres from the grid's north-west corner, (row direction, col direction)."""
        cs = self.cell_size
        return ((state[TR] + 0.5) * cs, (state[TC] + 0.5) * cs), ((state[DR] + 0.5) * cs, (state[DC] + 0.5) * cs)

    # belief
    def initial_belief(self, n: int, rng=None) -> np.ndarray:
        return grid_belief.initial_belief(self.start, n)

    def root_states(self, belief, state, out) -> None:
        grid_belief.root_states(belief, state[DR], state[DC], state[FIXED], out)

    def belief_move(self, belief, state):
        return grid_belief.belief_move(belief, state[DR], state[DC], self.mi, self.mf, self.reinvigoration)

    def fix_risk(self, belief, state) -> float:
        """The fraction of particles a surfacing now would lose: each counts its cell's surfacing risk."""
        return float(grid_belief.surfacing_loss(belief, self.mi, self.mf))

    def belief_fix(self, belief, state) -> None:
        grid_belief.belief_localize(belief, state[DR], state[DC], float(self.mf[MF_GPS_SIGMA]), self.mi)

    def slot_cells(self, values) -> np.ndarray:
        """Positions as the state holds them (cells) as (row, col) cell coordinates."""
        return np.asarray(values, dtype=np.float64)

    def belief_cells(self, belief) -> np.ndarray:
        """(N, 2) float32 (row, col) cell coordinates, for the review."""
        return belief.astype(np.float32)
