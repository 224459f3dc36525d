"""The vehicle's navigation in metres, `metric` (docs/DESIGN.md, "`metric`"), the model of a real mission: its compiled
kernels (the collision raster's look-ups, the transition, legal actions, rollout and progress).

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
range (12), the last GPS reading and the distance since the last fix (13-15), and a learning navigator's
estimates, accumulators and covariance (`navigator.py`, 16-63). The
particle filter is `belief.py`, the run's operations `model.py` (`MetricModel`), the route's stations
`route.py`, the packing of the arrays `builder.py`.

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
(no-surface), the traffic's p of the planning cell elsewhere (traffic, docs/DESIGN.md, "Traffic"), decided by a
uniform draw made only where 0 < p < 1 (the true vehicle maps its otherwise unused random-walk normal to
one), so that a map without traffic draws no extra uniform and keeps the traffic-free model's streams. On the
surface the
vehicle drifts with the current and the wind for the hold and the ascent/descent time (grounding there
fails too); the fix at the end is the true position plus the GPS error; the dead-reckoned position is reset
to it and the error rates are drawn anew (the "% of distance travelled" spec is the error accumulated since
the last fix). Without learning the current's error is not learnt from fixes; with `learn_from_fixes` the
navigator's Kalman filter updates its estimates from the fix, the dead-reckoned position is its corrected
one, and the vehicle steers with the estimates from then on (docs/DESIGN.md, "`metric`").

A fix's observation in the tree is a single symbol where what it shows cannot change what follows (after a
fix the error is reset, or a linear-Gaussian navigator's risk ahead depends on when the fixes were, not on
what they showed), and branching on its exact position would spread the simulations over hundreds of children
that none visits twice. Where the % errors' scale is known only as a range, a fix tells large from small: the
observation is then the bin of the innovation's normalized square among FIX_BINS (`fix_bin`;
docs/DESIGN.md, "What a fix shows, and the fixed schedule"); where the current may be of more than one kind (a
mixture), with which side of the mixture's mean the offset fell on besides.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from w2l_mission.geo.grid import LAND, NO_SURFACE
from w2l_mission.params import MAX_CURRENT_COMPONENTS
from w2l_mission.problems.auv.layout import (
    ACTIVE, CAUSE_GROUNDING, CAUSE_LEFT_MAP, CAUSE_NO_SURFACE, CAUSE_NONE, CAUSE_TRAFFIC, DC, DR, FAILED, FIXED, GOAL,
    LOCALIZE, MOVE, STATUS, TC, TR,
)
from w2l_mission.problems.auv.metric.navigator import (
    EST_ALONG, EST_CROSS, EST_E, EST_N, FixNoise, navigator_fix, navigator_leg,
)
from w2l_mission.solver.interface import KERNEL_OPTIONS, LEGAL_SIG, PROGRESS_SIG, ROLLOUT_SIG, SIM_STEP_SIG, STEP_SIG
from w2l_mission.ziggurat import standard_normal

TARGET, RATE_ALONG, RATE_CROSS, CUR_E, CUR_N, SAFE = 6, 7, 8, 9, 10, 11
STATE_DIM = 12
# after these, where the model has them: the run's error scale (an error known only as a range), the last
# fix's GPS reading and the distance flown since the last fix (what the belief weighs a fix by and what the
# tree observes of it), then a learning navigator's slots (`navigator.py`, from EST_E)
ERROR_SCALE, GPS_R, GPS_C, SINCE_FIX = 12, 13, 14, 15
SCALED_STATE_DIM = 16
# A fix that can teach (the scale known as a range) is observed by the tree as one of FIX_BINS symbols: the
# innovation's normalized square binned at its chi-square(2) quantiles (docs/DESIGN.md, "What a fix shows, and
# the fixed schedule")
FIX_BINS = 3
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
 MF_SCALE_LOW, MF_SCALE_HIGH, MF_SCALED, MF_RATE_VARIANCE_SCALE, MF_FIX_BINS, MF_WEIGH_FIX, MF_MIX_N,
 MF_MIX_AXIS_R, MF_MIX_AXIS_C, MF_MIX_VARIANCE, MF_MIX_COV_EE, MF_MIX_COV_EN, MF_MIX_COV_NN, MF_MIX) = range(41)
# A current forecast that may be wrong in kind: at most MAX_MIXTURE components from MF_MIX on, each its offset
# from the mixture's mean (east, north, m/s; the mean is the constant forecast) and its cumulative weight. The
# mixture's covariance (MF_MIX_COV_*), its mean variance per axis, and its principal axis in the model's frame
# (row, col), along which a fix tells one kind from another.
MAX_MIXTURE = MAX_CURRENT_COMPONENTS
MF_HEADER = MF_MIX + 3 * MAX_MIXTURE
# the collision raster's codes: clearance >= 0 (water), LAND_CODE, NO_SURFACE_BASE - clearance (no-surface)
LAND_CODE = -1.0
NO_SURFACE_BASE = -2.0


# --- compiled core --------------------------------------------------------------------------------------
@njit(**KERNEL_OPTIONS)
def hazard_code(mi, mf, row_m, col_m):
    """The collision raster's code at a point (see `hazard_codes`); NaN off the map. Class and clearance share
    one value so that a point costs one memory read: the raster is large, and reads are the step's cost."""
    if row_m < 0.0 or col_m < 0.0:
        return np.nan
    i, j = np.int64(row_m * mf[MF_INV_FINE]), np.int64(col_m * mf[MF_INV_FINE])
    if i >= mi[MI_HF] or j >= mi[MI_WF]:
        return np.nan
    return mf[mi[MI_OFF_HAZARD] + i * mi[MI_WF] + j]


@njit(**KERNEL_OPTIONS)
def code_class(code):
    if np.isnan(code):
        return -1
    if code >= 0.0:
        return 0
    if code == LAND_CODE:
        return LAND
    return NO_SURFACE


@njit(**KERNEL_OPTIONS)
def code_clearance(code):
    if code >= 0.0:
        return code
    if code <= NO_SURFACE_BASE:
        return NO_SURFACE_BASE - code
    return 0.0


@njit(**KERNEL_OPTIONS)
def hazard_class(mi, mf, row_m, col_m):
    """The collision raster's class at a point, -1 off the map."""
    return code_class(hazard_code(mi, mf, row_m, col_m))


@njit(**KERNEL_OPTIONS)
def surface_class(mi, mf, row_m, col_m):
    """hazard_class for a surfacing, which asks only "water or not": the planning cell's code answers where
    it holds no no-surface raster cell and keeps a clearance (most of the map), the raster elsewhere."""
    if row_m >= 0.0 and col_m >= 0.0:
        i, j = np.int64(row_m * mf[MF_INV_CELL]), np.int64(col_m * mf[MF_INV_CELL])
        if i < mi[MI_H] and j < mi[MI_W] and mf[mi[MI_OFF_COARSE] + i * mi[MI_W] + j] > 0.0:
            return 0
    return hazard_class(mi, mf, row_m, col_m)


@njit(**KERNEL_OPTIONS)
def surfacing_risk(mi, mf, row_m, col_m):
    """(P(a surfacing at this point fails), its cause): 1 and no-surface in a no-surface zone, the traffic's p of
    the planning cell and traffic elsewhere (0 without a traffic layer). The one place a fix's risk is read
    (docs/DESIGN.md, "Traffic")."""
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


@njit(**KERNEL_OPTIONS)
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


@njit(**KERNEL_OPTIONS)
def localize_available(state, mi, mf):
    """With `fix_outside_no_surface`, not where the dead-reckoned position is in a no-surface zone; under a
    horizon counted in steps (the paper's configuration), not straight after a fix (the grid's kernels.py says why)."""
    if mf[MF_NO_REPEAT_FIX] > 0.0 and state[FIXED] == 1.0:
        return False
    return not (mf[MF_FIX_OUTSIDE_NS] > 0.0 and hazard_class(mi, mf, state[DR], state[DC]) == NO_SURFACE)


@njit(**KERNEL_OPTIONS)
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
    current's change over the leg (read only where it has a correlation time).

    One function, for speed: it is inlined into every step of the search, where the common case (a known leg,
    no learning, no current) must be straight-line code; split into calls, numba passes the state and the
    half-computed track between them."""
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
    if mf[MF_WEIGH_FIX] > 0.0:
        state[SINCE_FIX] += length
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


@njit(**KERNEL_OPTIONS)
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


@njit(**KERNEL_OPTIONS)
def fix_noise(mf):
    """The navigator's `FixNoise` of this model: the rates' prior that of the error scale's where the scale is
    known only as a range (the navigator does not know the run's scale)."""
    t = mf[MF_SURFACE_TIME]
    return FixNoise(t, mf[MF_SURFACE_DRIFT_SIGMA] * t, mf[MF_GPS_SIGMA], mf[MF_RANDOM_WALK], mf[MF_RATES_PERSIST] > 0.0,
                    mf[MF_SIGMA_ALONG] * mf[MF_RATE_VARIANCE_SCALE], mf[MF_SIGMA_CROSS] * mf[MF_RATE_VARIANCE_SCALE])


@njit(**KERNEL_OPTIONS)
def _navigator_fix(state, gps_r, gps_c, mi, mf):
    """A learning navigator's fix (`navigator.navigator_fix`): it predicts its drift on the surface with the
    forecast where it believes it is and its estimate, and compares the GPS with that."""
    t = mf[MF_SURFACE_TIME]
    east, north = forecast_current(mi, mf, state[DR], state[DC])
    drift_r = -(north + state[EST_N]) * t
    drift_c = (east + state[EST_E]) * t
    return navigator_fix(state, gps_r, gps_c, state[DR], state[DC], drift_r, drift_c, fix_noise(mf))


@njit(**KERNEL_OPTIONS)
def fix_offset(state, gps_r, gps_c, mi, mf):
    """Before the fix's update: the offset between the GPS and where the vehicle believed it would read it,
    and the time the current has acted since the last fix (legs and surface). A vehicle that does not learn
    believed itself where it dead-reckoned, so the forecast's drift since the fix (which it does not steer
    against) is taken off; a learning one steers against the forecast and its estimate, which then act only
    on the surface."""
    t_current = state[SINCE_FIX] * mf[MF_INV_SPEED] * mf[MF_CURRENT_DRIFTS_DR] + mf[MF_SURFACE_TIME]
    east, north = forecast_current(mi, mf, state[DR], state[DC])
    t_forecast = t_current
    if mf[MF_LEARN] > 0.0:
        t_forecast = mf[MF_SURFACE_TIME]
        east += state[EST_E]
        north += state[EST_N]
    return gps_r - state[DR] + north * t_forecast, gps_c - state[DC] - east * t_forecast, t_current


@njit(**KERNEL_OPTIONS)
def offset_normalized(y_r, y_c, t_current, distance, mf):
    """A vehicle that does not learn: the offset's square (`fix_offset`) over its predicted variance per axis at
    the range's mean square scale: the current's error (and the mixture's spread) acting over `t_current`, the
    rates over the `distance` since the fix, the random walk, the wind and the GPS."""
    rates = 0.5 * (mf[MF_SIGMA_ALONG] ** 2 + mf[MF_SIGMA_CROSS] ** 2) * mf[MF_RATE_VARIANCE_SCALE] ** 2
    variance = ((mf[MF_CURRENT_SIGMA] ** 2 + mf[MF_MIX_VARIANCE]) * t_current * t_current
                + rates * distance * distance + mf[MF_RANDOM_WALK] ** 2 * distance
                + (mf[MF_SURFACE_DRIFT_SIGMA] * mf[MF_SURFACE_TIME]) ** 2 + mf[MF_GPS_SIGMA] ** 2)
    return (y_r * y_r + y_c * y_c) / variance


@njit(**KERNEL_OPTIONS)
def mixture_offset(mf, u):
    """(east, north) m/s: the offset from the mixture's mean of the component a uniform `u` picks by weight."""
    n = np.int64(mf[MF_MIX_N])
    for k in range(n):
        if u < mf[MF_MIX + 3 * k + 2] or k == n - 1:
            return mf[MF_MIX + 3 * k], mf[MF_MIX + 3 * k + 1]
    return 0.0, 0.0


@njit(cache=True, nogil=True, inline="always")
def fix_bin(normalized, bins):
    """The bin of a normalized squared innovation among `bins` equally likely under chi-square(2): its CDF
    1 - exp(-x / 2), times `bins`."""
    return np.int64(min(bins - 1.0, bins * (1.0 - math.exp(-0.5 * normalized))))


@njit(**KERNEL_OPTIONS)
def localize(state, u, z_gps_r, z_gps_c, z_rate_along, z_rate_cross, z_drift_r, z_drift_c, mi, mf):
    """The localize of the module docstring, each error drawn by its N(0, 1) argument; `u` ~ U[0, 1) decides
    the surfacing's risk (`surfacing`). The observation is 0, or where a fix can teach (`MF_FIX_BINS`) the bin of
    what it showed (`fix_bin`)."""
    reward = mf[MF_R_LOC]
    cause = surfacing(state, u, z_drift_r, z_drift_c, mi, mf)
    if cause != CAUSE_NONE:
        return reward + mf[MF_R_FAIL], 1.0, np.int64(-1), True, cause
    hit_r, hit_c = state[TR], state[TC]
    gps_r = hit_r + mf[MF_GPS_SIGMA] * z_gps_r
    gps_c = hit_c + mf[MF_GPS_SIGMA] * z_gps_c
    observation = np.int64(0)
    y_r = y_c = t_current = 0.0
    if mf[MF_FIX_BINS] > 0.0:
        y_r, y_c, t_current = fix_offset(state, gps_r, gps_c, mi, mf)
    if mf[MF_LEARN] > 0.0:
        state[DR], state[DC], normalized = _navigator_fix(state, gps_r, gps_c, mi, mf)
    else:
        normalized = offset_normalized(y_r, y_c, t_current, state[SINCE_FIX], mf) if mf[MF_FIX_BINS] > 0.0 else 0.0
        state[DR], state[DC] = gps_r, gps_c
    if mf[MF_WEIGH_FIX] > 0.0:
        state[GPS_R], state[GPS_C], state[SINCE_FIX] = gps_r, gps_c, 0.0
    if mf[MF_FIX_BINS] > 0.0:
        observation = fix_bin(normalized, mf[MF_FIX_BINS])
        if mf[MF_MIX_N] > 0.0 and y_r * mf[MF_MIX_AXIS_R] + y_c * mf[MF_MIX_AXIS_C] >= 0.0:
            observation += np.int64(mf[MF_FIX_BINS])   # which side of the mixture's mean the offset fell on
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
    return reward, 0.0, observation, False, CAUSE_NONE


@njit(**KERNEL_OPTIONS)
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


@njit(STEP_SIG, **KERNEL_OPTIONS)
def metric_step(state, action, mi, mf):
    r, c, o, terminal, cause = sampled_transition(state, action, mi, mf)
    return r, c, o, terminal


@njit(SIM_STEP_SIG, **KERNEL_OPTIONS)
def metric_sim_step(state, action, mi, mf):
    return sampled_transition(state, action, mi, mf)


@njit(PROGRESS_SIG, **KERNEL_OPTIONS)
def metric_progress(state, mi, mf):
    """The last station the dead-reckoned position reached."""
    return np.int64(state[TARGET]) - 1


@njit(ROLLOUT_SIG, **KERNEL_OPTIONS)
def metric_rollout(state, steps_left, gamma, mi, mf):
    """The nominal behaviour, as the grid model's: move; localize only when move is unavailable.

    The same few lines as the grid's `auv_rollout` (and `metric_legal` as its `auv_legal`), on purpose: numba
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


@njit(LEGAL_SIG, **KERNEL_OPTIONS)
def metric_legal(state, mi, mf):
    mask = np.int64(0)
    if move_available(state, mi):
        mask |= np.int64(1 << MOVE)
    if localize_available(state, mi, mf) or mask == 0:
        mask |= np.int64(1 << LOCALIZE)
    return mask


def _tie_caches() -> None:
    import w2l_mission.geo.grid as grid_module
    import w2l_mission.problems.auv.layout as layout_module
    import w2l_mission.problems.auv.metric.navigator as navigator_module
    import w2l_mission.ziggurat as ziggurat_module
    from w2l_mission._cache import depends_on

    depends_on((grid_module, layout_module, navigator_module, ziggurat_module),
               hazard_code, code_class, code_clearance, hazard_class, surface_class, surfacing_risk, traffic_draw,
               uniform_of_normal, track_hazard, _trace, forecast_current, station, move_available,
               localize_available, _leg_ages, move, surfacing, fix_noise, _navigator_fix, fix_offset,
               offset_normalized, mixture_offset, fix_bin,
               localize, transition,
               sampled_transition)


_tie_caches()
