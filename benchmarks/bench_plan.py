"""Wall time of `w2l plan` on the bundled St. Thomas mission, as a user sees it: a fresh process each time,
first with an empty numba cache (everything compiles), then with the cache filled.

    python benchmarks/bench_plan.py [--repeat 3]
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

from _common import cpu_name  # benchmarks/ is on sys.path when run as a script


def _plan(cache_dir: str, out: Path) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    began = time.perf_counter()
    subprocess.run([sys.executable, "-m", "w2l_mission", "plan", "stt", "-o", str(out), "--force", "--quiet"],
                   check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - began


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="warm runs to time (default 3)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cache, out = os.path.join(tmp, "numba-cache"), Path(tmp) / "out"
        cold = _plan(cache, out)
        warm = [_plan(cache, out) for _ in range(args.repeat)]
    print(f"w2l plan stt (1,000 Monte-Carlo runs, paper parameters, review.rrd); {cpu_name()}, Python {platform.python_version()}")
    print(f"{'run':<34}{'wall s':>10}")
    print("-" * 44)
    print(f"{'first (empty numba cache)':<34}{cold:>10.2f}")
    print(f"{'warm, median of ' + str(len(warm)):<34}{statistics.median(warm):>10.2f}")
    print(f"{'warm, min / max':<34}{min(warm):>5.2f} / {max(warm):.2f}")


if __name__ == "__main__":
    main()
