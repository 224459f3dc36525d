"""The study's metrics (docs/DESIGN.md, "Metrics"), per environment and planner configuration, from the results file's
lines.

Each line of `results.jsonl` is one run's summary (see `study.record_summary`); the metrics are pure
functions of those lines, sorted first, so a study computed in any order, resumed or run on a cluster gives
the same table. Decision times are the only values that differ from one execution to the next: they are
kept in their own columns (`TIMING_COLUMNS`) so that a comparison of two studies can leave them out.

Definitions:
- success = reached the goal; failure = a physical failure, split by cause (grounding, left the map,
  surfaced in a no-surface zone); timeout = neither within the step limit. Rates are fractions of runs,
  with a Wilson 95 % interval for the failure rate (100 runs give about +-6 points near 20 %).
- localizations per run and cumulative collision percentage: mean and sample standard deviation (ddof = 1)
  over runs; the collision percentage is compared with the 10 % threshold (c_hat = 0.10) by its mean and by
  the fraction of runs above it.
- decision time: median and 90th percentile over every decision of every run of the cell (pooled).
"""

from __future__ import annotations

import csv
import io
import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from w2l_mission.constants import THRESHOLD_PCT

CAUSES = ("grounding", "left-map", "no-surface")

TIMING_COLUMNS = ("decision_ms_median", "decision_ms_p90", "run_wall_s_mean")


@dataclass
class CellMetrics:
    """The metrics of one (environment, configuration) cell."""

    env: str
    config: str
    planner: str
    runs: int
    success_rate: float
    failure_rate: float
    failure_ci95_lo: float
    failure_ci95_hi: float
    grounding_rate: float
    left_map_rate: float
    no_surface_rate: float
    timeout_rate: float
    localizations_mean: float
    localizations_std: float
    collision_pct_mean: float
    collision_pct_std: float
    collision_over_threshold_rate: float     # fraction of runs whose cumulative collision % > threshold
    return_mean: float
    return_std: float
    steps_mean: float
    steps_std: float
    deprived_runs: int                       # runs in which every particle failed at least once
    decision_ms_median: float
    decision_ms_p90: float
    run_wall_s_mean: float
    localize_cells: Counter = field(default_factory=Counter, repr=False)   # (row, col) -> surfacings

    @property
    def over_threshold(self) -> bool:
        return self.collision_pct_mean > THRESHOLD_PCT

    def row(self) -> dict:
        out = asdict(self)
        out.pop("localize_cells")
        return out


COLUMNS = tuple(k for k in CellMetrics.__dataclass_fields__ if k != "localize_cells")


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return math.nan, math.nan
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else 0.0


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (well-behaved at 0 and n, unlike the normal one)."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # At k = 0 (k = n) the lower (upper) bound is exactly 0 (1); computed, it is off by a rounding error.
    return (0.0 if k == 0 else max(0.0, centre - half)), (1.0 if k == n else min(1.0, centre + half))


def cell_metrics(env: str, config: str, lines: Sequence[dict]) -> CellMetrics:
    """Metrics of one cell from its runs' summary lines (any order)."""
    lines = sorted(lines, key=lambda line: line["run"])
    n = len(lines)
    outcomes = Counter(line["outcome"] for line in lines)
    causes = Counter(line["failure_cause"] for line in lines if line["outcome"] == "failed")
    failed = outcomes["failed"]
    lo, hi = wilson_interval(failed, n)
    loc_mean, loc_std = _mean_std([line["localizations"] for line in lines])
    col_mean, col_std = _mean_std([line["cumulative_collision_pct"] for line in lines])
    ret_mean, ret_std = _mean_std([line["total_return"] for line in lines])
    steps_mean, steps_std = _mean_std([line["steps"] for line in lines])
    times = np.concatenate([np.asarray(line["planning_ms"], dtype=float) for line in lines]) if n else np.zeros(0)
    cells = Counter()
    for line in lines:
        cells.update((int(r), int(c)) for r, c in line["localize_cells"])
    rate = (lambda k: k / n) if n else (lambda k: math.nan)
    return CellMetrics(
        env=env, config=config, planner=lines[0]["planner"] if lines else "", runs=n,
        success_rate=rate(outcomes["goal"]), failure_rate=rate(failed), failure_ci95_lo=lo, failure_ci95_hi=hi,
        grounding_rate=rate(causes["grounding"]), left_map_rate=rate(causes["left-map"]),
        no_surface_rate=rate(causes["no-surface"]), timeout_rate=rate(outcomes["timeout"]),
        localizations_mean=loc_mean, localizations_std=loc_std,
        collision_pct_mean=col_mean, collision_pct_std=col_std,
        collision_over_threshold_rate=rate(sum(line["cumulative_collision_pct"] > THRESHOLD_PCT for line in lines)),
        return_mean=ret_mean, return_std=ret_std, steps_mean=steps_mean, steps_std=steps_std,
        deprived_runs=sum(1 for line in lines if line["deprived_steps"] > 0),
        decision_ms_median=float(np.median(times)) if times.size else math.nan,
        decision_ms_p90=float(np.percentile(times, 90)) if times.size else math.nan,
        run_wall_s_mean=float(np.mean([line["wall_s"] for line in lines])) if n else math.nan,
        localize_cells=cells,
    )


def compute_metrics(lines: Iterable[dict], envs: Sequence[str], configs: Sequence[str]) -> list[CellMetrics]:
    """One `CellMetrics` per (env, config), in the study's order (environments outer)."""
    groups: dict[tuple[str, str], list[dict]] = {(e, c): [] for e in envs for c in configs}
    for line in lines:
        key = (line["env"], line["config"])
        if key in groups:
            groups[key].append(line)
    return [cell_metrics(e, c, groups[(e, c)]) for e in envs for c in configs]


def _fmt(value) -> str:
    if isinstance(value, float):
        # Full precision (repr round-trips): the CSV is for further analysis; summary.md is for reading.
        return "" if math.isnan(value) else repr(value)
    return str(value)


def summary_csv(metrics: Sequence[CellMetrics]) -> str:
    """The summary table as CSV text: one row per cell, the columns of `COLUMNS`."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS)
    for m in metrics:
        row = m.row()
        writer.writerow([_fmt(row[c]) for c in COLUMNS])
    return buffer.getvalue()


def localizations_csv(metrics: Sequence[CellMetrics]) -> str:
    """Where each configuration surfaced: env, config, row, col, count (sorted by cell)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(("env", "config", "row", "col", "count"))
    for m in metrics:
        for (r, c), k in sorted(m.localize_cells.items()):
            writer.writerow((m.env, m.config, r, c, k))
    return buffer.getvalue()


def _pct(x: float) -> str:
    return "–" if math.isnan(x) else f"{100 * x:.0f}"


def _ms(x: float) -> str:
    return "–" if math.isnan(x) else (f"{x:.3f}" if x < 0.1 else f"{x:.2f}")


def summary_markdown_table(metrics: Sequence[CellMetrics]) -> str:
    """A Markdown table of the headline metrics (rates in %)."""
    head = ("| env | planner | runs | success % | failure % [95 % CI] | grounding % | left map % | no-surface % "
            f"| timeout % | localizations | cum. collision % | runs > {THRESHOLD_PCT:g} % | return | steps "
            "| decision ms "
            "median / p90 |")
    rule = "|" + "---|" * (head.count("|") - 1)
    rows = [head, rule]
    for m in metrics:
        flag = " **>**" if m.over_threshold else ""
        rows.append(
            f"| {m.env} | {m.config} | {m.runs} | {_pct(m.success_rate)} | {_pct(m.failure_rate)} "
            f"[{_pct(m.failure_ci95_lo)}, {_pct(m.failure_ci95_hi)}] | {_pct(m.grounding_rate)} | "
            f"{_pct(m.left_map_rate)} | {_pct(m.no_surface_rate)} | {_pct(m.timeout_rate)} | "
            f"{m.localizations_mean:.1f} ± {m.localizations_std:.1f} | "
            f"{m.collision_pct_mean:.1f} ± {m.collision_pct_std:.1f}{flag} | {_pct(m.collision_over_threshold_rate)} % | "
            f"{m.return_mean:.1f} ± {m.return_std:.1f} | {m.steps_mean:.1f} ± {m.steps_std:.1f} | "
            f"{_ms(m.decision_ms_median)} / {_ms(m.decision_ms_p90)} |")
    return "\n".join(rows) + "\n"


__all__ = ["CAUSES", "THRESHOLD_PCT", "TIMING_COLUMNS", "COLUMNS", "CellMetrics", "cell_metrics",
           "compute_metrics", "summary_csv", "localizations_csv", "summary_markdown_table", "wilson_interval"]
