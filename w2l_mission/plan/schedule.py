"""A fixed surfacing schedule and its Monte-Carlo risk (DESIGN §7).

A vehicle without an onboard planner gets a list of waypoints and surfaces at some of them. The schedule
comes from running a planner along the *nominal* outcome (every move goes exactly as commanded, so each fix
finds the vehicle where it believes it is). Its risk is then estimated by simulating many executions of that
fixed schedule under the real motion noise:

- the vehicle steers by dead reckoning with the direction field, as in the model;
- it surfaces when its dead-reckoned cell reaches a scheduled waypoint (or one past it, when a fix put it back
  on the path beyond the scheduled one); a fix that lands it on or beyond later scheduled waypoints counts for
  those too, since surfacing again on the spot would learn nothing;
- where it believes it is at the goal but is not, it surfaces (the model's rule), as any vehicle would.

Static policies (move k times, then surface) are evaluated by the same simulator for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.stats import beta

from w2l_mission.params import ModelParams
from w2l_mission.sim.run import default_max_steps
from w2l_mission.pomdp.model import (
    ACTIVE, CAUSE_NAMES, DC, DR, FAILED, GOAL, LOCALIZE, MOVE, STATUS, TC, TR, move_available, sampled_transition,
)

# outcome codes of one simulated execution
OUT_GOAL, OUT_FAILED, OUT_TIMEOUT = 0, 1, 2
# policy kinds
BY_WAYPOINT, EVERY_K_MOVES = 0, 1


@njit(cache=True, nogil=True)
def _simulate_fixed_policy(mi, mf, path_index, schedule, kind, k, start_r, start_c, n_runs, max_steps, seed):
    """Simulate `n_runs` executions; per run: outcome code, cause, surfacings, furthest waypoint index the
    dead-reckoned cell reached (before failing, for a failed run)."""
    np.random.seed(seed)
    w = mi[1]
    outcome = np.full(n_runs, OUT_TIMEOUT, np.int64)
    cause = np.zeros(n_runs, np.int64)
    surfacings = np.zeros(n_runs, np.int64)
    progress = np.zeros(n_runs, np.int64)
    state = np.empty(6, np.int64)
    for run in range(n_runs):
        state[:] = 0
        state[TR], state[TC], state[DR], state[DC] = start_r, start_c, start_r, start_c
        next_k = 0           # the next scheduled waypoint (index into `schedule`)
        moves_since_fix = 0
        furthest = path_index[start_r * w + start_c]
        for _ in range(max_steps):
            here = path_index[state[DR] * w + state[DC]]
            action = MOVE
            if not move_available(state, mi):
                action = LOCALIZE
            elif kind == BY_WAYPOINT:
                if next_k < schedule.shape[0] and here >= schedule[next_k]:
                    action = LOCALIZE
            elif moves_since_fix >= k:
                action = LOCALIZE
            _r, _c, _o, terminal, why = sampled_transition(state, action, mi, mf)
            if action == LOCALIZE:
                surfacings[run] += 1
                moves_since_fix = 0
                if state[STATUS] == ACTIVE:
                    here = path_index[state[DR] * w + state[DC]]
                    while next_k < schedule.shape[0] and schedule[next_k] <= max(here, furthest):
                        next_k += 1
            else:
                moves_since_fix += 1
            if state[STATUS] != FAILED:
                here = path_index[state[DR] * w + state[DC]]
                if here > furthest:
                    furthest = here
            if terminal:
                outcome[run] = OUT_GOAL if state[STATUS] == GOAL else OUT_FAILED
                cause[run] = why
                break
        progress[run] = furthest
    return outcome, cause, surfacings, progress


def clopper_pearson(failures: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact binomial confidence interval for a probability from `failures` out of `n`."""
    alpha = 1.0 - level
    lo = 0.0 if failures == 0 else float(beta.ppf(alpha / 2, failures, n - failures + 1))
    hi = 1.0 if failures == n else float(beta.ppf(1 - alpha / 2, failures + 1, n - failures))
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
    cumulative_risk: np.ndarray = field(repr=False)  # per path waypoint: P(failed before reaching it)

    def to_json(self) -> dict:
        return {
            "policy": self.policy, "runs": self.runs, "seed": self.seed, "failures": self.failures,
            "p_fail": self.p_fail, "p_fail_ci95": list(self.p_fail_ci95), "by_cause": dict(self.by_cause),
            "successes": self.successes, "timeouts": self.timeouts,
            "surfacings_mean": self.surfacings_mean, "surfacings_std": self.surfacings_std,
        }


def path_index_map(shape: tuple[int, int], path: np.ndarray) -> np.ndarray:
    """Flat (H*W) array: the waypoint index of each path cell, -1 elsewhere."""
    index = np.full(shape, -1, np.int64)
    index[path[:, 0], path[:, 1]] = np.arange(len(path))
    return index.ravel()


def estimate_risk(auv, path: np.ndarray, *, policy: str, schedule=None, every_k: int = 0, runs: int = 1000,
                  seed: int = 0, max_steps: int = 0) -> RiskEstimate:
    """Monte-Carlo risk of a fixed policy: surfacing at the waypoint indices `schedule`, or every `every_k`
    moves. `auv` is a `w2l_mission.pomdp.model.AUVModel` built on the scenario."""
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    path = np.asarray(path, np.int64)
    kind = EVERY_K_MOVES if every_k > 0 else BY_WAYPOINT
    schedule_arr = np.array(sorted(schedule or []), np.int64)
    max_steps = max_steps or default_max_steps(len(path), ModelParams())
    outcome, cause, surfacings, progress = _simulate_fixed_policy(
        auv.mi, auv.mf, path_index_map(auv.shape, path), schedule_arr, kind, int(every_k),
        int(path[0, 0]), int(path[0, 1]), int(runs), int(max_steps), int(seed))
    failed = outcome == OUT_FAILED
    n_fail = int(failed.sum())
    by_cause = {name: int(np.count_nonzero(failed & (cause == code)))
                for code, name in CAUSE_NAMES.items() if name is not None}
    # P(failed before the dead-reckoned cell first reached waypoint i); the last waypoint carries all failures.
    reached = np.bincount(progress[failed], minlength=len(path))
    cumulative = np.concatenate([[0], np.cumsum(reached)[:-1]]).astype(float) / runs
    cumulative[-1] = n_fail / runs
    return RiskEstimate(
        policy=policy, runs=int(runs), seed=int(seed), failures=n_fail, p_fail=n_fail / runs,
        p_fail_ci95=clopper_pearson(n_fail, int(runs)), by_cause=by_cause,
        successes=int(np.count_nonzero(outcome == OUT_GOAL)), timeouts=int(np.count_nonzero(outcome == OUT_TIMEOUT)),
        surfacings_mean=float(surfacings.mean()), surfacings_std=float(surfacings.std()),
        cumulative_risk=np.maximum.accumulate(cumulative),
    )


def schedule_from_record(record, path: np.ndarray) -> list[int]:
    """Waypoint indices where a nominal run surfaced (its dead-reckoned cell at each localize)."""
    index = {tuple(cell): i for i, cell in enumerate(np.asarray(path).tolist())}
    out = []
    for t, action in enumerate(record.actions):
        if action == "localize":
            cell = tuple(int(v) for v in record.dr_cells[t])
            if cell in index and (not out or out[-1] != index[cell]):
                out.append(index[cell])
    return out


def _tie_caches() -> None:
    """The simulator inlines the model's transition: recompile it when model.py (or grid.py) changes."""
    import w2l_mission.geo.grid as grid_module
    import w2l_mission.pomdp.model as model_module
    from w2l_mission.pomdp._cache import depends_on

    depends_on((model_module, grid_module), _simulate_fixed_policy)


_tie_caches()
