"""The AUV's policies that do not search, and what every policy sees of the vehicle.

The paper's static baselines M1x,L / M2x,L / M3x,L move k times, then localize; repeat. They ignore the belief
(the paper's "uninformed" planners). The one thing they must respect is the model's rule that move is
unavailable when the dead-reckoned position is at the goal: they then localize, and the count of moves starts
again from the fix. `SchedulePolicy` flies a fixed surfacing schedule.

The rules are compiled (`every_k_action`, `scheduled_action`, `fixes_passed`) because the schedule's
Monte-Carlo (`plan.schedule`, `plan.optimal`) flies them too, in its compiled loop: one rule, in one place.
The rule of every step takes scalars only (the next scheduled fix, not the schedule): an array argument costs
a compiled call its reference counting, measured at 5-10 % of the schedule's Monte-Carlo. A compiled kernel
that calls them keeps its cache against its own file: after changing a rule here, touch `plan/schedule.py`
and `plan/optimal.py` (or clear `__pycache__`).

All of them follow the policy protocol of `solver.interface` (`decide(belief, state)`,
`observe(decision, outcome)`), as the online planner does, so that a run flies every policy the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from w2l_mission.params import STATIC_PLANNERS
from w2l_mission.problems.auv.layout import FAILED, LOCALIZE, MOVE, STATUS, TC, TR
from w2l_mission.solver.interface import Decision, Outcome

NO_FIX = np.iinfo(np.int64).max   # the next scheduled fix once the schedule is done: never reached


@dataclass(frozen=True)
class VehicleView:
    """What the vehicle knows of itself at a decision, the `state` a policy is given: never its true position.

    `state` is the vehicle's state with the true position (slots TR, TC of every model) blanked to NaN: the
    dead-reckoned position, the fix flag, the status, and the model's own slots the planner's functions read
    of the vehicle (the metric model's target station and learning navigator). The metric model's drawn
    errors and current (its slots past the target) are left in the array: none of the functions that take
    the vehicle's state for the belief (`root_states`, `belief_move`, `fix_risk`, `belief_fix`) reads them,
    they share only the vehicle's own slots with the particles."""

    state: np.ndarray
    can_move: bool     # the model's move is available (the dead-reckoned position is not at the goal)
    progress: int      # the decision point the dead-reckoned position has reached (-1 off the route)


def view_of(model, state: np.ndarray) -> VehicleView:
    """`state` of the true vehicle as the vehicle itself knows it, through the planner's `model`."""
    known = state.copy()
    known[TR] = known[TC] = math.nan
    return VehicleView(known, model.can_move(known), int(model.progress(known, model.mi, model.mf)))


@njit(cache=True, nogil=True)
def every_k_action(move_available, moves_since_fix, k):
    """Move k times, then localize; localize too where move is unavailable."""
    return LOCALIZE if not move_available or moves_since_fix >= k else MOVE


@njit(cache=True, nogil=True)
def scheduled_action(move_available, here, next_fix):
    """Localize where the dead-reckoned position `here` (a decision point) has reached the next scheduled fix
    `next_fix` (`next_scheduled`), or passed it; and where move is unavailable (believed arrived but not)."""
    return LOCALIZE if not move_available or here >= next_fix else MOVE


@njit(cache=True, nogil=True)
def next_scheduled(schedule, next_k):
    """The decision point of the scheduled fix `next_k`; `NO_FIX` past the last one."""
    return schedule[next_k] if next_k < schedule.shape[0] else NO_FIX


@njit(cache=True, nogil=True)
def fixes_passed(schedule, next_k, reached):
    """After a fix taken at decision point `reached`: the next scheduled fix, as (its index into `schedule`, its
    decision point). A fix counts for every scheduled point it lands on or beyond, since surfacing again on
    the spot would learn nothing."""
    while next_k < schedule.shape[0] and schedule[next_k] <= reached:
        next_k += 1
    return next_k, next_scheduled(schedule, next_k)


class StaticPlanner:
    """Move k times, then localize (the paper's M1/M2/M3)."""

    depth = 0

    def __init__(self, name: str):
        if name not in STATIC_PLANNERS:
            raise ValueError(f"unknown static planner {name!r}; choose one of {', '.join(STATIC_PLANNERS)}")
        self.name = name
        self.k = STATIC_PLANNERS[name]
        self.moves_since_fix = 0

    def decide(self, belief: np.ndarray, state: VehicleView) -> Decision:
        return Decision.only(every_k_action(state.can_move, self.moves_since_fix, self.k))

    def observe(self, decision: Decision, outcome: Outcome) -> None:
        self.moves_since_fix = self.moves_since_fix + 1 if decision.action == MOVE else 0


class SchedulePolicy:
    """A fixed schedule flown as `plan.schedule`'s simulator flies it: surface where the dead-reckoned
    position reaches the next scheduled decision point (or passes it), a fix counting for every scheduled
    point it lands on or beyond; surface where move is unavailable (believed arrived but not)."""

    depth = 0

    def __init__(self, schedule):
        self.name = "fixed schedule"
        self.schedule = np.array(sorted(int(i) for i in schedule), np.int64)
        self.next_k, self.next_fix = 0, int(next_scheduled(self.schedule, 0))
        self.furthest = 0

    def decide(self, belief: np.ndarray, state: VehicleView) -> Decision:
        return Decision.only(scheduled_action(state.can_move, state.progress, self.next_fix))

    def observe(self, decision: Decision, outcome: Outcome) -> None:
        after: VehicleView = outcome.state
        if after.state[STATUS] == FAILED:
            return
        if decision.action == LOCALIZE:
            self.next_k, self.next_fix = fixes_passed(self.schedule, self.next_k, max(after.progress, self.furthest))
        self.furthest = max(self.furthest, after.progress)
