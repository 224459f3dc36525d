"""The drift-line model's compiled kernels: a vehicle that follows its route exactly along the track and drifts
across it at a constant rate per metre, drawn anew at every fix.

State (float64[9]): the shared slots of `w2l_mission.problems.auv.layout` -- true position (row, col) in cells,
dead-reckoned position (row, col) in cells, status, just fixed -- then POINT (the decision point the vehicle
believes it is at: the path's cell index), ERROR (the cross-track error, metres, positive to the left of the
direction of travel) and RATE (metres of cross-track error per metre travelled).

move: to the next path cell; ERROR grows by RATE times the leg's length; the true position is the dead-reckoned
one moved ERROR metres along the leg's left normal. Beyond the corridor's half-width the vehicle is lost
(cause grounding: the corridor is the route's clearance from land). Reaching the last cell ends the run at the
goal. localize: in a no-surface cell (the true position's) the surfacing fails (cause no-surface); otherwise the
fix puts the vehicle back on its track (ERROR 0, true = dead-reckoned) and a new RATE is drawn, N(0, sigma).
A second fix straight after one is not offered: it would learn nothing.

`mi`: [H, W, N, classes (H*W), path (2N)]; `mf`: the scalars below, then per decision point the left normal of
the leg into it (2N, unit, in cells) and that leg's length (N, metres; 0 at the start).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from w2l_mission.geo.grid import NO_SURFACE
from w2l_mission.problems.auv.layout import (
    ACTIVE, CAUSE_GROUNDING, CAUSE_NO_SURFACE, CAUSE_NONE, DC, DR, FAILED, FIXED, GOAL, LOCALIZE, MOVE, STATUS, TC, TR,
)
from w2l_mission.solver.interface import LEGAL_SIG, PROGRESS_SIG, ROLLOUT_SIG, SIM_STEP_SIG, STATE_DTYPE, STEP_SIG

POINT, ERROR, RATE = 6, 7, 8
STATE_DIM = 9
MI_H, MI_W, MI_N = 0, 1, 2
MI_HEADER = 3
MF_R_MOVE, MF_R_LOC, MF_R_GOAL, MF_R_FAIL, MF_CELL, MF_HALF_WIDTH, MF_SIGMA_RATE, MF_FIX_OUTSIDE_NS = range(8)
MF_HEADER = 8


@njit(cache=True, nogil=True)
def path_cell(mi, k):
    off = MI_HEADER + mi[MI_H] * mi[MI_W] + 2 * k
    return mi[off], mi[off + 1]


@njit(cache=True, nogil=True)
def cell_class(mi, row, col):
    """The class of the cell nearest to (row, col) in cell coordinates; -1 off the grid."""
    i, j = np.int64(np.floor(row + 0.5)), np.int64(np.floor(col + 0.5))
    if i < 0 or j < 0 or i >= mi[MI_H] or j >= mi[MI_W]:
        return -1
    return mi[MI_HEADER + i * mi[MI_W] + j]


@njit(cache=True, nogil=True)
def place(state, k, mi, mf):
    """The dead-reckoned position at path cell `k`, the true one ERROR metres off it along the leg's normal."""
    r, c = path_cell(mi, k)
    offset = state[ERROR] / mf[MF_CELL]
    state[DR], state[DC] = r, c
    state[TR] = r + offset * mf[MF_HEADER + 2 * k]
    state[TC] = c + offset * mf[MF_HEADER + 2 * k + 1]
    state[POINT] = k


@njit(cache=True, nogil=True)
def transition(state, action, z_rate, mi, mf):
    """One step, `state` mutated; `z_rate` ~ N(0, 1) draws a fix's new drift rate. (reward, cost, observation,
    terminal, cause); a terminal state, or a move from the last cell, is a zero step that changes nothing."""
    if state[STATUS] != ACTIVE:
        return 0.0, 0.0, np.int64(-1), True, CAUSE_NONE
    k = np.int64(state[POINT])
    n = mi[MI_N]
    if action == MOVE:
        if k >= n - 1:
            return 0.0, 0.0, np.int64(-1), False, CAUSE_NONE
        k += 1
        state[ERROR] += state[RATE] * mf[MF_HEADER + 2 * n + k]
        state[FIXED] = 0.0
        place(state, k, mi, mf)
        if abs(state[ERROR]) > mf[MF_HALF_WIDTH]:
            state[STATUS] = FAILED
            return mf[MF_R_MOVE] + mf[MF_R_FAIL], 1.0, np.int64(-1), True, CAUSE_GROUNDING
        if k == n - 1:
            state[STATUS] = GOAL
            return mf[MF_R_MOVE] + mf[MF_R_GOAL], 0.0, np.int64(-1), True, CAUSE_NONE
        return mf[MF_R_MOVE], 0.0, np.int64(-1), False, CAUSE_NONE
    if cell_class(mi, state[TR], state[TC]) == NO_SURFACE:
        state[STATUS] = FAILED
        return mf[MF_R_LOC] + mf[MF_R_FAIL], 1.0, np.int64(-1), True, CAUSE_NO_SURFACE
    state[ERROR] = 0.0
    state[RATE] = mf[MF_SIGMA_RATE] * z_rate
    state[FIXED] = 1.0
    place(state, k, mi, mf)
    return mf[MF_R_LOC], 0.0, np.int64(0), False, CAUSE_NONE


@njit(cache=True, nogil=True)
def sampled_transition(state, action, mi, mf):
    z = np.random.standard_normal() if action == LOCALIZE else 0.0
    return transition(state, action, z, mi, mf)


@njit(cache=True, nogil=True)
def move_available(state, mi):
    return np.int64(state[POINT]) < mi[MI_N] - 1


@njit(cache=True, nogil=True)
def localize_available(state, mi, mf):
    if state[FIXED] == 1.0:
        return False
    return not (mf[MF_FIX_OUTSIDE_NS] > 0.0 and cell_class(mi, state[DR], state[DC]) == NO_SURFACE)


@njit(STEP_SIG, cache=True, nogil=True)
def drift_step(state, action, mi, mf):
    r, c, o, terminal, _cause = sampled_transition(state, action, mi, mf)
    return r, c, o, terminal


@njit(SIM_STEP_SIG, cache=True, nogil=True)
def drift_sim_step(state, action, mi, mf):
    return sampled_transition(state, action, mi, mf)


@njit(LEGAL_SIG, cache=True, nogil=True)
def drift_legal(state, mi, mf):
    """MOVE where there is a next cell, LOCALIZE where offered; LOCALIZE when nothing else is (never empty)."""
    move = move_available(state, mi)
    fix = localize_available(state, mi, mf) or not move
    return (np.int64(move) << MOVE) | (np.int64(fix) << LOCALIZE)


@njit(PROGRESS_SIG, cache=True, nogil=True)
def drift_progress(state, mi, mf):
    return np.int64(state[POINT])


@njit(ROLLOUT_SIG, cache=True, nogil=True)
def drift_rollout(state, steps_left, gamma, mi, mf):
    """Keep moving (no fix by chance): a leaf's value is the risk of going on blind. An active vehicle can always
    move (the last cell ends the run), so the rollout ends at the goal, at a loss or after `steps_left`."""
    returns = np.zeros(2)
    discount = 1.0
    terminal = state[STATUS] != ACTIVE
    steps = 0
    while not terminal and steps < steps_left:
        reward, cost, _o, terminal, _cause = transition(state, MOVE, 0.0, mi, mf)
        returns[0] += discount * reward
        returns[1] += discount * cost
        discount *= gamma
        steps += 1
    return returns[0], returns[1]


# --- the belief: particles are whole states, each with its own error and rate ---------------------------
@njit(cache=True, nogil=True)
def share_vehicle(particles, vehicle, mi, mf):
    """The vehicle's own slots (where it believes it is, its fix flag) in every particle, each particle's true
    position placed by its own error."""
    for p in range(particles.shape[0]):
        particles[p, FIXED], particles[p, STATUS] = vehicle[FIXED], ACTIVE
        place(particles[p], np.int64(vehicle[POINT]), mi, mf)


@njit(cache=True, nogil=True)
def initial_particles(n, mi, mf):
    out = np.zeros((n, STATE_DIM), STATE_DTYPE)
    for p in range(n):
        out[p, RATE] = mf[MF_SIGMA_RATE] * np.random.standard_normal()
        out[p, STATUS] = ACTIVE
        place(out[p], 0, mi, mf)
    return out


@njit(cache=True, nogil=True)
def belief_move(particles, vehicle, mi, mf):
    """Every particle through the vehicle's move; the failed and arrived ones removed and counted, the rest
    resampled back to N. (failed, reached, deprived); deprived: none survived, the belief drawn anew."""
    n = particles.shape[0]
    share_vehicle(particles, vehicle, mi, mf)
    keep = np.empty(n, np.int64)
    kept = failed = reached = 0
    for p in range(n):
        transition(particles[p], MOVE, 0.0, mi, mf)
        if particles[p, STATUS] == FAILED:
            failed += 1
        elif particles[p, STATUS] == GOAL:
            reached += 1
        else:
            keep[kept] = p
            kept += 1
    if kept == 0:
        fresh = initial_particles(n, mi, mf)
        for p in range(n):
            particles[p, :] = fresh[p]
            place(particles[p], np.int64(vehicle[POINT]) + 1, mi, mf)
        return failed, reached, failed == n
    survivors = particles[keep[:kept]].copy()
    for p in range(n):
        particles[p, :] = survivors[p if p < kept else np.random.randint(kept)]
    return failed, reached, False


@njit(cache=True, nogil=True)
def fix_risk(particles, mi):
    lost = 0
    for p in range(particles.shape[0]):
        lost += cell_class(mi, particles[p, TR], particles[p, TC]) == NO_SURFACE
    return lost / particles.shape[0]


@njit(cache=True, nogil=True)
def belief_fix(particles, vehicle, mi, mf):
    """After a fix every particle is on the track with a new rate from the prior (the fix tells nothing of it)."""
    for p in range(particles.shape[0]):
        particles[p, ERROR] = 0.0
        particles[p, RATE] = mf[MF_SIGMA_RATE] * np.random.standard_normal()
    share_vehicle(particles, vehicle, mi, mf)
