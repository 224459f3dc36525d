"""What a study found: its `StudyResult`, and summary.csv, summary.md, localizations.csv and the figures,
derived from results.jsonl and rewritten, as one set, when every run is done."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from w2l_mission.constants import THRESHOLD_PCT
from w2l_mission.outputs import OutputSet, write_text_atomic
from w2l_mission.sim import metrics as met
from w2l_mission.study.spec import SCHEDULE_CONFIGS, StudySpec, replay_command, study_config
from w2l_mission.study.store import FIGURES_DIR, SUMMARY_FILES, own_figure_files


@dataclass
class StudyResult:
    outdir: Path
    spec: StudySpec
    lines: list[dict]
    metrics: list[met.CellMetrics]
    executed: int              # runs executed in this session
    resumed: int               # runs found in the results file
    wall_s: float              # this session
    total_wall_s: float        # every session of this study
    figures: list[Path] = field(default_factory=list)
    sessions: list[dict] = field(default_factory=list)   # from study.json: wall_s, executed, executor


def mean_interval(values) -> tuple[float, float, float]:
    """The mean of `values` and its 95 % Student t interval (the mean itself for fewer than two values)."""
    from scipy import stats

    a = np.asarray(values, dtype=float)
    mean = float(a.mean()) if a.size else math.nan
    if a.size < 2:
        return mean, mean, mean
    half = float(stats.t.ppf(0.975, a.size - 1)) * float(a.std(ddof=1)) / math.sqrt(a.size)
    return mean, mean - half, mean + half


def interval_rows(result: StudyResult) -> list[dict]:
    """Per cell, in the study's order: the fixes a run (mean, 95 % t interval) and the failure rate (95 %
    Wilson interval), what study.json's `intervals` and the printed table give."""
    rows = []
    for m in result.metrics:
        lines = [line for line in result.lines if line["env"] == m.env and line["config"] == m.config]
        fixes, lo, hi = mean_interval([line["localizations"] for line in lines])
        failed = sum(line["outcome"] == "failed" for line in lines)
        f_lo, f_hi = met.wilson_interval(failed, len(lines))
        rows.append({"env": m.env, "config": m.config, "runs": len(lines), "fixes_mean": fixes,
                     "fixes_ci95": [lo, hi], "failures": failed,
                     "failure_rate": failed / len(lines) if lines else math.nan, "failure_ci95": [f_lo, f_hi]})
    return rows


def interval_table(rows: list[dict]) -> str:
    """The intervals as a Markdown table."""
    out = ["| env | planner | runs | fixes a run [95 % CI, t] | failure % [95 % CI, Wilson] |", "|---|---|---|---|---|"]
    for r in rows:
        (lo, hi), (f_lo, f_hi) = r["fixes_ci95"], r["failure_ci95"]
        out.append(f"| {r['env']} | {r['config']} | {r['runs']} | {r['fixes_mean']:.2f} [{lo:.2f}, {hi:.2f}] | "
                   f"{100 * r['failure_rate']:.1f} [{100 * f_lo:.1f}, {100 * f_hi:.1f}] |")
    return "\n".join(out) + "\n"


def _duration(seconds: float) -> str:
    return f"{seconds:.1f} s" if seconds < 120 else f"{seconds / 60:.1f} min ({seconds:.0f} s)"


def summary_markdown(result: StudyResult, command: str | None = None) -> str:
    spec = result.spec
    lines = ["# Study summary", ""]
    if command:
        lines += ["Command:", "", f"    {command}", ""]
    lines += [f"- environments: {', '.join(spec.envs)}",
              "- planner configurations: " + "; ".join(f"`{c}` ({study_config(c).description})" for c in spec.configs),
              f"- runs per cell: {spec.runs}; study seed: {spec.seed}"]
    overrides = {k: v for k, v in (("simulations", spec.simulations), ("particles", spec.particles)) if v is not None}
    lines.append(f"- overrides: {', '.join(f'{k} = {v}' for k, v in overrides.items())}" if overrides
                 else "- parameters: each mission's (the defaults of docs/DESIGN.md, \"The planners\"; "
                      "cc-pomcp-paper the paper's)")
    sessions = result.sessions
    lines.append(f"- wall time of the runs: {_duration(result.total_wall_s)}"
                 + (f" on {sessions[0]['executor']}" if len(sessions) == 1 else
                    f" over {len(sessions)} sessions (" + ", ".join(f"{_duration(s['wall_s'])} for {s['executed']} runs"
                                                            for s in sessions) + ")"))
    lines += ["", f"Rates in % of runs; ± is one standard deviation over runs; **>** marks a mean cumulative "
              f"collision percentage above the {THRESHOLD_PCT:g} % threshold; 'runs > {THRESHOLD_PCT:g} %' is the "
              "share of runs above it. Decision time: median / 90th percentile over every decision (ms).", "",
              met.summary_markdown_table(result.metrics), "",
              "Fixes a run and the failure rate with their 95 % intervals (also in study.json, `intervals`):", "",
              interval_table(interval_rows(result)), "",
              "Files: `summary.csv` (every metric), `localizations.csv` (surfacings per cell), "
              "`results.jsonl` (one line per run), `figures/`.", "",
              "## Replaying a run", "",
              "Every run's seed is in `results.jsonl`; this replays one on its own and gives the same record:", ""]
    runnable = [line for line in result.lines if line["config"] not in SCHEDULE_CONFIGS]
    example = (runnable or result.lines or [None])[0]
    if example is not None:
        lines += [f"    {replay_command(example, spec, result.outdir)}", "",
                  f"(env {example['env']}, configuration {example['config']}, run {example['run']}: "
                  f"{example['outcome']} after {example['steps']} steps.)"]
    return "\n".join(lines) + "\n"


def write_summary(result: StudyResult, command: str | None = None, folder: Path | None = None) -> None:
    folder = result.outdir if folder is None else folder
    write_text_atomic(folder / "summary.csv", met.summary_csv(result.metrics))
    write_text_atomic(folder / "localizations.csv", met.localizations_csv(result.metrics))
    write_text_atomic(folder / "summary.md", summary_markdown(result, command))


def write_outputs(result: StudyResult, scenarios: dict, *, figures: bool, command: str | None = None) -> None:
    """The summary and (with `figures`) the figures into the study folder, as one set: written in a staging
    folder and moved in together, so the folder never holds a new summary beside the previous figures."""
    outdir = result.outdir
    own = SUMMARY_FILES + (own_figure_files() if figures else ())
    with OutputSet(outdir, force=True, own=own) as folder:
        write_summary(result, command=command, folder=folder)
        if figures:
            from w2l_mission.sim.figures import write_figures

            written = write_figures(result.metrics, scenarios, folder / FIGURES_DIR)
    if figures:
        result.figures = [outdir / path.relative_to(folder) for path in written]
