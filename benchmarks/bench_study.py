"""Study benchmark: runs per second per planner and environment, and the whole study's wall time.

    python benchmarks/bench_study.py [--runs 20] [--jobs N] [--envs ...] [--planners ...] [--simulations S]

Runs a study (paper parameters unless --simulations/--particles) into a temporary folder and prints:
- per (environment, planner): runs, mean seconds per run in one worker (the run's own wall time, from the
  results file), the single-worker throughput 1 / that, and the median decision time;
- the study's wall time, the aggregate throughput (all runs / wall time) over --jobs workers, and the time
  before the first run finished (pool start-up: spawning workers, loading the numba cache, the scenarios).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from _common import cpu_name  # noqa: E402  (benchmarks/ is on sys.path when run as a script)

from w2l_mission.study import DEFAULT_CONFIGS, DEFAULT_ENVS, StudyOptions, default_jobs, make_spec, run_study  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=default_jobs())
    parser.add_argument("--envs", nargs="+", default=list(DEFAULT_ENVS))
    parser.add_argument("--planners", nargs="+", default=list(DEFAULT_CONFIGS))
    parser.add_argument("--simulations", type=int, default=None)
    parser.add_argument("--particles", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    spec = make_spec(args.envs, args.planners, args.runs, args.seed, args.simulations, args.particles)
    first = []
    with tempfile.TemporaryDirectory(prefix="bench_study_") as tmp:
        outdir = Path(tmp) / "study"
        began = time.perf_counter()
        # The first finished run is observed through the results file's growth: a small thread polls it.
        import threading

        stop = threading.Event()

        def watch():
            path = outdir / "results.jsonl"
            while not stop.is_set():
                if path.exists() and path.stat().st_size > 0:
                    first.append(time.perf_counter() - began)
                    return
                time.sleep(0.01)

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        result = run_study(spec, outdir, StudyOptions(jobs=args.jobs, progress=False, figures=False, log=lambda _: None))
        wall = time.perf_counter() - began
        stop.set()
        lines = [json.loads(x) for x in (outdir / "results.jsonl").read_text().splitlines()]

    print(f"CPU: {cpu_name()} ({os.cpu_count()} logical cores); jobs {args.jobs}; runs per cell {args.runs}; "
          f"simulations {args.simulations or 'paper'}; particles {args.particles or 'paper'}")
    print()
    print(f"{'env':18s} {'planner':10s} {'runs':>5s} {'s/run':>8s} {'runs/s/worker':>14s} {'decision ms':>12s}")
    for env in spec.envs:
        for config in spec.configs:
            mine = [x for x in lines if x["env"] == env and x["config"] == config]
            per_run = statistics.fmean(x["wall_s"] for x in mine)
            decisions = [t for x in mine for t in x["planning_ms"]]
            print(f"{env:18s} {config:10s} {len(mine):5d} {per_run:8.3f} {1 / per_run:14.1f} "
                  f"{statistics.median(decisions):12.3f}")
    print()
    total = len(lines)
    print(f"study: {total} runs in {wall:.1f} s wall ({total / wall:.1f} runs/s over {args.jobs} workers); "
          f"runs only (without summary): {result.wall_s:.1f} s; first run finished after "
          f"{first[0] if first else float('nan'):.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
