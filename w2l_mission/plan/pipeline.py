"""`w2l plan` without the command line: scenario -> nominal run -> fixed schedule -> risk -> comparison.

Kept apart from the file writing so that tests and notebooks get the numbers without touching disk.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from w2l_mission.errors import W2LError, check_whole
from w2l_mission.geo.grid import NO_SURFACE
from w2l_mission.params import STATIC_PLANNERS
from w2l_mission.plan.schedule import RiskEstimate, estimate_risk, schedule_from_record
from w2l_mission.pomdp.model import build_model
from w2l_mission.sim.configs import scenario_params
from w2l_mission.sim.run import RunRecord, default_max_steps, resolve_params, run_scenario

# Seeds of the plan's random streams, derived from the user's one seed so that each can be replayed.
NOMINAL_STREAM, RISK_STREAM = 0, 1


@dataclass
class PolicySummary:
    """One policy's figures on the mission: distance, duration and Monte-Carlo risk."""

    policy: str
    schedule: list[int] | None          # waypoint indices (None: a rule, not a list — the static policies)
    risk: RiskEstimate
    distance_m: float
    duration_s: float                   # nominal: the path at speed plus the expected surfacings' time

    def to_json(self) -> dict:
        return {"policy": self.policy, "schedule": self.schedule, "distance_m": self.distance_m,
                "duration_s": self.duration_s, "risk": self.risk.to_json()}


@dataclass
class PlanResult:
    scenario: object
    planner: str                        # the base planner
    label: str                          # what the user asked for: the planner or a named configuration
    params: object                      # the PlannerParams the schedule was planned with
    seed: int
    runs: int
    record: RunRecord                   # the nominal run that produced the schedule
    schedule: list[int]
    chosen: PolicySummary
    baselines: list[PolicySummary] = field(default_factory=list)
    timings_s: dict[str, float] = field(default_factory=dict)


def derived_seed(seed: int, stream: int) -> int:
    return int(np.random.SeedSequence([int(seed), stream]).generate_state(1)[0])


def _summary(scenario, policy: str, risk: RiskEstimate, schedule) -> PolicySummary:
    vehicle = scenario.vehicle
    distance = scenario.path_length_m
    duration = distance / vehicle.speed_m_s + risk.surfacings_mean * (vehicle.surface_time_s + vehicle.gps_fix_hold_s)
    return PolicySummary(policy=policy, schedule=schedule, risk=risk, distance_m=distance, duration_s=duration)


def make_plan(scenario, *, planner: str = "cc-pomcp", seed: int = 0, runs: int = 1000, params=None,
              keep_particles: bool = True, progress=None) -> PlanResult:
    """Plan the mission: the schedule from `planner` (a planner or a named configuration of
    `w2l_mission.sim.configs`) along the nominal outcome, and its risk from `runs` simulated executions;
    the static policies and never surfacing evaluated alike for comparison. `params` replaces the
    configuration's parameters on this scenario (`scenario_params`) when given.

    `progress(stage, done, total)` is called as the work advances (for a progress bar).
    """
    check_whole(runs, "--runs", 1)
    label = planner
    config, default_params = scenario_params(scenario, label)
    planner = config.planner
    params = default_params if params is None else resolve_params(planner, params)
    timings = {}
    t0 = time.perf_counter()
    record = run_scenario(scenario, planner=planner, seed=derived_seed(seed, NOMINAL_STREAM), params=params,
                          keep_particles=keep_particles, nominal=True,
                          progress=(lambda t, n: progress("nominal run", t, n)) if progress else None)
    timings["nominal_run_s"] = time.perf_counter() - t0
    if record.outcome != "goal":
        cause = f" ({record.failure_cause})" if record.failure_cause else ""
        raise W2LError(f"{label} did not bring the vehicle to the goal even when every move goes as commanded: "
                       f"{record.outcome}{cause} after {record.steps} steps; no schedule to export. Raise "
                       "model.max_steps, or give the planner more simulations or a route with more room")
    schedule = schedule_from_record(record, scenario.path)
    in_zone = [i for i in schedule if scenario.grid.classes[tuple(scenario.path[i])] == NO_SURFACE]
    if in_zone:
        raise W2LError(f"{label} scheduled a surfacing inside a no-surface zone (waypoint {in_zone[0]}); refusing to "
                       "export it. Give the planner more simulations or particles")

    auv = build_model(scenario.grid.classes, scenario.direction, scenario.goal, scenario.model, params,
                      scenario.grid.cell_size)
    risk_seed = derived_seed(seed, RISK_STREAM)
    policies = [(label, schedule, 0), ("never surface", [], 0)]
    policies += [(name, None, k) for name, k in STATIC_PLANNERS.items()]
    summaries = []
    t0 = time.perf_counter()
    for done, (name, sched, k) in enumerate(policies):
        if progress:
            progress("Monte-Carlo risk", done, len(policies))
        # The same seed for every policy: common random numbers make their differences less noisy.
        risk = estimate_risk(auv, scenario.path, policy=name, schedule=sched, every_k=k, runs=runs, seed=risk_seed,
                             max_steps=default_max_steps(len(scenario.path), scenario.model))
        summaries.append(_summary(scenario, name, risk, sched))
    if progress:
        progress("Monte-Carlo risk", len(policies), len(policies))
    timings["risk_s"] = time.perf_counter() - t0
    return PlanResult(scenario=scenario, planner=planner, label=label, params=params, seed=int(seed), runs=int(runs),
                      record=record, schedule=schedule, chosen=summaries[0], baselines=summaries[1:], timings_s=timings)


def median_decision_ms(record: RunRecord) -> float:
    times = record.planning_time_s
    return 1000.0 * float(np.median(times)) if times else math.nan
