"""The vehicle's own navigator: a Kalman filter of its persistent errors, updated at every GPS fix
(docs/DESIGN.md, "A navigator that learns").

The metric model (`kernels.py`) calls these kernels from its compiled transition, so that the run, the
planner's generative model, the schedule's Monte-Carlo and the particle filter keep one transition.

The filter's error vector, in the model's frame (metres: row southwards, col eastwards):

    x = [p_row, p_col, de_east, de_north, dr_along, dr_cross]

p = true position - dead-reckoned position (m); de = current error - its estimate (m/s, east / north,
towards); dr = error rate - its estimate (metres of error per metre travelled, along and across the leg).
The vehicle steers with its estimates, so what it suffers on a leg of length L, time T, heading u (normal n)
is

    p += T B de + L (dr_along u + dr_cross n) + random walk,     B (east, north) -> (row, col) = (-north, east)

and the current's error is a first-order Gauss-Markov process (correlation time tau, stationary variance
sigma_c^2; tau = inf: constant over the run): de' = phi de + sqrt(1 - phi^2) sigma_c z, phi = exp(-T / tau),
the estimate decaying as phi too (its prior mean is 0: the forecast). The error rates are constant between
fixes: drawn anew at every fix (the "% of distance travelled" spec) or, where they persist, a speed scale
factor and a heading bias fixed for the run.

Between fixes the filter only accumulates what the legs do to x (a few scalars, the state's ACC_* slots), not
its 6 x 6 covariance: the decayed time S = sum T_k a_k (a_k the decay since the fix), the decay a, and the
variance V of X = sum T_k eta_k (eta the current's innovation since the fix, per axis), its covariance C with
eta and eta's variance W, the distance travelled (the random walk's variance) and, from the dead-reckoned
positions, the chord D = sum L_k u_k. A fix then predicts the covariance in one step, adds the surface drift
(the hold and the ascent/descent, T_s: p += T_s B de + wind) and updates with the GPS offset y = p + GPS
error (H = [I 0 0]). The state carries the posterior covariance (ACC_* reset) and the estimates.

Every step is exact for the model's own linear-Gaussian errors with a constant forecast current, so the
covariance depends only on when the fixes were, never on what they showed (docs/DESIGN.md, "The optimal fixed
schedule", uses that).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from w2l_mission.solver.interface import KERNEL_OPTIONS

# State slots after the metric model's own (0-15): the navigator's estimates, its accumulators since the last
# fix, and its covariance (6 x 6, row-major, of x at the last fix).
EST_E, EST_N, EST_ALONG, EST_CROSS = 16, 17, 18, 19
ACC_TIME, ACC_DECAY, ACC_VAR, ACC_COV, ACC_INNOVATION, ACC_LENGTH, FIX_R, FIX_C = 20, 21, 22, 23, 24, 25, 26, 27
COV = 28
N_ERRORS = 6
NAVIGATED_STATE_DIM = COV + N_ERRORS * N_ERRORS   # 64
P_ROW, P_COL, DE_E, DE_N, DR_ALONG, DR_CROSS = range(N_ERRORS)

# What a fix's update needs beyond the fix itself, one record (a numba named tuple): `surface_s` the time on the
# surface (the current's error acts over it), `wind_m` the wind's drift there (1-sigma per axis, m), `gps_m` the
# GPS error (1-sigma per axis, m), `walk_m_per_sqrt_m` the random walk, `rates_persist` whether the error rates
# hold for the run (else they are drawn anew at every fix), `sigma_along`, `sigma_cross` their prior 1-sigma.
FixNoise = namedtuple("FixNoise", "surface_s wind_m gps_m walk_m_per_sqrt_m rates_persist sigma_along sigma_cross")


@njit(cache=True, nogil=True)
def prior_covariance(sigma_current, sigma_along, sigma_cross):
    """x's covariance at the start: the position known, the current's error and the rates at their priors."""
    p = np.zeros((N_ERRORS, N_ERRORS))
    p[DE_E, DE_E] = p[DE_N, DE_N] = sigma_current * sigma_current
    p[DR_ALONG, DR_ALONG] = sigma_along * sigma_along
    p[DR_CROSS, DR_CROSS] = sigma_cross * sigma_cross
    return p


@njit(cache=True, nogil=True)
def reset_navigator(state, covariance, fix_r, fix_c):
    """Estimates 0, nothing accumulated since a fix at (fix_r, fix_c), the covariance given."""
    state[EST_E] = state[EST_N] = state[EST_ALONG] = state[EST_CROSS] = 0.0
    _restart_accumulators(state, fix_r, fix_c)
    for i in range(N_ERRORS):
        for j in range(N_ERRORS):
            state[COV + N_ERRORS * i + j] = covariance[i, j]


def navigator_slots(covariance: np.ndarray, fix_r: float, fix_c: float) -> np.ndarray:
    """The state's navigator slots (EST_E onwards) as `reset_navigator` sets them, to assign to many rows."""
    state = np.zeros(NAVIGATED_STATE_DIM)
    reset_navigator(state, np.ascontiguousarray(covariance, np.float64), float(fix_r), float(fix_c))
    return state[EST_E:]


@njit(cache=True, nogil=True, inline="always")
def _restart_accumulators(state, fix_r, fix_c):
    state[ACC_TIME] = state[ACC_VAR] = state[ACC_COV] = state[ACC_INNOVATION] = state[ACC_LENGTH] = 0.0
    state[ACC_DECAY] = 1.0
    state[FIX_R], state[FIX_C] = fix_r, fix_c


@njit(cache=True, nogil=True, inline="always")
def navigator_leg(state, length, drift_seconds, phi, sigma_current):
    """What one leg does to the filter's prediction: `drift_seconds` the time the current sets the vehicle
    (the leg's time; 0 where the navigation measures the velocity over ground), `phi` the current's decay over
    the leg. The estimate decays as the current's mean does, so the vehicle steers with phi * estimate next."""
    a = state[ACC_DECAY]
    w = state[ACC_INNOVATION]
    c = state[ACC_COV]
    t = drift_seconds
    state[ACC_TIME] += t * a
    state[ACC_VAR] += 2.0 * t * c + t * t * w
    c += t * w
    state[ACC_LENGTH] += length
    if phi < 1.0:
        state[ACC_DECAY] = a * phi
        c *= phi
        state[ACC_INNOVATION] = phi * phi * w + (1.0 - phi * phi) * sigma_current * sigma_current
        state[EST_E] *= phi
        state[EST_N] *= phi
    state[ACC_COV] = c


@njit(cache=True, nogil=True, inline="always")
def _propagate(state, s, a, chord_r, chord_c):
    """The covariance in `state`, in place, through x' = M x: p += s B de + dr_along chord + dr_cross rot(chord),
    de *= a (B maps east/north to row/col = (-north, east)). M P M^T by rows, then by columns: M differs from
    the identity in two rows and a scaling, so this is a few dozen products and no matrix."""
    n = N_ERRORS
    for side in range(2):
        # side 0: M P (rows); side 1: (M P) M^T (columns). stride: from one element of a row / column to the next
        along, across = (n, 1) if side == 0 else (1, n)
        for j in range(n):
            row_r, row_c = COV + P_ROW * along + j * across, COV + P_COL * along + j * across
            e_e, e_n = COV + DE_E * along + j * across, COV + DE_N * along + j * across
            r_a, r_c = COV + DR_ALONG * along + j * across, COV + DR_CROSS * along + j * across
            state[row_r] += -s * state[e_n] + chord_r * state[r_a] + chord_c * state[r_c]
            state[row_c] += s * state[e_e] + chord_c * state[r_a] - chord_r * state[r_c]
            state[e_e] *= a
            state[e_n] *= a


@njit(**KERNEL_OPTIONS)
def predict_covariance(state, chord_r, chord_c, surface_seconds, wind_m, walk_m_per_sqrt_m):
    """The covariance in `state`, in place, from the last fix to the GPS reading of this one: the legs since
    the fix (the accumulators; `chord` the dead-reckoned displacement since it), then the surface drift
    (`surface_seconds` of the current's error, `wind_m` 1-sigma per axis of the wind's)."""
    n = N_ERRORS
    _propagate(state, state[ACC_TIME], state[ACC_DECAY], chord_r, chord_c)
    # the current's innovation since the fix: X (its integral, through B) and eta (what de gained)
    var_x = state[ACC_VAR] + walk_m_per_sqrt_m * walk_m_per_sqrt_m * state[ACC_LENGTH]
    c = state[ACC_COV]
    state[COV + n * P_ROW + P_ROW] += var_x
    state[COV + n * P_COL + P_COL] += var_x
    state[COV + n * P_ROW + DE_N] -= c
    state[COV + n * DE_N + P_ROW] -= c
    state[COV + n * P_COL + DE_E] += c
    state[COV + n * DE_E + P_COL] += c
    state[COV + n * DE_E + DE_E] += state[ACC_INNOVATION]
    state[COV + n * DE_N + DE_N] += state[ACC_INNOVATION]
    _propagate(state, surface_seconds, 1.0, 0.0, 0.0)
    state[COV + n * P_ROW + P_ROW] += wind_m * wind_m
    state[COV + n * P_COL + P_COL] += wind_m * wind_m


@njit(**KERNEL_OPTIONS)
def navigator_fix(state, gps_r, gps_c, dr_r, dr_c, drift_r, drift_c, noise):
    """The Kalman update of a fix at `gps`: `dr` the dead-reckoned position where the vehicle surfaced, `drift`
    the surface drift the navigator predicts (forecast and estimated current over the surface time), `noise` the
    fix's `FixNoise`. Updates the estimates and the covariance in `state`, restarts the accumulators at the
    corrected position, and returns it (row, col), the vehicle's new dead-reckoned position, with the
    innovation's normalized square y^T S^-1 y (chi-square with 2 degrees of freedom where the filter's model is
    the truth). Rates that do not persist are drawn anew at a fix, so the filter forgets them: estimate 0,
    covariance the prior's, uncorrelated."""
    n = N_ERRORS
    predict_covariance(state, dr_r - state[FIX_R], dr_c - state[FIX_C], noise.surface_s, noise.wind_m,
                       noise.walk_m_per_sqrt_m)
    fix_r, fix_c = dr_r + drift_r, dr_c + drift_c
    y_r, y_c = gps_r - fix_r, gps_c - fix_c
    g = noise.gps_m * noise.gps_m
    s00 = state[COV + n * P_ROW + P_ROW] + g
    s01 = state[COV + n * P_ROW + P_COL]
    s11 = state[COV + n * P_COL + P_COL] + g
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    normalized = y_r * y_r * i00 + 2.0 * y_r * y_c * i01 + y_c * y_c * i11
    # K = P H^T S^-1 (row i: its gain on y_r, y_c, from P's position rows by symmetry); P -= K H P. The rows of
    # the current and the rates first, while the position rows they read are still the prediction's, then the
    # position rows column by column: no matrix allocated (a fix is in the search's inner loop).
    for i in range(2, n):
        k0 = state[COV + n * P_ROW + i] * i00 + state[COV + n * P_COL + i] * i01
        k1 = state[COV + n * P_ROW + i] * i01 + state[COV + n * P_COL + i] * i11
        estimate = k0 * y_r + k1 * y_c
        if i == DE_E:
            state[EST_E] += estimate
        elif i == DE_N:
            state[EST_N] += estimate
        elif i == DR_ALONG and noise.rates_persist:
            state[EST_ALONG] += estimate
        elif i == DR_CROSS and noise.rates_persist:
            state[EST_CROSS] += estimate
        for j in range(n):
            state[COV + n * i + j] -= k0 * state[COV + n * P_ROW + j] + k1 * state[COV + n * P_COL + j]
    p00, p01 = state[COV + n * P_ROW + P_ROW], state[COV + n * P_ROW + P_COL]
    p10, p11 = state[COV + n * P_COL + P_ROW], state[COV + n * P_COL + P_COL]
    k00, k10 = p00 * i00 + p10 * i01, p00 * i01 + p10 * i11
    k01, k11 = p01 * i00 + p11 * i01, p01 * i01 + p11 * i11
    for j in range(n):
        a, b = state[COV + n * P_ROW + j], state[COV + n * P_COL + j]
        state[COV + n * P_ROW + j] -= k00 * a + k10 * b
        state[COV + n * P_COL + j] -= k01 * a + k11 * b
    new_r = fix_r + (k00 * y_r + k10 * y_c)
    new_c = fix_c + (k01 * y_r + k11 * y_c)
    if not noise.rates_persist:
        state[EST_ALONG] = state[EST_CROSS] = 0.0
        for k in range(n):
            for r in (DR_ALONG, DR_CROSS):
                state[COV + n * r + k] = 0.0
                state[COV + n * k + r] = 0.0
        state[COV + n * DR_ALONG + DR_ALONG] = noise.sigma_along * noise.sigma_along
        state[COV + n * DR_CROSS + DR_CROSS] = noise.sigma_cross * noise.sigma_cross
    _restart_accumulators(state, new_r, new_c)
    return new_r, new_c, normalized


@njit(cache=True, nogil=True)
def covariance_of(state):
    """The covariance in `state`, as a 6 x 6 array."""
    out = np.empty((N_ERRORS, N_ERRORS))
    for i in range(N_ERRORS):
        for j in range(N_ERRORS):
            out[i, j] = state[COV + N_ERRORS * i + j]
    return out


@njit(cache=True, nogil=True)
def psd_factor(p):
    """L lower triangular with L L^T = p, for a positive semi-definite p: a Cholesky that takes a pivot at or
    under round-off as 0 (an error the model does not have, e.g. a rate of 0 %, is a zero row)."""
    n = p.shape[0]
    out = np.zeros((n, n))
    scale = 0.0
    for i in range(n):
        scale = max(scale, abs(p[i, i]))
    floor = 1e-12 * scale
    for j in range(n):
        d = p[j, j]
        for k in range(j):
            d -= out[j, k] * out[j, k]
        if d <= floor:
            continue
        root = math.sqrt(d)
        out[j, j] = root
        for i in range(j + 1, n):
            v = p[i, j]
            for k in range(j):
                v -= out[i, k] * out[j, k]
            out[i, j] = v / root
    return out
