"""The AUV's generative model (DESIGN §2) as compiled functions over a numeric state.

State (int64[6]): [true row, true col, dead-reckoned row, dead-reckoned col, status, fixed]; status ACTIVE,
GOAL or FAILED; fixed = 1 right after an exact fix. Actions: MOVE = 0, LOCALIZE = 1. The grid, the direction field and the goal travel in one int64
array `mi`, the probabilities and rewards in one float64 array `mf` (layouts below), so the generic search
of `w2l_mission.pomdp.search` can pass them through without knowing what they are.

move: the command u = direction[dead-reckoned cell]; the dead-reckoned cell advances one cell along u; the
true cell advances 1 cell (p_move_ok), 2 cells (p_overshoot) or none (p_undershoot) along u. Every traversed
cell is checked in order: off the grid -> failed (left-map), LAND -> failed (grounding), the goal -> goal
(also the first cell of an overshoot: the vehicle is done once it is there). move is not available when the
dead-reckoned cell is the goal (the vehicle believes it is there but has not arrived) or has no command.
localize: the true cell NO_SURFACE -> failed (no-surface); else the fix (the true cell, plus GPS noise if set)
becomes the dead-reckoned cell. A second localize straight after an exact fix (no move in between) is not
available: it would observe the same cell again, so it buys nothing towards the goal or the failure
probability and costs r_localize; a discounted, depth-limited search still likes it, because it pushes a
risky stretch (a lane ahead) one step further beyond the horizon, and without this rule CC-POMCP at the
paper's parameters surfaces on the spot for ever in front of a lane (found on ENV-TRAINING). With GPS noise a
repeated fix does add information, so it stays available. With the planner parameter
`fix_outside_no_surface` = 1 (off at the paper's parameters), localize is also unavailable where the
dead-reckoned cell is NO_SURFACE: the vehicle knows where it believes it is, and a fix planned inside a lane
is one no sane policy takes; without the rule the search's forced first try of every action at every node
surfaces in the lane over and over on a lane crossing, and those exploratory failures, averaged into the
cost values above them, make crossing look far riskier than it is (docs/THRESHOLD.md).
Rewards: r_move per move, r_localize per localize, r_goal on arrival, r_fail on failure; cost 1 on entering
failure.

Rollout policy beyond the tree (documented choice): the nominal LLP behaviour -- keep moving, localize only
when move is unavailable (the dead-reckoned cell is the goal). It never surfaces by chance, so a leaf's value is the risk of continuing blind;
a uniformly random rollout would instead surface in lanes half the time and make every leaf near a lane
look fatal regardless of what the tree decides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from w2l_mission.errors import input_error
from w2l_mission.geo.grid import LAND, NO_DIRECTION, NO_SURFACE, STEPS
from w2l_mission.params import ModelParams, PlannerParams
from w2l_mission.pomdp.search import LEGAL_SIG, ROLLOUT_SIG, STEP_SIG

MOVE, LOCALIZE = 0, 1
N_ACTIONS = 2
ACTION_NAMES = ("move", "localize")
ACTIVE, GOAL, FAILED = 0, 1, 2
# state layout; FIXED = 1 right after an exact fix (no move since), see `localize_available`
TR, TC, DR, DC, STATUS, FIXED = 0, 1, 2, 3, 4, 5
STATE_DIM = 6
# failure causes (also the compiled transition's fifth return value)
CAUSE_NONE, CAUSE_GROUNDING, CAUSE_LEFT_MAP, CAUSE_NO_SURFACE = 0, 1, 2, 3
CAUSE_NAMES = {CAUSE_NONE: None, CAUSE_GROUNDING: "grounding", CAUSE_LEFT_MAP: "left-map",
               CAUSE_NO_SURFACE: "no-surface"}
# mi layout: header, then classes (H*W), then direction (H*W), row-major
MI_H, MI_W, MI_GOAL_R, MI_GOAL_C = 0, 1, 2, 3
MI_HEADER = 4
# mf layout
MF_P_OK, MF_P_OVER, MF_P_UNDER, MF_R_GOAL, MF_R_MOVE, MF_R_LOC, MF_R_FAIL, MF_GPS_SIGMA, MF_FIX_OUTSIDE_NS = range(9)
MF_SIZE = 9
STEPS_NB = np.ascontiguousarray(STEPS, dtype=np.int64)  # a small global array, frozen into the code


@dataclass(frozen=True)
class AUVModel:
    """The compiled model's arrays plus what the planners need to know about them."""

    mi: np.ndarray
    mf: np.ndarray
    shape: tuple[int, int]
    goal: tuple[int, int]
    r_min: float   # the smallest and largest reward of one step, for lambda_max
    r_max: float

    @property
    def classes(self) -> np.ndarray:
        h, w = self.shape
        return self.mi[MI_HEADER:MI_HEADER + h * w].reshape(h, w)

    @property
    def direction(self) -> np.ndarray:
        h, w = self.shape
        return self.mi[MI_HEADER + h * w:MI_HEADER + 2 * h * w].reshape(h, w)


def build_model(classes: np.ndarray, direction: np.ndarray, goal, model: ModelParams,
                planner: PlannerParams, cell_size: float = 1.0) -> AUVModel:
    """Pack a grid, its direction field and the parameters into the compiled model's arrays.

    Probabilities are checked here, in Python, because the compiled code trusts them.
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
    if abs(sum(probs) - 1.0) > 1e-9:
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
    mi = np.concatenate([np.array([h, w, gr, gc], np.int64), classes.astype(np.int64).ravel(),
                         direction.astype(np.int64).ravel()])
    sigma_cells = model.gps_noise_m / cell_size if cell_size > 0 else 0.0
    mf = np.array([model.p_move_ok, model.p_overshoot, model.p_undershoot, planner.r_goal, planner.r_move,
                   planner.r_localize, planner.r_fail, sigma_cells,
                   float(planner.fix_outside_no_surface)], np.float64)
    outcomes = (planner.r_move, planner.r_move + planner.r_goal, planner.r_move + planner.r_fail,
                planner.r_localize, planner.r_localize + planner.r_fail)
    return AUVModel(mi=mi, mf=mf, shape=(h, w), goal=(gr, gc), r_min=min(outcomes), r_max=max(outcomes))


def initial_state(start) -> np.ndarray:
    """The state at the start: true and dead-reckoned cell both at `start`, active, not just fixed (the
    start position is known, but a first fix there is the planner's choice)."""
    return np.array([start[0], start[1], start[0], start[1], ACTIVE, 0], np.int64)


# --- compiled core --------------------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def cell_class(mi, r, c):
    """The class of (r, c), or -1 off the grid."""
    h, w = mi[MI_H], mi[MI_W]
    if r < 0 or r >= h or c < 0 or c >= w:
        return -1
    return mi[MI_HEADER + r * w + c]


@njit(cache=True, nogil=True)
def cell_direction(mi, r, c):
    h, w = mi[MI_H], mi[MI_W]
    if r < 0 or r >= h or c < 0 or c >= w:
        return NO_DIRECTION
    return mi[MI_HEADER + h * w + r * w + c]


@njit(cache=True, nogil=True)
def move_available(state, mi):
    """move needs a command: none when the dead-reckoned cell is the goal (or has no route to the path)."""
    if state[DR] == mi[MI_GOAL_R] and state[DC] == mi[MI_GOAL_C]:
        return False
    return cell_direction(mi, state[DR], state[DC]) != NO_DIRECTION


@njit(cache=True, nogil=True)
def localize_available(state, mi, mf):
    """Not straight after an exact fix (see the module docstring); always with GPS noise. With
    `fix_outside_no_surface`, also not where the dead-reckoned cell is NO_SURFACE (see the module docstring)."""
    if mf[MF_FIX_OUTSIDE_NS] > 0.0 and cell_class(mi, state[DR], state[DC]) == NO_SURFACE:
        return False
    return state[FIXED] == 0 or mf[MF_GPS_SIGMA] > 0.0


@njit(cache=True, nogil=True)
def transition(state, action, u, z_row, z_col, mi, mf):
    """One step of the model, mutating `state`; deterministic given the draws.

    `u` ~ U[0, 1) picks the motion outcome, `z_row`, `z_col` ~ N(0, 1) the GPS error of a fix (used only
    if the GPS noise is set). Returns (reward, cost, observation, terminal, cause); the observation of a
    localize is the fixed cell as row*W + col, a move observes nothing (-1). Calling it on a terminal state
    or with move unavailable is the caller's error; it then returns a zero step that changes nothing.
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
            r, c = state[TR] + dr, state[TC] + dc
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
        return reward, 0.0, np.int64(-1), False, CAUSE_NONE
    # localize
    reward = mf[MF_R_LOC]
    if cell_class(mi, state[TR], state[TC]) == NO_SURFACE:
        state[STATUS] = FAILED
        return reward + mf[MF_R_FAIL], 1.0, np.int64(-1), True, CAUSE_NO_SURFACE
    fr, fc = state[TR], state[TC]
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


@njit(cache=True, nogil=True)
def sampled_transition(state, action, mi, mf):
    """`transition` with its draws from numba's stream: the motion outcome always, the GPS error only for
    a fix with GPS noise set (so a noise-free model draws one number per step)."""
    u = np.random.random()
    z_row = z_col = 0.0
    if action == LOCALIZE and mf[MF_GPS_SIGMA] > 0.0:
        z_row = np.random.standard_normal()
        z_col = np.random.standard_normal()
    return transition(state, action, u, z_row, z_col, mi, mf)


@njit(STEP_SIG, cache=True, nogil=True)
def auv_step(state, action, mi, mf):
    """The generative model for the search."""
    r, c, o, terminal, cause = sampled_transition(state, action, mi, mf)
    return r, c, o, terminal


@njit(ROLLOUT_SIG, cache=True, nogil=True)
def auv_rollout(state, steps_left, gamma, mi, mf):
    """Nominal LLP behaviour: move; localize only when move is unavailable (see the module docstring)."""
    g_r, g_c, discount = 0.0, 0.0, 1.0
    for _ in range(steps_left):
        if move_available(state, mi):
            action = MOVE
        elif localize_available(state, mi, mf):
            action = LOCALIZE
        else:
            break  # stuck (cannot happen with exact fixes: a fix puts the dead-reckoned cell on a route)
        r, c, o, terminal, cause = sampled_transition(state, action, mi, mf)
        g_r += discount * r
        g_c += discount * c
        discount *= gamma
        if terminal:
            break
    return g_r, g_c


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
def true_step(state, action, u, z_row, z_col, mi, mf):
    """The real vehicle's step, with draws from its own stream (see `w2l_mission.sim.run`)."""
    return transition(state, action, u, z_row, z_col, mi, mf)


def auv_problem(model: AUVModel):
    """The AUV model as a `Problem` for `w2l_mission.pomdp.planner.OnlinePlanner`."""
    from w2l_mission.pomdp.planner import Problem

    return Problem(step=auv_step, rollout=auv_rollout, legal=auv_legal, mi=model.mi, mf=model.mf,
                   n_actions=N_ACTIONS, r_min=model.r_min, r_max=model.r_max)
