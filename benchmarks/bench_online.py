"""Online CC-POMCP against the optimal fixed schedule on the same model, on real-map missions (issue 20's table).

    python benchmarks/bench_online.py [--runs 300] [--seed 2026] [--missions stt stt-chart stt-west]
                                      [--set r_fail=0.0 depth=16 ...]
                                      [--nav error_scale_range=1,4 current_mixture=0.1:0:0.5,-0.1:0:0.5 ...]
                                      [--no-online]

Per mission: the optimal fixed schedule for the budget (`w2l plan --planner optimal`: the DP's schedule refined
and certified by the full Monte-Carlo) and `runs` seeded online runs of the mission's CC-POMCP on the simulated
vehicle (`plan.pipeline.online_summary`, the runs `w2l plan --online-runs` makes, its budget allocated by that
optimum unless the parameters say otherwise: `--set r_fail=-200 budget_allocation=whole` is `cc-pomcp-priced`), and the optimal
schedule flown on the same vehicles (its surfacings include those the arrival forces, as the online runs' do)
and the re-planning baseline from it (`plan.replan`: on the posterior's legs after every fix where a fix teaches,
a scale range or a current mixture),
with 95 % intervals: the failure rate by Clopper-Pearson, the surfacings a run by the normal approximation. The
run seeds derive from --seed through the plan's own stream, so they are not the seeds any tuning used (tuning
used 10000 + i). `--no-online` leaves the online runs out (their columns "-"): the references alone.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import fields, replace

from _common import cpu_name  # benchmarks/ is on sys.path when run as a script

from w2l_mission.params import FIELD_TYPES, NavigationParams
from w2l_mission.plan.optimal import DEFAULT_MAX_RUNS, find_optimum
from w2l_mission.plan.pipeline import (
    ONLINE_STREAM, RISK_STREAM, derived_seed, mean_ci95, online_summary, seeded_runs,
)
from w2l_mission.plan.replan import ReplanPolicy
from w2l_mission.plan.schedule import clopper_pearson
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.problems.auv.policies import SchedulePolicy
from w2l_mission.scenario import builtin_scenario, load_scenario, resolve_mission
from w2l_mission.sim.configs import scenario_params
from w2l_mission.sim.run import default_max_steps
from w2l_mission.params import check_planner_params


def navigation_overrides(items) -> dict:
    """`[vehicle.navigation]` fields as FIELD=VALUE (a range as low,high; a mixture as east:north:weight,...),
    typed as NavigationParams has them."""
    types = {f.name: type(f.default) for f in fields(NavigationParams)}
    out = {}
    for item in items:
        key, _, value = item.partition("=")
        kind = types[key]
        if key == "current_mixture":   # east:north:weight,east:north:weight
            out[key] = tuple(tuple(float(v) for v in part.split(":")) for part in value.split(","))
        else:
            out[key] = tuple(float(v) for v in value.split(",")) if kind is tuple else kind(value)
    return out


def one_mission(name: str, runs: int, seed: int, overrides: dict, navigation: dict | None = None,
                online_runs: bool = True) -> dict:
    scenario = load_scenario(resolve_mission(name)) if name.endswith(".toml") else builtin_scenario(name)
    if navigation:
        scenario = replace(scenario, navigation=replace(scenario.navigation, **navigation))
    _config, params = scenario_params(scenario, "cc-pomcp")
    params = check_planner_params(params.with_changes(**overrides))
    auv = build_auv_model(scenario, params)
    max_steps = default_max_steps(auv.n_points, scenario.model)
    optimum = find_optimum(scenario, auv, auv.n_points, float(params.search.c_hat), runs=1000,
                           max_runs=DEFAULT_MAX_RUNS,
                           seed=derived_seed(seed, RISK_STREAM), max_steps=max_steps)
    t0 = time.perf_counter()
    online = (online_summary(auv, "cc-pomcp", params, runs=runs, seed=seed, max_steps=max_steps, optimum=optimum)
              if online_runs else None)
    online_s = time.perf_counter() - t0
    # the optimal schedule flown on the same vehicles: its surfacings include those the arrival forces
    first = derived_seed(seed, ONLINE_STREAM)
    flown = seeded_runs(auv, params, stream_seed=first, runs=runs, max_steps=max_steps, planner="cc-pomcp",
                        policy=lambda: SchedulePolicy(optimum.schedule))
    # and the re-planning baseline (plan.replan) from it, on the same vehicles
    replanned = seeded_runs(auv, params, stream_seed=first, runs=runs, max_steps=max_steps, planner="cc-pomcp",
                            policy=lambda: ReplanPolicy(optimum.legs, optimum.schedule, float(params.search.c_hat)))
    return {"mission": scenario.name, "c_hat": float(params.search.c_hat), "optimum": optimum, "online": online,
            "online_s": online_s, "flown": flown, "replan": replanned}


def flown_cells(records) -> str:
    """The surfacings a run and the failures of `records`, with their 95 % intervals, as two table cells."""
    mean, half = mean_ci95([r.localizations for r in records])
    failed = sum(r.outcome == "failed" for r in records)
    lo, hi = clopper_pearson(failed, len(records))
    return (f"{mean:.2f} [{mean - half:.2f}, {mean + half:.2f}] | {100 * failed / len(records):.1f} % "
            f"[{100 * lo:.1f}, {100 * hi:.1f}]")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=300)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--missions", nargs="+", default=["stt", "stt-chart", "missions/stt-west.toml"])
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                        help="CC-POMCP parameters to change (PlannerParams fields), e.g. r_fail=0.0")
    parser.add_argument("--nav", nargs="*", default=[], metavar="FIELD=VALUE",
                        help="[vehicle.navigation] fields to change, e.g. learn_from_fixes=1 error_scale_range=1,4")
    parser.add_argument("--no-online", action="store_true", help="the fixed schedule and the re-planner only")
    args = parser.parse_args()
    navigation = navigation_overrides(args.nav)
    types = FIELD_TYPES
    overrides = {}
    for item in args.set:
        key, _, value = item.partition("=")
        overrides[key] = {"float": float, "int": int, "str": str}[types[key]](value)
    print(f"CPU: {cpu_name()}; {args.runs} online runs per mission, seed {args.seed}, changed: {overrides or 'none'}, "
          f"navigation: {navigation or 'as the mission'}")
    print("| mission | c_hat | optimal fixed: planned fixes | certified P(failure) [95 %] | flown: surfacings [95 %] "
          "| flown: failures [95 %] | re-planned: surfacings [95 %] | re-planned: failures [95 %] "
          "| online CC-POMCP: surfacings [95 %] | its failures [95 %] | online - flown |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in args.missions:
        row = one_mission(name, args.runs, args.seed, overrides, navigation, online_runs=not args.no_online)
        opt, onl = row["optimum"], row["online"]
        o_risk = opt.certified.risk
        print(f"| {row['mission']} | {100 * row['c_hat']:g} % | {opt.fixes} | {100 * o_risk.p_fail:.1f} % "
              f"[{100 * o_risk.p_fail_ci95[0]:.1f}, {100 * o_risk.p_fail_ci95[1]:.1f}] | {flown_cells(row['flown'])} "
              f"| {flown_cells(row['replan'])} | {online_cells(onl, row['flown'])} |", flush=True)


def online_cells(onl, flown) -> str:
    """The online runs' surfacings and failures with their intervals, and the surfacings over the flown
    optimum's, as three table cells ("-" without online runs)."""
    if onl is None:
        return "- | - | -"
    lo, hi = onl.p_fail_ci95
    f_lo, f_hi = onl.fixes_ci95
    s_mean = mean_ci95([r.localizations for r in flown])[0]
    return (f"{onl.fixes_mean:.2f} [{f_lo:.2f}, {f_hi:.2f}] | {100 * onl.p_fail:.1f} % [{100 * lo:.1f}, "
            f"{100 * hi:.1f}] | {onl.fixes_mean - s_mean:+.2f}")


if __name__ == "__main__":
    main()
