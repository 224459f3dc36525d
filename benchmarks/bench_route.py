"""Plan time against route length (docs/DESIGN.md, "The optimal fixed schedule", "Speed"): `make_plan` on a coast of
repeating headlands, the route 5, 10, 20 and 40 km long, warm, with its stages; then the whole `w2l plan` job
on one S-57 chart for a route of about 10 km and one of about 40 km.

    python benchmarks/bench_route.py [--lengths 5 10 20 40] [--repeat 1] [--no-chart | --chart-only]

The coast is made in code so that every length has the same water: land to the north with a headland every
2 km reaching to 150 m of the route, open water 1.7 km to the south, 50 m cells, the metric model at its
defaults (2 % dead reckoning, 100 m between decisions), CC-POMCP at its defaults, 1,000 Monte-Carlo runs.
What grows with the length is the route alone, so a plan linear in it shows the same seconds per km on each row.
Warm: the compiled code is loaded by one untimed plan first.

The chart: an S-57 cell of the whole of St. Thomas written into a temporary folder (`island_chart`), made as
maps/stt-chart/ is: the real GSHHG coastline and airport landfill of maps/stt/, made-up depths (a 0-5 m band
within 70 m of the coast, 5-50 m beyond) and a made-up reef (0-2 m) from the island's west end to the chart's
edge, so that the long route goes round the east end. Two missions on it, the same grid (50 m cells, 16 x 30
km): Brewers Bay to beyond Water Island (about 10.7 km), and from the north-west coast round the east end to the
south-west (about 38.7 km). Each is `w2l plan` as the command runs it (`app.plan.plan_mission`: the chart read
and rasterised, the route candidates searched and compared, the plan, the certification, 10 online runs, every
file but the review), warm; its time is report.json's `total_s`.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import tempfile
import time
from pathlib import Path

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


ISLAND = (-65.07, 18.28, -64.80, 18.42)   # the chart's cover and the missions' bounds (lon_min, lat_min, ...)
WEST_REEF = (-65.071, 18.347, -65.038, 18.357)
CHART_ROUTES = {"10 km": ((-64.978, 18.335), (-64.895, 18.305)), "40 km": ((-65.0, 18.385), (-64.99, 18.322))}
MAPS = Path(__file__).resolve().parents[1] / "maps"


def island_chart(folder: Path) -> Path:
    """The benchmark's S-57 cell of St. Thomas (the module's docstring says what is real and what made up)."""
    import shapely
    from pyproj import Transformer

    from w2l_mission.geo.enc_write import EncFeature, write_enc

    def layer(name):
        text = json.loads((MAPS / "stt" / name).read_text())
        return [shapely.geometry.shape(f["geometry"]) for f in text["features"]]

    to_utm = Transformer.from_crs(4326, "EPSG:32620", always_xy=True)
    to_lonlat = Transformer.from_crs("EPSG:32620", 4326, always_xy=True)

    def utm(g):
        return shapely.transform(g, lambda x, y: to_utm.transform(x, y), interleaved=False)

    def lonlat(g):
        return shapely.transform(g, lambda x, y: to_lonlat.transform(x, y), interleaved=False)

    cover = shapely.box(*ISLAND)
    land_ll = shapely.intersection(shapely.union_all(layer("gshhg_f_land_stt.geojson")
                                                     + layer("runway_landfill.geojson")), cover)
    land = utm(land_ll)
    reef = utm(shapely.box(*WEST_REEF)).difference(land)
    sea = utm(cover).difference(land).difference(reef)
    shallow = sea.intersection(land.buffer(70.0, quad_segs=4))
    features = [EncFeature("M_COVR", cover, {"CATCOV": 1})]
    features += [EncFeature("LNDARE", p) for p in shapely.get_parts(land_ll)]
    features += [EncFeature("COALNE", line) for line in shapely.get_parts(land_ll.boundary) if line.length > 0]
    for area, drval1, drval2 in ((reef, 0.0, 2.0), (shallow, 0.0, 5.0), (sea.difference(shallow), 5.0, 50.0)):
        features += [EncFeature("DEPARE", p, {"DRVAL1": drval1, "DRVAL2": drval2})
                     for p in shapely.get_parts(lonlat(area.simplify(5.0))) if p.area > 0]
    features += [EncFeature("ACHARE", a) for a in layer("anchorages_no_surface.geojson")]
    return write_enc(folder / "US5STTBX.000", features, comment="MADE FOR A BENCHMARK, NOT FOR NAVIGATION")


def chart_mission(folder: Path, name: str, start, goal) -> Path:
    path = folder / f"{name.replace(' ', '')}.toml"
    path.write_text(f"""name = "island-{name.replace(' ', '')}"
start = [{start[0]}, {start[1]}]
goal = [{goal[0]}, {goal[1]}]
bounds = [{', '.join(str(v) for v in ISLAND)}]
cell_size_m = 50.0
clearance_m = 100.0
snap_max_m = 400.0
[map]
enc = ["US5STTBX.000"]
under_keel_clearance_m = 1.0
[vehicle]
transit_depth_m = 4.0
[vehicle.navigation]
model = "metric"
""")
    return path


def chart_table(repeat: int) -> None:
    """The whole `w2l plan` job, warm, for the chart's two routes."""
    from w2l_mission.app.plan import PlanRequest, plan_mission

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        island_chart(folder)
        requests = [PlanRequest(mission=str(chart_mission(folder, name, start, goal)), output=folder / "out",
                                force=True, review="none") for name, (start, goal) in CHART_ROUTES.items()]
        plan_mission(requests[0])   # warm: the compiled code loaded
        rows = []
        for name, request in zip(CHART_ROUTES, requests):
            timed = [_cpu_timed(plan_mission, request) for _ in range(repeat)]
            result = timed[0][1].result
            rows.append((name, result.auv.route_length_m / 1000, result.auv.n_points, len(result.schedule),
                         statistics.median(o.result.timings_s["total_s"] for _, o in timed),
                         statistics.median(cpu for cpu, _ in timed), result.timings_s))
    print(f"\nw2l plan, the whole job (app.plan.plan_mission: chart read and rasterised, 3 route candidates, "
          f"CC-POMCP, 1,000 Monte-Carlo runs, 10 online runs, the files), on one S-57 chart of St. Thomas, warm, "
          f"median of {repeat}; {cpu_name()}")
    stages = STAGES + [("online_s", "online")]
    header = (f"{'route':>7}{'km':>7}{'points':>8}{'fixes':>7}{'job s':>8}{'x first':>9}{'cpu s':>8}{'x first':>9}"
              + "".join(f"{name + ' s':>{len(name) + 4}}" for _, name in stages) + f"{'s / km':>8}")
    print(header)
    print("-" * len(header))
    for name, km, points, fixes, total, cpu, timings in rows:
        print(f"{name:>7}{km:>7.1f}{points:>8}{fixes:>7}{total:>8.2f}{total / rows[0][4]:>9.2f}{cpu:>8.2f}"
              f"{cpu / rows[0][5]:>9.2f}" + "".join(f"{timings.get(key, 0.0):>{len(label) + 4}.2f}"
                                                    for key, label in stages) + f"{total / km:>8.2f}")
    print("(cpu s: the process's CPU seconds over the job, every thread, which another job's load on the cores "
          "changes less than the wall time; the prediction and the online runs fly beside each other, the "
          "certification and the comparison: their columns overlap the others)")


def _cpu_timed(function, *args):
    """(the process's CPU seconds over the call, every thread's, and what it returned)."""
    began = time.process_time()
    value = function(*args)
    return time.process_time() - began, value


def _plan(scenario, runs: int):
    t0 = time.perf_counter()
    cpu, result = _cpu_timed(lambda: make_plan(scenario, planner="cc-pomcp", seed=0, runs=runs))
    return time.perf_counter() - t0, cpu, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lengths", type=float, nargs="+", default=[5, 10, 20, 40], help="route lengths, km")
    parser.add_argument("--repeat", type=int, default=1, help="warm plans per length (median)")
    parser.add_argument("--runs", type=int, default=1000, help="Monte-Carlo runs (w2l plan's default)")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--no-chart", action="store_true", help="the coast's table only")
    which.add_argument("--chart-only", action="store_true", help="the chart's table only")
    args = parser.parse_args()
    if not args.chart_only:
        coast_table(args)
    if not args.no_chart:
        chart_table(args.repeat)


def coast_table(args) -> None:
    """`make_plan` on the coast of headlands, every length."""
    _plan(coast_scenario(min(args.lengths)), args.runs)   # warm-up: loads the compiled code
    rows = []
    for length in args.lengths:
        scenario = coast_scenario(length)
        timings = [_plan(scenario, args.runs) for _ in range(args.repeat)]
        result = timings[0][2]
        stages = result.timings_s
        rows.append((length, result.auv.n_points, result.optimum.fixes, len(result.schedule),
                     statistics.median(t for t, _, _ in timings), statistics.median(c for _, c, _ in timings),
                     [stages.get(key, 0.0) for key, _ in STAGES]))
    base = next((r for r in rows if r[0] == 10), rows[0])
    print(f"w2l plan (make_plan, CC-POMCP, {args.runs} Monte-Carlo runs) on a coast of headlands, warm, median of "
          f"{args.repeat}; {cpu_name()}, Python {platform.python_version()}")
    versus = "x " + format(base[0], "g") + " km"
    header = (f"{'km':>5}{'points':>8}{'optimum':>9}{'fixes':>7}{'plan s':>9}{versus:>10}{'cpu s':>8}{versus:>10}"
              + "".join(f"{name + ' s':>{len(name) + 4}}" for _, name in STAGES) + f"{'s / km':>8}")
    print(header)
    print("-" * len(header))
    for km, points, optimum, fixes, total, cpu, seconds in rows:
        print(f"{km:>5g}{points:>8}{optimum if optimum is not None else '-':>9}{fixes:>7}{total:>9.2f}"
              f"{total / base[4]:>10.2f}{cpu:>8.2f}{cpu / base[5]:>10.2f}"
              + "".join(f"{t:>{len(name) + 4}.2f}" for t, (_, name) in zip(seconds, STAGES)) + f"{total / km:>8.2f}")
    print("\nseconds per km of each stage")
    print(f"{'km':>5}" + "".join(f"{name:>{len(name) + 4}}" for _, name in STAGES))
    for km, _points, _optimum, _fixes, _total, _cpu, seconds in rows:
        print(f"{km:>5g}" + "".join(f"{t / km:>{len(name) + 4}.3f}" for t, (_, name) in zip(seconds, STAGES)))


if __name__ == "__main__":
    main()
