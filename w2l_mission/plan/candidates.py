"""The route chosen with its surfacings (docs/DESIGN.md, "Route and decisions"): candidate routes further
and further offshore, each scored by what the user pays for it, the mission time at the budget.

The shortest route along a shore needs fixes where the longer one offshore may need none: on St. Thomas nearly
all the risk comes from how close the route runs to land. So `choose_route` searches the route at the mission's
clearance and at twice, four times ... that clearance (`any_angle_route`), finds for each the fewest fixes
certified within the budget (`find_optimum`, as `w2l plan` does), and keeps the one whose transit plus
surfacings takes least time; a route whose optimum does not certify is never chosen over one that does.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

from w2l_mission.errors import input_error
from w2l_mission.geo import path as geopath
from w2l_mission.plan.optimal import Optimum, find_optimum
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.sim.run import default_max_steps

# each candidate keeps this many times the previous one's clearance from land where the water allows
CLEARANCE_FACTOR = 2.0


@dataclass(frozen=True)
class RouteCandidate:
    """One candidate route and its optimum at the budget."""

    clearance_m: float
    scenario: object = field(repr=False)     # the mission with this route
    length_m: float
    vertices: int                            # start, turns, goal
    optimum: Optimum | None = field(repr=False)   # None: not needed, its transit alone takes longer than the best
    mission_time_s: float                    # transit at speed plus the optimum's surfacings; inf: none certifies
    transit_s: float = 0.0                   # the route at the vehicle's speed
    optimum_s: float = 0.0                   # the time its optimum took
    auv: object = field(default=None, repr=False, compare=False)   # the model built on it (the plan's, if chosen)

    @property
    def fixes(self) -> int | None:
        return None if self.optimum is None else self.optimum.fixes

    @property
    def p_fail(self) -> float | None:
        certified = None if self.optimum is None else self.optimum.certified
        return None if certified is None else certified.risk.p_fail

    def to_json(self) -> dict:
        certified = None if self.optimum is None else self.optimum.certified
        return {"clearance_m": self.clearance_m, "length_m": self.length_m, "vertices": self.vertices,
                "transit_s": self.transit_s, "scored": self.optimum is not None, "fixes": self.fixes,
                "p_fail": self.p_fail, "verdict": None if certified is None else certified.verdict,
                "mission_time_s": self.mission_time_s if math.isfinite(self.mission_time_s) else None}


@dataclass(frozen=True)
class RouteChoice:
    """The candidates compared and the one chosen (`chosen` indexes `candidates`)."""

    candidates: list[RouteCandidate]
    chosen: int
    why: str

    @property
    def scenario(self):
        return self.candidates[self.chosen].scenario

    @property
    def optimum(self) -> Optimum:
        return self.candidates[self.chosen].optimum

    def to_json(self) -> dict:
        return {"chosen": self.chosen, "why": self.why, "candidates": [c.to_json() for c in self.candidates]}



def candidates_markdown(route: dict) -> list[str]:
    """report.md's section from `RouteChoice.to_json()`: the candidates' table and which one was chosen."""
    lines = ["## Route: the candidates, by mission time at the budget", "",
             f"{route['why']} Mission time: the route at the vehicle's speed plus the optimum's surfacings, each "
             "to the surface, the GPS-fix hold and down again (docs/DESIGN.md, "
             "\"`metric`: the vehicle's navigation in metres\").", "",
             "| route | clearance | length | turns | fixes at the budget | P(failure) | mission time | |",
             "|---|---|---|---|---|---|---|---|"]
    for k, c in enumerate(route["candidates"]):
        time = (f"over {c['transit_s'] / 60:.1f} min (transit; not scored)" if not c["scored"] else
                "none certifies" if c["mission_time_s"] is None else f"{c['mission_time_s'] / 60:.1f} min")
        risk = "-" if c["p_fail"] is None else f"{100 * c['p_fail']:.2f} %"
        lines.append(f"| {k + 1} | {c['clearance_m']:g} m | {c['length_m'] / 1000:.2f} km | {c['vertices'] - 2} | "
                     f"{'-' if c['fixes'] is None else c['fixes']} | {risk} | {time} | "
                     f"{'chosen' if k == route['chosen'] else ''} |")
    return lines


def candidate_clearances(base_m: float, cell_size: float, count: int) -> list[float]:
    """The clearances of `count` candidates: the mission's, then `CLEARANCE_FACTOR` times the one before (from
    two cells where the mission's is 0)."""
    if count < 1:
        raise input_error(None, "route_candidates", f"must be at least 1, got {count}; 1 plans the searched route alone")
    ladder = [float(base_m)]
    step = float(base_m) if base_m > 0 else 2.0 * cell_size / CLEARANCE_FACTOR
    while len(ladder) < count:
        step *= CLEARANCE_FACTOR
        ladder.append(step)
    return ladder


def with_route(scenario, clearance_m: float):
    """`scenario` with the any-angle route searched at `clearance_m` (its path and direction field with it)."""
    legs = geopath.any_angle_route(scenario.grid, scenario.start, scenario.goal, clearance_m=clearance_m)
    path = geopath.route_path(legs)
    return replace(scenario, route=legs, path=path, direction=geopath.direction_field(scenario.grid.classes, path))


def mission_time_s(scenario, auv, optimum: Optimum) -> float:
    """Transit at the vehicle's speed plus the optimum's surfacings (each surface, hold for the fix, dive)."""
    if optimum.fixes is None:
        return math.inf
    vehicle = scenario.vehicle
    return auv.route_length_m / vehicle.speed_m_s + optimum.fixes * (vehicle.surface_time_s + vehicle.gps_fix_hold_s)


def choose_route(scenario, params, *, count: int | None = None, clearance_m: float | None = None, runs: int,
                 max_runs: int, seed: int, leg_runs: int = 2000) -> RouteChoice:
    """The candidate with the least mission time at the budget `params.search.c_hat`; ties: the shorter.

    `count` defaults to the mission's `route_candidates`, `clearance_m` (the first candidate's) to its
    `clearance_m` (1 and 0 without a mission file). A user's route (map.path) and the paper's cell model (its
    route is cells, not legs) are planned as given: one candidate. Each optimum is found with the arguments
    `w2l plan` gives `find_optimum`, so the chosen one's is the plan's (`RouteChoice.optimum`) and the
    comparison costs the other candidates' optima only. Candidates whose route comes out the same are
    compared once.
    """
    mission = getattr(scenario, "mission", None)
    if count is None:
        count = mission.route_candidates if mission is not None else 1
    if clearance_m is None:
        clearance_m = float(mission.clearance_m) if mission is not None else 0.0
    metric = getattr(scenario.navigation, "model", "paper-grid") == "metric"
    user_route = mission is not None and mission.path is not None
    clearances = candidate_clearances(clearance_m, float(scenario.grid.cell_size), int(count))
    searched = metric and not user_route
    if not searched:
        clearances = clearances[:1]
    c_hat = float(params.search.c_hat)
    candidates: list[RouteCandidate] = []
    seen: set[bytes] = set()
    for clearance in clearances:
        option = with_route(scenario, clearance) if searched else scenario
        key = option.route_cells.tobytes()
        if key in seen:
            continue
        seen.add(key)
        auv = build_auv_model(option, params)
        n = auv.n_points
        transit = auv.route_length_m / option.vehicle.speed_m_s
        best = min((c.mission_time_s for c in candidates), default=math.inf)
        if transit >= best:
            # it cannot win: surfacings only add to its transit, which is already longer than the best's mission
            candidates.append(RouteCandidate(clearance_m=float(clearance), scenario=option,
                                             length_m=auv.route_length_m, vertices=len(option.route_cells),
                                             optimum=None, mission_time_s=math.inf, transit_s=transit, auv=auv))
            continue
        began = time.perf_counter()
        optimum = find_optimum(option, auv, n, c_hat, runs=runs, max_runs=max_runs, seed=seed, leg_runs=leg_runs,
                               max_steps=default_max_steps(n, option.model))
        candidates.append(RouteCandidate(clearance_m=float(clearance), scenario=option, length_m=auv.route_length_m,
                                         vertices=len(option.route_cells), optimum=optimum,
                                         mission_time_s=mission_time_s(option, auv, optimum), transit_s=transit,
                                         optimum_s=time.perf_counter() - began, auv=auv))
    chosen = min(range(len(candidates)),
                 key=lambda k: (candidates[k].mission_time_s, candidates[k].optimum is None, candidates[k].length_m, k))
    why = _why_chosen(candidates, chosen, user_route=user_route, metric=metric, tried=len(clearances), c_hat=c_hat)
    return RouteChoice(candidates=candidates, chosen=chosen, why=why)


def _why_chosen(candidates: list[RouteCandidate], chosen: int, *, user_route: bool, metric: bool, tried: int,
                c_hat: float) -> str:
    """Why `candidates[chosen]` is the route planned, for the report (`tried` clearances were tried)."""
    best = candidates[chosen]
    if len(candidates) == 1:
        why = ("One route: " + ("the user's (map.path)." if user_route else
                                "the paper's cell model plans its cells." if not metric else
                                f"the {tried} clearances tried give the same route." if tried > 1
                                else "route_candidates = 1."))
    elif not math.isfinite(best.mission_time_s):
        why = f"No candidate's optimum certifies within the budget {100 * c_hat:g} %; the first is kept."
    else:
        others = [c for k, c in enumerate(candidates) if k != chosen]
        saving = min(c.mission_time_s if c.optimum is not None else c.transit_s for c in others) - best.mission_time_s
        why = (f"Chosen: route {chosen + 1} (clearance {best.clearance_m:g} m), {best.fixes} fixes over "
               f"{best.length_m / 1000:.2f} km, at least {saving / 60:.1f} min quicker than the next. A route "
               "whose transit alone is longer than the best mission time is not scored.")
    return why
