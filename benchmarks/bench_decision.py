"""One CC-POMCP decision on St. Thomas against the generative floor, measured in the same process.

    python benchmarks/bench_decision.py [--mission stt] [--runs 2] [--repeat 3]

The mission's own CC-POMCP (`w2l plan`'s online planner: the metric model, 1000 particles, 2000 simulations,
its budget allocated by the mission's optimal fixed schedule, planned first) runs `--runs` seeded runs; a decision's time is what the run records for it (root particles + search +
policy), and the CPU time of its thread. Beside it, the generative floor of ENV-TRAINING's paper-grid model (`_common.generative_floor`: 2000 x
8 model steps, no tree). The ratio of the two is the number to compare between versions of the search, since
absolute times differ 2x between machines; `--repeat` measures both that many times, one after the other,
and prints each pair and the median ratio, so that a neighbour's load shows as spread instead of as a result.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import cpu_name, generative_floor  # noqa: E402  (benchmarks/ is on sys.path when run as a script)


def decision_times(auv, params, make_policy, runs: int, max_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Every decision's planning time over `runs` seeded online runs of `make_policy()`, in ms: the wall time
    the run records (root particles + search + policy) and the CPU time of the search's own thread, which a
    neighbour's load on a shared machine stretches less (a descheduled thread's CPU clock stops)."""
    from w2l_mission.sim.run import run_model

    cpu, wall = [], []
    for seed in range(runs):
        policy = make_policy()
        decide = policy.decide

        def timed(*args, decide=decide, **kwargs):
            began = time.thread_time()
            decision = decide(*args, **kwargs)
            cpu.append(time.thread_time() - began)
            return decision

        policy.decide = timed
        wall.extend(run_model(auv, planner="cc-pomcp", params=params, seed=seed, max_steps=max_steps,
                              policy=policy).planning_time_s)
    return np.array(wall) * 1000.0, np.array(cpu) * 1000.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", default="stt")
    parser.add_argument("--runs", type=int, default=2, help="online runs per measurement (default 2)")
    parser.add_argument("--repeat", type=int, default=3, help="measurements of decision and floor (default 3)")
    args = parser.parse_args()

    from w2l_mission.plan.allocation import allocated_planners, mission_optimum
    from w2l_mission.scenario import builtin_scenario, load_scenario, resolve_mission
    from w2l_mission.sim.configs import scenario_params
    from w2l_mission.sim.run import default_max_steps, run_model
    from w2l_mission.solver.planner import OnlinePlanner

    scenario = load_scenario(resolve_mission(args.mission))
    _config, params = scenario_params(scenario, "cc-pomcp")
    auv, optimum = mission_optimum(scenario, params, 0)     # the reference the budget is allocated by
    make_policy = (allocated_planners(auv, "cc-pomcp", params, optimum)
                   or (lambda: OnlinePlanner(auv.problem(), params)))
    max_steps = default_max_steps(auv.n_points, scenario.model)
    training = builtin_scenario("training")
    run_model(auv, planner="cc-pomcp", params=params, seed=0, max_steps=2, policy=make_policy())   # compile first

    print(f"CC-POMCP decision on {scenario.name} ({auv.kind} model, {params.belief.particles} particles, "
          f"{params.search.simulations} simulations); {cpu_name()}, Python {platform.python_version()}")
    print(f"{'measurement':<12} {'decisions':>9} {'wall ms':>8} {'cpu ms':>8} {'floor ms':>9} {'wall/floor':>10} "
          f"{'cpu/floor':>9}")
    walls, cpus = [], []
    for i in range(args.repeat):
        wall, cpu = decision_times(auv, params, make_policy, args.runs, max_steps)
        floor = generative_floor(training)
        walls.append(float(np.median(wall)) / floor)
        cpus.append(float(np.median(cpu)) / floor)
        print(f"{i + 1:<12} {len(wall):>9} {np.median(wall):>8.3f} {np.median(cpu):>8.3f} {floor:>9.3f} "
              f"{walls[-1]:>10.2f} {cpus[-1]:>9.2f}")
    print(f"median over the measurements: wall {statistics.median(walls):.2f}x, cpu {statistics.median(cpus):.2f}x "
          f"the floor (ENV-TRAINING's paper-grid model, 2000 x 8 steps, no tree)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
