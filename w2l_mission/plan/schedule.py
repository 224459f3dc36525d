"""A fixed surfacing schedule and its Monte-Carlo risk (docs/DESIGN.md, "The schedule, its risk and the mission files").

A vehicle without an onboard planner gets a list of waypoints and surfaces at some of them. The schedule
comes from running a planner along the *nominal* outcome (every move goes exactly as commanded, so each fix
finds the vehicle where it believes it is). Its risk is then estimated by simulating many executions of that
fixed schedule under the real motion noise:

- the vehicle steers by dead reckoning with the direction field, as in the model;
- it surfaces when its dead-reckoned cell reaches a scheduled waypoint (or one past it, when a fix put it back
  on the path beyond the scheduled one); a fix that lands it on or beyond later scheduled waypoints counts for
  those too, since surfacing again on the spot would learn nothing;
- where it believes it is at the goal but is not, it surfaces (the model's rule), as any vehicle would.

Static policies (move k times, then surface) are evaluated by the same simulator for comparison. The
simulator is the model's own compiled step (`solver.interface.SIM_STEP_SIG`), so the schedule's risk is
computed on the same transition as the planner's and the run's, whichever model the mission uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit, types
from scipy.special import betaincinv

from w2l_mission.problems.auv.layout import ACTIVE, CAUSE_NAMES, FAILED, GOAL, LOCALIZE, MOVE, STATUS
from w2l_mission.problems.auv.policies import every_k_action, fixes_passed, next_scheduled, scheduled_action
from w2l_mission.sim.record import step_limit
from w2l_mission.solver.interface import (
    LEGAL_SIG, PROGRESS_SIG, SIM_STEP_SIG, SIMULATOR_T, STATE_DTYPE, entry_point, first_class,
)

# outcome codes of one simulated execution
OUT_GOAL, OUT_FAILED, OUT_TIMEOUT = 0, 1, 2
# policy kinds
BY_WAYPOINT, EVERY_K_MOVES = 0, 1

class FixedPolicy(NamedTuple):
    """The settings of `_simulate_fixed_policy`, packed into one compiled record."""

    kind: int        # BY_WAYPOINT or EVERY_K_MOVES
    k: int           # the moves between fixes (EVERY_K_MOVES)
    runs: int
    max_steps: int
    seed: int
    fresh: int       # 1: the stream seeded with `seed` first; 0: drawn on from where this thread's stream is


_SIMULATE_SIG = types.UniTuple(types.int64[::1], 5)(
    SIMULATOR_T,
    types.float64[:, ::1],                  # the start state of every run
    types.int64[::1],                       # the schedule (BY_WAYPOINT)
    types.NamedUniTuple(types.int64, len(FixedPolicy._fields), FixedPolicy),
    types.float64[:, :, ::1],               # out: state slots 0-3 (true, dead-reckoned) of the first runs, by step
)


@njit(_SIMULATE_SIG, cache=True, nogil=True)
def _simulate_fixed_policy(simulator, starts, schedule, policy, tracks):
    """Simulate `policy.runs` executions of a fixed policy on any AUV model (`simulator`: its compiled
    `sim_step`, `legal`, `progress` and parameter arrays); per run: outcome code, cause, surfacings, furthest
    waypoint (station) index the dead-reckoned position reached (before failing, for a failed run), and of
    those surfacings the arrival fixes (taken because move is unavailable: the vehicle believes it has
    arrived but has not), which no schedule asks for. The first `tracks.shape[0]` runs also leave their true
    and dead-reckoned positions in `tracks` (NaN after the run ends), for the review; the draws do not
    depend on it. The rules are the policies' own (`problems.auv.policies`)."""
    sim_step, legal, progress_of, mi, mf = simulator
    n_runs = policy.runs
    if policy.fresh:
        np.random.seed(policy.seed)
    outcome = np.full(n_runs, OUT_TIMEOUT, np.int64)
    cause = np.zeros(n_runs, np.int64)
    surfacings = np.zeros(n_runs, np.int64)
    progress = np.zeros(n_runs, np.int64)
    arrival = np.zeros(n_runs, np.int64)
    state = np.empty(starts.shape[1], STATE_DTYPE)
    for run in range(n_runs):
        state[:] = starts[run]
        next_k, next_fix = 0, next_scheduled(schedule, 0)   # the next scheduled waypoint: index, decision point
        moves_since_fix = 0
        furthest = progress_of(state, mi, mf)
        traced = run < tracks.shape[0]
        if traced:
            tracks[run, :, :] = np.nan
            tracks[run, 0, :] = state[:4]
        for step in range(policy.max_steps):
            move_available = (legal(state, mi, mf) >> MOVE) & 1 == 1
            if policy.kind == BY_WAYPOINT:
                action = scheduled_action(move_available, progress_of(state, mi, mf), next_fix)
            else:
                action = every_k_action(move_available, moves_since_fix, policy.k)
            if not move_available:
                arrival[run] += 1
            _r, _c, _o, terminal, why = sim_step(state, action, mi, mf)
            if traced and step + 1 < tracks.shape[1]:
                tracks[run, step + 1, :] = state[:4]
            if action == LOCALIZE:
                surfacings[run] += 1
                moves_since_fix = 0
                if state[STATUS] == ACTIVE:
                    next_k, next_fix = fixes_passed(schedule, next_k, max(progress_of(state, mi, mf), furthest))
            else:
                moves_since_fix += 1
            if state[STATUS] != FAILED:
                here = progress_of(state, mi, mf)
                if here > furthest:
                    furthest = here
            if terminal:
                outcome[run] = OUT_GOAL if state[STATUS] == GOAL else OUT_FAILED
                cause[run] = why
                break
        progress[run] = max(furthest, 0)
    return outcome, cause, surfacings, progress, arrival


# Called past the dispatcher's type resolution, which for a tuple holding functions costs more than a
# certification's smaller simulations do (`solver.interface.entry_point`): the arguments must have exactly
# the signature's types.
_simulate = entry_point(_simulate_fixed_policy, _SIMULATE_SIG)


def simulator_of(auv, step=None) -> tuple:
    """What the schedule's simulators fly of a built AUV model (`solver.interface.SIMULATOR_T`), the functions
    as first-class values: its `sim_step`, or `step` (one of the same signature, e.g. `search_sim_step`)."""
    return (first_class(auv.sim_step if step is None else step, SIM_STEP_SIG), first_class(auv.legal, LEGAL_SIG),
            first_class(auv.progress, PROGRESS_SIG), auv.mi, auv.mf)


def clopper_pearson(failures: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact binomial confidence interval for a probability from `failures` out of `n`: the beta quantiles, by
    the inverse regularized incomplete beta function (what `scipy.stats.beta.ppf` computes, the same numbers,
    without importing scipy.stats, which was a tenth of `w2l plan`'s warm time)."""
    alpha = 1.0 - level
    lo = 0.0 if failures == 0 else float(betaincinv(failures, n - failures + 1, alpha / 2))
    hi = 1.0 if failures == n else float(betaincinv(failures + 1, n - failures, 1 - alpha / 2))
    return lo, hi


@dataclass(frozen=True)
class RiskEstimate:
    """What many simulated executions of one fixed policy say about it."""

    policy: str
    runs: int
    seed: int
    failures: int
    p_fail: float
    p_fail_ci95: tuple[float, float]
    by_cause: dict[str, int]
    successes: int
    timeouts: int
    surfacings_mean: float
    surfacings_std: float
    arrival_fixes_mean: float    # of surfacings_mean, the fixes taken believing to have arrived (no plan's)
    cumulative_risk: np.ndarray = field(repr=False)  # per path waypoint: P(failed before reaching it)

    def to_json(self) -> dict:
        return {
            "policy": self.policy, "runs": self.runs, "seed": self.seed, "failures": self.failures,
            "p_fail": self.p_fail, "p_fail_ci95": list(self.p_fail_ci95), "by_cause": dict(self.by_cause),
            "successes": self.successes, "timeouts": self.timeouts,
            "surfacings_mean": self.surfacings_mean, "surfacings_std": self.surfacings_std,
            "planned_fixes_mean": self.surfacings_mean - self.arrival_fixes_mean,
            "arrival_fixes_mean": self.arrival_fixes_mean,
        }


def estimate_risk(auv, n_points: int, *, policy: str, schedule=None, every_k: int = 0, runs: int = 1000,
                  seed: int = 0, max_steps: int = 0) -> RiskEstimate:
    """Monte-Carlo risk of a fixed policy: surfacing at the waypoint (station) indices `schedule`, or every
    `every_k` moves. `auv` is a built AUV model (`w2l_mission.problems.auv`), `n_points` its number of
    waypoints (paper-grid) or stations (metric). Each run starts from the vehicle's state at the start with its
    errors drawn by the same seeded stream."""
    return GrowingEstimate(auv, n_points, policy=policy, schedule=schedule, every_k=every_k, seed=seed,
                           max_steps=max_steps).estimate(runs)


class GrowingEstimate:
    """`estimate_risk` of one policy and seed at more and more runs (a certification doubles them), each
    `estimate(runs)` the same numbers as `estimate_risk(..., runs=runs)`, flying only the runs past the last
    estimate's where it can: the runs of one estimate are flown in order from one seeded stream, so the first
    ones of a larger estimate are the smaller one's whenever their start states are (a model's start draws
    may not be a prefix of a larger draw: then every run is flown again). Numba's stream is the thread's own
    and is left where the last run ended, so the next runs are drawn on from it: `estimate` must be called
    on one thread, with no other compiled draw on it in between."""

    def __init__(self, auv, n_points: int, *, policy: str, schedule=None, every_k: int = 0, seed: int = 0,
                 max_steps: int = 0):
        self.auv, self.n_points, self.policy, self.seed = auv, int(n_points), policy, int(seed)
        self.kind = EVERY_K_MOVES if every_k > 0 else BY_WAYPOINT
        self.every_k, self.max_steps = int(every_k), step_limit(n_points, max_steps)
        self.schedule = np.array(sorted(schedule or []), np.int64)
        self.starts = np.zeros((0, 0))
        self.flown: list[tuple] = []   # per call of the simulator: (outcome, cause, surfacings, progress, arrival)

    def estimate(self, runs: int) -> RiskEstimate:
        if runs < 1:
            raise ValueError(f"runs must be >= 1, got {runs}")
        starts = _start_states(self.auv, runs, self.seed)
        done = len(self.starts)
        if not (0 < done <= runs and np.array_equal(starts[:done], self.starts)):
            done, self.flown = 0, []
        if runs > done:
            settings = FixedPolicy(self.kind, self.every_k, int(runs - done), self.max_steps, self.seed, int(done == 0))
            self.flown.append(_simulate(simulator_of(self.auv), np.ascontiguousarray(starts[done:]), self.schedule,
                                        settings, np.zeros((0, 1, 4))))
        self.starts = starts
        return _risk_of(self.policy, self.seed, self.n_points, runs,
                        *(np.concatenate(column)[:runs] for column in zip(*self.flown)))


def _risk_of(policy: str, seed: int, n_points: int, runs: int, outcome, cause, surfacings, progress,
             arrival) -> RiskEstimate:
    """The figures of `runs` simulated executions (`_simulate_fixed_policy`'s arrays)."""
    failed = outcome == OUT_FAILED
    n_fail = int(failed.sum())
    by_cause = {name: int(np.count_nonzero(failed & (cause == code)))
                for code, name in CAUSE_NAMES.items() if name is not None}
    # P(failed before the dead-reckoned position first reached waypoint i); the last one carries all failures.
    reached = np.bincount(np.minimum(progress[failed], n_points - 1), minlength=n_points)
    cumulative = np.concatenate([[0], np.cumsum(reached)[:-1]]).astype(float) / runs
    cumulative[-1] = n_fail / runs
    return RiskEstimate(
        policy=policy, runs=int(runs), seed=int(seed), failures=n_fail, p_fail=n_fail / runs,
        p_fail_ci95=clopper_pearson(n_fail, int(runs)), by_cause=by_cause,
        successes=int(np.count_nonzero(outcome == OUT_GOAL)), timeouts=int(np.count_nonzero(outcome == OUT_TIMEOUT)),
        surfacings_mean=float(surfacings.mean()), surfacings_std=float(surfacings.std()),
        arrival_fixes_mean=float(arrival.mean()),
        cumulative_risk=np.maximum.accumulate(cumulative),
    )


@dataclass(frozen=True)
class Execution:
    """One simulated execution of a schedule, for the review: positions in the model's state units (cells
    for paper-grid, metres for metric), until the run ended."""

    true: np.ndarray       # (T, 2)
    dead_reckoned: np.ndarray
    outcome: str           # "goal" | "failed" | "timeout"
    cause: str | None


def sample_executions(auv, n_points: int, schedule, *, runs: int, seed: int, max_steps: int = 0,
                      failing: int = 3, succeeding: int = 5) -> list[Execution]:
    """Some executions of the schedule from the same seeded draws as `estimate_risk` (its first `runs`), the
    failing ones first: what can go wrong, and what usually happens."""
    schedule_arr = np.array(sorted(schedule or []), np.int64)
    max_steps = step_limit(n_points, max_steps)
    starts = _start_states(auv, runs, seed)
    tracks = np.empty((runs, max_steps + 1, 4))
    settings = FixedPolicy(BY_WAYPOINT, 0, int(runs), max_steps, int(seed), 1)
    outcome, cause, _surfacings, _progress, _arrival = _simulate(simulator_of(auv), starts, schedule_arr, settings,
                                                                 tracks)
    failed = list(np.flatnonzero(outcome == OUT_FAILED)[:failing])
    others = list(np.flatnonzero(outcome != OUT_FAILED)[:succeeding])
    names = {OUT_GOAL: "goal", OUT_FAILED: "failed", OUT_TIMEOUT: "timeout"}
    out = []
    for run in failed + others:
        steps = tracks[run][np.isfinite(tracks[run, :, 0])]
        out.append(Execution(true=steps[:, :2].copy(), dead_reckoned=steps[:, 2:4].copy(),
                             outcome=names[int(outcome[run])],
                             cause=CAUSE_NAMES[int(cause[run])] if outcome[run] == OUT_FAILED else None))
    return out


def _start_states(auv, runs: int, seed: int) -> np.ndarray:
    """One start state per run; the vehicle's errors that hold for a whole run are drawn here."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 1]))
    return np.ascontiguousarray(auv.initial_states(runs, rng), STATE_DTYPE)


def schedule_from_record(record) -> list[int]:
    """Waypoint (station) indices where a nominal run surfaced: the dead-reckoned position's progress at each
    localize."""
    out = []
    for t, action in enumerate(record.actions):
        if action == "localize":
            index = record.progress[t]
            if index >= 0 and (not out or out[-1] != index):
                out.append(index)
    return out
