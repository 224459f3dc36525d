"""The metric model as the run, the plan and the review see it: `MetricModel`, the compiled arrays with the
operations of the model contract (`problems/auv/contract.py`) on its state and belief."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import w2l_mission.problems.auv.metric.belief as metric_belief
from w2l_mission.problems.auv.layout import ACTIVE, DC, DR, FIXED, HORIZON_ACTIONS, N_ACTIONS, STATUS, TC, TR
from w2l_mission.problems.auv.metric.kernels import (
    CUR_E, CUR_N, ERROR_SCALE, MF_CURRENT_DRIFTS_DR, MF_CURRENT_SIGMA, MF_INV_CORRELATION_TIME, MF_INV_SPEED,
    MF_LEARN, MF_MIX_N, MF_RATES_PERSIST, MF_SCALE_HIGH, MF_SCALE_LOW, MF_SCALED, MF_SIGMA_ALONG, MF_SIGMA_CROSS,
    N_DRAWS, RATE_ALONG, RATE_CROSS, SAFE, STATE_DIM, TARGET, fix_noise, metric_legal, metric_progress,
    metric_rollout, metric_sim_step, metric_step, mixture_offset, move_available, transition,
)
from w2l_mission.problems.auv.metric.navigator import (
    EST_ALONG, EST_CROSS, EST_E, EST_N, covariance_of, navigator_fix, navigator_leg, navigator_slots, psd_factor,
)
from w2l_mission.solver.interface import STATE_DTYPE, Problem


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
    min_depth: int = 0   # the search's shortest horizon on this route (`builders.with_route_horizon`)

    @property
    def n_stations(self) -> int:
        return len(self.stations)

    # the route, as the plan, the exports and the review see it (the grid model offers the same)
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

    # the search's model is the simulator's: the metric filter adds no noise of its own
    search_sim_step = sim_step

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
            state[EST_E:] = navigator_slots(metric_belief.navigator_prior(self.mf), s_r, s_c)
        return state

    def fixed_at(self, state, index: int, earlier=()) -> np.ndarray:
        """`state` (its error rates and current error kept: drawn as a fix draws them) moved to just before the
        fix at station `index` that starts a leg of the optimal schedule (plan/optimal.py takes the fix): true
        and dead-reckoned position both the station, heading for the next one.

        A learning navigator's knowledge there depends on the fixes before, which a leg does not know
        (docs/DESIGN.md, "The optimal fixed schedule"): it is what fixes at the stations `earlier` and then at
        `index` teach (`learnt_covariance`); without `earlier`, one fix at `index` after the start (without drift
        on the surface, about the least any schedule with a fix there knows). The position is known before the fix.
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
        noise = fix_noise(mf)
        done = 0
        for fix in fixes:
            for k in range(done + 1, int(fix) + 1):
                length = float(np.hypot(*(self.stations[k] - self.stations[k - 1])))
                seconds = length * mf[MF_INV_SPEED]
                phi = math.exp(-seconds * mf[MF_INV_CORRELATION_TIME])
                navigator_leg(state, length, seconds * drifts, phi, mf[MF_CURRENT_SIGMA])
            r, c = self.stations[fix]
            navigator_fix(state, r, c, r, c, 0.0, 0.0, noise)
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
        if mf[MF_MIX_N] > 0.0:
            # after the scale's draws, for the same reason: each run's kind of current, by weight
            for row, u in zip(out, rng.random(int(n))):
                east, north = mixture_offset(mf, float(u))
                row[CUR_E] += east
                row[CUR_N] += north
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
        return metric_belief.initial_particles(int(n), int(self.state_dim), self.mi, self.mf)

    def root_states(self, belief, state, out) -> None:
        out[:] = belief
        metric_belief.share_vehicle(out, state)

    def belief_move(self, belief, state):
        return metric_belief.belief_move(belief, state, self.mi, self.mf)

    def fix_risk(self, belief, state) -> float:
        return float(metric_belief.fix_risk(belief, state, self.mi, self.mf))

    def belief_fix(self, belief, state) -> None:
        metric_belief.belief_fix(belief, state, self.mi, self.mf)

    def slot_cells(self, values) -> np.ndarray:
        """Positions as the state holds them (metres) as fractional (row, col) cell coordinates."""
        return np.asarray(values, dtype=np.float64) / self.cell_size - 0.5

    def belief_cells(self, belief) -> np.ndarray:
        """(N, 2) float32 fractional (row, col) cell coordinates (cell centres at whole numbers)."""
        return (belief[:, [TR, TC]] / self.cell_size - 0.5).astype(np.float32)
