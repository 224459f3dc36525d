"""Time of the optimal fixed schedule (docs/DESIGN.md, "The optimal fixed schedule") on St. Thomas, warm, and
(with --maps) the issue-10 table: per map, the budget-tight CC-POMCP schedule and the optimum, both certified.

    python benchmarks/bench_optimal.py [--repeat 3] [--maps]

Warm: the compiled code is loaded (one untimed call first), the scenario and the model are built; what is timed
is `find_optimum` as `w2l plan` calls it (1,000 executions to start each certification, at most 64,000; 2,000
executions per leg pass), split into the leg passes, the DP, and the refinement plus certification.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

from _common import cpu_name  # benchmarks/ is on sys.path when run as a script

from w2l_mission.params import paper_params
from w2l_mission.plan.optimal import DEFAULT_MAX_RUNS, find_optimum, leg_risks, optimal_schedules
from w2l_mission.plan.pipeline import RISK_STREAM, derived_seed, make_plan
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.scenario import builtin_scenario
from w2l_mission.sim.run import default_max_steps

# What the study's reproduction measured for online CC-POMCP at the paper's parameters (docs/RESULTS.md, 100
# runs each, paper-grid model): localizations per run and failure rate. The paper gives these only as figures.
STUDY_CC_POMCP = {"stt": (6.5, 0.06), "training": (8.3, 0.02), "tunnel": (6.5, 0.05), "training-nolanes": (4.4, 0.00)}


def _time_optimum(name: str, repeat: int) -> None:
    scenario = builtin_scenario(name)
    params = paper_params("cc-pomcp")
    auv = build_auv_model(scenario, params)
    n = auv.n_points
    steps = default_max_steps(n, scenario.model)
    seed = derived_seed(0, RISK_STREAM)
    kwargs = dict(runs=1000, max_runs=DEFAULT_MAX_RUNS, seed=seed, max_steps=steps)
    optimum = find_optimum(scenario, auv, n, params.search.c_hat, **kwargs)   # warm-up: loads the compiled code
    rows = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        legs = leg_risks(scenario, auv, n, runs=2000, seed=seed, max_steps=steps)
        t1 = time.perf_counter()
        optimal_schedules(legs)
        t2 = time.perf_counter()
        optimum = find_optimum(scenario, auv, n, params.search.c_hat, **kwargs)
        t3 = time.perf_counter()
        rows.append((t1 - t0, t2 - t1, t3 - t2))
    print(f"optimal fixed schedule, {name} ({auv.kind}, {n} decision points, {len(legs.candidates)} fix candidates); "
          f"{cpu_name()}, Python {platform.python_version()}, {repeat} warm runs, median")
    print(f"{'part':<46}{'s':>8}")
    print("-" * 54)
    for label, column in (("leg passes (2,000 executions per start)", 0), ("DP over (decision point, fixes)", 1),
                          ("find_optimum: all of it, as w2l plan calls it", 2)):
        print(f"{label:<46}{statistics.median(r[column] for r in rows):>8.3f}")
    cert = optimum.certified
    print(f"optimum: {optimum.fixes} fixes at {optimum.schedule}, P = {100 * cert.risk.p_fail:.2f} % "
          f"[{100 * cert.risk.p_fail_ci95[0]:.2f}, {100 * cert.risk.p_fail_ci95[1]:.2f}] ({cert.verdict}, "
          f"{cert.risk.runs} executions); tried {[(t['fixes'], t['verdict']) for t in optimum.tried]}")


def _maps() -> None:
    print("\nper map, w2l plan's pipeline (seed 0, 1,000 executions doubled to decide, paper parameters, c_hat 10 %)")
    print(f"{'map':<18}{'model':<12}{'CC-POMCP planned':>18}{'exported fixes, P %':>24}{'optimum fixes, P %':>24}"
          f"{'study CC-POMCP (online)':>26}")
    print("-" * 122)
    for name in ("stt", "training", "tunnel", "training-nolanes"):
        scenario = builtin_scenario(name)
        result = make_plan(scenario, seed=0, runs=1000, keep_particles=False)
        risk = result.chosen.risk
        o = result.optimum
        opt = (f"{o.fixes}, {100 * o.certified.risk.p_fail:.2f} [{100 * o.certified.risk.p_fail_ci95[1]:.2f}]"
               if o.schedule is not None else "none")
        loc, fail = STUDY_CC_POMCP[name]
        print(f"{name:<18}{result.auv.kind:<12}{len(result.repair.get('planned', result.schedule)):>18}"
              f"{f'{len(result.schedule)}, {100 * risk.p_fail:.2f} [{100 * risk.p_fail_ci95[1]:.2f}]':>24}"
              f"{opt:>24}{f'{loc:.1f}, {100 * fail:.0f}':>26}")
    print("P % [upper end of the 95 % interval]; study CC-POMCP: localizations per run and failure % of the paper's "
          "online planner (docs/RESULTS.md; stt there is the paper-grid stt-paper)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="warm runs to time (default 3)")
    parser.add_argument("--maps", action="store_true", help="also the table over the four maps (minutes)")
    args = parser.parse_args()
    _time_optimum("stt", args.repeat)
    if args.maps:
        _maps()


if __name__ == "__main__":
    main()
