"""Wall time of `w2l plan` on the bundled St. Thomas mission, as a user sees it: a fresh process each time,
first with an empty numba cache (everything compiles), then with the cache filled; with report.json's
`total_s` (the job from the mission read to the report, without Python's start and the imports).

    python benchmarks/bench_plan.py [--repeat 3] [--mission missions/stt.toml] [--rerun none]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import cpu_name  # benchmarks/ is on sys.path when run as a script


def _plan(cache_dir: str, out: Path, mission: str, rerun: str) -> tuple[float, float]:
    """(wall seconds, report.json total_s) of one `w2l plan` in a fresh process."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    began = time.perf_counter()
    subprocess.run([sys.executable, "-m", "w2l_mission", "plan", mission, "-o", str(out), "--force", "--quiet",
                    "--rerun", rerun], check=True, env=env, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - began
    return wall, json.loads((out / "report.json").read_text())["timings"]["stages_s"]["total_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="warm runs to time (default 3)")
    parser.add_argument("--mission", default="stt", help="a bundled mission's name or a mission file (default stt)")
    parser.add_argument("--rerun", default="save", help="w2l plan's --rerun (default save: review.rrd written)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cache, out = os.path.join(tmp, "numba-cache"), Path(tmp) / "out"
        cold = _plan(cache, out, args.mission, args.rerun)
        warm = [_plan(cache, out, args.mission, args.rerun) for _ in range(args.repeat)]
    print(f"w2l plan {args.mission} --rerun {args.rerun} (1,000 Monte-Carlo runs); {cpu_name()}, "
          f"Python {platform.python_version()}")
    print(f"{'run':<34}{'wall s':>10}{'total_s':>10}")
    print("-" * 54)
    print(f"{'first (empty numba cache)':<34}{cold[0]:>10.2f}{cold[1]:>10.2f}")
    for name, pick in (("warm, median of " + str(len(warm)), statistics.median), ("warm, min", min), ("warm, max", max)):
        print(f"{name:<34}{pick(w for w, _ in warm):>10.2f}{pick(t for _, t in warm):>10.2f}")


if __name__ == "__main__":
    main()
