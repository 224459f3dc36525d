"""The paper's cell model of the AUV, `paper-grid` (docs/DESIGN.md, "`paper-grid`"): its compiled kernels over a
numeric state.

State (float64[6], whole numbers): [true row, true col, dead-reckoned row, dead-reckoned col, status, fixed];
status ACTIVE, GOAL or FAILED; fixed = 1 right after an exact fix. Actions: MOVE = 0, LOCALIZE = 1. The grid,
the direction field, the goal and the path index travel in one int64 array `mi`, the probabilities and
rewards in one float64 array `mf` (layouts below), so the generic search of `w2l_mission.solver.search` can
pass them through without knowing what they are. This is the study's model: one move is one cell, whatever
the cell size, and the noise acts along the command only; a real mission uses the `metric` model
(`problems/auv/metric/`). The particle filter is `belief.py`, the run's operations `model.py` (`GridModel`), the
packing of the arrays `builder.py`.

move: the command u = direction[dead-reckoned cell]; the dead-reckoned cell advances one cell along u; the
true cell advances 1 cell (p_move_ok), 2 cells (p_overshoot) or none (p_undershoot) along u. Every traversed
cell is checked in order: off the grid -> failed (left-map), LAND -> failed (grounding), the goal -> goal
(also the first cell of an overshoot: the vehicle is done once it is there). move is not available when the
dead-reckoned cell is the goal (the vehicle believes it is there but has not arrived) or has no command.
localize: fails with the surfacing's risk at the true cell (`surfacing_risk`): 1 in a NO_SURFACE cell (cause
no-surface), the traffic's p elsewhere (cause traffic, docs/DESIGN.md, "Traffic"), decided by the step's uniform
draw `u` (a fix has no motion outcome, so the draw the study always made serves, and traffic adds no draw);
else the fix (the true cell, plus GPS noise if set)
becomes the dead-reckoned cell. A second exact fix straight after one is not an action: it leaves the state
as it is (the same cells, and the search's horizon, counted in moves, `problem().horizon_actions`, does not
move) at the cost of r_localize, so for every lambda >= 0 it is worth r_localize less than what follows it, at
the same cost -- dominated, never the optimum. Offered, it is chosen by estimation noise alone, and under a
binding budget that noise is multiplied by lambda: offered on ENV-TUNNEL, repeats are two fifths of `cc-pomcp`'s
fixes (docs/THRESHOLD.md). Under the paper's horizon in steps the same rule is what keeps CC-POMCP at the paper's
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

import numpy as np
from numba import njit

from w2l_mission.geo.grid import LAND, NO_DIRECTION, NO_SURFACE, STEPS
from w2l_mission.problems.auv.layout import (
    ACTIVE, CAUSE_GROUNDING, CAUSE_LEFT_MAP, CAUSE_NO_SURFACE, CAUSE_NONE, CAUSE_TRAFFIC, DC, DR, FAILED, FIXED, GOAL,
    LOCALIZE, MOVE, STATUS, TC, TR,
)
from w2l_mission.solver.interface import (
    KERNEL_OPTIONS, LEGAL_SIG, PROGRESS_SIG, ROLLOUT_SIG, SIM_STEP_SIG, STATE_DTYPE, STEP_SIG,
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
    and traffic elsewhere (0 without a traffic layer). The one place a fix's risk is read (docs/DESIGN.md,
    "Traffic")."""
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
    """The particle filter's reinvigoration of one particle (`belief.py`): the cell one step in direction k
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

    One function, for speed: it is inlined into every step of the search and of the particle filter, and the
    move's cell-by-cell walk, its failure checks and the filter's spread share the state's values in registers.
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


@njit(STEP_SIG, **KERNEL_OPTIONS)
def auv_step(state, action, mi, mf):
    """The generative model for the search."""
    r, c, o, terminal, cause = sampled_transition(state, action, mi, mf)
    return r, c, o, terminal


@njit(STEP_SIG, **KERNEL_OPTIONS)
def auv_spread_step(state, action, mi, mf):
    """The generative model for the search as the belief sees it: after a move the true cell spreads as the
    particle filter spreads its particles (`transition`'s `spread`), so that the search predicts the risk the
    belief will show (docs/DESIGN.md, "`paper-grid`")."""
    r, c, o, terminal, cause = drawn_transition(state, action, mi, mf, mf[MF_FILTER_SPREAD])
    return r, c, o, terminal


@njit(SIM_STEP_SIG, **KERNEL_OPTIONS)
def auv_sim_step(state, action, mi, mf):
    """The generative model with the failure cause, for the schedule's Monte-Carlo."""
    return sampled_transition(state, action, mi, mf)


@njit(SIM_STEP_SIG, **KERNEL_OPTIONS)
def auv_spread_sim_step(state, action, mi, mf):
    """`auv_spread_step` with the failure cause: the optimal schedule's passes on the search's own model, for
    the reference that allocates CC-POMCP's budget (`plan.allocation`)."""
    return drawn_transition(state, action, mi, mf, mf[MF_FILTER_SPREAD])


@njit(PROGRESS_SIG, **KERNEL_OPTIONS)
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


@njit(ROLLOUT_SIG, **KERNEL_OPTIONS)
def auv_rollout(state, steps_left, gamma, mi, mf):
    return nominal_rollout(state, steps_left, gamma, mi, mf, 0.0)


@njit(ROLLOUT_SIG, **KERNEL_OPTIONS)
def auv_spread_rollout(state, steps_left, gamma, mi, mf):
    return nominal_rollout(state, steps_left, gamma, mi, mf, mf[MF_FILTER_SPREAD])


@njit(LEGAL_SIG, **KERNEL_OPTIONS)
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


def _tie_caches() -> None:
    """The compiled functions inline the shared layout's and the grid's constants: recompile with them."""
    import w2l_mission.geo.grid as grid_module
    import w2l_mission.problems.auv.layout as layout_module
    from w2l_mission._cache import depends_on

    depends_on((grid_module, layout_module), cell_class, surfacing_risk, cell_direction, path_position, move_available,
               localize_available, transition, drawn_transition, sampled_transition, spread_cell,
               nominal_rollout, true_step)


_tie_caches()
