"""The mission's failure budget allocated along the route by the optimal fixed schedule (docs/DESIGN.md, "The
budget allocated along the mission"): what an online CC-POMCP, whose look-ahead ends short of the mission's
end, may spend within its look-ahead.

A joint chance constraint over a whole mission, planned by a look-ahead that sees only part of it, needs a
share of the budget for that part (risk allocation, Ono & Williams 2008): the search bounds its window's risk
by the window's share, where the share is how the best fixed schedule, which sees the whole mission, spends
its own risk.
"""

from __future__ import annotations

import numpy as np

from w2l_mission.params import allocates_budget
from w2l_mission.plan.optimal import DEFAULT_MAX_RUNS, LegRisks, Optimum, belief_leg_risks, find_optimum
from w2l_mission.plan.replan import best_tail
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.problems.auv.layout import FIXED
from w2l_mission.problems.auv.policies import NO_FIX, scheduled_action
from w2l_mission.sim.run import default_max_steps, run_scenario
from w2l_mission.solver.planner import OnlinePlanner


class ReferenceAllocation:
    """The look-ahead's share of the budget by the optimal fixed schedule from the vehicle's last fix (a
    `solver.planner.Reference`), for one run: after every fix, the DP over the leg risks is solved again from
    the fix's decision point with the budget that is left (open-loop feedback), on the legs as the belief after
    the fix sees them (`LegRisks.posterior`: the prior's where a fix teaches nothing), and its schedule's risk
    profile is the allocation until the next fix. Where the vehicle has passed one of the reference's fixes
    without taking it (the search found it over the share), the DP is solved again from where the vehicle is,
    on the legs from its belief there (`departed`, `plan.optimal.belief_leg_risks`; None: not re-solved)."""

    def __init__(self, legs: LegRisks, departed=None):
        self.legs = legs
        self.departed = departed   # (belief, here, current legs) -> the legs with the row from the belief at here
        self.schedule: list[int] = []              # the current reference's fixes after `replanned_at`
        self.remaining: np.ndarray | None = None   # the current reference's risk after each decision point
        self.replanned_at: int | None = None
        self.current = legs                        # the legs the current reference was solved on

    def _replan(self, belief, state, budget: float) -> None:
        here = max(int(state.progress), 0)
        fixed = state.state[FIXED] > 0 and here != self.replanned_at
        if self.remaining is None or fixed:
            # at the start, before any fix, the prior's own legs
            self.current = self.legs.posterior(belief, here) if state.state[FIXED] > 0 else self.legs
            self._solve(self.current, here, budget)
        elif self.departed is not None and any(self.replanned_at < f < here for f in self.schedule):
            # the vehicle passed a fix of the reference's without taking it: solved again from where it is
            self._solve(self.departed(belief, here, self.current), here, budget)

    def _solve(self, legs: LegRisks, here: int, budget: float) -> None:
        # on the legs' scale, as the re-planning baseline's budget: the DP's independent legs are optimistic
        # by `optimism` on this route, which would otherwise pass for room to spare
        self.schedule = schedule_from(legs, here, budget / max(1.0, float(legs.optimism)))
        self.remaining = remaining_risk(legs, here, self.schedule)
        self.replanned_at = here

    def action(self, belief, state, budget: float) -> int:
        """What the reference does now: localize where the vehicle has reached its next fix (or cannot move)."""
        self._replan(belief, state, budget)
        later = [fix for fix in self.schedule if fix > self.replanned_at]
        return int(scheduled_action(state.can_move, max(int(state.progress), 0), later[0] if later else NO_FIX))

    def share(self, belief, state, depth: int, budget: float) -> float:
        """The reference's risk over the next `depth` decision points from the vehicle's, over its risk from
        there to the end; 1 where the reference takes no risk beyond (the window may spend all that is left)."""
        self._replan(belief, state, budget)
        here = max(int(state.progress), 0)
        last = len(self.remaining) - 1
        here = min(here, last)
        ahead = float(self.remaining[here])
        if ahead <= 0.0:
            return 1.0
        return (ahead - float(self.remaining[min(here + int(depth), last)])) / ahead


def schedule_from(legs: LegRisks, fixed_at: int, budget: float) -> list[int]:
    """The fewest fixes after a fix at `fixed_at` (0: the mission's start) whose DP estimate of the rest's risk
    is within `budget` (`plan.replan.best_tail`); where none is, a fix at every candidate after it, the most
    the reference can do to bring the risk down."""
    tail = best_tail(legs, fixed_at, budget)
    return tail[0] if tail is not None else [c for c in legs.candidates if c > fixed_at]


def remaining_risk(legs: LegRisks, fixed_at: int, schedule: list[int]) -> np.ndarray:
    """`remaining[p]`: the probability that `schedule`, flown from a fix at `fixed_at`, fails after decision
    point p (the leg risks' increments along its legs summed), non-increasing, 0 at the last point and before
    `fixed_at` equal to its value there.

    Along a leg the risk taken by p is the least leg risk from p to the leg's end: r(start -> p) also counts a
    surfacing at p, which the leg does not make, and that is certain to fail inside a no-surface zone; the
    risk of failing before p, which the leg does take, is at most every r(start -> q) with q >= p, and the leg's
    end is r(start -> end) itself."""
    risk = legs.risk
    n = risk.shape[0]
    hazard = np.zeros(n)
    for start, end in zip([fixed_at, *schedule], [*schedule, n - 1]):
        along = risk[start, start + 1:end + 1]
        along = np.where(np.isfinite(along), along, np.inf)
        taken = np.minimum.accumulate(along[::-1])[::-1]
        taken = np.where(np.isfinite(taken), taken, 0.0)
        hazard[start + 1:end + 1] += np.diff(taken, prepend=0.0)
    # remaining[p] = the hazards of the points after p
    return np.concatenate([np.cumsum(hazard[::-1])[::-1][1:], [0.0]])


def allocated_planners(auv, planner: str, params, optimum: Optimum | None):
    """A maker of `planner`'s policy for a run (`seeded_runs`'s `policy`) that allocates the budget by
    `optimum`, or None where the planner runs as its name says: not CC-POMCP, `budget_allocation = "whole"`, or
    no reference schedule."""
    if not allocates_budget(planner, params) or optimum is None:
        return None
    legs = optimum.reference_legs

    def departed(belief, here, current):
        # flown as the reference's legs are: on the search's own model
        return belief_leg_risks(auv, current, belief, here, step=auv.search_sim_step,
                                saturation=optimum.legs.saturation, max_steps=optimum.legs.max_steps)

    return lambda: OnlinePlanner(auv.problem(), params, reference=ReferenceAllocation(legs, departed))


# the certification's executions and the leg passes' of the reference: `w2l plan`'s defaults
CERTIFY_RUNS = 1000
LEG_RUNS = 2000


_OPTIMA: dict = {}


def mission_optimum(scenario, params, seed: int) -> tuple[object, Optimum]:
    """(the model, the optimal fixed schedule) of `scenario` for CC-POMCP's `params`, planned with `seed` and
    `w2l plan`'s settings: what an allocating CC-POMCP is guided by where no plan gave it one (`w2l run`,
    the study). Once per process for a scenario, seed and parameters."""
    key = (id(scenario), int(seed), repr(params))
    if key not in _OPTIMA:
        auv = build_auv_model(scenario, params)
        n = auv.n_points
        optimum = find_optimum(scenario, auv, n, float(params.search.c_hat), runs=CERTIFY_RUNS,
                               max_runs=DEFAULT_MAX_RUNS, seed=int(seed), leg_runs=LEG_RUNS,
                               max_steps=default_max_steps(n, scenario.model))
        # the scenario is kept with its optimum, so that its id names no other scenario while cached
        _OPTIMA[key] = scenario, auv, optimum
    _scenario, auv, optimum = _OPTIMA[key]
    return auv, optimum


def run_allocated(scenario, auv, optimum: Optimum, planner: str, params, *, seed: int, max_steps: int | None = None,
                  keep_particles: bool = False):
    """One run of CC-POMCP with its budget allocated by `optimum` (`mission_optimum`, or a plan's)."""
    return run_scenario(scenario, planner, seed=seed, params=params, max_steps=max_steps,
                        keep_particles=keep_particles, auv=auv,
                        policy=allocated_planners(auv, planner, params, optimum)())


def run_planner(scenario, planner: str, params, *, seed: int, max_steps: int | None = None, reference_seed: int = 0):
    """One run of any planner on `scenario` (`sim.run.run_scenario`), a CC-POMCP that allocates its budget by
    the mission's optimal fixed schedule planned with `reference_seed` first (`mission_optimum`)."""
    if not allocates_budget(planner, params):
        return run_scenario(scenario, planner, seed=seed, params=params, max_steps=max_steps)
    auv, optimum = mission_optimum(scenario, params, reference_seed)
    return run_allocated(scenario, auv, optimum, planner, params, seed=seed, max_steps=max_steps)
