"""`w2l plan` without the command line: scenario -> nominal run -> fixed schedule -> risk -> comparison.

Kept apart from the file writing so that tests and notebooks get the numbers without touching disk.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from w2l_mission.errors import NoSchedule, check_whole, input_error
from w2l_mission.geo.grid import NO_SURFACE
from w2l_mission.params import ONLINE_PLANNERS, STATIC_PLANNERS, planner_entry
from w2l_mission.plan.allocation import allocated_planners
from w2l_mission.plan.candidates import RouteChoice, choose_route
from w2l_mission.plan.optimal import (
    DEFAULT_MAX_RUNS, WITHIN, Certified, Optimum, certify, core_threads, estimated_success,
)
from w2l_mission.plan.schedule import (
    RiskEstimate, clopper_pearson, estimate_risk, sample_executions, schedule_from_record,
)
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.problems.auv.builders import nearest_cells
from w2l_mission.problems.auv.policies import SchedulePolicy
from w2l_mission.sim.configs import OPTIMAL_PLANNER, scenario_params
from w2l_mission.sim.run import RunOptions, RunRecord, default_max_steps, resolve_params, run_model

# Seeds of the plan's random streams, derived from the user's one seed so that each can be replayed.
NOMINAL_STREAM, RISK_STREAM, OPTIMUM_STREAM, ONLINE_STREAM, PREDICTION_STREAM = 0, 1, 2, 3, 4
# the fields of `PlanResult` that runs flown in the background fill, and their stage in `timings_s`
PENDING_STAGES = {"predicted": "prediction_s", "online": "online_s"}
PREDICTION_RUNS = 200  # executions of the planned schedule the belief's prediction averages over
# The planner that is no search, the DP's optimal fixed schedule (plan/optimal.py), plans with the mission's
# CC-POMCP parameters for its budget c_hat.
OPTIMAL = OPTIMAL_PLANNER
NO_PLANNED_FIX = "no planned fix"
# how many fixes a repair may try to drop from a schedule with more than the optimum + 1 (each a certification)
PRUNE_TRIES = 3


@dataclass
class PolicySummary:
    """One policy's figures on the mission: distance, duration and Monte-Carlo risk."""

    policy: str
    schedule: list[int] | None          # waypoint indices (None: a rule, not a list — the static policies)
    risk: RiskEstimate
    distance_m: float
    duration_s: float                   # nominal: the path at speed plus the expected surfacings' time
    every_k: int = 0                    # a static policy's k (schedule None)

    def to_json(self) -> dict:
        """One schema for every policy: how it surfaces (a fixed schedule's decision points, or every k moves),
        then its figures; the Monte-Carlo's at the same level, not nested."""
        rule = ({"kind": "fixed schedule", "decision_points": list(self.schedule), "every_k_moves": 0}
                if self.schedule is not None else
                {"kind": "every k moves", "decision_points": [], "every_k_moves": int(self.every_k)})
        return {"policy": self.policy, **rule, "distance_m": self.distance_m, "duration_s": self.duration_s,
                **{k: v for k, v in self.risk.to_json().items() if k != "policy"}}


@dataclass(frozen=True)
class OnlineSummary:
    """What the online planner does on the vehicle: seeded runs of it deciding at every station from its own
    belief (`sim.run.run_model`), as a vehicle with the planner on board would fly the mission."""

    runs: int
    failures: int
    fixes_mean: float
    fixes_ci95: tuple[float, float]     # normal approximation of the mean's interval
    seeds: tuple[int, int]              # first and last run seed

    @property
    def p_fail(self) -> float:
        return self.failures / self.runs

    @property
    def p_fail_ci95(self) -> tuple[float, float]:
        return clopper_pearson(self.failures, self.runs)

    def to_json(self) -> dict:
        return {"runs": self.runs, "failures": self.failures, "p_fail": self.p_fail,
                "p_fail_ci95": list(self.p_fail_ci95), "fixes_mean": self.fixes_mean,
                "fixes_ci95": list(self.fixes_ci95), "seeds": list(self.seeds)}


def run_threads() -> ThreadPoolExecutor:
    """Threads for seeded runs, one per core (at most 8): the compiled search and filter release the GIL."""
    return core_threads()


@dataclass
class BackgroundRuns:
    """Seeded runs submitted to a pool's threads (`submit_runs`), flown while the plan goes on; `summary()` waits
    for them and gives `summarize(records)`. `seconds` is their span, from the submission to the last run's end,
    whenever they are waited for."""

    futures: list
    summarize: Callable[[list], object]
    started: float
    ended: list = field(default_factory=list)

    def summary(self) -> tuple[object, float]:
        records = [future.result() for future in self.futures]
        return self.summarize(records), max(self.ended, default=self.started) - self.started


def submit_runs(pool: ThreadPoolExecutor, auv, params, *, stream_seed: int, runs: int, max_steps: int,
                planner: str, summarize: Callable[[list], object], policy=None) -> BackgroundRuns:
    """`runs` runs of `planner` (or `policy`) on the simulated vehicle, seeds `stream_seed` + i, on `pool`'s
    threads: each run seeds its thread's own generator, so the records do not depend on the threads, nor on
    what else the pool or the calling thread runs meanwhile."""
    batch = BackgroundRuns(futures=[], summarize=summarize, started=time.perf_counter())

    def one(i):
        record = run_model(auv, planner=planner, params=params, seed=stream_seed + i, max_steps=max_steps,
                           policy=None if policy is None else policy())
        batch.ended.append(time.perf_counter())
        return record

    batch.futures.extend(pool.submit(one, i) for i in range(runs))
    return batch


def seeded_runs(auv, params, *, stream_seed: int, runs: int, max_steps: int, planner: str, policy=None) -> list:
    """`runs` runs of `planner` (or `policy`) on the simulated vehicle, seeds `stream_seed` + i, one per core at
    a time (`submit_runs`)."""
    with run_threads() as pool:
        records, _seconds = submit_runs(pool, auv, params, stream_seed=stream_seed, runs=runs, max_steps=max_steps,
                                        planner=planner, summarize=list, policy=policy).summary()
    return records


def mean_ci95(values) -> tuple[float, float]:
    """The mean of `values` and the half-width of its 95 % normal interval (0 for a single value)."""
    values = np.asarray(values, float)
    return float(values.mean()), (1.96 * float(values.std(ddof=1)) / math.sqrt(len(values)) if len(values) > 1
                                  else 0.0)


def online_summary(auv, planner: str, params, optimum: Optimum | None = None, *, runs: int, seed: int,
                   max_steps: int) -> OnlineSummary:
    """`runs` seeded online runs of `planner` on the vehicle (the true vehicle's noise included), its budget
    allocated by `optimum` where it allocates (`plan.allocation`)."""
    with run_threads() as pool:
        summary, _seconds = submit_online(pool, auv, planner, params, optimum, runs=runs, seed=seed,
                                          max_steps=max_steps).summary()
    return summary


def submit_online(pool: ThreadPoolExecutor, auv, planner: str, params, optimum: Optimum | None = None, *,
                  runs: int, seed: int, max_steps: int) -> BackgroundRuns:
    """`online_summary`'s runs, on `pool`'s threads."""
    first = derived_seed(seed, ONLINE_STREAM)

    def summarize(records) -> OnlineSummary:
        mean, half = mean_ci95([r.localizations for r in records])
        if runs == 1:
            half = math.inf
        return OnlineSummary(runs=int(runs), failures=sum(r.outcome == "failed" for r in records), fixes_mean=mean,
                             fixes_ci95=(mean - half, mean + half), seeds=(first, first + runs - 1))

    return submit_runs(pool, auv, params, stream_seed=first, runs=runs, max_steps=max_steps, planner=planner,
                       summarize=summarize, policy=allocated_planners(auv, planner, params, optimum))


@dataclass
class PlanResult:
    scenario: object
    planner: str                        # the base planner
    label: str                          # what the user asked for: the planner or a named configuration
    params: object                      # the PlannerParams the schedule was planned with
    seed: int
    runs: int
    record: RunRecord | None            # the nominal run that produced the schedule (None: the optimal planner)
    schedule: list[int]
    chosen: PolicySummary
    auv: object = None                  # the built model (`w2l_mission.problems.auv`)
    baselines: list[PolicySummary] = field(default_factory=list)
    timings_s: dict[str, float] = field(default_factory=dict)
    executions: list = field(default_factory=list)   # some simulated executions, in cell coordinates
    certified: Certified | None = None  # the exported schedule's certified risk (chosen.risk is its estimate)
    optimum: Optimum | None = None      # the reference: the fewest fixes for the budget
    route_choice: RouteChoice | None = None   # the candidate routes compared, and the one planned
    repair: dict = field(default_factory=dict)   # what was done to the planner's schedule, and why
    max_runs: int = DEFAULT_MAX_RUNS
    online: OnlineSummary | None = None   # the online planner on the vehicle (`online_runs` > 0)

    @property
    def schedule_cells(self) -> np.ndarray:
        """(n, 2) fractional (row, col) cell coordinates of the surfacings, in schedule order."""
        return self.auv.point_cells(self.schedule)

    @property
    def review_schedule(self) -> list[int]:
        """The surfacings as path waypoints (the nearest one to a metric station), for the review's map."""
        return self.auv.path_waypoints(self.schedule)

    predicted: dict | None = None       # the planner's belief's risk of the schedule it planned (`belief_prediction`)
    # the runs still in flight after `start_plan` (by the field each fills), and the threads flying them
    pending: dict[str, BackgroundRuns] = field(default_factory=dict, repr=False, compare=False)
    threads: ThreadPoolExecutor | None = field(default=None, repr=False, compare=False)

    def finish(self) -> PlanResult:
        """The plan with its runs in flight waited for: `predicted` and `online` filled in, their spans in
        `timings_s` (`prediction_s`, `online_s`). Once done, it returns at once."""
        try:
            for name in list(self.pending):
                value, seconds = self.pending[name].summary()
                setattr(self, name, value)
                self.timings_s[PENDING_STAGES[name]] = seconds
                del self.pending[name]
        finally:
            self.abandon()
        return self

    def abandon(self) -> None:
        """The runs not yet started cancelled, those flying waited for, the threads freed (where the plan is
        given up, or after `finish`)."""
        if self.threads is not None:
            self.threads.shutdown(wait=True, cancel_futures=True)
            self.threads = None
        self.pending.clear()


def belief_prediction(auv, schedule, params, *, runs: int, seed: int, max_steps: int) -> dict:
    """What the planner's own belief predicts for the schedule it planned, as the vehicle flies it: `runs`
    seeded executions of the schedule on the simulated vehicle with the run's particle filter, each predicting
    1 - prod(1 - f_t) over its failed-particle fractions, averaged. Along the nominal run alone the belief
    would predict the risk of a vehicle that surfaces exactly on each station, where a real one surfaces off it
    by the error it has gathered, and starts the next leg from there. The 95 % interval is the wider of the
    mean's (over the runs) and a probability's estimated from `particles` draws (Clopper-Pearson): the belief's
    estimate is no better than its particles."""
    with run_threads() as pool:
        predicted, _seconds = submit_prediction(pool, auv, schedule, params, runs=runs, seed=seed,
                                                max_steps=max_steps).summary()
    return predicted


def submit_prediction(pool: ThreadPoolExecutor, auv, schedule, params, *, runs: int, seed: int,
                      max_steps: int) -> BackgroundRuns:
    """`belief_prediction`'s runs, on `pool`'s threads."""
    particles, planned = int(params.belief.particles), list(schedule)

    def summarize(records) -> dict:
        p, half = mean_ci95([r.predicted_risk for r in records])
        lo, hi = clopper_pearson(int(round(p * particles)), particles)
        return {"p_fail": p, "p_fail_ci95": [max(0.0, min(lo, p - half)), min(1.0, max(hi, p + half))],
                "particles": particles, "runs": int(runs), "steps": float(np.mean([r.steps for r in records]))}

    return submit_runs(pool, auv, params, stream_seed=derived_seed(seed, PREDICTION_STREAM), runs=runs,
                       max_steps=max_steps, planner="schedule", summarize=summarize,
                       policy=lambda: SchedulePolicy(planned))


def derived_seed(seed: int, stream: int) -> int:
    return int(np.random.SeedSequence([int(seed), stream]).generate_state(1)[0])


def _summary(scenario, auv, policy: str, risk: RiskEstimate, schedule, every_k: int = 0) -> PolicySummary:
    vehicle = scenario.vehicle
    distance = auv.route_length_m
    duration = distance / vehicle.speed_m_s + risk.surfacings_mean * (vehicle.surface_time_s + vehicle.gps_fix_hold_s)
    return PolicySummary(policy=policy, schedule=schedule, risk=risk, distance_m=distance, duration_s=duration,
                         every_k=int(every_k))


@dataclass(frozen=True)
class Certifier:
    """Certifies fixed schedules of one model against one budget: `runs` executions doubled up to `max_runs`,
    every schedule with the same `seed` (common random numbers make their differences less noisy)."""

    auv: object
    n_points: int
    c_hat: float
    runs: int
    max_runs: int
    seed: int
    max_steps: int

    def check(self, schedule, policy: str) -> Certified:
        return certify(self.auv, self.n_points, schedule, self.c_hat, policy=policy, runs=self.runs,
                       max_runs=self.max_runs, seed=self.seed, max_steps=self.max_steps)


def _check_counts(runs: int, online_runs: int, max_runs: int) -> None:
    check_whole(runs, "--runs", 1)
    check_whole(online_runs, "--online-runs", 0)
    check_whole(max_runs, "--max-runs", 1)
    if max_runs < runs:
        raise input_error("--max-runs", None, f"must be at least --runs ({runs}), got {max_runs}")


def _planner_and_params(scenario, label: str, params):
    """(the base planner, its parameters on this scenario): `params` given replaces the configuration's. The
    optimal planner runs no search; its budget is the mission's CC-POMCP c_hat."""
    if planner_entry(label).optimal:
        _config, default_params = scenario_params(scenario, "cc-pomcp")
        return OPTIMAL, default_params if params is None else resolve_params("cc-pomcp", params)
    config, default_params = scenario_params(scenario, label)
    return config.planner, default_params if params is None else resolve_params(config.planner, params)


def _nominal_schedule(auv, scenario, optimum: Optimum, label: str, params, *, seed: int, keep_particles: bool,
                      max_steps: int, progress, timings: dict) -> tuple[RunRecord, list[int]]:
    """The schedule of the planner `params.name` along its nominal run (its budget allocated by `optimum`
    where it allocates), and the run; `NoSchedule` where the run does not reach the goal or surfaces in a
    no-surface zone."""
    planner = params.name
    allocated = allocated_planners(auv, planner, params, optimum)
    t0 = time.perf_counter()
    record = run_model(auv, planner=planner, params=params, seed=derived_seed(seed, NOMINAL_STREAM),
                       max_steps=max_steps, policy=None if allocated is None else allocated(), options=RunOptions(
                           nominal=True, keep_particles=keep_particles, name=scenario.name,
                           progress=(lambda t, n: progress("nominal run", t, n)) if progress else None))
    timings["nominal_run_s"] = time.perf_counter() - t0
    if record.outcome != "goal":
        cause = f" ({record.failure_cause})" if record.failure_cause else ""
        raise NoSchedule(f"{label} did not bring the vehicle to the goal even when every move goes as commanded: "
                         f"{record.outcome}{cause} after {record.steps} steps; no schedule to export. Raise "
                         "model.max_steps, or give the planner more simulations or a route with more room", label)
    schedule = schedule_from_record(record)
    cells = nearest_cells(auv.point_cells(schedule))
    in_zone = [i for i, cell in zip(schedule, cells) if scenario.grid.classes[tuple(cell)] == NO_SURFACE]
    if in_zone:
        raise NoSchedule(f"{label} scheduled a surfacing inside a no-surface zone (decision point {in_zone[0]}); "
                         "refusing to export it. Give the planner more simulations or particles", label)
    return record, schedule


def _optimal_export(optimum: Optimum, c_hat: float) -> tuple[list[int], Certified, dict]:
    """The optimal planner's schedule: the optimum itself, or `NoSchedule` where none certifies."""
    if optimum.schedule is None:
        raise NoSchedule(f"optimal: no fixed schedule of the route's decision points certifies within the budget "
                         f"c_hat = {c_hat:g} (tried {', '.join(str(t['fixes']) for t in optimum.tried)} fixes); "
                         "raise c_hat in [planner.cc-pomcp], or plan a route with more room from land", OPTIMAL)
    schedule, cert = list(optimum.schedule), optimum.certified
    repair = {"actions": [], "note": "the optimal schedule itself (certified by the full Monte-Carlo)",
              "export": {"source": "optimum", "why": "the optimal fixed schedule was asked for",
                         "fixes": len(schedule), "p_fail": cert.risk.p_fail}}
    return schedule, cert, repair


def _compared_policies(scenario, auv, label: str, cert: Certified, schedule, *, runs: int, seed: int,
                       max_steps: int, progress) -> list[PolicySummary]:
    """The exported schedule's summary, then no planned fix and the static policies evaluated alike."""
    policies = [(NO_PLANNED_FIX, [], 0)]
    policies += [(name, None, k) for name, k in STATIC_PLANNERS.items()]
    summaries = [_summary(scenario, auv, label, cert.risk, schedule)]
    for done, (name, sched, k) in enumerate(policies):
        if progress:
            progress("Monte-Carlo risk", done, len(policies))
        # The same seed for every policy: common random numbers make their differences less noisy.
        risk = estimate_risk(auv, auv.n_points, policy=name, schedule=sched, every_k=k, runs=runs,
                             seed=seed, max_steps=max_steps)
        summaries.append(_summary(scenario, auv, name, risk, sched, k))
    if progress:
        progress("Monte-Carlo risk", len(policies), len(policies))
    return summaries


def _review_executions(auv, schedule, *, runs: int, seed: int, max_steps: int) -> list:
    """Some executions of the schedule for the review, failing ones first, in cell coordinates."""
    return [replace(e, true=auv.slot_cells(e.true), dead_reckoned=auv.slot_cells(e.dead_reckoned))
            for e in sample_executions(auv, auv.n_points, schedule, runs=min(runs, 500), seed=seed,
                                       max_steps=max_steps)]


def make_plan(scenario, **options) -> PlanResult:
    """The plan of `start_plan(scenario, **options)`, its runs in flight waited for (`PlanResult.finish`)."""
    return start_plan(scenario, **options).finish()


def start_plan(scenario, *, planner: str = "cc-pomcp", seed: int = 0, runs: int = 1000, params=None,
               keep_particles: bool = True, progress=None, max_runs: int = DEFAULT_MAX_RUNS,
               leg_runs: int = 2000, online_runs: int = 0) -> PlanResult:
    """Plan the mission: the schedule from `planner` (a planner or a named configuration of
    `w2l_mission.sim.configs`, or `optimal`) along the nominal outcome; the optimal fixed schedule for the
    budget as reference; the planner's schedule made budget-tight (`tighten`: certified within c_hat, at most
    the optimum + 1 fixes); its risk certified from `runs` simulated executions doubled up to `max_runs`; the
    static policies and no planned fix evaluated alike (at `runs`) for comparison. `params` replaces the
    configuration's parameters on this scenario (`scenario_params`) when given.

    `online_runs` seeded runs of an online planner on the vehicle say what it would do with the planner on
    board (`online_summary`): the fixed schedule is what a vehicle without one flies.

    Those runs and the belief's prediction (`belief_prediction`) fly on threads of their own from the end of
    the nominal run, beside the certification and the comparison, and are still in flight when this returns:
    `PlanResult.finish()` waits for them, or `abandon()` gives them up. Every run seeds its own stream: the
    figures are the same either way. Wait for them before work that holds the GIL (drawing the PNGs): beside
    it, a run coming back from compiled code waits for the interpreter's switch interval at every step.

    `progress(stage, done, total)` is called as the work advances (for a progress bar).
    """
    _check_counts(runs, online_runs, max_runs)
    label, timings = planner, {}
    planner, params = _planner_and_params(scenario, label, params)
    risk_seed = derived_seed(seed, RISK_STREAM)
    if progress:
        progress("optimal schedule", 0, 1)
    # the route first: the candidates are compared by mission time at their optimum (plan/candidates.py)
    t0 = time.perf_counter()
    route_choice = choose_route(scenario, params, runs=runs, max_runs=max_runs, seed=risk_seed, leg_runs=leg_runs)
    scenario, optimum = route_choice.scenario, route_choice.optimum
    timings["optimum_s"] = route_choice.candidates[route_choice.chosen].optimum_s
    timings["route_choice_s"] = time.perf_counter() - t0 - timings["optimum_s"]
    # the chosen candidate's model is the plan's: the same route and parameters
    auv = route_choice.candidates[route_choice.chosen].auv or build_auv_model(scenario, params)
    max_steps = default_max_steps(auv.n_points, scenario.model)
    certifier = Certifier(auv, auv.n_points, float(params.search.c_hat), runs=runs, max_runs=max_runs, seed=risk_seed,
                          max_steps=max_steps)
    result = PlanResult(scenario=scenario, planner=planner, label=label, params=params, seed=int(seed),
                        runs=int(runs), record=None, schedule=[], chosen=None, auv=auv, timings_s=timings,
                        optimum=optimum, max_runs=int(max_runs), route_choice=route_choice, threads=run_threads())
    try:
        _plan_schedule(result, certifier, keep_particles=keep_particles, progress=progress, online_runs=online_runs)
    except BaseException:
        result.abandon()
        raise
    return result


def _plan_schedule(result: PlanResult, certifier: Certifier, *, keep_particles: bool, progress,
                   online_runs: int) -> None:
    """`start_plan`'s schedule into `result`: the planner's or the optimum's, certified; the policies compared;
    the review's executions. The belief's prediction and the online runs are submitted to `result.threads`
    after the nominal run, so that its decision times (the report's) are the planner's alone."""
    scenario, auv, optimum, timings = result.scenario, result.auv, result.optimum, result.timings_s
    planner, label, params, seed = result.planner, result.label, result.params, result.seed
    max_steps = certifier.max_steps
    if planner_entry(planner).optimal:
        schedule, cert, repair = _optimal_export(optimum, certifier.c_hat)
    else:
        result.record, schedule = _nominal_schedule(auv, scenario, optimum, label, params, seed=seed,
                                                    keep_particles=keep_particles, max_steps=max_steps,
                                                    progress=progress, timings=timings)
        # the online runs first: each searches at every decision, many times a prediction run's work, and the
        # threads' last runs are then short ones, not one long run beside an idle thread
        if online_runs and planner in ONLINE_PLANNERS:
            result.pending["online"] = submit_online(result.threads, auv, planner, params, optimum,
                                                     runs=online_runs, seed=seed, max_steps=max_steps)
        result.pending["predicted"] = submit_prediction(result.threads, auv, schedule, params, runs=PREDICTION_RUNS,
                                                        seed=seed, max_steps=max_steps)
        t0 = time.perf_counter()
        schedule, cert, repair = tighten(certifier, label, schedule, optimum)
        schedule, cert, repair["export"] = best_certified(certifier, label, schedule, cert, optimum)
        timings["certify_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    summaries = _compared_policies(scenario, auv, label, cert, schedule, runs=certifier.runs, seed=certifier.seed,
                                   max_steps=max_steps, progress=progress)
    timings["risk_s"] = time.perf_counter() - t0
    result.schedule, result.certified, result.repair = schedule, cert, repair
    result.chosen, result.baselines = summaries[0], summaries[1:]
    result.executions = (_review_executions(auv, schedule, runs=certifier.runs, seed=certifier.seed,
                                            max_steps=max_steps) if keep_particles else [])


def _step_to_within(certifier: Certifier, label: str, schedule, cert: Certified, optimum: Optimum,
                    actions: list[str]) -> tuple[list[int], Certified]:
    """Over budget (or undecided): add (or drop: a surfacing carries risk of its own), one fix at a time, the
    change the leg risks say helps most, until the schedule certifies; the optimum's schedule where that does
    not converge."""
    legs = optimum.legs
    seen = {tuple(schedule)}
    while cert.verdict != WITHIN:
        options = [("added", c, sorted([*schedule, c])) for c in legs.candidates if c not in schedule]
        options += [("dropped", x, [c for c in schedule if c != x]) for x in schedule]
        options = [o for o in options if tuple(o[2]) not in seen]
        if not options or len(seen) > 2 * len(legs.candidates) + 2:
            if optimum.schedule is None:
                raise NoSchedule(f"{label}: its schedule is not within the budget c_hat = {certifier.c_hat:g} "
                                 f"({cert.why}) and no fixed schedule of the route certifies; refusing to export "
                                 "it. Raise c_hat, or plan a route with more room from land", label)
            actions.append(f"no change of one fix at a time certified: replaced by the optimal schedule "
                           f"({optimum.fixes} fixes, {_pct(optimum.certified.risk.p_fail)})")
            return list(optimum.schedule), optimum.certified
        kind, point, trial = max(options, key=lambda o: estimated_success(legs, o[2]))
        was = cert
        schedule = trial
        seen.add(tuple(schedule))
        cert = certifier.check(schedule, label)
        actions.append(f"{kind} a fix at decision point {point}: {was.verdict} ({_pct(was.risk.p_fail)}, "
                       f"{was.risk.runs} executions) -> {cert.verdict} ({_pct(cert.risk.p_fail)})")
    return schedule, cert


def _prune_to(certifier: Certifier, label: str, schedule, cert: Certified, optimum: Optimum, limit: int,
              actions: list[str]) -> tuple[list[int], Certified]:
    """More fixes than `limit`: drop, one at a time, the fix whose loss the leg risks say costs least, if the
    result still certifies (the best `PRUNE_TRIES` tried); if none does, the DP's schedule with `limit`
    fixes, then the optimum's, replaces it."""
    legs = optimum.legs
    while len(schedule) > limit:
        options = sorted(schedule, key=lambda x: -estimated_success(legs, [c for c in schedule if c != x]))
        for drop in options[:PRUNE_TRIES]:
            trial = [c for c in schedule if c != drop]
            trial_cert = certifier.check(trial, label)
            if trial_cert.verdict == WITHIN:
                actions.append(f"dropped the fix at decision point {drop}: still within "
                               f"({_pct(trial_cert.risk.p_fail)}, {trial_cert.risk.runs} executions)")
                schedule, cert = trial, trial_cert
                break
        else:
            break
    if len(schedule) > limit:
        curve = {row["fixes"]: row["schedule"] for row in optimum.curve}
        for k in (limit, optimum.fixes):
            if k in curve:
                trial = list(curve[k])
                trial_cert = certifier.check(trial, label)
                if trial_cert.verdict == WITHIN:
                    actions.append(f"no fix could be dropped within the budget: replaced by the optimal "
                                   f"schedule of {k} fixes ({_pct(trial_cert.risk.p_fail)})")
                    return trial, trial_cert
    return schedule, cert


def tighten(certifier: Certifier, label: str, schedule, optimum: Optimum) -> tuple[list[int], Certified, dict]:
    """The planner's schedule made budget-tight: never exported over budget, at most the optimum + 1 fixes
    (`_step_to_within`, then `_prune_to`). Returns the schedule, its certified risk and what was done
    (`actions`, in order). One not within the budget with more than the optimum + 1 fixes is returned as
    planned, not repaired (`note` says why): `best_certified` never exports it."""
    schedule = sorted(schedule)
    cert = certifier.check(schedule, label)
    repair = {"planned": list(schedule), "planned_risk": cert.to_json(), "actions": []}
    if cert.verdict is None:
        repair["note"] = "no failure budget: exported as planned"
        return schedule, cert, repair
    if cert.verdict != WITHIN and optimum.fixes is not None and len(schedule) > optimum.fixes + 1:
        # The repair steps one fix at a time until it certifies, adding where the legs say that helps most, and
        # prunes only to the optimum + 1: from here it could be exported over the optimum only by dropping fixes
        # while over the budget, down past the optimum's count. Its certifications (each the whole route, and
        # most a long route's plan time) are not flown for a schedule that is then not exported.
        repair["note"] = (f"not repaired: {cert.verdict} the budget with {len(schedule)} fixes, more than the "
                          f"optimum's {optimum.fixes} + 1 (a repair adds a fix at a time until it certifies and "
                          f"prunes only to {optimum.fixes + 1}, so it would not be exported over the optimum's "
                          f"{optimum.fixes}, certified within)")
        return schedule, cert, repair
    schedule, cert = _step_to_within(certifier, label, schedule, cert, optimum, repair["actions"])
    if optimum.fixes is not None:
        schedule, cert = _prune_to(certifier, label, schedule, cert, optimum, optimum.fixes + 1, repair["actions"])
    repair["note"] = ("exported as planned" if not repair["actions"] else
                      f"repaired: {len(repair['actions'])} change(s) to the planned schedule")
    return schedule, cert, repair


def best_certified(certifier: Certifier, label: str, schedule, cert: Certified,
                   optimum: Optimum) -> tuple[list[int], Certified, dict]:
    """The schedule to export: of every fixed schedule the plan has certified within the budget -- the
    planner's (after `tighten`), the optimum's and the trade-off curve's -- the fewest fixes, then the least
    risk. A curve schedule that beats the current choice on its single Monte-Carlo estimate is certified first
    (same seed, common random numbers), so the export is never one its own trade-off table dominates.

    Returns the schedule, its certificate and `export`: which source it is and why (report.json `repair`)."""
    def key(s, c):
        return (len(s), c.risk.p_fail)

    if cert.verdict is None:   # no budget: nothing to compare against
        return schedule, cert, {"source": "planner", "why": "no failure budget: the planner's schedule as planned"}
    # `tighten` has certified the planner's within, unless it was left unrepaired
    options = [("planner", list(schedule), cert)] if cert.verdict == WITHIN else []
    if optimum.schedule is not None:
        options.append(("optimum", list(optimum.schedule), optimum.certified))
    for row in optimum.curve:
        if any(row["schedule"] == s for _src, s, _c in options):
            continue
        best = min((key(s, c) for _src, s, c in options), default=(math.inf, math.inf))
        if (len(row["schedule"]), row["p_fail"]) < best:
            row_cert = certifier.check(row["schedule"], f"optimum ({row['fixes']} fixes)")
            if row_cert.verdict == WITHIN:
                options.append(("trade-off curve", list(row["schedule"]), row_cert))
    source, chosen, chosen_cert = min(options, key=lambda o: key(o[1], o[2]))
    planner_text = f"{label}'s schedule ({len(schedule)} fixes, {_pct(cert.risk.p_fail)}, {cert.verdict})"
    if source == "planner":
        why = f"{planner_text}: no certified schedule has fewer fixes, or as few with less risk"
    else:
        why = (f"{planner_text} is beaten by the {source}'s ({len(chosen)} fixes, {_pct(chosen_cert.risk.p_fail)}, "
               f"certified within): " + ("fewer fixes" if len(chosen) < len(schedule) else
                                         "as few fixes with less risk"))
    return chosen, chosen_cert, {"source": source, "why": why, "fixes": len(chosen),
                                 "p_fail": chosen_cert.risk.p_fail}


def _pct(p: float) -> str:
    return f"{100 * p:.2f} %"


def median_decision_ms(record: RunRecord | None) -> float:
    times = record.planning_time_s if record is not None else None
    return 1000.0 * float(np.median(times)) if times else math.nan
