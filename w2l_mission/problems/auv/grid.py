"""The paper's cell model of the AUV, `paper-grid` (docs/DESIGN.md §2.1), as compiled functions over a numeric state.

State (float64[6], whole numbers): [true row, true col, dead-reckoned row, dead-reckoned col, status, fixed];
status ACTIVE, GOAL or FAILED; fixed = 1 right after an exact fix. Actions: MOVE = 0, LOCALIZE = 1. The grid,
the direction field, the goal and the path index travel in one int64 array `mi`, the probabilities and
rewards in one float64 array `mf` (layouts below), so the generic search of `w2l_mission.solver.search` can
pass them through without knowing what they are. This is the study's model: one move is one cell, whatever
the cell size, and the noise acts along the command only; a real mission uses `metric.py`.

move: the command u = direction[dead-reckoned cell]; the dead-reckoned cell advances one cell along u; the
true cell advances 1 cell (p_move_ok), 2 cells (p_overshoot) or none (p_undershoot) along u. Every traversed
cell is checked in order: off the grid -> failed (left-map), LAND -> failed (grounding), the goal -> goal
(also the first cell of an overshoot: the vehicle is done once it is there). move is not available when the
dead-reckoned cell is the goal (the vehicle believes it is there but has not arrived) or has no command.
localize: fails with the surfacing's risk at the true cell (`surfacing_risk`): 1 in a NO_SURFACE cell (cause
no-surface), the traffic's p elsewhere (cause traffic, docs/DESIGN.md §2.5), decided by the step's uniform
draw `u` (a fix has no motion outcome, so the draw the study always made serves, and without traffic the
draws are the same as before); else the fix (the true cell, plus GPS noise if set)
becomes the dead-reckoned cell. A second exact fix straight after one is not an action: it leaves the state
as it is (the same cells, and the search's horizon, counted in moves, `problem().horizon_actions`, does not
move) at the cost of r_localize, so for every lambda >= 0 it is worth r_localize less than what follows it, at
the same cost -- dominated, never the optimum. Offered, it is chosen by estimation noise alone, and under a
binding budget that noise is multiplied by lambda: on ENV-TUNNEL two fifths of `cc-pomcp`'s fixes were repeats
(docs/THRESHOLD.md). Under the paper's horizon in steps the same rule is what keeps CC-POMCP at the paper's
parameters from surfacing on the spot for ever in front of a lane (a fix there pushes the risk ahead out of the
look-ahead). With GPS noise a repeated fix adds information, so it stays. With the planner
parameter `fix_outside_no_surface` = 1 (the default; 0 in the paper's configuration), localize is unavailable
where the dead-reckoned cell is NO_SURFACE: a no-surface zone is a prohibition on the vehicle's operator, who
will not plan a surfacing where the vehicle believes it is inside one. (Without the rule the search also
explores that fix at every new node of a lane crossing, and those exploratory failures, averaged into the cost
values above them, make crossing look riskier than it is: docs/THRESHOLD.md.)
Rewards: r_move per move, r_localize per localize, r_goal on arrival, r_fail on failure; cost 1 on entering
failure.

Rollout policy beyond the tree (documented choice): the nominal LLP behaviour -- keep moving, localize only
when move is unavailable (the dead-reckoned cell is the goal). It never surfaces by chance, so a leaf's value is the risk of continuing blind;
a uniformly random rollout would instead surface in lanes half the time and make every leaf near a lane
look fatal regardless of what the tree decides.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from w2l_mission.constants import PROBABILITY_SUM_TOLERANCE
from w2l_mission.errors import input_error
from w2l_mission.geo.grid import LAND, NO_DIRECTION, NO_SURFACE, STEPS
from w2l_mission.params import ModelParams, PlannerParams
from w2l_mission.problems.auv.layout import (  # noqa: F401  (re-exported: the names of the grid model's state)
    ACTION_NAMES, ACTIVE, CAUSE_GROUNDING, CAUSE_LEFT_MAP, CAUSE_NAMES, CAUSE_NO_SURFACE, CAUSE_NONE, CAUSE_TRAFFIC,
    DC, DR, FAILED, FIXED, GOAL, HORIZON_ACTIONS, LOCALIZE, MOVE, N_ACTIONS, STATUS, TC, TR,
)
from w2l_mission.solver.interface import (
    LEGAL_SIG, PROGRESS_SIG, ROLLOUT_SIG, SIM_STEP_SIG, STATE_DTYPE, STEP_SIG, Problem,
)

STATE_DIM = 6
# mi layout: header, then classes (H*W), direction (H*W) and the path index of each cell (H*W, -1 off the
# path), row-major
MI_H, MI_W, MI_GOAL_R, MI_GOAL_C = 0, 1, 2, 3
MI_HEADER = 4
# mf layout: scalars, then (with MF_TRAFFIC = 1) P(a surfacing fails by traffic) per cell (H*W, row-major)
(MF_P_OK, MF_P_OVER, MF_P_UNDER, MF_R_GOAL, MF_R_MOVE, MF_R_LOC, MF_R_FAIL, MF_GPS_SIGMA, MF_FIX_OUTSIDE_NS,
 MF_TRAFFIC, MF_FILTER_SPREAD) = range(11)
MF_SIZE = 11
STEPS_NB = np.ascontiguousarray(STEPS, dtype=np.int64)  # a small global array, frozen into the code


def build_model(classes: np.ndarray, direction: np.ndarray, goal, model: ModelParams,
                planner: PlannerParams, cell_size: float = 1.0, path=None, surface_risk=None) -> "GridModel":
    """Pack a grid, its direction field, the path and the parameters into the compiled model's arrays.

    Probabilities are checked here, in Python, because the compiled code trusts them. `path` (the (N, 2)
    waypoint cells) gives each path cell its waypoint index, what a fixed schedule counts by (docs/DESIGN.md §7).
    `surface_risk` (H, W) is the traffic's P(a surfacing fails) per cell (docs/DESIGN.md §2.5); None or all 0:
    no graded risk, the model and its draws exactly as without it.
    """
    classes = np.asarray(classes)
    direction = np.asarray(direction)
    if classes.ndim != 2 or classes.shape != direction.shape:
        raise ValueError("classes and direction must be 2-D arrays of the same shape")
    probs = (model.p_move_ok, model.p_overshoot, model.p_undershoot)
    names = ("p_move_ok", "p_overshoot", "p_undershoot")
    for name, p in zip(names, probs):
        if not (0.0 <= p <= 1.0):
            raise input_error("model", name, f"must be a probability in [0, 1], got {p}")
    if abs(sum(probs) - 1.0) > PROBABILITY_SUM_TOLERANCE:
        raise input_error("model", "p_move_ok + p_overshoot + p_undershoot",
                          f"must sum to 1, got {sum(probs):.6g}")
    if model.gps_noise_m < 0:
        raise input_error("model", "gps_noise_m", f"must be >= 0, got {model.gps_noise_m}")
    if not (0.0 <= model.reinvigoration <= 1.0):
        raise input_error("model", "reinvigoration", f"must be in [0, 1], got {model.reinvigoration}")
    h, w = classes.shape
    gr, gc = int(goal[0]), int(goal[1])
    if not (0 <= gr < h and 0 <= gc < w) or classes[gr, gc] == LAND:
        raise input_error("model", "goal", f"cell {(gr, gc)} is not a navigable cell of the {h}x{w} grid")
    path_index = np.full((h, w), -1, np.int64)
    if path is not None:
        path = np.asarray(path, np.int64)
        path_index[path[:, 0], path[:, 1]] = np.arange(len(path))
    mi = np.concatenate([np.array([h, w, gr, gc], np.int64), classes.astype(np.int64).ravel(),
                         direction.astype(np.int64).ravel(), path_index.ravel()])
    sigma_cells = model.gps_noise_m / cell_size if cell_size > 0 else 0.0
    traffic = traffic_array(surface_risk, (h, w))
    mf = np.concatenate([np.array([model.p_move_ok, model.p_overshoot, model.p_undershoot,
                                   planner.rewards.r_goal, planner.rewards.r_move, planner.rewards.r_localize,
                                   planner.rewards.r_fail, sigma_cells,
                                   float(planner.rewards.fix_outside_no_surface), float(traffic.size > 0),
                                   model.reinvigoration if planner.rewards.filter_spread_in_model else 0.0],
                                  np.float64),
                         traffic])
    outcomes = (planner.rewards.r_move, planner.rewards.r_move + planner.rewards.r_goal,
                planner.rewards.r_move + planner.rewards.r_fail,
                planner.rewards.r_localize, planner.rewards.r_localize + planner.rewards.r_fail)
    start = (int(path[0, 0]), int(path[0, 1])) if path is not None else (gr, gc)
    return GridModel(mi=mi, mf=mf, shape=(h, w), goal=(gr, gc), start=start, r_min=min(outcomes),
                     r_max=max(outcomes), cell_size=float(cell_size), reinvigoration=float(model.reinvigoration),
                     path=np.zeros((0, 2), np.int64) if path is None else path)


def traffic_array(surface_risk, shape) -> np.ndarray:
    """The traffic's per-cell risk as the compiled arrays carry it: flat, checked to be probabilities; empty
    where there is none (then no look-up and no draw is made for it)."""
    if surface_risk is None:
        return np.zeros(0)
    risk = np.asarray(surface_risk, np.float64)
    if risk.shape != tuple(shape):
        raise ValueError(f"the surfacing risk is {risk.shape}, the grid {tuple(shape)}")
    if not (np.isfinite(risk).all() and (risk >= 0).all() and (risk <= 1).all()):
        raise ValueError("the surfacing risk must be probabilities in [0, 1]")
    return risk.ravel().copy() if (risk > 0).any() else np.zeros(0)


def initial_state(start) -> np.ndarray:
    """The state at the start: true and dead-reckoned cell both at `start`, active, not just fixed (the
    start position is known, but a first fix there is the planner's choice)."""
    return np.array([start[0], start[1], start[0], start[1], ACTIVE, 0], STATE_DTYPE)


# --- compiled core --------------------------------------------------------------------------------------
@njit(cache=True, nogil=True, inline="always")
def cell_class(mi, r, c):
    """The class of (r, c), or -1 off the grid."""
    r, c = np.int64(r), np.int64(c)
    h, w = mi[MI_H], mi[MI_W]
    if r < 0 or r >= h or c < 0 or c >= w:
        return -1
    return mi[MI_HEADER + r * w + c]


@njit(cache=True, nogil=True, inline="always")
def cell_direction(mi, r, c):
    r, c = np.int64(r), np.int64(c)
    h, w = mi[MI_H], mi[MI_W]
    if r < 0 or r >= h or c < 0 or c >= w:
        return NO_DIRECTION
    return mi[MI_HEADER + h * w + r * w + c]


@njit(cache=True, nogil=True, inline="always")
def path_position(mi, r, c):
    """The waypoint index of cell (r, c), -1 off the path."""
    r, c = np.int64(r), np.int64(c)
    h, w = mi[MI_H], mi[MI_W]
    if r < 0 or r >= h or c < 0 or c >= w:
        return np.int64(-1)
    return mi[MI_HEADER + 2 * h * w + r * w + c]


@njit(cache=True, nogil=True, inline="always")
def surfacing_risk(mi, mf, r, c):
    """(P(a surfacing in cell (r, c) fails), its cause): 1 and no-surface in a NO_SURFACE cell, the traffic's p
    and traffic elsewhere (0 without a traffic layer). The one place a fix's risk is read (docs/DESIGN.md §2.5)."""
    if cell_class(mi, r, c) == NO_SURFACE:
        return 1.0, CAUSE_NO_SURFACE
    if mf[MF_TRAFFIC] == 0.0:
        return 0.0, CAUSE_NONE
    return mf[MF_SIZE + np.int64(r) * mi[MI_W] + np.int64(c)], CAUSE_TRAFFIC


@njit(cache=True, nogil=True, inline="always")
def move_available(state, mi):
    """move needs a command: none when the dead-reckoned cell is the goal (or has no route to the path)."""
    if state[DR] == mi[MI_GOAL_R] and state[DC] == mi[MI_GOAL_C]:
        return False
    return cell_direction(mi, state[DR], state[DC]) != NO_DIRECTION


@njit(cache=True, nogil=True, inline="always")
def localize_available(state, mi, mf):
    """Not straight after an exact fix (dominated, module docstring); with `fix_outside_no_surface`, not where
    the dead-reckoned cell is NO_SURFACE."""
    if state[FIXED] == 1 and mf[MF_GPS_SIGMA] <= 0.0:
        return False
    return not (mf[MF_FIX_OUTSIDE_NS] > 0.0 and cell_class(mi, state[DR], state[DC]) == NO_SURFACE)


@njit(cache=True, nogil=True, inline="always")
def spread_cell(mi, r, c, k):
    """The particle filter's reinvigoration of one particle (`grid_belief`): the cell one step in direction k
    from (r, c) where that is a navigable cell other than the goal, else (r, c) itself."""
    nr, nc = np.int64(r) + STEPS_NB[k, 0], np.int64(c) + STEPS_NB[k, 1]
    cls = cell_class(mi, nr, nc)
    if cls >= 0 and cls != LAND and not (nr == mi[MI_GOAL_R] and nc == mi[MI_GOAL_C]):
        return nr, nc
    return np.int64(r), np.int64(c)


@njit(cache=True, nogil=True, inline="always")
def transition(state, action, u, z_row, z_col, mi, mf, spread):
    """One step of the model, mutating `state`; deterministic given the draws.

    `u` ~ U[0, 1) picks the motion outcome of a move and whether a fix fails (u >= 1 - p: u = 0, the nominal
    draw, fails only where p = 1), `z_row`, `z_col` ~ N(0, 1) the GPS error of a fix (used only
    if the GPS noise is set). `spread` > 0 (the search's model of the belief, `auv_spread_step`; 0 for the
    vehicle and the filter) moves the true cell after a move that goes on as the filter's reinvigoration moves
    a particle (`spread_cell`), with that probability. Returns (reward, cost, observation, terminal, cause);
    the observation of a localize is the fixed cell as row*W + col, a move observes nothing (-1). Calling it
    on a terminal state or with move unavailable is the caller's error; it then returns a zero step that
    changes nothing.
    """
    if state[STATUS] != ACTIVE:
        return 0.0, 0.0, np.int64(-1), True, CAUSE_NONE
    w = mi[MI_W]
    if action == MOVE:
        if not move_available(state, mi):
            return 0.0, 0.0, np.int64(-1), False, CAUSE_NONE
        cmd = cell_direction(mi, state[DR], state[DC])
        state[FIXED] = 0
        dr, dc = STEPS_NB[cmd, 0], STEPS_NB[cmd, 1]
        state[DR] += dr
        state[DC] += dc
        if u < mf[MF_P_OK]:
            cells = 1
        elif u < mf[MF_P_OK] + mf[MF_P_OVER]:
            cells = 2
        else:
            cells = 0
        reward = mf[MF_R_MOVE]
        for _ in range(cells):
            r, c = np.int64(state[TR]) + dr, np.int64(state[TC]) + dc
            cls = cell_class(mi, r, c)
            if cls < 0 or cls == LAND:
                # The vehicle stops where it struck (or at the edge it crossed); the cell is kept on the grid.
                state[STATUS] = FAILED
                cause = CAUSE_LEFT_MAP if cls < 0 else CAUSE_GROUNDING
                if cls == LAND:
                    state[TR], state[TC] = r, c
                return reward + mf[MF_R_FAIL], 1.0, np.int64(-1), True, cause
            state[TR], state[TC] = r, c
            if r == mi[MI_GOAL_R] and c == mi[MI_GOAL_C]:
                state[STATUS] = GOAL
                return reward + mf[MF_R_GOAL], 0.0, np.int64(-1), True, CAUSE_NONE
        if spread > 0.0:
            # The filter's spread, decided by the same draw: where u lies within its outcome's band is, given
            # the band, uniform and independent of it; the band's lowest `spread` spreads, the quarter of that
            # giving the direction. Multiplications only: this is on every move of the search.
            if cells == 1:
                low, width = 0.0, mf[MF_P_OK]
            elif cells == 2:
                low, width = mf[MF_P_OK], mf[MF_P_OVER]
            else:
                low, width = mf[MF_P_OK] + mf[MF_P_OVER], mf[MF_P_UNDER]
            reach = spread * width
            offset = u - low
            if offset < reach:
                state[TR], state[TC] = spread_cell(mi, state[TR], state[TC], min(np.int64(4.0 * offset / reach), 3))
        return reward, 0.0, np.int64(-1), False, CAUSE_NONE
    # localize
    reward = mf[MF_R_LOC]
    p, cause = surfacing_risk(mi, mf, state[TR], state[TC])
    if p > 0.0 and u >= 1.0 - p:   # p > 0: a u of exactly 1 (erf's rounding) risks nothing
        state[STATUS] = FAILED
        return reward + mf[MF_R_FAIL], 1.0, np.int64(-1), True, cause
    fr, fc = np.int64(state[TR]), np.int64(state[TC])
    sigma = mf[MF_GPS_SIGMA]
    if sigma > 0.0:
        nr = min(max(fr + np.int64(np.round(z_row * sigma)), 0), mi[MI_H] - 1)
        nc = min(max(fc + np.int64(np.round(z_col * sigma)), 0), w - 1)
        # A vehicle on the surface knows it is afloat: a fix on land is an outlier its navigator rejects,
        # keeping the fix cell of the true position (the error it would otherwise introduce is below a cell).
        if cell_class(mi, nr, nc) != LAND:
            fr, fc = nr, nc
    state[DR], state[DC] = fr, fc
    state[FIXED] = 1
    return reward, 0.0, np.int64(fr * w + fc), False, CAUSE_NONE


@njit(cache=True, nogil=True, inline="always")
def drawn_transition(state, action, mi, mf, spread):
    """`transition` with its draws from numba's stream (see `sampled_transition`). The draws are written out
    here rather than returned by a helper: a returned tuple of draws cost the compiled step about 9 %."""
    u = np.random.random()
    z_row = z_col = 0.0
    if action == LOCALIZE and mf[MF_GPS_SIGMA] > 0.0:
        z_row = np.random.standard_normal()
        z_col = np.random.standard_normal()
    return transition(state, action, u, z_row, z_col, mi, mf, spread)


@njit(cache=True, nogil=True, inline="always")
def sampled_transition(state, action, mi, mf):
    """`transition` with its draws from numba's stream: the motion outcome always, the GPS error only for
    a fix with GPS noise set (so a noise-free model draws one number per step)."""
    return drawn_transition(state, action, mi, mf, 0.0)


@njit(STEP_SIG, cache=True, nogil=True)
def auv_step(state, action, mi, mf):
    """The generative model for the search."""
    r, c, o, terminal, cause = sampled_transition(state, action, mi, mf)
    return r, c, o, terminal


@njit(STEP_SIG, cache=True, nogil=True)
def auv_spread_step(state, action, mi, mf):
    """The generative model for the search as the belief sees it: after a move the true cell spreads as the
    particle filter spreads its particles (`transition`'s `spread`), so that the search predicts the risk the
    belief will show (docs/DESIGN.md §2.1)."""
    r, c, o, terminal, cause = drawn_transition(state, action, mi, mf, mf[MF_FILTER_SPREAD])
    return r, c, o, terminal


@njit(SIM_STEP_SIG, cache=True, nogil=True)
def auv_sim_step(state, action, mi, mf):
    """The generative model with the failure cause, for the schedule's Monte-Carlo."""
    return sampled_transition(state, action, mi, mf)


@njit(PROGRESS_SIG, cache=True, nogil=True)
def auv_progress(state, mi, mf):
    """The waypoint index of the dead-reckoned cell (-1 off the path)."""
    return path_position(mi, state[DR], state[DC])


@njit(cache=True, nogil=True, inline="always")
def nominal_rollout(state, steps_left, gamma, mi, mf, spread):
    """Nominal LLP behaviour: move; localize only when move is unavailable (see the module docstring).
    `spread`: the probability of the filter's spread after a move (`transition`; 0 for the plain model)."""
    g_r, g_c, discount = 0.0, 0.0, 1.0
    for _ in range(steps_left):
        if move_available(state, mi):
            action = MOVE
        elif localize_available(state, mi, mf):
            action = LOCALIZE
        else:
            break  # stuck (cannot happen with exact fixes: a fix puts the dead-reckoned cell on a route)
        r, c, o, terminal, cause = drawn_transition(state, action, mi, mf, spread)
        g_r += discount * r
        g_c += discount * c
        discount *= gamma
        if terminal:
            break
    return g_r, g_c


@njit(ROLLOUT_SIG, cache=True, nogil=True)
def auv_rollout(state, steps_left, gamma, mi, mf):
    return nominal_rollout(state, steps_left, gamma, mi, mf, 0.0)


@njit(ROLLOUT_SIG, cache=True, nogil=True)
def auv_spread_rollout(state, steps_left, gamma, mi, mf):
    return nominal_rollout(state, steps_left, gamma, mi, mf, mf[MF_FILTER_SPREAD])


@njit(LEGAL_SIG, cache=True, nogil=True)
def auv_legal(state, mi, mf):
    """Bit MOVE if move is available, bit LOCALIZE if localize is; localize if neither (never empty)."""
    mask = np.int64(0)
    if move_available(state, mi):
        mask |= np.int64(1 << MOVE)
    if localize_available(state, mi, mf) or mask == 0:
        mask |= np.int64(1 << LOCALIZE)
    return mask


@njit(cache=True, nogil=True)
def true_step(state, action, draws, mi, mf):
    """The real vehicle's step, with draws [u, z_row, z_col] from its own stream (see `w2l_mission.sim.run`)."""
    return transition(state, action, draws[0], draws[1], draws[2], mi, mf, 0.0)


@dataclass(frozen=True)
class GridModel:
    """The paper-grid model: its compiled arrays and the run's operations on its state and belief.

    The belief is an (N, 2) array of true cells; the dead-reckoned cell, a function of the action history,
    is shared by all particles and kept in the vehicle's state (`grid_belief.py`).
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
    min_depth: int = 0   # the search's shortest horizon on this route (`build_auv_model`, docs/DESIGN.md §3)
    state_dim: int = STATE_DIM
    n_draws: int = 3

    # the route, as the plan, the exports and the review see it (metric.py offers the same)
    @property
    def n_points(self) -> int:
        """The decision points on the route: the path's cells."""
        return len(self.path)

    @property
    def route_length_m(self) -> float:
        from w2l_mission.geo.path import path_length_m

        return path_length_m(self.path, self.cell_size)

    def point_cells(self, indices) -> np.ndarray:
        """(n, 2) (row, col) cell coordinates of decision points."""
        return self.path[np.asarray(list(indices), np.int64)].astype(float).reshape(-1, 2)

    def path_waypoints(self, indices) -> list[int]:
        """Decision points as path waypoints: the same."""
        return [int(i) for i in indices]

    def mission_points(self, grid, schedule) -> list[int]:
        """The decision points that become mission waypoints: the path's turns, start, goal and surfacings."""
        from w2l_mission.geo.path import route_indices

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
        from w2l_mission.problems.auv import grid_belief

        return grid_belief.initial_belief(self.start, n)

    def root_states(self, belief, state, out) -> None:
        from w2l_mission.problems.auv import grid_belief

        grid_belief.root_states(belief, state[DR], state[DC], state[FIXED], out)

    def belief_move(self, belief, state):
        from w2l_mission.problems.auv import grid_belief

        return grid_belief.belief_move(belief, state[DR], state[DC], self.mi, self.mf, self.reinvigoration)

    def fix_risk(self, belief, state) -> float:
        """The fraction of particles a surfacing now would lose: each counts its cell's surfacing risk."""
        from w2l_mission.problems.auv import grid_belief

        return float(grid_belief.surfacing_loss(belief, self.mi, self.mf))

    def belief_fix(self, belief, state) -> None:
        from w2l_mission.problems.auv import grid_belief

        grid_belief.belief_localize(belief, state[DR], state[DC], float(self.mf[MF_GPS_SIGMA]), self.mi)

    def slot_cells(self, values) -> np.ndarray:
        """Positions as the state holds them (cells) as (row, col) cell coordinates."""
        return np.asarray(values, dtype=np.float64)

    def belief_cells(self, belief) -> np.ndarray:
        """(N, 2) float32 (row, col) cell coordinates, for the review."""
        return belief.astype(np.float32)


def _tie_caches() -> None:
    """The compiled functions inline the shared layout's and the grid's constants: recompile with them."""
    import w2l_mission.geo.grid as grid_module
    import w2l_mission.problems.auv.layout as layout_module
    from w2l_mission._cache import depends_on

    depends_on((grid_module, layout_module), cell_class, surfacing_risk, cell_direction, path_position, move_available,
               localize_available, transition, drawn_transition, sampled_transition, spread_cell,
               nominal_rollout, true_step)


_tie_caches()
