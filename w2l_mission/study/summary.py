"""What a study found: its `StudyResult`, and summary.csv, summary.md, localizations.csv and the figures,
derived from results.jsonl and rewritten, as one set, when every run is done."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from w2l_mission.constants import THRESHOLD_PCT
from w2l_mission.outputs import OutputSet, write_text_atomic
from w2l_mission.sim import metrics as met
from w2l_mission.sim.configs import get_config
from w2l_mission.study.spec import StudySpec, replay_command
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


def _duration(seconds: float) -> str:
    return f"{seconds:.1f} s" if seconds < 120 else f"{seconds / 60:.1f} min ({seconds:.0f} s)"


def summary_markdown(result: StudyResult, command: str | None = None) -> str:
    spec = result.spec
    lines = ["# Study summary", ""]
    if command:
        lines += ["Command:", "", f"    {command}", ""]
    lines += [f"- environments: {', '.join(spec.envs)}",
              "- planner configurations: " + "; ".join(f"`{c}` ({get_config(c).description})" for c in spec.configs),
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
              "Files: `summary.csv` (every metric), `localizations.csv` (surfacings per cell), "
              "`results.jsonl` (one line per run), `figures/`.", "",
              "## Replaying a run", "",
              "Every run's seed is in `results.jsonl`; this replays one on its own and gives the same record:", ""]
    example = result.lines[0] if result.lines else None
    if example is not None:
        lines += [f"    {replay_command(example, spec)}", "",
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
