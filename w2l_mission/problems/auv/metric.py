"""The vehicle's navigation in metres, `metric` (docs/DESIGN.md §2.2): the model of a real mission.

The grid is only the map. True and dead-reckoned positions are continuous, in metres in the grid's frame
(`row_m` southwards from the north edge, `col_m` eastwards from the west edge, so the cell of a point is
`floor(row_m / cell_size)`). The vehicle flies its route as its autopilot does: straight from where it
believes it is to the next station, a station being a point of the route every `decision_spacing_m` at
most (the simplified route's turns, with points added on long legs). One move = one such leg; a decision
(move or localize) is taken at every station.

State (float64[12]): true row_m, col_m | dead-reckoned row_m, col_m | status | fixed | target (index of the
station the vehicle heads for) | along-track and cross-track error rates (metres of error per metre
travelled, drawn at every fix) | the current's error east and north (m/s, drawn once per run) | a safe radius.
After these, where the mission has them: the run's factor on the % errors where they are known only as a
range (12), and a learning navigator's estimates, accumulators and covariance (`navigator.py`, 13-60).

move, a leg of length L from the dead-reckoned position to the target station: the dead-reckoned position
becomes the station. The true position moves by the same commanded displacement, plus the along-track error
(rate * L + random walk * sqrt(L) * N(0,1)) along the leg's heading and the cross-track error across it,
plus, with `velocity_reference = "water"`, the drift of the current over the leg's time L / speed (forecast
at the true position plus the run's error). The true track is checked against the collision raster (`hazard`,
finer than the planning grid) by sphere tracing a clearance field: land or the map's edge anywhere on the
track fails the run (grounding / left-map), at the point of contact. Reaching the last station by dead
reckoning arrives at the goal when the true position is within `goal_radius_m` of it; otherwise move is not
available and the vehicle must surface, as in the paper's model. The last station, the recovery point, is
where the route last keeps `goal_radius_m` from land (`end_with_standoff`), not the goal cell on the beach.
localize: a surfacing fails with its risk at the true position (`surfacing_risk`): 1 in a no-surface zone
(no-surface), the traffic's p of the planning cell elsewhere (traffic, docs/DESIGN.md §2.5), decided by a
uniform draw made only where 0 < p < 1 (the true vehicle maps its otherwise unused random-walk normal to
one), so that without traffic every stream is as before. On the surface the
vehicle drifts with the current and the wind for the hold and the ascent/descent time (grounding there
fails too); the fix at the end is the true position plus the GPS error; the dead-reckoned position is reset
to it and the error rates are drawn anew (the "% of distance travelled" spec is the error accumulated since
the last fix). Without learning the current's error is not learnt from fixes; with `learn_from_fixes` the
navigator's Kalman filter updates its estimates from the fix, the dead-reckoned position is its corrected
one, and the vehicle steers with the estimates from then on (docs/DESIGN.md §2.2).

A fix's observation in the tree is a single symbol: after a fix the error is reset, so what follows depends
on the fix's exact position only through a few metres of offset from the route, while branching on it would
spread the simulations over hundreds of children that none visits twice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.ndimage import distance_transform_edt

from w2l_mission.errors import input_error
from w2l_mission.geo.grid import LAND, NO_SURFACE
from w2l_mission.params import NavigationParams, PlannerParams
from w2l_mission.problems.auv.grid import traffic_array
from w2l_mission.problems.auv.layout import (
    ACTIVE, CAUSE_GROUNDING, CAUSE_LEFT_MAP, CAUSE_NO_SURFACE, CAUSE_NONE, CAUSE_TRAFFIC, DC, DR, FAILED, FIXED, GOAL,
    HORIZON_ACTIONS, LOCALIZE, MOVE, N_ACTIONS, STATUS, TC, TR,
)
from w2l_mission.problems.auv.navigator import (
    EST_ALONG, EST_CROSS, EST_E, EST_N, NAVIGATED_STATE_DIM, covariance_of, navigator_fix, navigator_leg,
    navigator_slots, prior_covariance, psd_factor, reset_navigator,
)
from w2l_mission.solver.interface import (
    LEGAL_SIG, PROGRESS_SIG, ROLLOUT_SIG, SIM_STEP_SIG, STATE_DTYPE, STEP_SIG, Problem,
)
from w2l_mission.ziggurat import standard_normal

TARGET, RATE_ALONG, RATE_CROSS, CUR_E, CUR_N, SAFE = 6, 7, 8, 9, 10, 11
STATE_DIM = 12
# after these, where the model has them: the run's error scale (an error known only as a range), then a
# learning navigator's slots (`navigator.py`, from EST_E)
ERROR_SCALE = 12
SCALED_STATE_DIM = 13
N_DRAWS = 8  # per step: random walk along, across; GPS row, col; error rates along, across; surface drift row, col
CEP50_PER_SIGMA = math.sqrt(2.0 * math.log(2.0))   # circular error probable of a 2-D N(0, s^2 I) is 1.1774 s

# mi layout: the header alone (the rasters are in mf)
(MI_H, MI_W, MI_HF, MI_WF, MI_M, MI_OFF_STATIONS, MI_OFF_HAZARD, MI_OFF_CURRENT, MI_OFF_COARSE, MI_OFF_LEGS,
 MI_OFF_TRAFFIC) = range(11)
MI_HEADER = 11
# mf layout: scalars, then the stations (2M), the collision raster (HF*WF, see `hazard_codes`), the forecast
# current (2*H*W; read only when it varies over the map) and the clearance per planning cell (H*W, the least
# of its raster cells', coded as the raster is, no-surface where any of its raster cells is: small enough to
# stay in cache, it answers most look-ups in open water), then per station k the leg from station k - 1 to it
# (3M: length, unit vector), the move's common case precomputed, then the traffic's P(a surfacing fails) per
# planning cell (H*W; absent, MI_OFF_TRAFFIC = -1, without a traffic layer)
(MF_R_GOAL, MF_R_MOVE, MF_R_LOC, MF_R_FAIL, MF_FIX_OUTSIDE_NS, MF_SIGMA_ALONG, MF_SIGMA_CROSS, MF_RANDOM_WALK,
 MF_SPEED, MF_CURRENT_DRIFTS_DR, MF_CURRENT_SIGMA, MF_GPS_SIGMA, MF_SURFACE_TIME, MF_SURFACE_DRIFT_SIGMA,
 MF_GOAL_RADIUS, MF_FINE_CELL, MF_CELL, MF_CURRENT_VARIES, MF_CURRENT_E, MF_CURRENT_N, MF_INV_FINE,
 MF_INV_CELL, MF_INV_SPEED, MF_NO_REPEAT_FIX, MF_LEARN, MF_INV_CORRELATION_TIME, MF_RATES_PERSIST,
 MF_SCALE_LOW, MF_SCALE_HIGH, MF_SCALED, MF_RATE_VARIANCE_SCALE) = range(31)
MF_HEADER = 31
# the collision raster's codes: clearance >= 0 (water), LAND_CODE, NO_SURFACE_BASE - clearance (no-surface)
LAND_CODE = -1.0
NO_SURFACE_BASE = -2.0


# --- compiled core --------------------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def hazard_code(mi, mf, row_m, col_m):
    """The collision raster's code at a point (see `hazard_codes`); NaN off the map. Class and clearance share
    one value so that a point costs one memory read: the raster is large, and reads are the step's cost."""
    if row_m < 0.0 or col_m < 0.0:
        return np.nan
    i, j = np.int64(row_m * mf[MF_INV_FINE]), np.int64(col_m * mf[MF_INV_FINE])
    if i >= mi[MI_HF] or j >= mi[MI_WF]:
        return np.nan
    return mf[mi[MI_OFF_HAZARD] + i * mi[MI_WF] + j]


@njit(cache=True, nogil=True)
def code_class(code):
    if np.isnan(code):
        return -1
    if code >= 0.0:
        return 0
    if code == LAND_CODE:
        return LAND
    return NO_SURFACE


@njit(cache=True, nogil=True)
def code_clearance(code):
    if code >= 0.0:
        return code
    if code <= NO_SURFACE_BASE:
        return NO_SURFACE_BASE - code
    return 0.0


@njit(cache=True, nogil=True)
def hazard_class(mi, mf, row_m, col_m):
    """The collision raster's class at a point, -1 off the map."""
    return code_class(hazard_code(mi, mf, row_m, col_m))


@njit(cache=True, nogil=True)
def surface_class(mi, mf, row_m, col_m):
    """hazard_class for a surfacing, which asks only "water or not": the planning cell's code answers where
    it holds no no-surface raster cell and keeps a clearance (most of the map), the raster elsewhere."""
    if row_m >= 0.0 and col_m >= 0.0:
        i, j = np.int64(row_m * mf[MF_INV_CELL]), np.int64(col_m * mf[MF_INV_CELL])
        if i < mi[MI_H] and j < mi[MI_W] and mf[mi[MI_OFF_COARSE] + i * mi[MI_W] + j] > 0.0:
            return 0
    return hazard_class(mi, mf, row_m, col_m)


@njit(cache=True, nogil=True)
def surfacing_risk(mi, mf, row_m, col_m):
    """(P(a surfacing at this point fails), its cause): 1 and no-surface in a no-surface zone, the traffic's p of
    the planning cell and traffic elsewhere (0 without a traffic layer). The one place a fix's risk is read
    (docs/DESIGN.md §2.4)."""
    if surface_class(mi, mf, row_m, col_m) == NO_SURFACE:
        return 1.0, CAUSE_NO_SURFACE
    off = mi[MI_OFF_TRAFFIC]
    if off < 0:
        return 0.0, CAUSE_NONE
    i = min(max(np.int64(row_m * mf[MF_INV_CELL]), 0), mi[MI_H] - 1)
    j = min(max(np.int64(col_m * mf[MF_INV_CELL]), 0), mi[MI_W] - 1)
    return mf[off + i * mi[MI_W] + j], CAUSE_TRAFFIC


@njit(cache=True, nogil=True, inline="always")
def traffic_draw(state, mi, mf):
    """The uniform draw that decides a fix's traffic failure, from numba's stream only where 0 < p < 1 (0.0,
    which decides nothing there, elsewhere: no traffic layer, no draw)."""
    if mi[MI_OFF_TRAFFIC] < 0:
        return 0.0
    p, _cause = surfacing_risk(mi, mf, state[TR], state[TC])
    return np.random.random() if 0.0 < p < 1.0 else 0.0


@njit(cache=True, nogil=True, inline="always")
def uniform_of_normal(z):
    """A U[0, 1) value from a N(0, 1) one: 2 Phi(|z|) - 1 = erf(|z| / sqrt 2), 0 at the nominal z = 0 (so the
    nominal vehicle survives every risk under 1)."""
    return math.erf(abs(z) * 0.7071067811865476)


@njit(cache=True, nogil=True, inline="always")
def track_hazard(mi, mf, r0, c0, r1, c1, safe):
    """The first point of the straight track (r0, c0) -> (r1, c1) on land or off the map:
    (cause, row, col, safe at the end).

    `safe` is a known lower bound on the start point's distance to land or the map's edge (0: unknown). A
    track shorter than it needs no look-up at all (the end inherits safe - length). Otherwise sphere tracing:
    each step jumps by the clearance of the current point (a lower bound on the distance to the nearest
    blocked cell, `clearance_field`): the planning cell's where that is more than half a raster cell, else
    the raster cell's, at least half a raster cell, so the track is checked at sub-cell resolution where it
    comes close and in one or two look-ups of a small array in open water.
    """
    d_r, d_c = r1 - r0, c1 - c0
    bound = abs(d_r) + abs(d_c)   # at least the track's length, and no square root
    if bound < safe:
        return CAUSE_NONE, r1, c1, safe - bound
    return _trace(mi, mf, r0, c0, r1, c1)


@njit(cache=True, nogil=True)
def _trace(mi, mf, r0, c0, r1, c1):
    """track_hazard's sphere tracing, where the safe radius does not settle the track (kept out of line: the
    common case above is inlined into the model's steps, this loop would only make them slow to compile)."""
    d_r, d_c = r1 - r0, c1 - c0
    length = np.sqrt(d_r * d_r + d_c * d_c)
    inverse = 1.0 / length if length > 0.0 else 0.0
    half = 0.5 * mf[MF_FINE_CELL]
    inv_cell = mf[MF_INV_CELL]
    h, w = mi[MI_H], mi[MI_W]
    coarse = mi[MI_OFF_COARSE]
    s = 0.0
    while True:
        t = s * inverse if length > 0.0 else 1.0
        pr, pc = r0 + d_r * t, c0 + d_c * t
        left = length - s
        if pr >= 0.0 and pc >= 0.0:
            i, j = np.int64(pr * inv_cell), np.int64(pc * inv_cell)
            if i < h and j < w:
                clear = code_clearance(mf[coarse + i * w + j])
                if clear >= left:
                    return CAUSE_NONE, r1, c1, clear - left
                if clear > half:
                    s += clear
                    continue
        code = hazard_code(mi, mf, pr, pc)
        cls = code_class(code)
        if cls < 0:
            return CAUSE_LEFT_MAP, pr, pc, 0.0
        if cls == LAND:
            return CAUSE_GROUNDING, pr, pc, 0.0
        clear = code_clearance(code)
        if clear >= left:
            return CAUSE_NONE, r1, c1, clear - left
        s = min(length, s + max(clear, half))


@njit(cache=True, nogil=True, inline="always")
def forecast_current(mi, mf, row_m, col_m):
    """(east, north) m/s of the forecast current at a point (the nearest planning cell, clamped to the map)."""
    if mf[MF_CURRENT_VARIES] == 0.0:
        return mf[MF_CURRENT_E], mf[MF_CURRENT_N]
    h, w = mi[MI_H], mi[MI_W]
    cell = mf[MF_CELL]
    i = min(max(np.int64(row_m / cell), 0), h - 1)
    j = min(max(np.int64(col_m / cell), 0), w - 1)
    off = mi[MI_OFF_CURRENT]
    return mf[off + i * w + j], mf[off + h * w + i * w + j]


@njit(cache=True, nogil=True, inline="always")
def station(mi, mf, k):
    off = mi[MI_OFF_STATIONS]
    return mf[off + 2 * k], mf[off + 2 * k + 1]


@njit(cache=True, nogil=True, inline="always")
def move_available(state, mi):
    """move heads for the target station: none once the dead-reckoned position is at the last one."""
    return np.int64(state[TARGET]) < mi[MI_M]


@njit(cache=True, nogil=True)
def localize_available(state, mi, mf):
    """With `fix_outside_no_surface`, not where the dead-reckoned position is in a no-surface zone; under a
    horizon counted in steps (the paper's configuration), not straight after a fix (grid.py says why)."""
    if mf[MF_NO_REPEAT_FIX] > 0.0 and state[FIXED] == 1.0:
        return False
    return not (mf[MF_FIX_OUTSIDE_NS] > 0.0 and hazard_class(mi, mf, state[DR], state[DC]) == NO_SURFACE)


@njit(cache=True, nogil=True)
def _leg_ages(state, length, z_current_e, z_current_n, mf):
    """After a leg: the current's error takes its Gauss-Markov step (where it has a correlation time), and a
    learning navigator its prediction (`navigator.navigator_leg`)."""
    seconds = length * mf[MF_INV_SPEED]
    phi = 1.0
    if mf[MF_INV_CORRELATION_TIME] > 0.0:
        phi = math.exp(-seconds * mf[MF_INV_CORRELATION_TIME])
        kick = math.sqrt(1.0 - phi * phi) * mf[MF_CURRENT_SIGMA]
        state[CUR_E] = phi * state[CUR_E] + kick * z_current_e
        state[CUR_N] = phi * state[CUR_N] + kick * z_current_n
    if mf[MF_LEARN] > 0.0:
        navigator_leg(state, length, seconds * mf[MF_CURRENT_DRIFTS_DR], phi, mf[MF_CURRENT_SIGMA])


@njit(cache=True, nogil=True, inline="always")
def move(state, z_along, z_cross, z_current_e, z_current_n, mi, mf):
    """The move of the module docstring; `z_along`, `z_cross` ~ N(0, 1) draw the random walk, `z_current_*` the
    current's change over the leg (read only where it has a correlation time)."""
    target = np.int64(state[TARGET])
    n_stations = mi[MI_M]
    if target >= n_stations:
        return 0.0, 0.0, np.int64(-1), False, CAUSE_NONE
    s_r, s_c = station(mi, mf, target)
    v_r, v_c = s_r - state[DR], s_c - state[DC]
    if state[FIXED] == 0.0 and target > 0:
        # Not straight after a fix, the dead-reckoned position is the previous station: the leg is known.
        legs = mi[MI_OFF_LEGS] + 3 * target
        length, u_r, u_c = mf[legs], mf[legs + 1], mf[legs + 2]
    else:
        length = np.sqrt(v_r * v_r + v_c * v_c)
        inverse = 1.0 / length if length > 0.0 else 0.0
        u_r, u_c = v_r * inverse, v_c * inverse
    state[DR], state[DC] = s_r, s_c
    state[TARGET] = target + 1
    state[FIXED] = 0.0
    reward = mf[MF_R_MOVE]
    learning = mf[MF_LEARN] > 0.0
    if length > 0.0:
        rate_along, rate_cross = state[RATE_ALONG], state[RATE_CROSS]
        if learning:
            # the navigator corrects what it has learnt: the vehicle suffers the rest
            rate_along -= state[EST_ALONG]
            rate_cross -= state[EST_CROSS]
        along = rate_along * length
        cross = rate_cross * length
        if mf[MF_RANDOM_WALK] > 0.0:
            root = np.sqrt(length)
            along += mf[MF_RANDOM_WALK] * root * z_along
            cross += mf[MF_RANDOM_WALK] * root * z_cross
        r0, c0 = state[TR], state[TC]
        r1 = r0 + v_r + along * u_r + cross * u_c
        c1 = c0 + v_c + along * u_c - cross * u_r
        if mf[MF_CURRENT_DRIFTS_DR] > 0.0:
            east, north = forecast_current(mi, mf, r0, c0)
            current_e, current_n = state[CUR_E], state[CUR_N]
            if learning:
                # it steers against the forecast where it believes it is, and against its estimate
                if mf[MF_CURRENT_VARIES] > 0.0:
                    dr_east, dr_north = forecast_current(mi, mf, s_r - v_r, s_c - v_c)
                    east -= dr_east
                    north -= dr_north
                else:
                    east = north = 0.0
                current_e -= state[EST_E]
                current_n -= state[EST_N]
            seconds = length * mf[MF_INV_SPEED]
            r1 -= (north + current_n) * seconds
            c1 += (east + current_e) * seconds
        cause, hit_r, hit_c, state[SAFE] = track_hazard(mi, mf, r0, c0, r1, c1, state[SAFE])
        state[TR], state[TC] = hit_r, hit_c
        if cause != CAUSE_NONE:
            state[STATUS] = FAILED
            return reward + mf[MF_R_FAIL], 1.0, np.int64(-1), True, cause
        if learning or mf[MF_INV_CORRELATION_TIME] > 0.0:
            _leg_ages(state, length, z_current_e, z_current_n, mf)
    if target + 1 == n_stations:
        g_r, g_c = station(mi, mf, n_stations - 1)
        if (state[TR] - g_r) ** 2 + (state[TC] - g_c) ** 2 <= mf[MF_GOAL_RADIUS] ** 2:
            state[STATUS] = GOAL
            return reward + mf[MF_R_GOAL], 0.0, np.int64(-1), True, CAUSE_NONE
    return reward, 0.0, np.int64(-1), False, CAUSE_NONE


@njit(cache=True, nogil=True)
def surfacing(state, u, z_drift_r, z_drift_c, mi, mf):
    """A fix's surfacing, up to the GPS reading: its risk (`u` ~ U[0, 1) decides it: fails when u >= 1 - p,
    never at p = 0, always at p = 1), then the drift on the surface. Returns the cause of a failure (the state
    FAILED), CAUSE_NONE afloat."""
    p, cause = surfacing_risk(mi, mf, state[TR], state[TC])
    if p > 0.0 and u >= 1.0 - p:   # p > 0: a u of exactly 1 (erf's rounding) risks nothing
        state[STATUS] = FAILED
        return cause
    # Afloat, the vehicle drifts with the surface current whatever its navigation measures.
    east, north = forecast_current(mi, mf, state[TR], state[TC])
    t = mf[MF_SURFACE_TIME]
    wind = mf[MF_SURFACE_DRIFT_SIGMA] * t
    r0, c0 = state[TR], state[TC]
    r1 = r0 - (north + state[CUR_N]) * t + wind * z_drift_r
    c1 = c0 + (east + state[CUR_E]) * t + wind * z_drift_c
    cause, hit_r, hit_c, state[SAFE] = track_hazard(mi, mf, r0, c0, r1, c1, state[SAFE])
    state[TR], state[TC] = hit_r, hit_c
    if cause == CAUSE_NONE and surface_class(mi, mf, hit_r, hit_c) == NO_SURFACE:
        cause = CAUSE_NO_SURFACE
    if cause != CAUSE_NONE:
        state[STATUS] = FAILED
    return cause


@njit(cache=True, nogil=True)
def _navigator_fix(state, gps_r, gps_c, mi, mf):
    """A learning navigator's fix (`navigator.navigator_fix`): it predicts its drift on the surface with the
    forecast where it believes it is and its estimate, and compares the GPS with that."""
    t = mf[MF_SURFACE_TIME]
    east, north = forecast_current(mi, mf, state[DR], state[DC])
    drift_r = -(north + state[EST_N]) * t
    drift_c = (east + state[EST_E]) * t
    return navigator_fix(state, gps_r, gps_c, state[DR], state[DC], drift_r, drift_c, t,
                         mf[MF_SURFACE_DRIFT_SIGMA] * t, mf[MF_GPS_SIGMA], mf[MF_RANDOM_WALK],
                         mf[MF_RATES_PERSIST] > 0.0, mf[MF_SIGMA_ALONG] * mf[MF_RATE_VARIANCE_SCALE],
                         mf[MF_SIGMA_CROSS] * mf[MF_RATE_VARIANCE_SCALE])


@njit(cache=True, nogil=True)
def localize(state, u, z_gps_r, z_gps_c, z_rate_along, z_rate_cross, z_drift_r, z_drift_c, mi, mf):
    """The localize of the module docstring, each error drawn by its N(0, 1) argument; `u` ~ U[0, 1) decides
    the surfacing's risk (`surfacing`)."""
    reward = mf[MF_R_LOC]
    cause = surfacing(state, u, z_drift_r, z_drift_c, mi, mf)
    if cause != CAUSE_NONE:
        return reward + mf[MF_R_FAIL], 1.0, np.int64(-1), True, cause
    hit_r, hit_c = state[TR], state[TC]
    gps_r = hit_r + mf[MF_GPS_SIGMA] * z_gps_r
    gps_c = hit_c + mf[MF_GPS_SIGMA] * z_gps_c
    if mf[MF_LEARN] > 0.0:
        state[DR], state[DC] = _navigator_fix(state, gps_r, gps_c, mi, mf)
    else:
        state[DR], state[DC] = gps_r, gps_c
    if mf[MF_RATES_PERSIST] == 0.0:
        if mf[MF_SCALED] > 0.0:
            scale = state[ERROR_SCALE]
            state[RATE_ALONG] = mf[MF_SIGMA_ALONG] * scale * z_rate_along
            state[RATE_CROSS] = mf[MF_SIGMA_CROSS] * scale * z_rate_cross
        else:
            state[RATE_ALONG] = mf[MF_SIGMA_ALONG] * z_rate_along
            state[RATE_CROSS] = mf[MF_SIGMA_CROSS] * z_rate_cross
    state[FIXED] = 1.0
    if np.int64(state[TARGET]) >= mi[MI_M]:
        state[TARGET] = mi[MI_M] - 1   # believed at the goal but not there: head for it from the fix
    return reward, 0.0, np.int64(0), False, CAUSE_NONE


@njit(cache=True, nogil=True)
def transition(state, action, draws, mi, mf):
    """One step, mutating `state`; deterministic given `draws` (N_DRAWS standard normals, see N_DRAWS; a fix
    uses no random walk, so its traffic draw is the first of those, made uniform; a move uses no GPS error, so
    the current's change over the leg is drawn by those two).

    Returns (reward, cost, observation, terminal, cause). A terminal state, or move where none is available,
    gives a zero step that changes nothing.
    """
    if state[STATUS] != ACTIVE:
        return 0.0, 0.0, np.int64(-1), True, CAUSE_NONE
    if action == MOVE:
        return move(state, draws[0], draws[1], draws[2], draws[3], mi, mf)
    return localize(state, uniform_of_normal(draws[0]), draws[2], draws[3], draws[4], draws[5], draws[6], draws[7],
                    mi, mf)


@njit(cache=True, nogil=True, inline="always")
def sampled_transition(state, action, mi, mf):
    """`transition` with its draws from numba's stream, only those the step uses (no array, and the ziggurat's
    normals: this is the search's inner loop)."""
    if state[STATUS] != ACTIVE:
        return 0.0, 0.0, np.int64(-1), True, CAUSE_NONE
    if action == MOVE:
        z_along = z_cross = z_current_e = z_current_n = 0.0
        if mf[MF_RANDOM_WALK] > 0.0:
            z_along, z_cross = standard_normal(), standard_normal()
        if mf[MF_INV_CORRELATION_TIME] > 0.0:
            z_current_e, z_current_n = standard_normal(), standard_normal()
        return move(state, z_along, z_cross, z_current_e, z_current_n, mi, mf)
    return localize(state, traffic_draw(state, mi, mf), standard_normal(), standard_normal(), standard_normal(),
                    standard_normal(), standard_normal(), standard_normal(), mi, mf)


@njit(STEP_SIG, cache=True, nogil=True)
def metric_step(state, action, mi, mf):
    r, c, o, terminal, cause = sampled_transition(state, action, mi, mf)
    return r, c, o, terminal


@njit(SIM_STEP_SIG, cache=True, nogil=True)
def metric_sim_step(state, action, mi, mf):
    return sampled_transition(state, action, mi, mf)


@njit(PROGRESS_SIG, cache=True, nogil=True)
def metric_progress(state, mi, mf):
    """The last station the dead-reckoned position reached."""
    return np.int64(state[TARGET]) - 1


@njit(ROLLOUT_SIG, cache=True, nogil=True)
def metric_rollout(state, steps_left, gamma, mi, mf):
    """The nominal behaviour, as grid.py's: move; localize only when move is unavailable.

    The same few lines as `grid.auv_rollout` (and `metric_legal` as `grid.auv_legal`), on purpose: numba
    inlines a model's own functions here, where one shared kernel would reach them through function types,
    an indirect call per step of the search's inner loop."""
    g_r, g_c, discount = 0.0, 0.0, 1.0
    for _ in range(steps_left):
        if move_available(state, mi):
            action = MOVE
        elif localize_available(state, mi, mf):
            action = LOCALIZE
        else:
            break
        r, c, o, terminal, cause = sampled_transition(state, action, mi, mf)
        g_r += discount * r
        g_c += discount * c
        discount *= gamma
        if terminal:
            break
    return g_r, g_c


@njit(LEGAL_SIG, cache=True, nogil=True)
def metric_legal(state, mi, mf):
    mask = np.int64(0)
    if move_available(state, mi):
        mask |= np.int64(1 << MOVE)
    if localize_available(state, mi, mf) or mask == 0:
        mask |= np.int64(1 << LOCALIZE)
    return mask


# --- the particle filter: particles are whole states ----------------------------------------------------
@njit(cache=True, nogil=True)
def navigator_prior(mf):
    """A learning navigator's covariance at the start: its rates' variance that of the error scale's prior
    where the scale is known only as a range (E[s^2] sigma^2: it does not know the run's scale)."""
    v = mf[MF_RATE_VARIANCE_SCALE]
    return prior_covariance(mf[MF_CURRENT_SIGMA], mf[MF_SIGMA_ALONG] * v, mf[MF_SIGMA_CROSS] * v)


@njit(cache=True, nogil=True)
def _draw_prior(out, mi, mf):
    """Every row: at the start, error rates and the current's error drawn from their priors."""
    s_r, s_c = station(mi, mf, 0)
    navigated = mf[MF_LEARN] > 0.0
    if navigated:
        prior = navigator_prior(mf)
    for k in range(out.shape[0]):
        if navigated:
            reset_navigator(out[k], prior, s_r, s_c)
        scale = 1.0
        if mf[MF_SCALED] > 0.0:
            scale = mf[MF_SCALE_LOW] + (mf[MF_SCALE_HIGH] - mf[MF_SCALE_LOW]) * np.random.random()
        if out.shape[1] > STATE_DIM:
            out[k, ERROR_SCALE] = scale
        out[k, TR], out[k, TC], out[k, DR], out[k, DC] = s_r, s_c, s_r, s_c
        out[k, STATUS], out[k, FIXED], out[k, TARGET] = ACTIVE, 0.0, 1.0
        out[k, RATE_ALONG] = mf[MF_SIGMA_ALONG] * scale * standard_normal()
        out[k, RATE_CROSS] = mf[MF_SIGMA_CROSS] * scale * standard_normal()
        out[k, CUR_E] = mf[MF_CURRENT_SIGMA] * standard_normal()
        out[k, CUR_N] = mf[MF_CURRENT_SIGMA] * standard_normal()
        out[k, SAFE] = 0.0


@njit(cache=True, nogil=True)
def _share_vehicle(particles, vehicle):
    """The dead-reckoned position, target and fix flag are the vehicle's own, the same in every particle, and so
    is a learning navigator's state (its estimates and covariance)."""
    for k in range(particles.shape[0]):
        particles[k, DR], particles[k, DC] = vehicle[DR], vehicle[DC]
        particles[k, TARGET], particles[k, FIXED], particles[k, STATUS] = vehicle[TARGET], vehicle[FIXED], ACTIVE
        for i in range(EST_E, particles.shape[1]):
            particles[k, i] = vehicle[i]


@njit(cache=True, nogil=True)
def belief_move(particles, vehicle, mi, mf):
    """Propagate every particle through the move the vehicle makes from `vehicle` (its state before it).

    Particles that fail, or arrive while the vehicle is still running, are removed and counted; the rest are
    resampled back to N by copying. No noise is added: particles differ by their own error rates and current,
    so the cloud does not collapse, and any added spread would be risk the vehicle does not have.
    Returns (failed, reached, deprived).
    """
    n = particles.shape[0]
    _share_vehicle(particles, vehicle)
    keep = np.empty(n, np.int64)
    kept = 0
    failed = 0
    reached = 0
    for k in range(n):
        metric_sim_step(particles[k], MOVE, mi, mf)
        status = particles[k, STATUS]
        if status == FAILED:
            failed += 1
        elif status == GOAL:
            reached += 1
        else:
            keep[kept] = k
            kept += 1
    if kept == 0:
        # Nothing is left to say where the vehicle is: restart the cloud at its dead-reckoned position.
        _draw_prior(particles, mi, mf)
        for k in range(n):
            particles[k, TR], particles[k, TC] = particles[k, DR], particles[k, DC]
            particles[k, SAFE] = 0.0
        return failed, reached, failed == n
    survivors = particles[keep[:kept]].copy()
    for k in range(n):
        src = k if k < kept else np.random.randint(kept)
        particles[k, :] = survivors[src]
    return failed, reached, False


@njit(cache=True, nogil=True)
def fix_risk(particles, vehicle, mi, mf):
    """The fraction of particles a surfacing now would lose (in a no-surface zone, struck by traffic, or
    drifting ashore): each counts its surfacing risk p in expectation, not by a draw, plus (1 - p) times a
    loss on the drift; the drift's normals are drawn as the step draws them."""
    n = particles.shape[0]
    state = np.empty(particles.shape[1], STATE_DTYPE)
    lost = 0.0
    for k in range(n):
        state[:] = particles[k]
        state[DR], state[DC], state[TARGET], state[FIXED] = vehicle[DR], vehicle[DC], vehicle[TARGET], 0.0
        p, _cause = surfacing_risk(mi, mf, state[TR], state[TC])
        # the fix's six normals in the step's order, the GPS and rate ones unused: only the surfacing can fail
        for _unused in range(4):
            standard_normal()
        z_drift_r, z_drift_c = standard_normal(), standard_normal()
        # u = 0 fails only where p = 1, so this is the drift's loss (or 1 at p = 1)
        drift_lost = surfacing(state, 0.0, z_drift_r, z_drift_c, mi, mf) != CAUSE_NONE
        lost += p + (1.0 - p) * (1.0 if drift_lost else 0.0)
    return lost / n


@njit(cache=True, nogil=True)
def belief_fix(particles, vehicle, mi, mf):
    """After a fix (the vehicle's new dead-reckoned position): the true position is the fix less a GPS error,
    the error rates start anew (where they persist each particle keeps its own), each particle keeps its
    current. A learning navigator's Kalman posterior is exact for the model's linear-Gaussian errors, so
    there the particles are drawn from it: position, current and rates (docs/DESIGN.md §2.3)."""
    _share_vehicle(particles, vehicle)
    if mf[MF_LEARN] > 0.0:
        factor = psd_factor(covariance_of(vehicle))
        n_errors = factor.shape[0]
        z = np.empty(n_errors)
        delta = np.empty(n_errors)
        for k in range(particles.shape[0]):
            for i in range(n_errors):
                z[i] = standard_normal()
            for i in range(n_errors):
                delta[i] = 0.0
                for j in range(i + 1):
                    delta[i] += factor[i, j] * z[j]
            particles[k, TR], particles[k, TC] = vehicle[DR] + delta[0], vehicle[DC] + delta[1]
            particles[k, CUR_E], particles[k, CUR_N] = vehicle[EST_E] + delta[2], vehicle[EST_N] + delta[3]
            particles[k, RATE_ALONG] = vehicle[EST_ALONG] + delta[4]
            particles[k, RATE_CROSS] = vehicle[EST_CROSS] + delta[5]
            particles[k, SAFE] = 0.0
        return
    for k in range(particles.shape[0]):
        particles[k, TR] = vehicle[DR] + mf[MF_GPS_SIGMA] * standard_normal()
        particles[k, TC] = vehicle[DC] + mf[MF_GPS_SIGMA] * standard_normal()
        particles[k, SAFE] = 0.0
        if mf[MF_RATES_PERSIST] == 0.0:
            scale = particles[k, ERROR_SCALE] if mf[MF_SCALED] > 0.0 else 1.0
            particles[k, RATE_ALONG] = mf[MF_SIGMA_ALONG] * scale * standard_normal()
            particles[k, RATE_CROSS] = mf[MF_SIGMA_CROSS] * scale * standard_normal()


@njit(cache=True, nogil=True)
def initial_particles(n, state_dim, mi, mf):
    out = np.empty((n, state_dim), STATE_DTYPE)
    _draw_prior(out, mi, mf)
    return out


def _tie_caches() -> None:
    import w2l_mission.geo.grid as grid_module
    import w2l_mission.problems.auv.layout as layout_module
    import w2l_mission.problems.auv.navigator as navigator_module
    import w2l_mission.ziggurat as ziggurat_module
    from w2l_mission._cache import depends_on

    depends_on((grid_module, layout_module, navigator_module, ziggurat_module),
               hazard_code, code_class, code_clearance, hazard_class, surface_class, surfacing_risk, traffic_draw,
               uniform_of_normal, track_hazard, _trace, forecast_current, station, move_available,
               localize_available, _leg_ages, move, surfacing, _navigator_fix, localize, navigator_prior, transition,
               sampled_transition, _draw_prior, _share_vehicle, belief_move, fix_risk, belief_fix, initial_particles)


_tie_caches()


# --- building the model ---------------------------------------------------------------------------------
def hazard_codes(clearance: np.ndarray, land: np.ndarray | None, zone: np.ndarray) -> np.ndarray:
    """The raster's one float per cell (`hazard_code`): the clearance (`clearance_field`, >= 0) in water,
    LAND_CODE on `land`, NO_SURFACE_BASE - clearance in a no-surface `zone`."""
    code = clearance.copy()
    if land is not None:
        code[land] = LAND_CODE
    code[zone] = NO_SURFACE_BASE - clearance[zone]
    return code


def clearance_field(blocked: np.ndarray, fine: float) -> np.ndarray:
    """Per raster cell, a lower bound (m) on the distance from any point of the cell to the nearest blocked
    cell (land, or beyond the map's edge): centre-to-centre distance less a cell diagonal (half for the
    point's offset in its cell, half for the blocked cell's extent)."""
    padded = np.pad(~blocked, 1, constant_values=False)
    distance = distance_transform_edt(padded)[1:-1, 1:-1] * fine
    return np.maximum(distance - fine * math.sqrt(2.0), 0.0)


def end_with_standoff(vertices: np.ndarray, clearance: np.ndarray, fine: float, standoff: float) -> np.ndarray:
    """The route cut where it last keeps `standoff` metres from land before the goal: the recovery point.

    A goal cell on a beach lies a fraction of a cell from land, so an arrival there would carry a risk set by
    the cell size; a standoff in metres makes the final approach the same at any cell size. Unchanged where
    the goal already keeps the standoff (or no point of the route does).
    """
    hf, wf = clearance.shape

    def clear_at(point) -> float:
        i, j = int(point[0] // fine), int(point[1] // fine)
        return float(clearance[i, j]) if 0 <= i < hf and 0 <= j < wf else 0.0

    if clear_at(vertices[-1]) >= standoff:
        return vertices
    for k in range(len(vertices) - 1, 0, -1):
        a, b = vertices[k - 1], vertices[k]
        steps = max(1, int(np.ceil(np.hypot(*(b - a)) / (0.5 * fine))))
        for t in np.linspace(1.0, 0.0, steps + 1)[1:]:
            point = a + (b - a) * t
            if clear_at(point) >= standoff:
                return np.vstack([vertices[:k], point[None, :]])
    return vertices


def stations_along(points: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """The route's vertices with points added so that no leg is longer than `spacing`; (stations (M, 2), is
    a vertex of the route (M,) bool)."""
    out, vertex = [points[0]], [True]
    for a, b in zip(points[:-1], points[1:]):
        pieces = max(1, math.ceil(float(np.hypot(*(b - a))) / spacing - 1e-9))
        for k in range(1, pieces + 1):
            out.append(a + (b - a) * (k / pieces))
            vertex.append(k == pieces)
    return np.array(out, np.float64), np.array(vertex, bool)


def sigma_rates(nav: NavigationParams) -> tuple[float, float]:
    """The 1-sigma error rates per axis (fractions of distance) from the spec as given."""
    scale = 1.0 / CEP50_PER_SIGMA if nav.error_spec == "CEP50" else 1.0
    return nav.along_track_pct / 100.0 * scale, nav.cross_track_pct / 100.0 * scale


@dataclass(frozen=True)
class MetricModel:
    """The metric model: its compiled arrays and the run's operations on its state and belief."""

    mi: np.ndarray
    mf: np.ndarray
    shape: tuple[int, int]
    cell_size: float
    r_min: float
    r_max: float
    stations: np.ndarray = field(repr=False)          # (M, 2) row_m, col_m
    station_is_vertex: np.ndarray = field(repr=False)  # (M,) a turn of the route (or start, goal)
    station_path_index: np.ndarray = field(repr=False)  # (M,) the nearest path waypoint, for the exports
    kind: str = "metric"
    state_dim: int = STATE_DIM
    n_draws: int = N_DRAWS
    min_depth: int = 0   # the search's shortest horizon on this route (`build_auv_model`, docs/DESIGN.md §3)

    @property
    def n_stations(self) -> int:
        return len(self.stations)

    # the route, as the plan, the exports and the review see it (grid.py offers the same)
    @property
    def n_points(self) -> int:
        """The decision points on the route: its stations."""
        return len(self.stations)

    @property
    def route_length_m(self) -> float:
        return float(np.hypot(*np.diff(self.stations, axis=0).T).sum())

    def point_cells(self, indices) -> np.ndarray:
        """(n, 2) fractional (row, col) cell coordinates of stations."""
        return self.stations[np.asarray(list(indices), np.int64)] / self.cell_size - 0.5

    def path_waypoints(self, indices) -> list[int]:
        """Stations as their nearest path waypoints (the review's map draws the path)."""
        return [int(self.station_path_index[i]) for i in indices]

    def mission_points(self, grid, schedule) -> list[int]:
        """The stations that become mission waypoints: the route's turns (start and goal among them) and the
        surfacings; the others lie on a straight leg between two of these."""
        surfacing = set(schedule)
        return [i for i in range(self.n_stations) if self.station_is_vertex[i] or i in surfacing]

    @property
    def start_cell(self) -> tuple[int, int]:
        return tuple(int(v) for v in self.stations[0] // self.cell_size)

    @property
    def goal_cell(self) -> tuple[int, int]:
        return tuple(int(v) for v in self.stations[-1] // self.cell_size)

    def problem(self) -> Problem:
        return Problem(step=metric_step, rollout=metric_rollout, legal=metric_legal, mi=self.mi, mf=self.mf,
                       n_actions=N_ACTIONS, r_min=self.r_min, r_max=self.r_max, horizon_actions=HORIZON_ACTIONS,
                       min_depth=self.min_depth)

    @property
    def sim_step(self):
        return metric_sim_step

    @property
    def progress(self):
        return metric_progress

    @property
    def legal(self):
        return metric_legal

    @property
    def learns(self) -> bool:
        """The navigator learns its persistent errors at every fix (`navigator.py`)."""
        return self.mf[MF_LEARN] > 0.0

    def initial_state(self, rng=None) -> np.ndarray:
        """The vehicle at the start, its error rates and current drawn from `rng` (the mean with None)."""
        if rng is not None:
            return self.initial_states(1, rng)[0]
        s_r, s_c = self.stations[0]
        state = np.zeros(self.state_dim, STATE_DTYPE)
        state[:STATE_DIM] = [s_r, s_c, s_r, s_c, ACTIVE, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        if self.state_dim > STATE_DIM:
            state[ERROR_SCALE] = 0.5 * (self.mf[MF_SCALE_LOW] + self.mf[MF_SCALE_HIGH])   # the range's mean
        if self.learns:
            state[EST_E:] = navigator_slots(navigator_prior(self.mf), s_r, s_c)
        return state

    def fixed_at(self, state, index: int, earlier=()) -> np.ndarray:
        """`state` (its error rates and current error kept: drawn as a fix draws them) moved to just before the
        fix at station `index` that starts a leg of the optimal schedule (plan/optimal.py takes the fix): true
        and dead-reckoned position both the station, heading for the next one.

        A learning navigator's knowledge there depends on the fixes before, which a leg does not know
        (docs/DESIGN.md §7.1): it is what fixes at the stations `earlier` and then at `index` teach
        (`learnt_covariance`); without `earlier`, one fix at `index` after the start (without drift on the
        surface, about the least any schedule with a fix there knows). The position is known before the fix.
        The estimates are the errors less a draw from that posterior, made from the row's own error draws
        (scaled by the filter's factor), so no other stream moves."""
        out = np.array(state, STATE_DTYPE)   # one state, or one per row
        r, c = self.stations[index]
        out[..., TR], out[..., TC], out[..., DR], out[..., DC] = r, c, r, c
        out[..., STATUS], out[..., FIXED], out[..., TARGET], out[..., SAFE] = ACTIVE, 1.0, index + 1, 0.0
        if self.learns:
            self._learnt_before(out, [*earlier, index])
        return out

    def _learnt_before(self, out: np.ndarray, fixes) -> None:
        rows = out.reshape(-1, out.shape[-1])
        posterior = self.learnt_covariance(fixes)
        known = np.zeros_like(posterior)
        known[2:, 2:] = posterior[2:, 2:]   # the position known: the leg starts at the station
        rows[:, EST_E:] = navigator_slots(known, *self.stations[fixes[-1]])
        mf = self.mf
        scale = rows[:, ERROR_SCALE] if mf[MF_SCALED] > 0.0 else np.ones(len(rows))
        current = np.full(len(rows), mf[MF_CURRENT_SIGMA])
        sigmas = np.column_stack([current, current, mf[MF_SIGMA_ALONG] * scale, mf[MF_SIGMA_CROSS] * scale])
        errors = rows[:, [CUR_E, CUR_N, RATE_ALONG, RATE_CROSS]]
        z = np.divide(errors, sigmas, out=np.zeros_like(errors), where=sigmas > 0.0)
        # rates drawn anew at the fix are not the filter's to know: their estimates stay 0
        learnt = 4 if mf[MF_RATES_PERSIST] > 0.0 else 2
        left = z[:, :learnt] @ psd_factor(known[2:2 + learnt, 2:2 + learnt]).T
        for k, slot in enumerate((EST_E, EST_N, EST_ALONG, EST_CROSS)[:learnt]):
            rows[:, slot] = errors[:, k] - left[:, k]

    def learnt_covariance(self, fixes) -> np.ndarray:
        """The navigator's covariance right after fixes at the stations `fixes` (in order along the route),
        the vehicle flying the stations from the start: the Kalman filter's own prediction and updates, which
        do not depend on what the fixes show."""
        state = self.initial_state(None)
        mf = self.mf
        drifts = mf[MF_CURRENT_DRIFTS_DR]
        t = mf[MF_SURFACE_TIME]
        rate_scale = mf[MF_RATE_VARIANCE_SCALE]
        done = 0
        for fix in fixes:
            for k in range(done + 1, int(fix) + 1):
                length = float(np.hypot(*(self.stations[k] - self.stations[k - 1])))
                seconds = length * mf[MF_INV_SPEED]
                phi = math.exp(-seconds * mf[MF_INV_CORRELATION_TIME])
                navigator_leg(state, length, seconds * drifts, phi, mf[MF_CURRENT_SIGMA])
            r, c = self.stations[fix]
            navigator_fix(state, r, c, r, c, 0.0, 0.0, t, mf[MF_SURFACE_DRIFT_SIGMA] * t, mf[MF_GPS_SIGMA],
                          mf[MF_RANDOM_WALK], mf[MF_RATES_PERSIST] > 0.0, mf[MF_SIGMA_ALONG] * rate_scale,
                          mf[MF_SIGMA_CROSS] * rate_scale)
            done = int(fix)
        return covariance_of(state)

    def initial_states(self, n: int, rng) -> np.ndarray:
        """`n` start states drawn from `rng` at once (a generator's draws are sequential: the same numbers as
        `n` calls of `initial_state(rng)`), without a Python call per run."""
        z = rng.standard_normal((int(n), 4))
        out = np.tile(self.initial_state(None), (int(n), 1))
        mf = self.mf
        scale = 1.0
        if mf[MF_SCALED] > 0.0:
            # after the normals, so that the same seed draws the same errors as without the range
            scale = mf[MF_SCALE_LOW] + (mf[MF_SCALE_HIGH] - mf[MF_SCALE_LOW]) * rng.random(int(n))
            out[:, ERROR_SCALE] = scale
        out[:, RATE_ALONG] = mf[MF_SIGMA_ALONG] * scale * z[:, 0]
        out[:, RATE_CROSS] = mf[MF_SIGMA_CROSS] * scale * z[:, 1]
        out[:, CUR_E] = mf[MF_CURRENT_SIGMA] * z[:, 2]
        out[:, CUR_N] = mf[MF_CURRENT_SIGMA] * z[:, 3]
        return out

    def draws(self, rng) -> np.ndarray:
        return rng.standard_normal(N_DRAWS)

    def nominal_draws(self) -> np.ndarray:
        return np.zeros(N_DRAWS)

    def true_step(self, state, action, draws):
        return transition(state, action, draws, self.mi, self.mf)

    def can_move(self, state) -> bool:
        return bool(move_available(state, self.mi))

    def command(self, state) -> int:
        """The station the move heads for."""
        return int(state[TARGET])

    def cells(self, state):
        cs = self.cell_size
        return ((int(state[TR] // cs), int(state[TC] // cs)), (int(state[DR] // cs), int(state[DC] // cs)))

    def positions_m(self, state):
        return (float(state[TR]), float(state[TC])), (float(state[DR]), float(state[DC]))

    def initial_belief(self, n: int, rng=None) -> np.ndarray:
        return initial_particles(int(n), int(self.state_dim), self.mi, self.mf)

    def root_states(self, belief, state, out) -> None:
        out[:] = belief
        _share_vehicle(out, state)

    def belief_move(self, belief, state):
        return belief_move(belief, state, self.mi, self.mf)

    def fix_risk(self, belief, state) -> float:
        return float(fix_risk(belief, state, self.mi, self.mf))

    def belief_fix(self, belief, state) -> None:
        belief_fix(belief, state, self.mi, self.mf)

    def slot_cells(self, values) -> np.ndarray:
        """Positions as the state holds them (metres) as fractional (row, col) cell coordinates."""
        return np.asarray(values, dtype=np.float64) / self.cell_size - 0.5

    def belief_cells(self, belief) -> np.ndarray:
        """(N, 2) float32 fractional (row, col) cell coordinates (cell centres at whole numbers)."""
        return (belief[:, [TR, TC]] / self.cell_size - 0.5).astype(np.float32)


def build_metric_model(*, classes: np.ndarray, cell_size: float, route_cells: np.ndarray, path: np.ndarray,
                       nav: NavigationParams, vehicle, planner: PlannerParams, hazard_classes: np.ndarray | None = None,
                       current: np.ndarray | None = None, surface_risk: np.ndarray | None = None,
                       source: str = "vehicle.navigation") -> MetricModel:
    """Pack the map, the route and the vehicle into the compiled model's arrays.

    `route_cells` are the route's vertices as path cells (start, turns, goal); `hazard_classes` is the
    collision raster, a whole number of times finer than `classes` over the same extent (the planning grid
    itself when None); `current` (2, H, W) east and north m/s on the planning grid, or the constant of `nav`;
    `surface_risk` (H, W) the traffic's P(a surfacing fails) per planning cell (docs/DESIGN.md §2.5).
    """
    classes = np.asarray(classes)
    h, w = classes.shape
    if hazard_classes is None:
        hazard_classes = classes
    hazard_classes = np.asarray(hazard_classes)
    hf, wf = hazard_classes.shape
    if hf % h or wf % w or hf // h != wf // w:
        raise ValueError("the collision raster must be a whole number of times finer than the grid")
    fine = cell_size * h / hf
    speed = float(vehicle.speed_m_s)
    if current is None:
        current = np.empty((2, h, w))
        current[0], current[1] = nav.current_east_m_s, nav.current_north_m_s
    current = np.asarray(current, np.float64)
    fastest = float(np.max(np.hypot(current[0], current[1]))) + 2.0 * nav.current_sigma_m_s
    if nav.velocity_reference == "water" and fastest >= speed:
        raise input_error(source, "current", f"the current reaches {fastest:.2f} m/s (forecast plus twice its "
                          f"uncertainty), at or above the vehicle's speed of {speed:g} m/s: it cannot make way. "
                          "Lower the current or raise vehicle.speed_m_s")
    route_cells = np.asarray(route_cells, np.int64)
    land = hazard_classes == LAND
    clearance = clearance_field(land, fine)
    codes = hazard_codes(clearance, land, hazard_classes == NO_SURFACE)
    vertices = (route_cells.astype(np.float64) + 0.5) * cell_size
    vertices = end_with_standoff(vertices, clearance, fine, float(nav.goal_radius_m))
    stations, is_vertex = stations_along(vertices, float(nav.decision_spacing_m))
    path = np.asarray(path, np.int64)
    centres = (path.astype(np.float64) + 0.5) * cell_size
    nearest = np.argmin(((stations[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2), axis=1)
    sigma_along, sigma_cross = sigma_rates(nav)
    m = len(stations)
    off_stations = MF_HEADER
    off_hazard = off_stations + 2 * m
    off_current = off_hazard + hf * wf
    off_coarse = off_current + 2 * h * w
    off_legs = off_coarse + h * w
    traffic = traffic_array(surface_risk, (h, w))
    off_traffic = off_legs + 3 * m if traffic.size else -1
    mi = np.array([h, w, hf, wf, m, off_stations, off_hazard, off_current, off_coarse, off_legs, off_traffic],
                  np.int64)
    legs = np.zeros((m, 3))
    steps = np.diff(stations, axis=0)
    legs[1:, 0] = np.hypot(steps[:, 0], steps[:, 1])
    legs[1:, 1:] = steps / np.where(legs[1:, :1] > 0.0, legs[1:, :1], 1.0)
    k = hf // h
    # per planning cell: the least clearance of its raster cells, no-surface where any of them is
    coarse = hazard_codes(clearance.reshape(h, k, w, k).min(axis=(1, 3)), None,
                          (hazard_classes == NO_SURFACE).reshape(h, k, w, k).any(axis=(1, 3)))
    scalars = np.zeros(MF_HEADER)
    scalars[MF_R_GOAL], scalars[MF_R_MOVE] = planner.rewards.r_goal, planner.rewards.r_move
    scalars[MF_R_LOC], scalars[MF_R_FAIL] = planner.rewards.r_localize, planner.rewards.r_fail
    scalars[MF_FIX_OUTSIDE_NS] = float(planner.rewards.fix_outside_no_surface)
    scalars[MF_NO_REPEAT_FIX] = float(planner.search.horizon == "steps")
    scalars[MF_SIGMA_ALONG], scalars[MF_SIGMA_CROSS] = sigma_along, sigma_cross
    scalars[MF_RANDOM_WALK] = nav.random_walk_m_per_sqrt_m
    scalars[MF_SPEED], scalars[MF_INV_SPEED] = speed, 1.0 / speed
    scalars[MF_CURRENT_DRIFTS_DR] = 1.0 if nav.velocity_reference == "water" else 0.0
    scalars[MF_CURRENT_SIGMA] = nav.current_sigma_m_s
    scalars[MF_GPS_SIGMA] = nav.gps_error_m
    scalars[MF_SURFACE_TIME] = float(vehicle.gps_fix_hold_s) + float(vehicle.surface_time_s)
    scalars[MF_SURFACE_DRIFT_SIGMA] = nav.surface_drift_sigma_m_s
    scalars[MF_GOAL_RADIUS] = nav.goal_radius_m
    scalars[MF_FINE_CELL], scalars[MF_CELL] = fine, cell_size
    scalars[MF_INV_FINE], scalars[MF_INV_CELL] = 1.0 / fine, 1.0 / cell_size
    varies = bool(np.ptp(current[0]) > 0 or np.ptp(current[1]) > 0)
    scalars[MF_CURRENT_VARIES] = 1.0 if varies else 0.0
    scalars[MF_CURRENT_E], scalars[MF_CURRENT_N] = float(current[0].flat[0]), float(current[1].flat[0])
    scalars[MF_LEARN] = float(nav.learn_from_fixes)
    scalars[MF_INV_CORRELATION_TIME] = 1.0 / nav.current_correlation_time_s
    scalars[MF_RATES_PERSIST] = float(nav.error_rates_persist)
    low, high = (float(v) for v in nav.error_scale_range)
    scaled = not low == high == 1.0
    scalars[MF_SCALE_LOW], scalars[MF_SCALE_HIGH], scalars[MF_SCALED] = low, high, float(scaled)
    # the root mean square of a uniform scale: what a navigator that does not know the run's scale expects
    scalars[MF_RATE_VARIANCE_SCALE] = math.sqrt((low * low + low * high + high * high) / 3.0)
    mf = np.concatenate([scalars, stations.ravel(), codes.ravel(), current[0].ravel(), current[1].ravel(),
                         coarse.ravel(), legs.ravel(), traffic])
    outcomes = (planner.rewards.r_move, planner.rewards.r_move + planner.rewards.r_goal,
                planner.rewards.r_move + planner.rewards.r_fail,
                planner.rewards.r_localize, planner.rewards.r_localize + planner.rewards.r_fail)
    return MetricModel(mi=mi, mf=mf, shape=(h, w), cell_size=float(cell_size), r_min=min(outcomes),
                       r_max=max(outcomes), stations=stations, station_is_vertex=is_vertex,
                       station_path_index=nearest,
                       state_dim=(NAVIGATED_STATE_DIM if nav.learn_from_fixes else
                                  SCALED_STATE_DIM if scaled else STATE_DIM))
