"""The re-planning baseline: the optimal fixed schedule, solved again after every fix from where the vehicle is,
with the budget that is left (open-loop feedback control; docs/DESIGN.md, "The re-planning baseline").

A `ReplanPolicy` flies a fixed schedule by `SchedulePolicy`'s rule. After each fix it survives it charges the leg
just flown against the budget, as CC-POMCP charges a step (c <- (c - spent) / (1 - spent): a failure ends the run
and spends nothing after it), and solves the fixed-schedule DP (`plan.optimal.optimal_schedules`) for the rest of
the route from the decision point the fix put it at: the fewest fixes whose estimated risk is within the budget
left. `spent` is the leg's risk as the same leg risks estimate it, r(last fix -> the point where it surfaced), so
that the charge and the tails are on one scale: the tail of the schedule it flies is then still within the
budget left, and a re-solve departs from it only where the fix put the vehicle elsewhere than planned or the
budget has room to spare. The budget starts on that scale too: c_hat over the legs' optimism (the certified
risk of the optimum over their estimate of it), else the DP's optimism would pass for room to spare.

The posterior after a fix: without a learning navigator and where a fix teaches nothing, the vehicle's state
after a fix is a fresh start at the fix (the errors drawn anew), so the legs from a fix at point p are the leg
passes from p (`plan.optimal.leg_risks`), computed once. Where a fix teaches (an error scale known only as a
range, a current that may be of one kind or another: the belief weighs the fix), the re-solve waits for the
belief after the fix, which the next `decide` brings, and re-simulates the passes from p on with their
executions drawn from its particles (`LegRisks.posterior`). With a learning navigator and nothing else to
learn, the legs depend on when the earlier fixes were, not on what they showed; the leg passes take the
navigator's knowledge at p to be what one fix at p after the start teaches, and this policy re-solves on those
legs, not on the real fix history (the restriction docs/DESIGN.md states).
"""

from __future__ import annotations

import math

import numpy as np

from w2l_mission.plan.optimal import LegRisks, optimal_schedules
from w2l_mission.problems.auv.layout import FAILED, LOCALIZE, STATUS
from w2l_mission.problems.auv.policies import SchedulePolicy, VehicleView
from w2l_mission.solver.interface import Decision, Outcome


def tail_risk(legs: LegRisks, start: int, tail) -> float:
    """1 - prod(1 - r) over the legs of `tail` flown from a fix at `start` (to the arrival)."""
    points = [int(start), *sorted(int(x) for x in tail), legs.risk.shape[0] - 1]
    success = 1.0
    for a, b in zip(points[:-1], points[1:]):
        r = legs.risk[a, b]
        success *= 0.0 if not np.isfinite(r) else 1.0 - r
    return 1.0 - success


def best_tail(legs: LegRisks, start: int, budget: float) -> tuple[list[int], float] | None:
    """The fewest fixes after a fix at decision point `start` whose estimated risk is within `budget` (for that
    count, the least risk), as (schedule, risk); None if no tail is."""
    n = legs.risk.shape[0]
    if not 0 <= start < n - 1 or not np.isfinite(legs.risk[start, n - 1]):
        return None
    after = [c for c in legs.candidates if c > start]
    # the DP over the rest of the route: its start is `start`, its candidates those after it
    rest = LegRisks(risk=legs.risk[start:, start:], candidates=[c - start for c in after], runs=legs.runs,
                    seed=legs.seed)
    for schedule, risk in optimal_schedules(rest, budget=budget, beyond=0):
        if risk <= budget:
            return [start + s for s in schedule], float(risk)
    return None


def budget_after(budget: float, spent: float) -> float:
    """The budget left once a leg that spent `spent` is survived: CC-POMCP's rule, never below 0."""
    if not spent < 1.0:
        return 0.0
    return max(0.0, (budget - spent) / (1.0 - spent))


class ReplanPolicy:
    """Fly `schedule` and re-solve it after every fix (module docstring), on `legs` under the budget `c_hat`.

    `resolves` records every re-solve: where (the decision point after the fix), the budget left, the tail it
    flew before and the one it flies after (the same where nothing better fits)."""

    depth = 0

    def __init__(self, legs: LegRisks, schedule, c_hat: float):
        self.name = "re-planning"
        self.prior_legs = legs
        self.legs = legs             # what the schedule it flies was solved on: the prior's, then each fix's posterior
        # on the legs' scale: they are optimistic by `optimism` on this route (the DP's independent legs), and a
        # budget compared with them as it is would drop fixes the certified schedule needs
        self.budget = float(c_hat) / max(1.0, float(legs.optimism))
        self.flying = SchedulePolicy(schedule)
        self.leg_from = 0            # the decision point of the last fix (the start before the first)
        self.surfaced_at = 0         # where the dead-reckoned position was when the vehicle surfaced
        self.fixed_at: int | None = None   # a fix survived there and not yet re-solved from
        self.resolves: list[dict] = []

    def decide(self, belief: np.ndarray, state: VehicleView) -> Decision:
        if self.fixed_at is not None:
            # the belief after the fix, which `observe` does not see
            self.legs = self.prior_legs.posterior(belief, self.fixed_at)
            self._resolve(self.fixed_at)
            self.fixed_at = None
        decision = self.flying.decide(belief, state)
        if decision.action == LOCALIZE:
            self.surfaced_at = int(state.progress)
        return decision

    def observe(self, decision: Decision, outcome: Outcome) -> None:
        self.flying.observe(decision, outcome)
        after: VehicleView = outcome.state
        if decision.action != LOCALIZE or outcome.terminal or after.state[STATUS] == FAILED:
            return
        # the leg's risk as the legs its plan was solved on saw it, before the fix told more: the spend of a
        # chance constraint is charged on the belief it was taken under, as CC-POMCP's step cost is
        spent = self.legs.risk[self.leg_from, self.surfaced_at] if self.surfaced_at > self.leg_from else 0.0
        self.budget = budget_after(self.budget, float(spent) if math.isfinite(spent) else 1.0)
        here = int(after.progress)
        if here < 0:
            return   # off the route: no leg starts there
        self.leg_from = here
        self.fixed_at = here

    def _resolve(self, here: int) -> None:
        ahead = [int(x) for x in self.flying.schedule[self.flying.next_k:] if x > here]
        current = tail_risk(self.legs, here, ahead)
        best = best_tail(self.legs, here, self.budget)
        # the tail it flies is kept unless the DP fits fewer fixes in the budget left, or it no longer fits; on a
        # posterior's legs also where the DP's tail of as many fixes is safer (the refined schedule it flies was
        # refined on the prior)
        posterior = self.legs is not self.prior_legs
        better = best is not None and (len(best[0]) < len(ahead) or current > self.budget
                                       or (posterior and len(best[0]) == len(ahead) and best[1] < current))
        if better:
            flying = SchedulePolicy(best[0])
            flying.furthest = here     # a leg from a fix at `here`, as the leg passes fly it
            self.flying = flying
        self.resolves.append({"at": here, "budget": self.budget, "before": ahead,
                              "after": best[0] if better else ahead,
                              "risk": best[1] if better else current})
