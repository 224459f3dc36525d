"""A Rerun recording of one run along a mission, and opening it in the viewer (docs/DESIGN.md, "Review").

What the `.rrd` holds. Timeline `step`: frame k shows the state before step k of the RunRecord (frame T, the
final state) and the metrics of step k, the decision taken from that state. Static entities carry no time.

    /map                          AnnotationContext: class id -> label and colour (water, land, no-surface)
    /map/grid                     SegmentationImage of GridMap.classes (static)
    /map/path                     LineStrips2D: the waypoint path (static)
    /map/start, /map/goal         Points2D (static)
    /map/schedule                 Points2D: planned surfacing waypoints, "fix 1", "fix 2", ... (static)
    /map/executions/N/true, /dead_reckoned, /end   LineStrips2D of simulated executions of the schedule,
                                  red where it failed (a point labelled with the cause), green where it arrived
    /metrics/budget/risk_pct, /limit_pct   Scalars: the belief's P(failure) so far, and the budget, in %
    /map/true/track, /position    LineStrips2D growing with the run, Points2D of the current cell (per step)
    /map/dead_reckoned/track, ... the same for the dead-reckoned cell (what the LLP steers by)
    /map/particles                Points2D: the belief's particle cells (per step, when the record has them)
    /map/surfacings               Points2D: every fix so far (per step, from the first localize on)
    /metrics/risk/failed_fraction Scalars: fraction of the belief's particles that failed at the step
    /metrics/risk/c_hat           Scalars: the cost budget the step was planned under (finite values only)
    /metrics/lambda               Scalars: CC-POMCP's Lagrange multiplier after the step's search
    /metrics/collision/cumulative_pct  Scalars: sum of failed fractions so far, in percent (docs/DESIGN.md, "Metrics")
    /metrics/collision/threshold_pct   Scalars: 100 * the first step's c_hat (10 % where not finite)
    /metrics/planning_time_s      Scalars: seconds the planner took for the step
    /events                       TextLog: surfacings (INFO), all-particles-failed (WARN), failure (ERROR), goal
    /notes                        TextLog (static): what the recording leaves out, e.g. no geography
    /geo/route                    GeoLineStrings of the path, (lat, lon) (static; georeferenced grids only)
    /geo/start, /geo/goal, /geo/schedule   GeoPoints (static)
    /geo/true_track, /geo/surfacings       GeoLineStrings / GeoPoints (per step)
    /geo/executions/N             GeoLineStrings of the simulated executions (static)

The 2-D view works in image pixel space: cell (row, col) is the pixel square [col, col+1] x [row, row+1], so
its centre is x = col + 0.5, y = row + 0.5 and tracks drawn there lie on the image's cells.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from w2l_mission.constants import CLASS_COLOURS, THRESHOLD_PCT
from w2l_mission.errors import W2LError, input_error
from w2l_mission.geo.grid import CLASS_NAMES, GridMap
from w2l_mission.sim.record import RunRecord
from w2l_mission.outputs import write_bytes_atomic

TIMELINE = "step"
REVIEW_MODES = ("save", "spawn", "connect", "none")
DEFAULT_VIEWER_URL = "rerun+http://127.0.0.1:9876/proxy"   # where a Rerun viewer listens by default
VIEWER_URL_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")  # the viewer colours its log lines
RRD_MAGIC = b"RRF"  # every .rrd starts with RRF and a format digit ("RRF2" in 0.41)

TRUE_COLOUR = (20, 20, 20)
DR_COLOUR = (30, 120, 255)
PARTICLE_COLOUR = (255, 140, 0, 110)  # translucent, so stacked particles on one cell darken it
SURFACE_COLOUR = (0, 170, 80)
SCHEDULE_COLOUR = (120, 0, 200)
START_COLOUR = (0, 150, 0)
GOAL_COLOUR = (200, 0, 0)
FAILED_TRACK_COLOUR = (220, 30, 30)    # a simulated execution that failed
ARRIVED_TRACK_COLOUR = (40, 170, 90)   # one that arrived



# --- the inputs, normalised -------------------------------------------------------------------------

@dataclass(frozen=True)
class _Run:
    """A `sim.record.RunRecord` as arrays, lengths checked. T steps; cell arrays and particle frames T + 1."""

    actions: list[str]           # T: "move" | "localize"
    true_cells: np.ndarray       # (T + 1, 2) int64: row t the state before step t, the last the final state
    dr_cells: np.ndarray         # (T + 1, 2) int64
    failed_fraction: np.ndarray  # (T,)
    lam: np.ndarray              # (T,)
    c_hat: np.ndarray            # (T,) the budget each step was planned under (inf for POMCP, nan static)
    planning_time_s: np.ndarray  # (T,)
    particles: list[np.ndarray] | None  # T + 1 frames (n, 2) of (row, col), or None without keep_particles
    deprived: set[int]           # steps where no particle survived (belief reset)
    outcome: str
    cause: str | None

    @property
    def n_steps(self) -> int:
        return len(self.actions)


def _as_run(record: RunRecord, cell_size: float = 1.0) -> _Run:
    """A `RunRecord`'s fields as arrays, their lengths checked.

    Positions are (row, col) cell coordinates, fractional for the metric model (from its positions in
    metres), so that a track is drawn where the vehicle was, not at the centre of its cell."""
    actions = [str(a) for a in record.actions]
    n = len(actions)
    metric = record.model == "metric"

    def cells(name, values, metres):
        if metric:
            arr = np.asarray(metres, dtype=np.float64).reshape(-1, 2) / cell_size - 0.5
        else:
            arr = np.asarray(values, dtype=np.float64).reshape(-1, 2)
        if len(arr) != n + 1:
            raise ValueError(f"run record: {name} has {len(arr)} rows; {n} steps need {n + 1}")
        return arr

    def series(name, values):
        arr = np.asarray(values, dtype=np.float64).reshape(-1)
        if len(arr) != n:
            raise ValueError(f"run record: {name} has {len(arr)} values for {n} steps")
        return arr

    particles = record.particles
    if particles is not None:
        particles = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in particles]
        if len(particles) != n + 1:
            raise ValueError(f"run record: particles has {len(particles)} frames; {n} steps need {n + 1}")
    return _Run(actions=actions, true_cells=cells("true_cells", record.true_cells, record.true_m),
                dr_cells=cells("dr_cells", record.dr_cells, record.dr_m),
                failed_fraction=series("failed_fraction", record.failed_fraction), lam=series("lam", record.lam),
                c_hat=series("c_hat", record.c_hat), planning_time_s=series("planning_time_s", record.planning_time_s),
                particles=particles, deprived={int(t) for t in record.deprived_steps}, outcome=str(record.outcome),
                cause=record.failure_cause)


def _grid_and_path(source) -> tuple[GridMap, np.ndarray, str]:
    """Accept a Scenario (anything with .grid and .path) or a (grid, path) pair."""
    if hasattr(source, "grid") and hasattr(source, "path"):
        grid, path, name = source.grid, source.path, getattr(source, "name", "") or ""
    else:
        grid, path = source
        name = ""
    if not isinstance(grid, GridMap):
        raise TypeError("write_review needs a GridMap (or a Scenario holding one)")
    path = np.asarray(path, dtype=np.int64).reshape(-1, 2)
    if len(path) == 0:
        raise ValueError("write_review: the path is empty")
    return grid, path, name or grid.name


# --- geometry helpers -------------------------------------------------------------------------------

def cell_centres(cells: np.ndarray) -> np.ndarray:
    """(row, col) cells -> (x, y) = (col + 0.5, row + 0.5) in the segmentation image's pixel space."""
    cells = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    return np.column_stack([cells[:, 1] + 0.5, cells[:, 0] + 0.5])


def cells_lat_lon(grid: GridMap, cells: np.ndarray) -> np.ndarray:
    """(row, col) cells -> (lat, lon) rows: Rerun's geo archetypes take latitude first."""
    cells = np.asarray(cells).reshape(-1, 2)
    lon, lat = grid.cell_to_lonlat(cells[:, 0], cells[:, 1])
    return np.column_stack([np.asarray(lat, float), np.asarray(lon, float)])


# --- writing ----------------------------------------------------------------------------------------

def write_review(
    path: str | Path,
    scenario_or_grid_and_path,
    record: RunRecord | None = None,
    *,
    schedule: Sequence[int] | None = None,
    application_id: str = "w2l-mission",
    threshold_pct: float | None = None,
    recording_id: str | None = None,
    executions: Sequence | None = None,
    budget: float | None = None,
) -> Path:
    """Write a Rerun recording of a run to `path` (.rrd) and return `path`.

    `scenario_or_grid_and_path`: a `Scenario` or a `(GridMap, (N, 2) path)` pair. `record`: a
    `sim.record.RunRecord` (None: the map, path and schedule alone, e.g. for a plan). `schedule`: waypoint
    indices into the path where the vehicle is planned to surface, labelled fix 1, 2, ... in order as in the
    report and plan.png. `threshold_pct`: the line drawn with the cumulative collision %; default 100 * the
    first step's c_hat, or 10 % where that is not finite. `executions`: simulated executions of the schedule
    (objects with `true` and `dead_reckoned` (T, 2) cell coordinates, `outcome`, `cause`), drawn as tracks:
    what can go wrong, which the nominal run never shows. `budget`: the probability of failure the plan must
    stay within, drawn against the risk accumulated along the run.
    The file appears only complete: it is written under a temporary name beside `path` and renamed.
    """
    grid, wpath, name = _grid_and_path(scenario_or_grid_and_path)
    # The line the vehicle flies: the metric model's straight legs between turns where the scenario has them
    # (its cell path steps along each leg's cells), else the cells themselves (the paper's model moves by cell).
    legs = getattr(scenario_or_grid_and_path, "route", None)
    line = wpath if legs is None else np.asarray(legs, dtype=np.int64).reshape(-1, 2)
    run = None if record is None else _as_run(record, float(grid.cell_size))
    schedule_idx = _schedule_indices(schedule, len(wpath))
    geographic = grid.crs is not None
    destination = Path(path)
    if not destination.parent.is_dir():
        raise input_error(destination, None, "the folder for the review does not exist; create it first")

    if recording_id is None:
        recording_id = f"{name or 'review'}/seed-{None if record is None else record.seed}"
    rec = _new_recording(application_id, recording_id)
    # Recorded into memory and written by our own atomic writer: Rerun's file sink writes from a thread of its
    # own, which on a full disk hung the command for minutes instead of failing; ours fails at once, with
    # the file's name, and leaves no partial file.
    memory = rec.memory_recording()
    try:
        zoom = map_zoom(cells_lat_lon(grid, line)) if geographic else None
        rec.send_blueprint(_blueprint(geographic, zoom), make_active=True, make_default=True)
        if name:
            rec.send_recording_name(name)
        _log_static(rec, grid, wpath, line, schedule_idx, geographic)
        if executions:
            _log_executions(rec, grid, executions, geographic)
        if run is not None:
            _log_run(rec, grid, run, geographic, threshold_pct, budget)
        rec.flush()
        data = memory.drain_as_bytes()
    finally:
        rec.disconnect()
    write_bytes_atomic(destination, data)
    return destination


def _new_recording(application_id: str, recording_id: str):
    """A recording of our own, not the process-global one: the library must not log into a user's recording,
    and tests writing several files must not see each other's data. Its id is a name, not a random draw: the
    same plan gives the same id (uuid5 of the name)."""
    import rerun as rr

    rec = rr.RecordingStream(application_id, recording_id=uuid.uuid5(uuid.NAMESPACE_URL, f"w2l:{recording_id}"))
    # No wall-clock `log_time`/`log_tick` timelines: the only time axis is the run's step.
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


def _schedule_indices(schedule, n_waypoints: int) -> np.ndarray | None:
    if schedule is None:
        return None
    idx = np.asarray(list(schedule), dtype=np.int64).reshape(-1)
    bad = idx[(idx < 0) | (idx >= n_waypoints)]
    if bad.size:
        raise ValueError(f"schedule index {int(bad[0])} is outside the path's {n_waypoints} waypoints")
    return idx


def map_zoom(lat_lon: np.ndarray, view_px: float = 300.0) -> float:
    """The web-map zoom level at which the route (lat, lon rows, degrees) fits a view about `view_px` wide:
    OpenStreetMap's tiles are 256 px and zoom z spans 360 degrees of longitude in 256 * 2^z px; a north-south
    extent is stretched by 1 / cos(latitude) in Web Mercator. The viewer's own default frames a whole region,
    where a 4 km route is a few pixels."""
    lat, lon = np.asarray(lat_lon, float)[:, 0], np.asarray(lat_lon, float)[:, 1]
    stretch = 1.0 / max(math.cos(math.radians(float(np.mean(lat)))), 1e-6)
    extent_deg = max(float(np.ptp(lon)), float(np.ptp(lat)) * stretch, 1e-5)
    return float(np.clip(math.floor(math.log2(view_px * 360.0 / (256.0 * extent_deg)) * 2) / 2, 1.0, 18.0))


def _blueprint(geographic: bool, zoom: float | None = None):
    import rerun.blueprint as rrb

    side = rrb.Vertical(
        rrb.TimeSeriesView(origin="/metrics/budget", name="P(failure) so far vs the budget, %"),
        rrb.TimeSeriesView(origin="/metrics/collision", name="cumulative collision %"),
        rrb.TimeSeriesView(origin="/metrics/risk/failed_fraction", name="failed fraction per step"),
        rrb.TimeSeriesView(origin="/metrics/risk/c_hat", name="CC-POMCP's running budget c_hat"),
        rrb.TimeSeriesView(origin="/metrics/lambda", name="lambda"),
        rrb.TextLogView(origin="/", contents=["/events/**", "/notes/**"], name="events"),
    )
    views = [rrb.Spatial2DView(origin="/map", name="grid")]
    if geographic:
        views.append(rrb.MapView(origin="/geo", name="route", background=rrb.MapProvider.OpenStreetMap, zoom=zoom))
    return rrb.Blueprint(rrb.Horizontal(rrb.Vertical(*views) if geographic else views[0], side,
                                        column_shares=[3, 2]),
                         collapse_panels=False)


def _log_static(rec, grid: GridMap, wpath: np.ndarray, line: np.ndarray, schedule_idx, geographic: bool) -> None:
    import rerun as rr

    rec.log("map", rr.AnnotationContext(
        [rr.AnnotationInfo(id=k, label=CLASS_NAMES[k], color=CLASS_COLOURS[k]) for k in sorted(CLASS_NAMES)]
    ), static=True)
    # Class ids as uint8 (the grid is int8): a segmentation image needs unsigned ids.
    rec.log("map/grid", rr.SegmentationImage(grid.classes.astype(np.uint8), draw_order=-10.0), static=True)
    rec.log("map/path", rr.LineStrips2D([cell_centres(line)], colors=[(80, 80, 80)], radii=[0.08]),
            static=True)
    rec.log("map/start", rr.Points2D(cell_centres(wpath[:1]), colors=[START_COLOUR], radii=[0.45],
                                     labels=["start"]), static=True)
    rec.log("map/goal", rr.Points2D(cell_centres(wpath[-1:]), colors=[GOAL_COLOUR], radii=[0.45],
                                    labels=["goal"]), static=True)
    if schedule_idx is not None:
        rec.log("map/schedule", rr.Points2D(cell_centres(wpath[schedule_idx]), colors=[SCHEDULE_COLOUR],
                                            radii=[0.35], labels=[f"fix {n}" for n in range(1, len(schedule_idx) + 1)]),
                static=True)
    if geographic:
        rec.log("geo/route", rr.GeoLineStrings(lat_lon=[cells_lat_lon(grid, line)], colors=[(80, 80, 80)],
                                               radii=rr.Radius.ui_points(2.0)), static=True)
        rec.log("geo/start", rr.GeoPoints(lat_lon=cells_lat_lon(grid, wpath[:1]), colors=[START_COLOUR],
                                          radii=rr.Radius.ui_points(6.0)), static=True)
        rec.log("geo/goal", rr.GeoPoints(lat_lon=cells_lat_lon(grid, wpath[-1:]), colors=[GOAL_COLOUR],
                                         radii=rr.Radius.ui_points(6.0)), static=True)
        if schedule_idx is not None:
            rec.log("geo/schedule", rr.GeoPoints(lat_lon=cells_lat_lon(grid, wpath[schedule_idx]),
                                                 colors=[SCHEDULE_COLOUR], radii=rr.Radius.ui_points(5.0)),
                    static=True)
    else:
        rec.log("notes", rr.TextLog(f"grid {grid.name or '(unnamed)'} is synthetic (no CRS): no geographic map view",
                                    level=rr.TextLogLevel.INFO), static=True)
    # Series styles are static: names and colours do not change with the step.
    for entity, label, color in (
        ("metrics/risk/failed_fraction", "failed fraction", (230, 80, 40)),
        ("metrics/risk/c_hat", "c_hat", (40, 120, 230)),
        ("metrics/lambda", "lambda", (120, 60, 200)),
        ("metrics/collision/cumulative_pct", "cumulative collision %", (230, 80, 40)),
        ("metrics/collision/threshold_pct", "threshold %", (120, 120, 120)),
        ("metrics/budget/risk_pct", "P(failure) so far, belief", (230, 80, 40)),
        ("metrics/budget/limit_pct", "budget", (120, 120, 120)),
        ("metrics/planning_time_s", "planning time (s)", (90, 90, 90)),
    ):
        rec.log(entity, rr.SeriesLines(names=[label], colors=[color]), static=True)


def _log_scalar(rec, entity: str, value: float) -> None:
    import rerun as rr

    # Only finite values: POMCP's budget is inf and a static policy's nan; a plot of those would either
    # wreck the axis or invent a number, so such steps simply have no point.
    if np.isfinite(value):
        rec.log(entity, rr.Scalars(float(value)))


def _log_executions(rec, grid: GridMap, executions, geographic: bool) -> None:
    """Simulated executions of the schedule (static): true track red where the run failed, green where it
    arrived; its dead-reckoned track thin and grey; a cross where a failed run ended."""
    import rerun as rr

    for n, execution in enumerate(executions, 1):
        failed = execution.outcome == "failed"
        base = f"map/executions/{n}"
        colour = FAILED_TRACK_COLOUR if failed else ARRIVED_TRACK_COLOUR
        true_xy = cell_centres(execution.true)
        # No labels on the tracks (eight of them would cover the map): the entity path names each one.
        rec.log(f"{base}/true", rr.LineStrips2D([true_xy], colors=[colour], radii=[0.07]), static=True)
        rec.log(f"{base}/dead_reckoned", rr.LineStrips2D([cell_centres(execution.dead_reckoned)],
                                                         colors=[(110, 110, 110)], radii=[0.03]), static=True)
        if failed:
            rec.log(f"{base}/end", rr.Points2D(true_xy[-1:], colors=[colour], radii=[0.4],
                                               labels=[execution.cause or "failed"]), static=True)
        if geographic:
            rec.log(f"geo/executions/{n}", rr.GeoLineStrings(lat_lon=[cells_lat_lon(grid, execution.true)],
                                                             colors=[colour], radii=rr.Radius.ui_points(1.5)),
                    static=True)


@dataclass(frozen=True)
class _Tracks:
    """A run's positions as drawn: the true and dead-reckoned cell centres, and the true lat/lon on a
    georeferenced map (None on a synthetic one)."""

    true_cells: np.ndarray
    true_xy: np.ndarray
    dr_xy: np.ndarray
    true_ll: np.ndarray | None

    def where(self, k: int) -> str:
        row, col = (int(v) for v in self.true_cells[k])
        text = f"cell ({row}, {col})"
        if self.true_ll is not None:
            text += f", lat {self.true_ll[k, 0]:.6f} lon {self.true_ll[k, 1]:.6f}"
        return text


def _log_run(rec, grid: GridMap, run: _Run, geographic: bool, threshold_pct: float | None,
             budget: float | None = None) -> None:
    """Frame k of the `step` timeline shows the state before step k (the last frame: the final state) and
    the metrics of step k, the decision taken from that state and its immediate consequences."""
    tracks = _Tracks(run.true_cells, cell_centres(run.true_cells), cell_centres(run.dr_cells),
                     cells_lat_lon(grid, run.true_cells) if geographic else None)
    cumulative_pct = 100.0 * np.cumsum(run.failed_fraction)
    risk_so_far_pct = 100.0 * (1.0 - np.cumprod(1.0 - np.clip(run.failed_fraction, 0.0, 1.0)))
    if threshold_pct is None:
        first = run.c_hat[0] if run.n_steps else np.nan
        threshold_pct = 100.0 * first if np.isfinite(first) else THRESHOLD_PCT
    fixes: list[int] = []
    for k in range(run.n_steps + 1):
        rec.set_time(TIMELINE, sequence=k)
        _log_positions(rec, run, tracks, k)
        if k == run.n_steps:
            break
        # the step decided in this frame
        _log_scalar(rec, "metrics/risk/failed_fraction", run.failed_fraction[k])
        _log_scalar(rec, "metrics/risk/c_hat", run.c_hat[k])
        _log_scalar(rec, "metrics/lambda", run.lam[k])
        _log_scalar(rec, "metrics/collision/cumulative_pct", cumulative_pct[k])
        _log_scalar(rec, "metrics/collision/threshold_pct", threshold_pct)
        _log_scalar(rec, "metrics/budget/risk_pct", risk_so_far_pct[k])
        if budget is not None:
            _log_scalar(rec, "metrics/budget/limit_pct", 100.0 * budget)
        _log_scalar(rec, "metrics/planning_time_s", run.planning_time_s[k])
        _log_step_events(rec, run, tracks, k, fixes)
    _log_end(rec, run, tracks)


def _log_positions(rec, run: _Run, tracks: _Tracks, k: int) -> None:
    """The vehicle's true and dead-reckoned tracks up to frame k, and the belief's particles."""
    import rerun as rr

    rec.log("map/true/track", rr.LineStrips2D([tracks.true_xy[: k + 1]], colors=[TRUE_COLOUR], radii=[0.06]))
    rec.log("map/true/position", rr.Points2D(tracks.true_xy[k: k + 1], colors=[TRUE_COLOUR], radii=[0.3]))
    rec.log("map/dead_reckoned/track", rr.LineStrips2D([tracks.dr_xy[: k + 1]], colors=[DR_COLOUR], radii=[0.06]))
    rec.log("map/dead_reckoned/position", rr.Points2D(tracks.dr_xy[k: k + 1], colors=[DR_COLOUR], radii=[0.3]))
    if run.particles is not None:
        rec.log("map/particles", rr.Points2D(cell_centres(run.particles[k]), colors=[PARTICLE_COLOUR],
                                             radii=[0.12]))
    if tracks.true_ll is not None:
        rec.log("geo/true_track", rr.GeoLineStrings(lat_lon=[tracks.true_ll[: k + 1]], colors=[TRUE_COLOUR],
                                                    radii=rr.Radius.ui_points(1.5)))


def _log_step_events(rec, run: _Run, tracks: _Tracks, t: int, fixes: list[int]) -> None:
    """Step t's surfacing (added to `fixes`), and what its belief lost."""
    import rerun as rr

    last = t == run.n_steps - 1
    if run.actions[t] == "localize":
        fixes.append(t)
        rec.log("map/surfacings", rr.Points2D(tracks.true_xy[fixes], colors=[SURFACE_COLOUR], radii=[0.35]))
        if tracks.true_ll is not None:
            rec.log("geo/surfacings", rr.GeoPoints(lat_lon=tracks.true_ll[fixes], colors=[SURFACE_COLOUR],
                                                   radii=rr.Radius.ui_points(5.0)))
        if not (last and run.outcome == "failed"):  # a fatal fix is reported as the failure below
            rec.log("events", rr.TextLog(f"step {t}: surfaced for a GPS fix at {tracks.where(t)}",
                                         level=rr.TextLogLevel.INFO))
    if t in run.deprived:
        rec.log("events", rr.TextLog(
            f"step {t}: every belief particle failed; belief reset to the dead-reckoned cell",
            level=rr.TextLogLevel.WARN))
    elif run.failed_fraction[t] > 0:
        what = "would fail in this surfacing" if run.actions[t] == "localize" else "failed"
        rec.log("events", rr.TextLog(
            f"step {t}: {100 * run.failed_fraction[t]:.1f} % of the belief's particles {what}",
            level=rr.TextLogLevel.WARN))


def _log_end(rec, run: _Run, tracks: _Tracks) -> None:
    """The run's end, on the final frame, where the vehicle's final cell is drawn."""
    import rerun as rr

    end = run.n_steps
    rec.set_time(TIMELINE, sequence=end)
    if run.outcome == "failed":
        action = run.actions[-1] if run.actions else "?"
        rec.log("events", rr.TextLog(
            f"step {end - 1}: run FAILED ({run.cause or 'unknown cause'}) on {action}, at {tracks.where(end)}",
            level=rr.TextLogLevel.ERROR))
    elif run.outcome == "goal":
        rec.log("events", rr.TextLog(f"step {end - 1}: reached the goal at {tracks.where(end)}",
                                     level=rr.TextLogLevel.INFO))
    else:
        rec.log("events", rr.TextLog(f"step {end - 1}: run ended without reaching the goal ({run.outcome})",
                                     level=rr.TextLogLevel.WARN))


# --- checking and opening a saved recording ----------------------------------------------------------

def check_rrd(path: str | Path) -> Path:
    """Raise a one-line W2LError unless `path` is a readable Rerun recording."""
    path = Path(path)
    if not path.exists():
        raise input_error(path, None, "no such file; give the path of a saved review (.rrd)")
    if not path.is_file():
        raise input_error(path, None, "is not a file; give the path of a saved review (.rrd)")
    try:
        with path.open("rb") as f:
            head = f.read(4)
    except OSError as exc:
        raise input_error(path, None, f"cannot read the file ({exc.strerror})")
    if not head.startswith(RRD_MAGIC):
        raise input_error(path, None, "is not a Rerun recording (.rrd): it does not start with the RRF header")
    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # legacy (footer-less) files warn; they still open
            recordings = RrdReader(path).recordings()
    except (RuntimeError, ValueError, OSError) as exc:
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        message = message.replace(f"Failed to read RRD file at {path}: ", "")  # the path is named already
        raise input_error(path, None, f"is not a readable Rerun recording ({message})")
    if not recordings:
        raise input_error(path, None, "holds no recording (a blueprint-only file?)")
    return path


def summarize_rrd(path: str | Path) -> str:
    """A few lines naming the recording and, per entity, its static and per-step row counts."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    lines = []
    for entry in reader.recordings():
        lines.append(f"{path}: recording {entry.recording_id} of {entry.application_id}")
        rows: dict[str, list[int]] = {}
        for chunk in reader.stream(store=entry):
            counts = rows.setdefault(chunk.entity_path, [0, 0])
            counts[0 if chunk.is_static else 1] += chunk.num_rows
        for entity in sorted(rows):
            if entity.startswith("/__"):
                continue  # the recording's own properties
            static, temporal = rows[entity]
            parts = (["static"] if static else []) + ([f"{temporal} rows on the step timeline"] if temporal else [])
            lines.append(f"  {entity}: " + ", ".join(parts))
    lines.append(f"  blueprint: {'yes' if reader.blueprints() else 'none'}")
    return "\n".join(lines)


def rerun_executable() -> str | None:
    """The `rerun` viewer binary shipped in the rerun-sdk wheel (package rerun_cli), else one on PATH."""
    try:
        import rerun_cli

        bundled = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
        if bundled.is_file() and os.access(bundled, os.X_OK):
            return str(bundled)
    except ImportError:
        pass
    return shutil.which("rerun")


def _no_display() -> bool:
    # The viewer's window library (winit) needs one of these on Linux and fails at once without them.
    return sys.platform.startswith("linux") and not any(
        os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"))


def open_in_viewer(path: str | Path, *, executable: str | None = None, wait_s: float = 2.0) -> subprocess.Popen:
    """Start the Rerun viewer on a saved `.rrd`, detached, and return its process.

    A viewer that cannot start (no display, missing binary) usually exits within a moment; we wait up to
    `wait_s` seconds for that so the user gets the reason as a W2LError instead of a silent nothing.
    """
    path = check_rrd(path)

    def fail(reason: str) -> W2LError:
        return W2LError(f"could not start the Rerun viewer: {reason}; "
                        f"open {path} with `rerun {path}` on a machine with a display")

    exe = executable or rerun_executable()
    if exe is None:
        raise fail("no `rerun` executable found (is rerun-sdk installed?)")
    if executable is None and _no_display():
        raise fail("no display (neither DISPLAY nor WAYLAND_DISPLAY is set)")
    # Tell the viewer it was started by an application (skips its first-run analytics notice), as rr.spawn does.
    env = dict(os.environ, RERUN_APP_ONLY="true")
    with tempfile.TemporaryFile() as err:
        try:
            proc = subprocess.Popen([exe, str(path)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                    stderr=err, env=env, start_new_session=True)
        except OSError as exc:
            raise fail(f"{exe}: {exc.strerror or exc}")
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        if proc.poll() is not None and proc.returncode != 0:
            err.seek(0)
            text = _ANSI.sub("", err.read().decode("utf-8", "replace"))
            lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
            error_lines = [ln for ln in lines if "error" in ln.lower()]
            reason = (error_lines or lines or [f"exit status {proc.returncode}"])[-1]
            raise fail(reason)
    return proc


def parse_rerun_option(text: str, option: str = "--rerun") -> tuple[str, str | None]:
    """`save`, `spawn`, `none`, `connect` or `connect=URL` -> (mode, viewer URL for connect)."""
    mode, _, url = str(text).partition("=")
    if mode not in REVIEW_MODES or (url and mode != "connect"):
        raise input_error(option, None, f"{text!r}: choose save, spawn, none, connect or connect=URL "
                                        f"(a running viewer's gRPC URL, default {DEFAULT_VIEWER_URL})")
    if mode != "connect":
        return mode, None
    url = url or DEFAULT_VIEWER_URL
    if not url.startswith(VIEWER_URL_SCHEMES) or not url.rstrip("/").endswith("/proxy"):
        raise input_error(option, None, f"{url!r} is not a Rerun viewer URL; give one like {DEFAULT_VIEWER_URL} "
                                        "(the viewer prints its URL when it starts)")
    return mode, url


def send_to_viewer(path: str | Path, url: str, application_id: str = "w2l-mission") -> None:
    """Stream a saved review to a viewer (or `rerun --serve-grpc` / `rerun --save`) that is already running,
    on this machine or another, the way Rerun users connect a logging process to their viewer."""
    import rerun as rr

    from rerun.chunk import RrdReader

    path = check_rrd(path)
    # The stream that forwards the file takes the file's own recording id, so the viewer shows the one
    # recording and not an empty second one beside it.
    stores = RrdReader(path).recordings()
    rec = rr.RecordingStream(application_id, recording_id=stores[0].recording_id if stores else None)
    try:
        rec.connect_grpc(url)
        rec.log_file_from_path(path)
        rec.flush()
    except (RuntimeError, ValueError) as exc:
        raise W2LError(f"could not send {path} to the Rerun viewer at {url}: {' '.join(str(exc).split())}; "
                       f"the file is saved, open it with `rerun {path}`") from None
    finally:
        rec.disconnect()


def publish_review(
    mode: str,
    path: str | Path,
    scenario_or_grid_and_path,
    record=None,
    *,
    schedule: Sequence[int] | None = None,
    application_id: str = "w2l-mission",
) -> Path | None:
    """What `w2l plan --rerun MODE` does: "none" writes nothing; "save" writes `path`; "spawn" writes it and
    opens it in the viewer (the file stays, so a viewer failure loses nothing)."""
    if mode not in REVIEW_MODES:
        raise input_error("--rerun", None, f"unknown mode {mode!r}; choose one of {', '.join(REVIEW_MODES)}")
    if mode == "none":
        return None
    out = write_review(path, scenario_or_grid_and_path, record, schedule=schedule,
                       application_id=application_id)
    if mode == "spawn":
        open_in_viewer(out)
    return out
