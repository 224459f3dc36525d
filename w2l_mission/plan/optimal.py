"""The fewest surfacings for the budget: leg risks, the optimal fixed schedule and a certified risk
(docs/DESIGN.md, "The optimal fixed schedule").

After a fix the vehicle knows where it is (up to the GPS error) and its dead-reckoning error restarts, so a
fixed schedule splits the mission into legs between fixes. `leg_risks` estimates, on the model's own compiled
step, r(i -> j): the probability that a vehicle just fixed at decision point i fails before its dead-reckoned
position reaches decision point j, or fails in the surfacing there (j the last point: fails before arriving).
One compiled pass per i gives r(i -> j) for every j: N executions from a fix at i that never surface (except
where the model forces a fix, believing it has arrived but not), each recording how far it got and, at every
decision point it passes, whether a surfacing there would fail (a copy of the state takes the fix).

`optimal_schedules` is then a DP over (decision point, fixes so far) maximizing prod(1 - r) over the legs: for
every number of fixes k, the schedule of k fixes with the least estimated risk. It assumes the legs
independent given a fix, which the models are not exactly (stated in docs/DESIGN.md, "The optimal fixed schedule"):
every leg starts at the decision point itself, with the run's errors drawn afresh. So the DP's choice is verified with
the full Monte-Carlo of `plan.schedule.estimate_risk` (`certify`), and the verified number is the one reported.

`certify` decides "within budget" on the upper end of the 95 % Clopper-Pearson interval, doubling the
executions until the interval lies on one side of c_hat or a stated maximum is reached ("undecided").
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from functools import cached_property, partial
from typing import NamedTuple

import numpy as np
from numba import njit, types

from w2l_mission.constants import FAILURE_THRESHOLD
from w2l_mission.geo.grid import NO_SURFACE
from w2l_mission.plan.schedule import GrowingEstimate, RiskEstimate, _start_states, simulator_of
from w2l_mission.problems.auv.builders import nearest_cells
from w2l_mission.problems.auv.layout import ACTIVE, FAILED, LOCALIZE, MOVE, STATUS
from w2l_mission.problems.auv.metric.kernels import MF_WEIGH_FIX
from w2l_mission.problems.auv.policies import fixes_passed, next_scheduled, scheduled_action
from w2l_mission.sim.record import step_limit
from w2l_mission.solver.interface import SIMULATOR_T, STATE_DTYPE, entry_point

# Leg passes use their own streams, apart from the plan's, so that adding the optimum changes no other number.
LEG_STREAM = 2
POSTERIOR_STREAM = 3   # the passes re-simulated from a belief after a fix (`posterior_leg_risks`)
DEPARTURE_STREAM = 4   # the pass from a belief that left its schedule (`belief_leg_risks`)
WITHIN, OVER, UNDECIDED = "within", "over", "undecided"
DEFAULT_MAX_RUNS = 64_000   # 64 x the default --runs; on St. Thomas about 1 s of simulation



class LegPass(NamedTuple):
    """The settings of one call of `_leg_failures`, packed into one compiled record."""

    max_steps: int
    seed: int
    stop_at: int     # the decision point where a run stops, to be flown on by a later call


class Segment(NamedTuple):
    """The settings of `_segment_failures`, packed into one compiled record."""

    stop_after: int
    max_steps: int
    seed: int
    surface_first: int   # 1: the runs start with the model's fix at their start (`_leg_start`)
    give_up_at: int      # stop counting at this many failures (a trial that can no longer beat the best)


def _record_type(cls):
    return types.NamedUniTuple(types.int64, len(cls._fields), cls)


_LEG_SIG = types.void(SIMULATOR_T, types.float64[:, ::1], types.int64[::1], types.int64[::1], types.boolean[::1],
                      types.int64[::1], types.int64[::1], types.int64[::1], _record_type(LegPass))
# the first window of a bounded leg pass, in decision points past its start (`leg_risks`): about 3 km at the
# default 100 m between decisions, where a small AUV's dead reckoning is some tens of metres off
FIRST_WINDOW = 32
WINDOW_STEP = 16   # ... widened by this until the leg's risk saturates: at most this far past it
# the leg passes of `find_optimum` stop where a leg's risk reaches this many times the budget: far enough that
# the schedules near the budget are those of unbounded passes, near enough that a pass is a few km
LEG_SATURATION = 2.0
# a start whose surfacing fails is drawn again at most this often (its failure is the previous leg's)
_SURFACE_TRIES = 100
# `find_optimum`: the most numbers of fixes it certifies in its search, and the trade-off curve's reach either
# side of the optimum
MAX_TRIES = 8
CURVE_EXTRA = 3
NO_LIMIT = 2 ** 62   # a count `_segment_failures` never stops at


@njit(cache=True, nogil=True)
def _leg_start(sim_step, mi, mf, start, state, surface_first):
    """`state` set to `start`, after the model's fix there with `surface_first`, conditioned on surviving it
    (drawn again, at most `_SURFACE_TRIES` times); False where every surfacing there failed."""
    state[:] = start
    if not surface_first:
        return True
    for _try in range(_SURFACE_TRIES):
        state[:] = start
        sim_step(state, LOCALIZE, mi, mf)
        if state[STATUS] == ACTIVE:
            return True
    return False


_SETUP_SIG = types.void(SIMULATOR_T, types.float64[:, ::1], types.float64[:, ::1], types.int64[::1],
                        types.boolean[::1], types.int64, types.boolean)


@njit(_SETUP_SIG, cache=True, nogil=True)
def _leg_setup(simulator, starts, states, furthest, live, seed, surface_first):
    """The executions of a leg pass at their start (`_leg_start`), with how far each has got; a run whose
    every surfacing there failed is not live (the leg before carries that failure)."""
    sim_step, _legal, progress_of, mi, mf = simulator
    np.random.seed(seed)
    for run in range(starts.shape[0]):
        live[run] = _leg_start(sim_step, mi, mf, starts[run], states[run], surface_first)
        furthest[run] = progress_of(states[run], mi, mf)


@njit(_LEG_SIG, cache=True, nogil=True)
def _leg_failures(simulator, states, furthest, steps, live, travel, surfacing, ends, settings):
    """The live executions of a leg pass flown on, never surfacing by choice, until each has failed, arrived,
    used `settings.max_steps`, or reached decision point `settings.stop_at` (it stays live, to be flown on by
    a later call).
    Counted into `travel` (a difference array: a run that failed short of j + 1 counts from j + 1, so its
    running sum is how many fail before reaching j), `surfacing` (per j, how many would fail in a surfacing
    there: a copy of the state takes the fix) and `ends[0]` (how many fail before arriving at all). The counts
    are complete up to `stop_at` (all of them when no run stops there)."""
    sim_step, legal, progress_of, mi, mf = simulator
    max_steps, stop_at = settings.max_steps, settings.stop_at
    np.random.seed(settings.seed)
    n_points = surfacing.shape[0]
    probe = np.empty(states.shape[1], STATE_DTYPE)
    for run in range(states.shape[0]):
        if not live[run]:
            continue
        state = states[run]
        while True:
            if steps[run] >= max_steps:
                live[run] = False
                break
            steps[run] += 1
            # as the schedule's simulator: move; surface only where move is unavailable (the arrival fix)
            action = MOVE if (legal(state, mi, mf) >> MOVE) & 1 else LOCALIZE
            _r, _c, _o, terminal, _why = sim_step(state, action, mi, mf)
            if state[STATUS] != FAILED:
                here = progress_of(state, mi, mf)
                if here > furthest[run]:
                    if state[STATUS] == ACTIVE:
                        # a scheduled fix at any point passed in this step would be taken here, now
                        probe[:] = state
                        sim_step(probe, LOCALIZE, mi, mf)
                        if probe[STATUS] == FAILED:
                            for j in range(furthest[run] + 1, min(here, n_points - 2) + 1):
                                surfacing[j] += 1
                    furthest[run] = here
            if terminal:
                live[run] = False
                if state[STATUS] == FAILED:
                    ends[0] += 1
                    travel[min(max(furthest[run], 0) + 1, n_points)] += 1
                break
            if furthest[run] >= stop_at:
                break


_SEGMENT_SIG = types.int64(SIMULATOR_T, types.float64[:, ::1], types.int64[::1], _record_type(Segment))


@njit(_SEGMENT_SIG, cache=True, nogil=True)
def _segment_failures(simulator, starts, schedule, segment):
    """How many of the executions from `starts` fail before they have taken the fix at
    `schedule[segment.stop_after]` (all of `schedule` and the arrival with stop_after >= len(schedule)),
    surfacing as the schedule's simulator does (`plan.schedule`, with the policies' rules): where the
    dead-reckoned position reaches the next scheduled point, and where the vehicle believes it has arrived but
    has not. The count stops at `segment.give_up_at`: a trial with that many is no better than the best."""
    sim_step, legal, progress_of, mi, mf = simulator
    stop_after, surface_first = segment.stop_after, segment.surface_first != 0
    np.random.seed(segment.seed)
    failures = 0
    state = np.empty(starts.shape[1], STATE_DTYPE)
    for run in range(starts.shape[0]):
        if failures >= segment.give_up_at:
            break
        if not _leg_start(sim_step, mi, mf, starts[run], state, surface_first):
            continue   # the leg before carries it
        next_k, next_fix = 0, next_scheduled(schedule, 0)
        furthest = progress_of(state, mi, mf)
        for _ in range(segment.max_steps):
            move_available = (legal(state, mi, mf) >> MOVE) & 1 == 1
            action = scheduled_action(move_available, progress_of(state, mi, mf), next_fix)
            _r, _c, _o, terminal, _why = sim_step(state, action, mi, mf)
            if state[STATUS] == FAILED:
                failures += 1
                break
            here = progress_of(state, mi, mf)
            furthest = max(furthest, here)
            if action == LOCALIZE:
                next_k, next_fix = fixes_passed(schedule, next_k, furthest)
                if next_k > stop_after:
                    break
            if terminal:
                break
    return failures


# past the dispatchers' type resolution, as `plan.schedule._simulate`
_setup = entry_point(_leg_setup, _SETUP_SIG)
_fly_leg = entry_point(_leg_failures, _LEG_SIG)
_segment = entry_point(_segment_failures, _SEGMENT_SIG)


@dataclass(frozen=True)
class LegRisks:
    """r(i -> j) for every start i (0: the mission's start, without a fix) and end j > i."""

    risk: np.ndarray = field(repr=False)     # (n, n), NaN where j <= i or i is not a start
    candidates: list[int]                    # decision points a fix may be scheduled at
    runs: int                                # executions per pass
    seed: int
    # per start i, the last decision point its pass reached (the last point: it ran to the end); r(i -> j)
    # past it is a lower bound (`leg_risks`)
    reach: dict[int, int] | None = None
    # where a fix teaches (`fix_teaches`): the model and the passes' settings, to re-simulate them from a belief
    model: object = field(default=None, repr=False, compare=False)
    saturation: float = 1.0
    max_steps: int = 0
    # the optimum's certified risk over these legs' estimate of its schedule, at least 1 (`find_optimum`): how
    # optimistic the legs' independence is on this route, for a re-planner that compares their tails with a budget
    optimism: float = 1.0

    def posterior(self, belief, here: int) -> "LegRisks":
        """The legs from a fix at `here` as the belief after it (its particles, model states) sees them
        (`posterior_leg_risks`); these legs themselves where a fix teaches nothing, or without a belief."""
        if self.model is None or belief is None or len(belief) == 0:
            return self
        return posterior_leg_risks(self.model, self, belief, here, saturation=self.saturation,
                                   max_steps=self.max_steps)


def fix_candidates(scenario, auv, n_points: int) -> list[int]:
    """Decision points a fix may be scheduled at: not the start (the position is known there), not the last
    point (the arrival's own surfacing), not inside a no-surface zone (the pipeline refuses to export that)."""

    inner = list(range(1, n_points - 1))
    if not inner:
        return []
    cells = nearest_cells(auv.point_cells(inner))
    return [i for i, cell in zip(inner, cells) if scenario.grid.classes[tuple(cell)] != NO_SURFACE]


def leg_risks(scenario, auv, n_points: int, *, runs: int = 2000, seed: int = 0, max_steps: int = 0,
              threads: int = 0, saturation: float = 1.0, step=None) -> LegRisks:
    """One compiled pass of `runs` executions from the start and from a fix at every candidate, on `threads`
    threads (0: one per core, at most 8), flying the model's `sim_step` (or `step`, `search_sim_step`).

    With `saturation` < 1, a pass from i goes only as far as a point e where the share of its executions that
    failed before reaching e is at least `saturation`: first `FIRST_WINDOW` points past i, the window widened
    by `WINDOW_STEP` (the runs flying on from where they stopped) until that share is reached or the route ends. Up to e,
    r(i -> j) is estimated as by an unbounded pass, from as many executions; beyond e it is the lower bound
    r(i -> e)'s travel part (failing before e), at least `saturation`. A schedule with a leg past its window
    is therefore estimated at or above `saturation`, so for every k whose best schedule the unbounded DP
    estimates under `saturation`, the bounded DP finds the same optimisation's answer (docs/DESIGN.md,
    "The optimal fixed schedule"). Each pass costs the distance its risk takes to saturate, not the rest of the route:
    the passes grow with the route, not with its square."""
    candidates = fix_candidates(scenario, auv, n_points)
    simulator = simulator_of(auv, step)
    risk = np.full((n_points, n_points), np.nan)
    settings = (simulator, step_limit(n_points, max_steps), saturation)
    reach: dict[int, int] = {}

    def one_pass(i):
        pass_seed = int(np.random.SeedSequence([int(seed), LEG_STREAM, i]).generate_state(1)[0])
        starts = _start_states(auv, runs, pass_seed)
        reach[i] = _leg_pass(auv, settings, starts, i, pass_seed, risk[i])

    _passes(one_pass, [0, *candidates], threads)
    return LegRisks(risk=risk, candidates=candidates, runs=int(runs), seed=int(seed),
                    reach=dict(sorted(reach.items())), model=auv if fix_teaches(auv) else None,
                    saturation=float(saturation), max_steps=int(max_steps))


def _passes(one_pass, starts_at: list[int], threads: int) -> None:
    """`one_pass(i)` for every i of `starts_at`, on `threads` pool threads (0: one per core, at most 8), never on
    the caller's: numba's stream is per thread, and a pass seeds its own, so the caller's (a run's belief and
    search draw from it) is left as it was."""
    workers = max(1, min(threads or os.cpu_count() or 1, 8, len(starts_at)))
    # the compiled pass releases the GIL (nogil): the passes run side by side
    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(one_pass, starts_at))


def _leg_pass(auv, settings, starts: np.ndarray, i: int, pass_seed: int, row: np.ndarray, from_fix: bool = True) -> int:
    """`leg_risks`' pass of the executions `starts` (one per run) from a fix at i (the start, 0, without one;
    without one either where not `from_fix`: the executions fly on from the states they are in):
    r(i -> j) written into `row` (indexed by j); returns the last decision point it reached."""
    simulator, max_steps, saturation = settings
    n_points = row.shape[0]
    last = n_points - 1
    runs = starts.shape[0]
    from_fix = from_fix and i > 0
    if from_fix:
        starts = np.ascontiguousarray(auv.fixed_at(starts, i), STATE_DTYPE)
    states, furthest = np.empty_like(starts), np.zeros(runs, np.int64)
    steps, live = np.zeros(runs, np.int64), np.zeros(runs, np.bool_)
    travel, surfacing, ends = np.zeros(n_points + 1, np.int64), np.zeros(n_points, np.int64), np.zeros(1, np.int64)
    # each call seeds the compiled stream of its own thread (numba's is per thread): the same numbers
    # whatever the number of threads
    _setup(simulator, starts, states, furthest, live, pass_seed, from_fix)
    window, stop, widening = FIRST_WINDOW if saturation < 1.0 else last, i, 0
    while True:
        stop = min(last, i + window)
        # a run reaching the last point still flies on to its arrival: no stop there
        leg = LegPass(int(max_steps), pass_seed + widening, int(stop) if stop < last else int(n_points))
        _fly_leg(simulator, states, furthest, steps, live, travel, surfacing, ends, leg)
        if stop == last or travel[:stop + 1].sum() >= saturation * runs:
            break
        window, widening = window + WINDOW_STEP, widening + 1
    before = np.cumsum(travel[:n_points])
    row[i + 1:stop + 1] = (before + surfacing)[i + 1:stop + 1] / runs
    if stop == last:
        row[last] = ends[0] / runs
    else:
        row[stop + 1:] = before[stop] / runs
    return int(stop)


def fix_teaches(auv) -> bool:
    """Whether a fix's reading re-weighs the belief (`metric.belief.weigh_fix`: an error scale known only as a
    range, a current forecast that may be wrong in kind), so that the legs ahead depend on what it showed."""
    mf = getattr(auv, "mf", None)
    return getattr(auv, "kind", None) == "metric" and mf is not None and mf[MF_WEIGH_FIX] > 0.0


def _belief_starts(legs: LegRisks, particles: np.ndarray, stream: int, here: int) -> np.ndarray:
    """`legs.runs` executions drawn from the belief's `particles` (model states), seeded by `legs.seed`, the
    passes' `stream` and the point `here`: the same belief gives the same draw."""
    particles = np.ascontiguousarray(particles, STATE_DTYPE)
    draw = np.random.default_rng(np.random.SeedSequence([int(legs.seed), stream, int(here)]))
    return np.ascontiguousarray(particles[draw.integers(0, len(particles), int(legs.runs))])


def posterior_leg_risks(auv, legs: LegRisks, particles: np.ndarray, here: int, *, saturation: float,
                        max_steps: int = 0, threads: int = 0) -> LegRisks:
    """The leg risks from a fix at `here` on, as the belief after that fix sees them (docs/DESIGN.md, "The
    re-planning baseline"): `leg_risks`' passes from `here` and from every candidate after it, their
    executions drawn from the belief's `particles` (model states: their errors that hold for the run, such as the
    scale, the current's error, the rates where they persist) in place of the prior. Rows before `here` are
    NaN. `legs.runs` executions a pass, each pass seeded by `legs.seed`, the fix's point and its own start, so
    the same belief gives the same legs."""
    n_points = legs.risk.shape[0]
    risk = np.full((n_points, n_points), np.nan)
    settings = (simulator_of(auv), step_limit(n_points, max_steps), saturation)
    starts = _belief_starts(legs, particles, POSTERIOR_STREAM, here)
    reach: dict[int, int] = {}

    def one_pass(i):
        pass_seed = int(np.random.SeedSequence([int(legs.seed), POSTERIOR_STREAM, int(here), i]).generate_state(1)[0])
        reach[i] = _leg_pass(auv, settings, starts, i, pass_seed, risk[i])

    _passes(one_pass, [int(here), *(c for c in legs.candidates if c > here)], threads)
    return LegRisks(risk=risk, candidates=legs.candidates, runs=legs.runs, seed=legs.seed,
                    reach=dict(sorted(reach.items())), optimism=legs.optimism)


def belief_leg_risks(auv, legs: LegRisks, particles: np.ndarray, here: int, *, step=None,
                     saturation: float = 1.0, max_steps: int = 0) -> LegRisks:
    """`legs` with the row from `here` flown from the belief's `particles` as they are, without a fix: where a
    vehicle that left its schedule stands, r(here -> j) of the tails that start from it."""
    n_points = legs.risk.shape[0]
    risk = np.array(legs.risk)
    settings = (simulator_of(auv, step), step_limit(n_points, max_steps), saturation)
    starts = _belief_starts(legs, particles, DEPARTURE_STREAM, here)
    pass_seed = int(np.random.SeedSequence([int(legs.seed), DEPARTURE_STREAM, int(here), 1]).generate_state(1)[0])
    risk[here] = np.nan
    reach = dict(legs.reach or {})
    reach[int(here)] = _leg_pass(auv, settings, starts, int(here), pass_seed, risk[here], from_fix=False)
    return replace(legs, risk=risk, reach=dict(sorted(reach.items())))


def optimal_schedules(legs: LegRisks, max_fixes: int | None = None, *, budget: float | None = None,
                      beyond: int = 0) -> list[tuple[list[int], float]]:
    """For k = 0, 1, ... fixes: the schedule of k fixes maximizing prod(1 - r) over its legs, and its
    estimated P(failure) = 1 - that product. A DP over (decision point, fixes so far).

    With a `budget`, it stops `beyond` fixes past the first k estimated at or under it: each k costs a layer
    over every pair of decision points, and a route's fixes grow with its length, so all k would cost the cube
    of the length where the search round the budget needs a few (the earlier k's are the same either way)."""
    n = legs.risk.shape[0]
    nodes = [0, *legs.candidates, n - 1]
    m = len(nodes)
    with np.errstate(divide="ignore"):
        # log success of the leg from node a to node b (b after a); -inf for a certain failure or no leg. One
        # array operation: a re-planning reference solves this after every fix of every run
        at = np.asarray(nodes)
        success = np.log(np.clip(1.0 - np.nan_to_num(legs.risk[np.ix_(at, at)], nan=1.0), 0.0, 1.0))
        logs = np.where(np.triu(np.ones((m, m), np.bool_), 1), success, -np.inf)
    k_max = len(legs.candidates) if max_fixes is None else min(max_fixes, len(legs.candidates))
    # best[b]: the largest log success of reaching node b with k fixes taken (b's own fix counted, the start's
    # and the end's not); parent pointers per k to read the schedule back
    best = np.full(m, -np.inf)
    best[0] = 0.0
    parents = []
    out = []
    last_k = k_max
    for k in range(k_max + 1):
        if budget is not None and last_k == k_max and out and out[-1][1] <= budget:
            last_k = min(k_max, k - 1 + beyond)
        if k > last_k:
            break
        if k == 0:
            ends = np.full(m, -np.inf)
            ends[-1] = logs[0, -1]
            out.append(([], 1.0 - math.exp(ends[-1]) if np.isfinite(ends[-1]) else 1.0))
            layer = np.full(m, -np.inf)
            layer[1:-1] = logs[0, 1:-1]
            parents.append(np.zeros(m, np.int64))
            best = layer
            continue
        # best holds k fixes ending at each candidate node; the mission's end closes the schedule
        total = best + logs[:, -1]
        end_from = int(np.argmax(total))
        value = float(total[end_from])
        schedule = []
        node, level = end_from, k - 1
        while node != 0 and level >= 0:
            schedule.append(nodes[node])
            node = int(parents[level][node]) if level > 0 else 0
            level -= 1
        out.append((schedule[::-1], 1.0 - math.exp(value) if np.isfinite(value) else 1.0))
        # extend to k + 1 fixes: a leg from a node with k fixes to a later candidate
        cand = best[:, None] + logs
        cand[:, 0] = -np.inf
        cand[:, -1] = -np.inf
        parent = np.argmax(cand, axis=0)
        layer = cand[parent, np.arange(m)]
        parents.append(parent)
        best = layer
    return out


@dataclass(frozen=True)
class Certified:
    """A schedule's full Monte-Carlo risk, with the executions doubled until the 95 % interval decides."""

    risk: RiskEstimate
    verdict: str | None          # within / over / undecided; None without a budget
    c_hat: float
    runs_tried: list[int]
    max_runs: int

    @property
    def why(self) -> str:
        lo, hi = self.risk.p_fail_ci95
        if self.verdict == UNDECIDED:
            return (f"the 95 % interval [{100 * lo:.2f}, {100 * hi:.2f}] % still contains the budget "
                    f"{100 * self.c_hat:g} % after {self.risk.runs} executions (the maximum, --max-runs)")
        if self.verdict == WITHIN:
            return f"the 95 % interval's upper end {100 * hi:.2f} % is at or under {100 * self.c_hat:g} %"
        if self.verdict == OVER:
            return f"the 95 % interval's lower end {100 * lo:.2f} % is above {100 * self.c_hat:g} %"
        return "no failure budget"

    def to_json(self) -> dict:
        return {"verdict": self.verdict, "why": self.why, "c_hat": self.c_hat, "runs": self.risk.runs,
                "runs_tried": list(self.runs_tried), "max_runs": self.max_runs,
                "p_fail": self.risk.p_fail, "p_fail_ci95": list(self.risk.p_fail_ci95)}


def certify(auv, n_points: int, schedule, c_hat: float, *, policy: str, runs: int, max_runs: int, seed: int,
            max_steps: int = 0) -> Certified:
    """The schedule's risk, `runs` executions doubled (to at most `max_runs`) until the Clopper-Pearson 95 %
    interval lies at or under c_hat (within) or above it (over). The same seed at every size: the first runs
    of a larger estimate are the smaller one's, so doubling only adds executions, and only those are flown
    (`GrowingEstimate`)."""
    n = int(runs)
    tried = []
    estimates = GrowingEstimate(auv, n_points, policy=policy, schedule=schedule, seed=seed, max_steps=max_steps)
    while True:
        risk = estimates.estimate(n)
        tried.append(n)
        lo, hi = risk.p_fail_ci95
        if not math.isfinite(c_hat):
            return Certified(risk, None, c_hat, tried, max_runs)
        if hi <= c_hat:
            return Certified(risk, WITHIN, c_hat, tried, max_runs)
        if lo > c_hat:
            return Certified(risk, OVER, c_hat, tried, max_runs)
        if n >= max_runs:
            return Certified(risk, UNDECIDED, c_hat, tried, max_runs)
        n = min(2 * n, int(max_runs))


@dataclass(frozen=True)
class Optimum:
    """The optimal fixed schedule for the budget and the trade-off curve it comes from."""

    schedule: list[int] | None          # None: no schedule certifies within the budget
    certified: Certified | None         # the verified risk of `schedule`
    curve: list[dict]                   # per k: the DP's schedule, its estimated P, and the verified P where run
    legs: LegRisks = field(repr=False)
    tried: list[dict] = field(default_factory=list)   # the k tried, in order, with their verdicts
    # the leg passes on the search's own model (`search_sim_step`) where it is not the simulator's, to fly
    search_passes: Callable[[], LegRisks] | None = field(default=None, repr=False, compare=False)

    @cached_property
    def reference_legs(self) -> LegRisks:
        """The leg risks a reference for the search's budget re-plans on, counted as the search counts risk:
        `legs`, or the passes on the search's own model (flown once, when first asked for)."""
        return self.legs if self.search_passes is None else self.search_passes()

    @property
    def fixes(self) -> int | None:
        return None if self.schedule is None else len(self.schedule)

    def to_json(self) -> dict:
        return {"fixes": self.fixes, "schedule": self.schedule,
                "certified": self.certified.to_json() if self.certified else None,
                "curve": self.curve, "tried": self.tried,
                "leg_risks": {"runs_per_pass": self.legs.runs, "candidates": len(self.legs.candidates),
                              "assumption": "legs independent given a fix, each from the decision point itself"}}


class SegmentCounts:
    """The refinement's trials (`_segment_failures`) of one model, seed and number of runs, counted once: a
    trial is a seeded, deterministic count of its stretch, so a fix whose neighbours did not move since the
    last round, or a stretch that the schedules of two numbers of fixes share (`find_optimum` refines several),
    asks for the same count again, which this answers without flying it. A count only has to say whether it
    beats the best, so it stops there: what is kept is exact below the limit it was counted to, and a lower
    bound at it. Counts not yet known are flown on `pool`'s threads side by side (each seeds its thread's
    own stream, so the counts do not depend on the threads)."""

    def __init__(self, auv, n_points: int, *, runs: int, seed: int, max_steps: int = 0, pool=None):
        self.auv, self.seed, self.pool = auv, int(seed), pool
        self.max_steps = step_limit(n_points, max_steps)
        self.from_start = _start_states(auv, runs, seed)
        self.simulator = simulator_of(auv)
        self.counted: dict[tuple, tuple[int, int]] = {}   # key -> (count, the limit it was counted to)

    def _fly(self, key: tuple, limit: int) -> tuple[int, int]:
        start, fixes, stop_after = key
        starts = (self.from_start if start == 0 else
                  np.ascontiguousarray(self.auv.fixed_at(self.from_start, start), STATE_DTYPE))
        segment = Segment(int(stop_after), int(self.max_steps), self.seed, int(start > 0), int(limit))
        return int(_segment(self.simulator, starts, np.array(fixes, np.int64), segment)), int(limit)

    def failures(self, trials: list[tuple], limit: int = NO_LIMIT) -> list[int]:
        """Per trial (start, fixes, stop_after): its failures, counted up to `limit` (the count if below it,
        else `limit`)."""
        todo = []
        for key in dict.fromkeys(trials):
            count, counted_to = self.counted.get(key, (0, 0))
            if count >= counted_to and counted_to < limit:   # cut short below what is asked now
                todo.append(key)
        fly = partial(self._fly, limit=limit)
        flown = (self.pool.map(fly, todo) if self.pool is not None and len(todo) > 1 else map(fly, todo))
        self.counted.update(zip(todo, flown))
        return [min(self.counted.get(key, (0, 0))[0], limit) for key in trials]


def refine(auv, n_points: int, schedule, candidates, *, runs: int, seed: int, max_steps: int = 0,
           window: int = 3, rounds: int = 4, counts: SegmentCounts | None = None) -> list[int]:
    """The DP's schedule improved on the Monte-Carlo: each fix in turn is moved to the best of the free
    candidates within `window` decision points (past a neighbour too), until a round changes nothing. Its full
    Monte-Carlo is the caller's (`certify`, with the same seed and runs).

    A move changes the legs round it only, so its trials are compared on that stretch of the route alone
    (`_segment_failures`): from the last other fix before the window (or the start), fixed there as a leg pass
    is, until the first other fix after it is taken (or the arrival). The legs' dependence that the DP leaves
    out is where the vehicle really is when it surfaces, which that stretch holds: after the next fix the
    vehicle knows where it is again, up to the GPS error. Common random numbers (one seed for every trial) make the
    comparisons sharp, and the stretch makes each trial cost a few legs, not the route. `counts` (of the same
    model, runs, seed and step limit) keeps the trials already counted, and may fly a fix's trials side by
    side; the schedule is the same with or without it."""
    schedule = sorted(schedule)
    allowed = set(candidates)
    counts = counts or SegmentCounts(auv, n_points, runs=runs, seed=seed, max_steps=max_steps)
    for _ in range(rounds):
        changed = False
        for here in list(schedule):
            if here not in schedule:
                continue
            rest = [x for x in schedule if x != here]
            start = max([x for x in rest if x < here - window], default=0)
            after = [x for x in rest if x > here + window]
            inside = [x for x in rest if start < x <= (after[0] if after else n_points)]

            def trial(c):
                fixes = sorted([*inside, c])
                return start, tuple(fixes), fixes.index(after[0]) if after else len(fixes)

            (best,) = counts.failures([trial(here)])
            moves = [c for c in range(here - window, here + window + 1)
                     if c != here and c in allowed and c not in rest]
            # each counted only as far as the fix's own count: below it exact, and the best can only fall, so
            # the first move under the best so far is the one a count after each move would pick
            for c, failed in zip(moves, counts.failures([trial(c) for c in moves], best)):
                if failed < best:
                    schedule, best, changed = sorted([*rest, c]), failed, True
        if not changed:
            break
    return schedule


def find_optimum(scenario, auv, n_points: int, c_hat: float, *, runs: int, max_runs: int, seed: int,
                 leg_runs: int = 2000, max_steps: int = 0) -> Optimum:
    """The fewest fixes whose schedule certifies within c_hat. For a number of fixes k: the DP's schedule,
    refined on the full Monte-Carlo (`refine`), then certified. From one below the smallest k the DP
    estimates within the budget: down while it certifies, else up until one does (the DP's estimate is not the
    verdict), at most `MAX_TRIES` k. The curve goes from `CURVE_EXTRA` fixes below the optimum to as many
    beyond it, and no planned fix, each DP schedule verified once at `runs` executions, for the report's
    trade-off.

    The leg passes stop where a leg's risk reaches `LEG_SATURATION` times the budget (`leg_risks`): every k
    whose DP estimate is under that is the unbounded DP's; a curve row at or over it has `dp_exact` false and
    its DP estimate is a lower bound (the Monte-Carlo column is, as always, the schedule's own risk)."""
    budget = c_hat if math.isfinite(c_hat) else FAILURE_THRESHOLD   # the reference of a planner without a budget
    saturation = min(1.0, LEG_SATURATION * budget)
    legs = leg_risks(scenario, auv, n_points, runs=leg_runs, seed=seed, max_steps=max_steps, saturation=saturation)
    # the same passes on the search's own model, where it differs, flown only for a reference that allocates
    search_passes = None if auv.search_sim_step is auv.sim_step else partial(
        leg_risks, scenario, auv, n_points, runs=leg_runs, seed=seed, max_steps=max_steps, saturation=saturation,
        step=auv.search_sim_step)
    # the search and the curve reach at most MAX_TRIES - 1 + CURVE_EXTRA fixes past the DP's first k within
    dp = optimal_schedules(legs, budget=budget, beyond=MAX_TRIES + CURVE_EXTRA)
    verified: dict[int, tuple[list[int], Certified]] = {}
    tried = []

    def attempt(k):
        schedule = refine(auv, n_points, dp[k][0], legs.candidates, runs=runs, seed=seed, max_steps=max_steps,
                          counts=counts)
        cert = certify(auv, n_points, schedule, budget, policy=f"optimum ({k} fixes)", runs=runs,
                       max_runs=max_runs, seed=seed, max_steps=max_steps)
        verified[k] = (schedule, cert)
        tried.append({"fixes": k, "schedule": schedule, "verdict": cert.verdict, "p_fail": cert.risk.p_fail,
                      "runs": cert.risk.runs})
        return cert.verdict == WITHIN

    def verify(k):
        """The DP's schedule of k fixes, certified once at `runs` executions (a curve row)."""
        return dp[k][0], certify(auv, n_points, dp[k][0], budget, policy=f"optimum ({k} fixes)", runs=runs,
                                 max_runs=runs, seed=seed, max_steps=max_steps)

    # the refinement's trials and the curve's rows are seeded counts of their own, flown side by side: each
    # seeds its thread's stream, so the optimum does not depend on the threads
    with core_threads() as pool:
        counts = SegmentCounts(auv, n_points, runs=runs, seed=seed, max_steps=max_steps, pool=pool)
        chosen = _fewest_within(dp, budget, attempt, tried)
        rows = {k: pool.submit(verify, k) for k in _curve_rows(dp, chosen, tried) if k not in verified}
        curve = _tradeoff_curve(dp, chosen, tried, verified, lambda k: rows[k].result(), saturation)
    if chosen is not None:
        legs = replace(legs, optimism=_optimism(legs, *verified[chosen]))
    return Optimum(schedule=None if chosen is None else verified[chosen][0],
                   certified=None if chosen is None else verified[chosen][1], curve=curve, legs=legs, tried=tried,
                   search_passes=search_passes)


def _optimism(legs: LegRisks, schedule, certified: Certified) -> float:
    """The certified risk of `schedule` over the legs' estimate of it, at least 1 (1 where either is 0)."""
    estimate = 1.0 - estimated_success(legs, schedule)
    if estimate <= 0.0 or certified.risk.p_fail <= 0.0:
        return 1.0
    return max(1.0, certified.risk.p_fail / estimate)


def _fewest_within(dp, budget: float, attempt, tried: list) -> int | None:
    """The fewest fixes k whose `attempt(k)` certifies within the budget, searched from one below the DP's
    first k within it: down while it certifies, else up until one does; None if none of those tried does."""
    chosen = None
    first = next((k for k, (_s, p) in enumerate(dp) if p <= budget), len(dp) - 1)
    k = max(first - 1, 0)
    if attempt(k):
        chosen = k
        while k > 0 and len(tried) < MAX_TRIES and attempt(k - 1):
            k -= 1
            chosen = k
    else:
        while k + 1 < len(dp) and len(tried) < MAX_TRIES:
            k += 1
            if attempt(k):
                chosen = k
                break
    return chosen


def _curve_rows(dp, chosen: int | None, tried: list) -> list[int]:
    """The numbers of fixes of the trade-off curve: 0, and `CURVE_EXTRA` either side of the optimum (or of the
    k tried, without one). Each row is a Monte-Carlo of the whole route: a window round the optimum keeps them
    a fixed number."""
    near = [chosen] if chosen is not None else [t["fixes"] for t in tried]
    top, bottom = min(max(near) + CURVE_EXTRA, len(dp) - 1), max(min(near) - CURVE_EXTRA, 0)
    return sorted({0, *range(bottom, top + 1)})


def core_threads() -> ThreadPoolExecutor:
    """Threads for seeded counts and runs side by side, one per core (at most 8): the compiled code releases the GIL."""
    return ThreadPoolExecutor(max(1, min(os.cpu_count() or 1, 8)))


def _tradeoff_curve(dp, chosen: int | None, tried: list, verified: dict, verify, saturation: float) -> list[dict]:
    """The report's trade-off rows: no fix, and `CURVE_EXTRA` fixes either side of the optimum (or of the k
    tried, without one); a k not yet certified is `verify`-ed once into `verified`."""
    curve = []
    for k in _curve_rows(dp, chosen, tried):
        refined = k in verified
        if not refined:
            verified[k] = verify(k)
        schedule, cert = verified[k]
        r = cert.risk
        curve.append({"fixes": k, "schedule": schedule, "p_fail_dp": dp[k][1], "p_fail": r.p_fail,
                      "p_fail_ci95": list(r.p_fail_ci95), "runs": r.runs, "verdict": cert.verdict,
                      "refined": refined, "dp_exact": bool(dp[k][1] < saturation)})
    return curve


def estimated_success(legs: LegRisks, schedule) -> float:
    """prod(1 - r) over the schedule's legs, by the leg risks (for the repair's choice of fix)."""
    n = legs.risk.shape[0]
    points = [0, *sorted(schedule), n - 1]
    p = 1.0
    for a, b in zip(points[:-1], points[1:]):
        r = legs.risk[a, b]
        p *= 0.0 if not np.isfinite(r) else 1.0 - r
    return p
