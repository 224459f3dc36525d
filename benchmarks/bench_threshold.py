"""Does CC-POMCP keep the cumulative collision percentage under its threshold? (docs/THRESHOLD.md)

    python benchmarks/bench_threshold.py [--seeds 100] [--envs training,tunnel,stt] [--workers 2]
        [--config NAME[:field=value,field=value...]] ...

Runs `--seeds` seeds (0..N-1) of every configuration in every environment in parallel processes and prints
one row per (environment, configuration): physical failure rate, mean and std of the cumulative collision
percentage (100 x the sum over a run of the belief's failed-particle fraction, docs/DESIGN.md, "Metrics"), the share of
runs over the 10 % threshold, mean localizations, mean steps, mean decision time (ms). A configuration is a name
of `w2l_mission.sim.configs.CONFIGS` (`cc-pomcp`, `cc-pomcp-paper`, `pomcp`, ...), or
`LABEL[@BASE]:field=value,...`: the registry entry BASE (the product's CC-POMCP when BASE is not one)
with PlannerParams overrides, shown as LABEL, e.g. `hi-sims:simulations=10000` or
`paper-d16@cc-pomcp-paper:depth=16`. The columns `mix %` (decisions whose root policy mixed) and `lam max`
(the median over runs of the largest lambda) show the constraint at work. `--per-step ENV` instead prints
where along the path the particle failures accumulate (mean failed fraction per path index, and the budget and
lambda the planner saw).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

THRESHOLD_PCT = 10.0
_SCENARIOS = {}


def _scenario(env):
    from w2l_mission.scenario import builtin_scenario

    if env not in _SCENARIOS:
        _SCENARIOS[env] = builtin_scenario(env)
    return _SCENARIOS[env]


def _coerce(name, text):
    from w2l_mission.params import FIELD_TYPES

    kind = FIELD_TYPES[name]
    if kind == "int":
        return int(text)
    if kind == "str":
        return text
    if kind == "bool":
        if text.lower() not in ("1", "0", "true", "false", "yes", "no"):
            raise ValueError(f"{name}: expected a boolean, got {text!r}")
        return text.lower() in ("1", "true", "yes")
    return float(text)


def parse_config(spec: str):
    """'NAME[:k=v,...]' -> (label, base planner, PlannerParams)."""
    from w2l_mission.params import default_params

    name, _, rest = spec.partition(":")
    label, _, base = name.partition("@")
    name = base or label
    params, planner = None, None
    try:
        from w2l_mission.sim.configs import CONFIGS

        if name in CONFIGS:
            config = CONFIGS[name]
            planner, params = config.planner, config.params()
    except ImportError:
        pass
    if params is None:
        planner = name if name in ("cc-pomcp", "pomcp") else "cc-pomcp"
        params = default_params(planner)
    changes = {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        changes[key.strip()] = _coerce(key.strip(), value.strip())
    return label, planner, params.with_changes(**changes)


def _one(job):
    env, label, planner, params, seed, per_step = job
    from w2l_mission.plan.allocation import run_planner

    sc = _scenario(env)
    t0 = time.perf_counter()
    rec = run_planner(sc, planner, params, seed=seed)
    wall = time.perf_counter() - t0
    out = dict(env=env, label=label, seed=seed, failed=rec.outcome == "failed", timeout=rec.outcome == "timeout",
               ccp=rec.cumulative_collision_pct, loc=rec.localizations, steps=rec.steps,
               ms=1000 * float(np.mean(rec.planning_time_s)), wall=wall,
               mix=float(np.mean([0.0 < p < 1.0 for p in rec.p_lo])), lam=float(np.max(rec.lam)))
    if per_step:
        # index every step by the path waypoint nearest the dead-reckoned cell before it
        path = np.asarray(sc.path)
        idx = [int(np.argmin(np.abs(path - rec.dr_cells[t]).sum(axis=1))) for t in range(rec.steps)]
        out.update(idx=idx, frac=list(rec.failed_fraction), c_hat=list(rec.c_hat), lams=list(rec.lam),
                   actions=list(rec.actions))
    return out


def run_jobs(jobs, workers):
    if workers <= 1:
        return [_one(j) for j in jobs]
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(_one, jobs, chunksize=max(1, len(jobs) // (8 * workers))))


def table(results, envs, labels):
    head = (f"{'env':<17} {'config':<16} {'runs':>4} {'fail':>5} {'ccp mean':>8} {'ccp std':>7} {'>10%':>5} "
            f"{'loc':>5} {'steps':>5} {'mix %':>5} {'lam max':>8} {'ms/dec':>6}")
    lines = [head, "-" * len(head)]
    for env in envs:
        for label in labels:
            rows = [r for r in results if r["env"] == env and r["label"] == label]
            if not rows:
                continue
            ccp = np.array([r["ccp"] for r in rows])
            lines.append(
                f"{env:<17} {label:<16} {len(rows):>4} {np.mean([r['failed'] for r in rows]):>5.2f} "
                f"{ccp.mean():>8.2f} {ccp.std():>7.2f} {np.mean(ccp > THRESHOLD_PCT):>5.2f} "
                f"{np.mean([r['loc'] for r in rows]):>5.1f} {np.mean([r['steps'] for r in rows]):>5.1f} "
                f"{100 * np.mean([r['mix'] for r in rows]):>5.1f} {np.median([r['lam'] for r in rows]):>8.1f} "
                f"{np.mean([r['ms'] for r in rows]):>6.2f}")
    return "\n".join(lines)


def per_step_table(results, env):
    sc = _scenario(env)
    n_path = len(sc.path)
    lines = []
    for label in dict.fromkeys(r["label"] for r in results):
        rows = [r for r in results if r["label"] == label]
        frac = np.zeros(n_path)
        locs = np.zeros(n_path)
        chat = [[] for _ in range(n_path)]
        lam = [[] for _ in range(n_path)]
        for r in rows:
            for t, i in enumerate(r["idx"]):
                frac[i] += r["frac"][t]
                locs[i] += r["actions"][t] == "localize"
                chat[i].append(r["c_hat"][t])
                lam[i].append(r["lams"][t])
        frac *= 100.0 / len(rows)
        lines.append(f"{env} / {label}: per path index (cell, class), mean failed % there, cumulative %, "
                     f"localizations per run there, mean budget c_hat and lambda seen there")
        cum = 0.0
        for i in range(n_path):
            cum += frac[i]
            r_, c_ = sc.path[i]
            cls = int(sc.grid.classes[r_, c_])
            lines.append(f"  {i:>3} ({r_:>3},{c_:>3}) cls={cls} fail%={frac[i]:6.2f} cum%={cum:6.2f} "
                         f"loc={locs[i] / len(rows):5.2f} c_hat={np.mean(chat[i]) if chat[i] else float('nan'):7.3f} "
                         f"lam={np.mean(lam[i]) if lam[i] else float('nan'):6.2f}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--envs", default="training,tunnel,stt")
    ap.add_argument("--config", action="append", default=None)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--per-step", action="store_true", help="also print where failures accumulate")
    args = ap.parse_args(argv)
    envs = [e for e in args.envs.split(",") if e]
    configs = [parse_config(s) for s in (args.config or ["cc-pomcp"])]
    jobs = [(env, label, planner, params, seed, args.per_step)
            for env in envs for (label, planner, params) in configs
            for seed in range(args.first_seed, args.first_seed + args.seeds)]
    for label, planner, params in configs:
        changed = {f.name: getattr(params, f.name) for f in fields(params)}
        print(f"# {label}: {planner} {changed}")
    t0 = time.perf_counter()
    results = run_jobs(jobs, args.workers)
    print(table(results, envs, [c[0] for c in configs]))
    print(f"# {len(jobs)} runs, {time.perf_counter() - t0:.1f} s wall, {args.workers} workers")
    if args.per_step:
        for env in envs:
            print(per_step_table([r for r in results if r["env"] == env], env))


if __name__ == "__main__":
    main()
