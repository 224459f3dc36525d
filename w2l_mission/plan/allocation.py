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
from w2l_mission.plan.optimal import LegRisks, Optimum
from w2l_mission.plan.replan import best_tail
from w2l_mission.problems.auv.layout import FIXED
from w2l_mission.problems.auv.policies import NO_FIX, scheduled_action
from w2l_mission.solver.planner import OnlinePlanner


class ReferenceAllocation:
    """The look-ahead's share of the budget by the optimal fixed schedule from the vehicle's last fix (a
    `solver.planner.Reference`), for one run: after every fix, the DP over the leg risks is solved again from
    the fix's decision point with the budget that is left (open-loop feedback), on the legs as the belief after
    the fix sees them (`LegRisks.posterior`: the prior's where a fix teaches nothing), and its schedule's risk
    profile is the allocation until the next fix."""

    def __init__(self, legs: LegRisks):
        self.legs = legs
        self.schedule: list[int] = []              # the current reference's fixes after `replanned_at`
        self.remaining: np.ndarray | None = None   # the current reference's risk after each decision point
        self.replanned_at: int | None = None

    def _replan(self, belief, state, budget: float) -> None:
        here = max(int(state.progress), 0)
        if self.remaining is None or (state.state[FIXED] > 0 and here != self.replanned_at):
            # at the start, before any fix, the prior's own legs
            legs = self.legs.posterior(belief, here) if state.state[FIXED] > 0 else self.legs
            self.schedule = schedule_from(legs, here, budget)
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
    `fixed_at` equal to its value there."""
    risk = legs.risk
    n = risk.shape[0]
    hazard = np.zeros(n)
    for start, end in zip([fixed_at, *schedule], [*schedule, n - 1]):
        before = 0.0
        for p in range(start + 1, end + 1):
            value = risk[start, p]
            value = before if not np.isfinite(value) else max(before, float(value))
            hazard[p] += value - before
            before = value
    # remaining[p] = the hazards of the points after p
    return np.concatenate([np.cumsum(hazard[::-1])[::-1][1:], [0.0]])


def allocated_planners(auv, planner: str, params, optimum: Optimum | None):
    """A maker of `planner`'s policy for a run (`seeded_runs`'s `policy`) that allocates the budget by
    `optimum`, or None where the planner runs as its name says: not CC-POMCP, `budget_allocation = "whole"`, or
    no reference schedule."""
    if not allocates_budget(planner, params) or optimum is None:
        return None
    legs = optimum.legs
    return lambda: OnlinePlanner(auv.problem(), params, reference=ReferenceAllocation(legs))
