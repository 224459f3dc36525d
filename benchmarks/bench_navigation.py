"""The navigation models side by side on the bundled St. Thomas mission (docs/DESIGN.md, "The model").

1. Decision time: CC-POMCP at the paper's 2,000 simulations along the nominal run, the paper-grid model and
   the metric model, measured in the same process one after the other (the ratio is what to compare: absolute
   times differ 2x between machines).
2. Resolution: the metric model at several cell sizes; never surfacing, surfacing about every kilometre, and
   the CC-POMCP schedule, each with its Monte-Carlo P(failure) and 95 % interval. With the paper-grid model
   for comparison, whose drift per metre changes with the cell.
3. Learning (docs/DESIGN.md, "`metric`: the vehicle's navigation in metres"): the metric model at 50 m without and with
`learn_from_fixes`: CC-POMCP's
   decision time (interleaved pairs, as in 1), P(failure) surfacing about every kilometre, and the optimal
   fixed schedule (`--planner optimal`: its fixes and certified P(failure)).

    python benchmarks/bench_navigation.py [--cells 25 50 100] [--runs 2000] [--only 3]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from _common import cpu_name  # benchmarks/ is on sys.path when run as a script

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from w2l_mission.config import mission_from_dict  # noqa: E402
from w2l_mission.params import paper_params  # noqa: E402
from w2l_mission.plan.pipeline import make_plan  # noqa: E402
from w2l_mission.plan.schedule import estimate_risk  # noqa: E402
from w2l_mission.problems.auv import build_auv_model  # noqa: E402
from w2l_mission.scenario import build_scenario  # noqa: E402


def stt(cell_size_m: float, model: str, **navigation):
    missions = REPO / "missions"
    data = tomllib.loads((missions / "stt.toml").read_text())
    data["cell_size_m"] = cell_size_m
    data["vehicle"]["navigation"]["model"] = model
    data["vehicle"]["navigation"].update(navigation)
    return build_scenario(mission_from_dict(data, source=missions / "stt.toml", folder=missions))


def every_km(scenario, auv) -> list[int]:
    """Decision points about every 1,000 m along the route (stations or path cells)."""
    if auv.kind == "metric":
        points = auv.stations
    else:
        points = (scenario.path + 0.5) * scenario.grid.cell_size
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    return sorted({int(np.argmin(np.abs(along - m))) for m in np.arange(1000.0, along[-1] - 500.0, 1000.0)})


def pct(estimate) -> str:
    lo, hi = estimate.p_fail_ci95
    return f"{100 * estimate.p_fail:5.1f} [{100 * lo:4.1f}, {100 * hi:4.1f}]"


def decision_times(repeat: int) -> None:
    print("1. CC-POMCP decision time, St. Thomas 50 m")
    compare_decision_times({model: stt(50.0, model) for model in ("paper-grid", "metric")}, repeat)


def compare_decision_times(scenarios: dict, repeat: int) -> None:
    """Median decision time over the nominal run of each scenario, `repeat` runs each, interleaved; the ratio
    of the second to the first."""
    params = paper_params("cc-pomcp")
    print(f"   at {params.search.simulations} simulations, {params.belief.particles} particles, median over the "
          "nominal run; "
          f"{repeat} run(s) each, interleaved")
    for scenario in scenarios.values():   # compile and warm the caches
        make_plan(scenario, seed=0, runs=10, params=params.with_changes(simulations=50), keep_particles=False)
    medians = {name: [] for name in scenarios}
    for r in range(repeat):
        for name, scenario in scenarios.items():
            result = make_plan(scenario, seed=r, runs=10, params=params, keep_particles=False)
            medians[name].append(1000.0 * statistics.median(result.record.planning_time_s))
    print(f"{'':<12}{'median ms':>12}   per run")
    for name, values in medians.items():
        print(f"{name:<12}{statistics.median(values):>12.2f}   " + "  ".join(f"{v:.2f}" for v in values))
    # Each pair ran back to back, so its ratio is the least disturbed by other load on the machine.
    first, second = medians
    ratios = [b / a for a, b in zip(medians[first], medians[second])]
    print(f"{second} / {first}: median of the {repeat} back-to-back ratios {statistics.median(ratios):.2f} "
          f"(each: {'  '.join(f'{r:.2f}' for r in ratios)})\n")


def learning(runs: int, repeat: int) -> None:
    print("3. Learning off and on, St. Thomas 50 m (metric)")
    scenarios = {"learning off": stt(50.0, "metric"), "learning on": stt(50.0, "metric", learn_from_fixes=True)}
    compare_decision_times(scenarios, repeat)
    header = f"{'':<14}{'every ~1 km':>22}{'optimal fixes':>15}{'optimal':>22}{'optimum s':>11}"
    print(header)
    print("-" * len(header))
    for name, scenario in scenarios.items():
        auv = build_auv_model(scenario, paper_params("cc-pomcp"))
        km = estimate_risk(auv, auv.n_points, policy="every km", schedule=every_km(scenario, auv), runs=runs,
                           seed=3)
        began = time.perf_counter()
        result = make_plan(scenario, planner="optimal", seed=0, keep_particles=False)
        took = time.perf_counter() - began
        print(f"{name:<14}{pct(km):>22}{len(result.schedule):>15}{pct(result.chosen.risk):>22}{took:>11.1f}")


def resolution(cells: list[float], runs: int) -> None:
    print(f"2. P(failure) in % [95 % interval], {runs} Monte-Carlo runs, against the cell size")
    header = (f"{'model':<11}{'cell m':>7}{'points':>7}{'never surface':>22}{'every ~1 km':>22}"
              f"{'cc-pomcp fixes':>15}{'cc-pomcp':>22}{'plan s':>8}")
    print(header)
    print("-" * len(header))
    for model in ("metric", "paper-grid"):
        for cs in cells:
            scenario = stt(cs, model)
            auv = build_auv_model(scenario, paper_params("cc-pomcp"))
            n = auv.n_points
            never = estimate_risk(auv, n, policy="never", schedule=[], runs=runs, seed=3)
            km = estimate_risk(auv, n, policy="every km", schedule=every_km(scenario, auv), runs=runs, seed=3)
            began = time.perf_counter()
            result = make_plan(scenario, seed=0, runs=runs, keep_particles=False)
            took = time.perf_counter() - began
            print(f"{model:<11}{cs:>7g}{n:>7}{pct(never):>22}{pct(km):>22}{len(result.schedule):>15}"
                  f"{pct(result.chosen.risk):>22}{took:>8.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=float, nargs="+", default=[25.0, 50.0, 100.0])
    parser.add_argument("--runs", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--only", type=int, choices=(1, 2, 3), help="run one part")
    args = parser.parse_args()
    print(f"{cpu_name()}, Python {platform.python_version()}\n")
    if args.only in (None, 1):
        decision_times(args.repeat)
    if args.only in (None, 2):
        resolution(args.cells, args.runs)
    if args.only in (None, 3):
        learning(args.runs, args.repeat)


if __name__ == "__main__":
    main()
