"""Planner benchmark: decision time against the model's generative floor, simulations per second, whole-run
time and compile/cache start-up.

    python benchmarks/bench_planner.py [--mission training] [--runs 4] [--skip-startup]

On ENV-TRAINING (1000 particles, 2000 simulations):
- the generative floor of a decision measured beside the planners: 2000 x 8 steps of the model alone, no
  tree (`_common.generative_floor`);
- per-decision planning time of POMCP (paper), `cc-pomcp` and `cc-pomcp-paper` (median, 10th/90th
  percentile, max, and the median over the floor) over every decision of `--runs` whole runs (at least 50
  decisions), and the simulations per second that gives;
- the whole run's wall time (median over the runs);
- start-up in a fresh process: import + first decision with an empty numba cache (NUMBA_CACHE_DIR pointing
  at a new temporary folder: everything compiles) and again with that cache filled (everything loads).
Timings are wall-clock on one core (the compiled search is single-threaded); the CPU is printed with them.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from _common import cpu_name, generative_floor  # noqa: E402  (benchmarks/ is on sys.path when run as a script)

STARTUP_SNIPPET = """
import time
t0 = time.perf_counter()
from w2l_mission.scenario import builtin_scenario
from w2l_mission.params import default_params
from w2l_mission.sim.run import run_once
scenario = builtin_scenario({mission!r})
t1 = time.perf_counter()
whole = default_params("cc-pomcp").with_changes(budget_allocation="whole")   # a first decision needs no reference
run_once(scenario.grid.classes, scenario.path, scenario.direction, planner="cc-pomcp", params=whole, seed=0,
         max_steps=1)
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def startup(mission: str, cache_dir: str) -> tuple[float, float, float]:
    """(import + scenario s, first run step s, process wall s) in a fresh interpreter."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir, "PYTHONPATH": str(ROOT)}
    began = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", STARTUP_SNIPPET.format(mission=mission)], env=env,
                         capture_output=True, text=True, check=True, cwd=ROOT)
    wall = time.perf_counter() - began
    load, first = (float(x) for x in out.stdout.split())
    return load, first, wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", default="training")
    parser.add_argument("--runs", type=int, default=4, help="whole runs per planner (default 4)")
    parser.add_argument("--skip-startup", action="store_true", help="skip the fresh-process start-up timing")
    args = parser.parse_args()

    from w2l_mission.scenario import builtin_scenario
    from w2l_mission.sim.configs import scenario_params
    from w2l_mission.plan.allocation import run_planner

    scenario = builtin_scenario(args.mission)
    path = scenario.path
    configs = ("pomcp", "cc-pomcp", "cc-pomcp-paper")
    # warm up: compile (or load) everything before timing
    for name in configs:
        config, params = scenario_params(scenario, name)
        run_planner(scenario, config.planner, params, seed=0, max_steps=2)
    floor = generative_floor(scenario)

    print(f"w2l-mission planner benchmark: {scenario.name}, {scenario.grid.height}x{scenario.grid.width} grid, "
          f"path {len(path)} cells; {cpu_name()}, Python {platform.python_version()}")
    print(f"generative floor (2000 x 8 model steps, no tree): {floor:.3f} ms")
    header = (f"{'planner':<15} {'decisions':>9} {'median ms':>10} {'x floor':>7} {'p10 ms':>8} {'p90 ms':>8} "
              f"{'max ms':>8} {'sims/s':>10} {'run s':>7}  outcomes")
    print(header)
    print("-" * len(header))
    for name in configs:
        config, params = scenario_params(scenario, name)
        times, run_walls, outcomes = [], [], []
        seed = 0
        while seed < args.runs or len(times) < 50:
            began = time.perf_counter()
            rec = run_planner(scenario, config.planner, params, seed=seed)
            run_walls.append(time.perf_counter() - began)
            times.extend(rec.planning_time_s)
            outcomes.append(rec.outcome[0])
            seed += 1
        t = np.array(times) * 1000
        median = float(np.median(t))
        print(f"{name:<15} {len(t):>9} {median:>10.2f} {median / floor:>7.1f} {np.percentile(t, 10):>8.2f} "
              f"{np.percentile(t, 90):>8.2f} {t.max():>8.2f} {params.search.simulations / (median / 1000):>10,.0f} "
              f"{statistics.median(run_walls):>7.2f}  {''.join(outcomes)} (g=goal f=failed t=timeout)")
    print("parameters: each configuration's (docs/DESIGN.md, \"The planners\"); decision time = root particles + "
          "search + policy, as in a run")

    if not args.skip_startup:
        with tempfile.TemporaryDirectory(prefix="w2l-numba-cold-") as cache:
            cold = startup(args.mission, cache)
            warm = startup(args.mission, cache)
        print(f"{'start-up (fresh process)':<26} {'import+scenario s':>18} {'first decision s':>17} {'process s':>10}")
        print(f"{'cold (empty numba cache)':<26} {cold[0]:>18.2f} {cold[1]:>17.2f} {cold[2]:>10.2f}")
        print(f"{'warm (cache filled)':<26} {warm[0]:>18.2f} {warm[1]:>17.2f} {warm[2]:>10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
