"""The paper-grid model's belief: a particle filter over the true cell (docs/DESIGN.md, "`paper-grid`").

Particles are an (N, 2) int64 array of (row, col); the dead-reckoned cell is one value shared by all of them
(it is a function of the action history), kept in the vehicle's state. Draws come from numba's stream, which
`w2l_mission.sim.run` seeds once per run. This is the paper's filter, kept for the study: its
reinvigoration moves particles sideways, which the vehicle's motion never does, and so adds risk of its own
(docs/DESIGN.md, "`paper-grid`"); the metric model's filter (`problems/auv/metric/belief.py`) needs none.

After a move every particle is propagated with the same command through the model's own transition, so the
filter and the planner agree on the physics. Particles that fail are removed and counted (their fraction is
the step's "failed-particle fraction" of docs/DESIGN.md, "Metrics"); particles that reach the goal are removed
too, because the vehicle is still running and so has not arrived. The survivors are kept and topped up to N by copying
random survivors, then each particle is moved one cell in a random direction with probability
`reinvigoration` (onto a navigable non-goal cell only), which keeps the cloud from collapsing onto a few
cells. If nothing survives, the belief is reset to the dead-reckoned cell and the caller records it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from w2l_mission.geo.grid import LAND
from w2l_mission.problems.auv.grid.kernels import STATE_DIM, cell_class, spread_cell, surfacing_risk, transition
from w2l_mission.problems.auv.layout import ACTIVE, DC, DR, FAILED, FIXED, GOAL, MOVE, STATUS, TC, TR
from w2l_mission.solver.interface import STATE_DTYPE


def initial_belief(start, n_particles: int) -> np.ndarray:
    """All particles at the start cell."""
    cells = np.empty((n_particles, 2), np.int64)
    cells[:, 0], cells[:, 1] = start[0], start[1]
    return cells


@njit(cache=True, nogil=True)
def _reinvigorate(cells, fraction, mi):
    if fraction <= 0.0:
        return
    for i in range(cells.shape[0]):
        if np.random.random() < fraction:
            cells[i, 0], cells[i, 1] = spread_cell(mi, cells[i, 0], cells[i, 1], np.random.randint(4))


@njit(cache=True, nogil=True)
def belief_move(cells, dr_row, dr_col, mi, mf, reinvigoration):
    """Propagate the belief through one move from dead-reckoned cell (dr_row, dr_col), in place.

    Returns (failed, reached_goal, deprived): the number of particles that failed and that reached the
    goal, and whether every particle failed. When none survives (all failed, or some failed and the rest
    reached the goal the vehicle has not reached) the belief is reset to the new dead-reckoned cell.
    """
    n = cells.shape[0]
    state = np.empty(STATE_DIM, STATE_DTYPE)
    survivors = np.empty((n, 2), np.int64)
    n_survivors = 0
    failed = 0
    reached = 0
    new_dr_row, new_dr_col = dr_row, dr_col
    for i in range(n):
        state[TR], state[TC], state[DR], state[DC] = cells[i, 0], cells[i, 1], dr_row, dr_col
        state[STATUS], state[FIXED] = ACTIVE, 0
        transition(state, MOVE, np.random.random(), 0.0, 0.0, mi, mf, 0.0)
        new_dr_row, new_dr_col = np.int64(state[DR]), np.int64(state[DC])
        if state[STATUS] == FAILED:
            failed += 1
        elif state[STATUS] == GOAL:
            reached += 1
        else:
            survivors[n_survivors, 0], survivors[n_survivors, 1] = np.int64(state[TR]), np.int64(state[TC])
            n_survivors += 1
    if n_survivors == 0:
        for i in range(n):
            cells[i, 0], cells[i, 1] = new_dr_row, new_dr_col
        return failed, reached, failed == n
    for i in range(n_survivors):
        cells[i, 0], cells[i, 1] = survivors[i, 0], survivors[i, 1]
    for i in range(n_survivors, n):
        k = np.random.randint(n_survivors)
        cells[i, 0], cells[i, 1] = survivors[k, 0], survivors[k, 1]
    _reinvigorate(cells, reinvigoration, mi)
    return failed, reached, False


@njit(cache=True, nogil=True)
def belief_localize(cells, fix_row, fix_col, sigma_cells, mi):
    """After a fix: every particle at the fixed cell, or spread around it by the GPS noise (in cells) onto
    navigable cells when the noise is set."""
    fix_row, fix_col = np.int64(fix_row), np.int64(fix_col)
    for i in range(cells.shape[0]):
        r, c = fix_row, fix_col
        if sigma_cells > 0.0:
            rr = fix_row + np.int64(np.round(np.random.standard_normal() * sigma_cells))
            cc = fix_col + np.int64(np.round(np.random.standard_normal() * sigma_cells))
            cls = cell_class(mi, rr, cc)
            if cls >= 0 and cls != LAND:
                r, c = rr, cc
        cells[i, 0], cells[i, 1] = r, c


@njit(cache=True, nogil=True)
def surfacing_loss(cells, mi, mf):
    """The expected fraction of particles a surfacing now would lose: the mean of their cells' surfacing risk
    (1 in a no-surface zone, the traffic's p elsewhere). No draw: the belief's prediction is an expectation."""
    total = 0.0
    for i in range(cells.shape[0]):
        p, _cause = surfacing_risk(mi, mf, cells[i, 0], cells[i, 1])
        total += p
    return total / cells.shape[0]


@njit(cache=True, nogil=True)
def root_states(cells, dr_row, dr_col, fixed, out):
    """The search's root particles: each belief cell with the vehicle's dead-reckoned cell and fix flag."""
    for i in range(cells.shape[0]):
        out[i, TR], out[i, TC] = cells[i, 0], cells[i, 1]
        out[i, DR], out[i, DC] = dr_row, dr_col
        out[i, STATUS] = ACTIVE
        out[i, FIXED] = fixed


# These functions inline the model's transition and cell lookups: recompile them when kernels.py changes.
def _tie_caches() -> None:
    import w2l_mission.geo.grid as grid_module
    import w2l_mission.problems.auv.grid.kernels as model_module
    import w2l_mission.problems.auv.layout as layout_module
    from w2l_mission._cache import depends_on

    depends_on((model_module, grid_module, layout_module), _reinvigorate, belief_move, belief_localize, surfacing_loss,
               root_states)


_tie_caches()
