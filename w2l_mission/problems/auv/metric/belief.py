"""The metric model's belief: a particle filter whose particles are whole states (docs/DESIGN.md, "The belief").

Each particle carries its own error rates and current error; the dead-reckoned position, the target, the fix
flag and a learning navigator's state are the vehicle's own, the same in every particle. Particles move through
the model's own compiled step (`kernels.metric_sim_step`), so the filter and the planner agree on the physics.
Draws come from numba's stream, which `w2l_mission.sim.run` seeds once per run.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from w2l_mission.problems.auv.layout import ACTIVE, CAUSE_NONE, DC, DR, FAILED, FIXED, GOAL, MOVE, STATUS, TC, TR
from w2l_mission.problems.auv.metric.kernels import (
    CUR_E, CUR_N, ERROR_SCALE, GPS_C, GPS_R, MF_CURRENT_SIGMA, MF_GPS_SIGMA, MF_LEARN, MF_RATE_VARIANCE_SCALE,
    MF_RATES_PERSIST, MF_SCALE_HIGH, MF_SCALE_LOW, MF_SCALED, MF_SIGMA_ALONG, MF_SIGMA_CROSS, MF_SURFACE_DRIFT_SIGMA,
    MF_MIX_COV_EE, MF_MIX_COV_EN, MF_MIX_COV_NN, MF_MIX_N, MF_SURFACE_TIME, MF_WEIGH_FIX, RATE_ALONG, RATE_CROSS, SAFE,
    STATE_DIM, TARGET, forecast_current, metric_sim_step, mixture_offset, station, surfacing, surfacing_risk,
)
from w2l_mission.problems.auv.metric.navigator import (
    DE_E, DE_N, EST_ALONG, EST_CROSS, EST_E, EST_N, covariance_of, prior_covariance, psd_factor, reset_navigator,
)
from w2l_mission.solver.interface import STATE_DTYPE
from w2l_mission.ziggurat import standard_normal


@njit(cache=True, nogil=True)
def navigator_prior(mf):
    """A learning navigator's covariance at the start: its rates' variance that of the error scale's prior
    where the scale is known only as a range (E[s^2] sigma^2: it does not know the run's scale)."""
    v = mf[MF_RATE_VARIANCE_SCALE]
    prior = prior_covariance(mf[MF_CURRENT_SIGMA], mf[MF_SIGMA_ALONG] * v, mf[MF_SIGMA_CROSS] * v)
    # a forecast that may be wrong in kind: the mixture's spread about its mean too (the navigator's Gaussian
    # matches the mixture's first two moments)
    prior[DE_E, DE_E] += mf[MF_MIX_COV_EE]
    prior[DE_E, DE_N] += mf[MF_MIX_COV_EN]
    prior[DE_N, DE_E] += mf[MF_MIX_COV_EN]
    prior[DE_N, DE_N] += mf[MF_MIX_COV_NN]
    return prior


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
        if mf[MF_MIX_N] > 0.0:
            east, north = mixture_offset(mf, np.random.random())
            out[k, CUR_E] += east
            out[k, CUR_N] += north
        out[k, SAFE] = 0.0


@njit(cache=True, nogil=True)
def share_vehicle(particles, vehicle):
    """The dead-reckoned position, target and fix flag are the vehicle's own, the same in every particle, and so
    is what the vehicle knows of its fixes (the last GPS reading, the distance since) and a learning navigator's
    state (its estimates and covariance). The error scale is each particle's own."""
    for k in range(particles.shape[0]):
        particles[k, DR], particles[k, DC] = vehicle[DR], vehicle[DC]
        particles[k, TARGET], particles[k, FIXED], particles[k, STATUS] = vehicle[TARGET], vehicle[FIXED], ACTIVE
        for i in range(GPS_R, particles.shape[1]):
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
    share_vehicle(particles, vehicle)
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


# Liu and West's shrinkage of the resampled parameters (2001), a = (3 delta - 1) / (2 delta) at their discount
# delta = 0.95: the kernel keeps the weighted posterior's mean and covariance, and moves each copy by
# sqrt(1 - a^2) of the posterior's spread, so that copies of one ancestor part
SHRINK = (3.0 * 0.95 - 1.0) / (2.0 * 0.95)
N_PERSISTENT = 5   # what a fix weighs: the error scale, the current's error (east, north), persistent rates


@njit(cache=True, nogil=True)
def _surfaced_at(particle, mi, mf):
    """Where a particle would read its GPS fix, less the wind's and the GPS's errors: its position before the
    surfacing plus the drift of the forecast and its own current over the surface time."""
    t = mf[MF_SURFACE_TIME]
    east, north = forecast_current(mi, mf, particle[TR], particle[TC])
    return particle[TR] - (north + particle[CUR_N]) * t, particle[TC] + (east + particle[CUR_E]) * t


@njit(cache=True, nogil=True)
def _persistent(particle, out):
    out[0], out[1], out[2] = particle[ERROR_SCALE], particle[CUR_E], particle[CUR_N]
    out[3], out[4] = particle[RATE_ALONG], particle[RATE_CROSS]


@njit(cache=True, nogil=True)
def fix_weights(particles, vehicle, mi, mf):
    """Each particle's GPS likelihood of the fix the vehicle read (`GPS_R`, `GPS_C`), normalized: the reading is
    where the particle surfaced plus the wind's drift and the GPS error, both Gaussian and its own, so the
    likelihood is exact given the particle's position and current."""
    n = particles.shape[0]
    wind = mf[MF_SURFACE_DRIFT_SIGMA] * mf[MF_SURFACE_TIME]
    inverse = 0.5 / (mf[MF_GPS_SIGMA] ** 2 + wind * wind)
    log_w = np.empty(n)
    for k in range(n):
        m_r, m_c = _surfaced_at(particles[k], mi, mf)
        log_w[k] = -((vehicle[GPS_R] - m_r) ** 2 + (vehicle[GPS_C] - m_c) ** 2) * inverse
    w = np.exp(log_w - log_w.max())
    return w / w.sum()


@njit(cache=True, nogil=True)
def _weighted_moments(particles, w, persist):
    """Mean and covariance of the persistent errors under the weights (the rates' rows zero unless they
    persist: drawn anew at the fix, they are not the fix's to learn)."""
    n_theta = N_PERSISTENT if persist else 3
    theta = np.empty(N_PERSISTENT)
    mean = np.zeros(N_PERSISTENT)
    cov = np.zeros((N_PERSISTENT, N_PERSISTENT))
    for k in range(particles.shape[0]):
        _persistent(particles[k], theta)
        for i in range(n_theta):
            mean[i] += w[k] * theta[i]
    for k in range(particles.shape[0]):
        _persistent(particles[k], theta)
        for i in range(n_theta):
            for j in range(n_theta):
                cov[i, j] += w[k] * (theta[i] - mean[i]) * (theta[j] - mean[j])
    return mean, cov


@njit(cache=True, nogil=True)
def _systematic(w):
    """Systematic resampling's ancestors (one uniform): each particle copied floor or ceil of N w times."""
    n = w.shape[0]
    out = np.empty(n, np.int64)
    u = np.random.random() / n
    total = w[0]
    j = 0
    for k in range(n):
        target = u + k / n
        while total < target and j < n - 1:
            j += 1
            total += w[j]
        out[k] = j
    return out


@njit(cache=True, nogil=True)
def weigh_fix(particles, vehicle, mi, mf):
    """A fix where what it shows can teach (the scale known only as a range, a current forecast that may be
    wrong in kind): the particles weighted by their
    GPS likelihood (`fix_weights`) and resampled, their persistent errors (scale, current, rates where they
    persist) shrunk towards the weighted posterior's mean with Liu and West's kernel (`SHRINK`), which keeps
    its mean and covariance: no spread is added that the posterior does not have (docs/DESIGN.md, "The
    belief"). Each particle's true position is then drawn from its own exact posterior given the reading (its
    surfacing point and the wind's drift against the GPS error); rates that do not persist are drawn anew at
    its own scale."""
    n = particles.shape[0]
    w = fix_weights(particles, vehicle, mi, mf)
    persist = mf[MF_RATES_PERSIST] > 0.0
    n_theta = N_PERSISTENT if persist else 3
    mean, cov = _weighted_moments(particles, w, persist)
    factor = psd_factor(cov)
    ancestors = _systematic(w)
    before = particles.copy()
    wind = mf[MF_SURFACE_DRIFT_SIGMA] * mf[MF_SURFACE_TIME]
    gps2 = mf[MF_GPS_SIGMA] ** 2
    gain = wind * wind / (wind * wind + gps2)
    spread = np.sqrt(wind * wind * gps2 / (wind * wind + gps2))
    kick = np.sqrt(1.0 - SHRINK * SHRINK)
    theta = np.empty(N_PERSISTENT)
    z = np.empty(N_PERSISTENT)
    low, high = mf[MF_SCALE_LOW], mf[MF_SCALE_HIGH]
    for k in range(n):
        particles[k, :] = before[ancestors[k]]
        m_r, m_c = _surfaced_at(particles[k], mi, mf)
        _persistent(particles[k], theta)
        for i in range(n_theta):
            z[i] = standard_normal()
        for i in range(n_theta):
            moved = SHRINK * theta[i] + (1.0 - SHRINK) * mean[i]
            for j in range(i + 1):
                moved += kick * factor[i, j] * z[j]
            theta[i] = moved
        # the scale stays in its range, reflected at its ends
        scale = theta[0]
        if high > low:
            while scale < low or scale > high:
                scale = 2.0 * low - scale if scale < low else 2.0 * high - scale
        particles[k, ERROR_SCALE] = scale
        particles[k, CUR_E], particles[k, CUR_N] = theta[1], theta[2]
        if persist:
            particles[k, RATE_ALONG], particles[k, RATE_CROSS] = theta[3], theta[4]
        else:
            particles[k, RATE_ALONG] = mf[MF_SIGMA_ALONG] * scale * standard_normal()
            particles[k, RATE_CROSS] = mf[MF_SIGMA_CROSS] * scale * standard_normal()
        particles[k, TR] = m_r + gain * (vehicle[GPS_R] - m_r) + spread * standard_normal()
        particles[k, TC] = m_c + gain * (vehicle[GPS_C] - m_c) + spread * standard_normal()
        particles[k, SAFE] = 0.0
    share_vehicle(particles, vehicle)


@njit(cache=True, nogil=True)
def belief_fix(particles, vehicle, mi, mf):
    """After a fix (the vehicle's new dead-reckoned position): where the error scale is known only as a range,
    the fix is weighed (`weigh_fix`). Otherwise the true position is the fix less a GPS error, the error rates
    start anew (where they persist each particle keeps its own), each particle keeps its current; a learning
    navigator's Kalman posterior is exact for the model's linear-Gaussian errors, so there the particles are
    drawn from it: position, current and rates (docs/DESIGN.md, "The belief")."""
    if mf[MF_WEIGH_FIX] > 0.0:
        weigh_fix(particles, vehicle, mi, mf)
        return
    share_vehicle(particles, vehicle)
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


# These functions inline the model's step and the navigator's kernels: recompile them when those change.
def _tie_caches() -> None:
    import w2l_mission.geo.grid as grid_module
    import w2l_mission.problems.auv.layout as layout_module
    import w2l_mission.problems.auv.metric.kernels as kernels_module
    import w2l_mission.problems.auv.metric.navigator as navigator_module
    import w2l_mission.ziggurat as ziggurat_module
    from w2l_mission._cache import depends_on

    depends_on((grid_module, layout_module, kernels_module, navigator_module, ziggurat_module),
               navigator_prior, _draw_prior, share_vehicle, belief_move, fix_risk, _surfaced_at, _persistent,
               fix_weights, _weighted_moments, _systematic, weigh_fix, belief_fix, initial_particles)


_tie_caches()
