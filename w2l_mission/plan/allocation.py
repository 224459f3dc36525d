"""The mission's failure budget allocated along the route by the optimal fixed schedule (docs/DESIGN.md, "The
budget allocated along the mission"): what an online CC-POMCP, whose look-ahead ends short of the mission's
end, may spend within its look-ahead.

A joint chance constraint over a whole mission, planned by a look-ahead that sees only part of it, needs a
share of the budget for that part (risk allocation, Ono & Williams 2008): the search bounds its window's risk
by the window's share, where the share is how the best fixed schedule, which sees the whole mission, spends
its own risk.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from w2l_mission.plan.optimal import LegRisks, Optimum, optimal_schedules
from w2l_mission.problems.auv.layout import FIXED
from w2l_mission.solver.planner import OnlinePlanner


class ReferenceAllocation:
    """The look-ahead's share of the budget by the optimal fixed schedule from the vehicle's last fix (a
    `solver.planner.BudgetShare`), for one run: after every fix, the DP over the leg risks is solved again from
    the fix's decision point with the budget that is left (open-loop feedback), and its schedule's risk profile
    is the allocation until the next fix."""

    def __init__(self, legs: LegRisks):
        self.legs = legs
        self.remaining: np.ndarray | None = None   # the current reference's risk after each decision point
        self.replanned_at: int | None = None

    def share(self, belief, state, depth: int, budget: float) -> float:
        """The reference's risk over the next `depth` decision points from the vehicle's, over its risk from
        there to the end; 1 where the reference takes no risk beyond (the window may spend all that is left)."""
        here = max(int(state.progress), 0)
        if self.remaining is None or (state.state[FIXED] > 0 and here != self.replanned_at):
            self.remaining = remaining_risk(self.legs, here, budget)
            self.replanned_at = here
        last = len(self.remaining) - 1
        here = min(here, last)
        ahead = float(self.remaining[here])
        if ahead <= 0.0:
            return 1.0
        return (ahead - float(self.remaining[min(here + int(depth), last)])) / ahead


def schedule_from(legs: LegRisks, fixed_at: int, budget: float) -> list[int]:
    """The fewest fixes after a fix at `fixed_at` (0: the mission's start) whose DP estimate of the rest's risk
    is within `budget` (else the least risky the DP found): `optimal_schedules` with the fix's own leg risks
    as the start's."""
    risk = legs.risk
    if fixed_at > 0:
        risk = risk.copy()
        risk[0] = np.nan
        risk[0, fixed_at + 1:] = legs.risk[fixed_at, fixed_at + 1:]
    later = [c for c in legs.candidates if c > fixed_at]
    options = optimal_schedules(replace(legs, risk=risk, candidates=later), budget=budget, beyond=1)
    within = [schedule for schedule, p_fail in options if p_fail <= budget]
    return within[0] if within else min(options, key=lambda option: option[1])[0]


def remaining_risk(legs: LegRisks, fixed_at: int, budget: float) -> np.ndarray:
    """`remaining[p]`: the probability that the reference from a fix at `fixed_at` fails after decision point p
    (the leg risks' increments along its legs summed), non-increasing, 0 at the last point and before
    `fixed_at` equal to its value there."""
    risk = legs.risk
    n = risk.shape[0]
    hazard = np.zeros(n)
    schedule = schedule_from(legs, fixed_at, budget)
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
    if planner != "cc-pomcp" or params.search.budget_allocation != "reference" or optimum is None:
        return None
    legs = optimum.legs
    return lambda: OnlinePlanner(auv.problem(), params, allocation=ReferenceAllocation(legs))
