"""The `w2l plan` job: a mission planned, and its files written -- the mission files, report.json, report.md,
plan.png, tradeoff.png and review.rrd (none for `--planner optimal`, which has no nominal run to review).

The files are written into a staging folder beside the output folder and moved in together when all are
complete (`outputs.OutputSet`), so an interrupted or failed run leaves the previous plan's files, never a mix
of two plans.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from w2l_mission.errors import OutputError, W2LError, display_path, input_error
from w2l_mission.outputs import OutputSet

if TYPE_CHECKING:
    from w2l_mission.plan.pipeline import PlanResult

# The planning modules are imported when a job runs, not with this module: `w2l grid` and `w2l --help` do not
# pay for compiling the planner.

# Every file `w2l plan` may write: those not written this time (review.rrd with --rerun none) are removed
# from the folder, so it never holds a review of another plan.
PLAN_FILES = ("plan.geojson", "plan.plan", "plan.waypoints", "plan.gpx", "plan.kml", "plan.csv", "plan.png", "tradeoff.png",
              "review.rrd", "report.json", "report.md")
# Unless given, the certification's cap is never below what `runs` asked for (a single estimate of many runs).
DEFAULT_MAX_RUNS = 64000


@dataclass(frozen=True)
class PlanRequest:
    """What `w2l plan` is asked: the mission (a file or a bundled mission's name), where to write, and how."""

    mission: str
    output: str | Path
    force: bool = False
    planner: str = "cc-pomcp"           # a planner, a named configuration, or `optimal`
    seed: int = 0
    runs: int = 1000                    # Monte-Carlo executions of a certification, doubled up to `max_runs`
    max_runs: int | None = None         # None: DEFAULT_MAX_RUNS, or `runs` if larger
    simulations: int | None = None      # override the planner's
    particles: int | None = None        # override the planner's
    online_runs: int = 10
    review: str = "save"                # save | spawn | connect | none (`review.parse_rerun_option`)


@dataclass(frozen=True)
class PlanOutcome:
    """What the job did: the plan's figures (`result`), the mission it exported, the files it wrote (key ->
    name) and where they are."""

    result: PlanResult
    plan: object                        # the exported `export.MissionPlan`
    written: dict[str, str]
    outdir: Path
    has_review: bool                    # review.rrd was written

    @property
    def review_path(self) -> Path:
        return self.outdir / "review.rrd"


def plan_mission(request: PlanRequest, *, note: Callable[[str], None] | None = None,
                 progress: Callable[[str | None, int, int], None] | None = None) -> PlanOutcome:
    """Plan `request.mission` and write its files. `note(text)` hears the scenario's notes before the planning;
    `progress(stage, done, total)` hears the planning advance, and `progress(None, 0, 0)` its end."""
    from w2l_mission.plan.pipeline import start_plan
    from w2l_mission.plan.route import mission_plan
    from w2l_mission.scenario import load_scenario, resolve_mission
    from w2l_mission.sim.configs import scenario_params

    began = time.perf_counter()
    mission_path = resolve_mission(request.mission)
    outputs = OutputSet(request.output, force=request.force, own=PLAN_FILES)
    scenario = load_scenario(mission_path)
    if not scenario.grid.crs:
        raise input_error(display_path(mission_path), "map",
                          "a synthetic grid has no lon/lat, so it has no mission files; plan a mission with map "
                          "layers (use `w2l run` or `w2l study` for the synthetic grids)")
    for text in scenario.notes:
        if note is not None:
            note(text)
    optimal = request.planner == "optimal"
    # the optimal planner plans with the mission's CC-POMCP parameters (its budget c_hat)
    _config, params = scenario_params(scenario, "cc-pomcp" if optimal else request.planner, source="--planner",
                                      simulations=request.simulations, particles=request.particles)
    max_runs = request.max_runs if request.max_runs is not None else max(DEFAULT_MAX_RUNS, request.runs)
    try:
        result = start_plan(scenario, planner=request.planner, seed=request.seed, runs=request.runs, params=params,
                            max_runs=max_runs, keep_particles=request.review != "none" and not optimal,
                            progress=progress, online_runs=request.online_runs)
    finally:
        if progress is not None:
            progress(None, 0, 0)
    # the belief's prediction and the online runs flew beside the certification and the comparison (compiled,
    # GIL-free); they are waited for before the files, whose drawing holds the GIL: beside it, a run coming back
    # from compiled code waits for the interpreter's switch interval at every step, and the overlap is lost
    try:
        result.finish()
        plan, route = mission_plan(scenario, result.schedule, result.chosen.risk.cumulative_risk, result.auv)
        has_review = request.review != "none" and result.record is not None
        written = _write_plan_files(outputs, result, plan, route, has_review, began)
    finally:
        result.abandon()
    return PlanOutcome(result=result, plan=plan, written=written, outdir=outputs.target, has_review=has_review)


def _write_plan_files(outputs: OutputSet, result: PlanResult, plan, route, has_review: bool, began: float) -> dict:
    """Every file of the plan, into a staging folder first and the set swapped in at the end: an interrupted
    or failed write leaves the previous plan's files, never some of each."""
    from w2l_mission.export import write_all
    from w2l_mission.plan.report import save_plan_png, save_tradeoff_png, write_report

    with outputs as folder:
        written = {key: path.name for key, path in write_all(plan, folder).items()}
        save_plan_png(result, route, folder / "plan.png")
        written["png"] = "plan.png"
        save_tradeoff_png(result, folder / "tradeoff.png")
        written["tradeoff_png"] = "tradeoff.png"
        if has_review:
            written["review"] = "review.rrd"
            _write_review(folder / "review.rrd", result, outputs.target)
        written["report_json"], written["report_md"] = "report.json", "report.md"
        result.timings_s["total_s"] = time.perf_counter() - began
        write_report(result, plan, folder, written, target=outputs.target)
    return written


def _write_review(destination: Path, result: PlanResult, target: Path) -> None:
    from w2l_mission.review import write_review

    c_hat = result.params.search.c_hat
    try:
        write_review(destination, result.scenario, result.record, schedule=result.review_schedule,
                     recording_id=f"{result.scenario.name}/{result.label}/seed-{result.seed}",
                     executions=result.executions, budget=c_hat if math.isfinite(c_hat) else None)
    except RuntimeError as exc:
        # Rerun reports its own failures (an encoder, a sink) as RuntimeError, not as OSError; a full
        # disk comes from our writer as an OSError, which the output set reports.
        raise OutputError(f"{display_path(target / 'review.rrd')}: cannot write the review "
                          f"({' '.join(str(exc).split())}); no file of this plan was written, "
                          f"{display_path(target)} keeps what it held") from None


def send_review(outcome: PlanOutcome, url: str) -> None:
    """Stream the written review to the Rerun viewer at `url`; a `W2LError` saying how to open it later
    where no viewer listens there (asked first on a socket of our own, so that Rerun's SDK does not retry
    for 7 s and print its coloured log lines)."""
    from w2l_mission.review import send_to_viewer

    unreachable = _viewer_unreachable(url)
    if unreachable:
        raise W2LError(f"the Rerun viewer at {url} was not reached ({unreachable}); every file is "
                       f"written, open the review with `w2l review {display_path(outcome.review_path)}`")
    send_to_viewer(outcome.review_path, url)


def open_review(outcome: PlanOutcome) -> None:
    """Open the written review in a new Rerun viewer (a `W2LError` where none can start)."""
    from w2l_mission.review import open_in_viewer

    open_in_viewer(outcome.review_path)


def _viewer_unreachable(url: str, timeout_s: float = 3.0) -> str | None:
    """Why nothing listens at a Rerun viewer URL (rerun+http://host:port/proxy), or None when something does."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(url.partition("+")[2] or url)
    try:
        port = parts.port or (443 if parts.scheme == "https" else 80)
        socket.create_connection((parts.hostname or "127.0.0.1", port), timeout=timeout_s).close()
    except (OSError, ValueError) as exc:
        return getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return None
