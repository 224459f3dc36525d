"""Plan time against route length (docs/DESIGN.md, "The optimal fixed schedule", "Speed"): `make_plan` on a coast of
repeating headlands, the route 5, 10, 20 and 40 km long, warm, with its stages.

    python benchmarks/bench_route.py [--lengths 5 10 20 40] [--repeat 1]

The coast is made in code so that every length has the same water: land to the north with a headland every
2 km reaching to 150 m of the route, open water 1.7 km to the south, 50 m cells, the metric model at its
defaults (2 % dead reckoning, 100 m between decisions), CC-POMCP at its defaults, 1,000 Monte-Carlo runs.
What grows with the length is the route alone, so a plan linear in it shows the same seconds per km on each row.
Warm: the compiled code is loaded by one untimed plan first.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np
from _common import cpu_name  # benchmarks/ is on sys.path when run as a script

from w2l_mission.geo.grid import LAND, GridMap
from w2l_mission.params import NavigationParams
from w2l_mission.plan.pipeline import make_plan
from w2l_mission.scenario import scenario_from_grid

CELL_M = 50.0
HEADLAND_EVERY = 40     # cells: 2 km
ROUTE_ROW = 26
# make_plan's stages (`PlanResult.timings_s`) and their columns
STAGES = [("optimum_s", "optimum"), ("nominal_run_s", "nominal"), ("prediction_s", "prediction"),
          ("certify_s", "certify"), ("risk_s", "risk"), ("route_choice_s", "route")]


def coast_scenario(length_km: float):
    """A straight coast with a headland every 2 km; start and goal `length_km` apart, 400 m off the shore."""
    cells = int(round(length_km * 1000 / CELL_M))
    width, height = cells + 20, 60
    classes = np.zeros((height, width), np.int8)
    classes[:15, :] = LAND
    for centre in range(HEADLAND_EVERY // 2, width, HEADLAND_EVERY):
        for k in range(-5, 6):   # a triangular headland, its tip 3 cells (150 m) from the route's row
            if 0 <= centre + k < width:
                classes[:ROUTE_ROW - 3 - abs(k), centre + k] = LAND
    grid = GridMap.synthetic(classes, name=f"coast-{length_km:g}km", cell_size=CELL_M)
    return scenario_from_grid(grid.name, grid, (ROUTE_ROW, 10), (ROUTE_ROW, 10 + cells), clearance_m=100.0,
                              navigation=NavigationParams(model="metric"), any_angle=True,
                              planners=None)


def _plan(scenario, runs: int):
    t0 = time.perf_counter()
    result = make_plan(scenario, planner="cc-pomcp", seed=0, runs=runs)
    return time.perf_counter() - t0, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lengths", type=float, nargs="+", default=[5, 10, 20, 40], help="route lengths, km")
    parser.add_argument("--repeat", type=int, default=1, help="warm plans per length (median)")
    parser.add_argument("--runs", type=int, default=1000, help="Monte-Carlo runs (w2l plan's default)")
    args = parser.parse_args()
    _plan(coast_scenario(min(args.lengths)), args.runs)   # warm-up: loads the compiled code
    rows = []
    for length in args.lengths:
        scenario = coast_scenario(length)
        timings = [_plan(scenario, args.runs) for _ in range(args.repeat)]
        result = timings[0][1]
        stages = result.timings_s
        rows.append((length, result.auv.n_points, result.optimum.fixes, len(result.schedule),
                     statistics.median(t for t, _ in timings), [stages.get(key, 0.0) for key, _ in STAGES]))
    base = next((r for r in rows if r[0] == 10), rows[0])
    print(f"w2l plan (make_plan, CC-POMCP, {args.runs} Monte-Carlo runs) on a coast of headlands, warm, median of "
          f"{args.repeat}; {cpu_name()}, Python {platform.python_version()}")
    header = (f"{'km':>5}{'points':>8}{'optimum':>9}{'fixes':>7}{'plan s':>9}"
              + "".join(f"{name + ' s':>{len(name) + 4}}" for _, name in STAGES)
              + f"{'s / km':>8}{'x ' + format(base[0], 'g') + ' km':>10}")
    print(header)
    print("-" * len(header))
    for km, points, optimum, fixes, total, seconds in rows:
        print(f"{km:>5g}{points:>8}{optimum if optimum is not None else '-':>9}{fixes:>7}{total:>9.2f}"
              + "".join(f"{t:>{len(name) + 4}.2f}" for t, (_, name) in zip(seconds, STAGES))
              + f"{total / km:>8.2f}{total / base[4]:>10.2f}")
    print("\nseconds per km of each stage")
    print(f"{'km':>5}" + "".join(f"{name:>{len(name) + 4}}" for _, name in STAGES))
    for km, _points, _optimum, _fixes, _total, seconds in rows:
        print(f"{km:>5g}" + "".join(f"{t / km:>{len(name) + 4}.3f}" for t, (_, name) in zip(seconds, STAGES)))


if __name__ == "__main__":
    main()
