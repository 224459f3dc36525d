"""The Rerun review: write a recording of a run, read it back with rerun.chunk.RrdReader, compare with the run.

Every check reads the .rrd file itself (not the objects that were logged), so a wrong entity, a shifted step,
a swapped lat/lon or a lost value shows up as a mismatch with the RunRecord or the grid.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from w2l_mission.constants import CLASS_COLOURS
import pytest
from affine import Affine
from pyproj import Transformer
from rerun.chunk import RrdReader

from w2l_mission import cli
from w2l_mission.errors import W2LError
from w2l_mission.geo.grid import LAND, NO_SURFACE, GridMap
from w2l_mission.params import default_params
from w2l_mission.review import rerun_review as rv
from w2l_mission.scenario import scenario_from_grid
from w2l_mission.sim.run import RunRecord, run_scenario

# the run the review shows: CC-POMCP as `cc-pomcp-priced` flies it, which needs no optimal fixed schedule
WHOLE = default_params("cc-pomcp").with_changes(r_fail=-200.0, budget_allocation="whole")


# --- fixtures -----------------------------------------------------------------------------------------

def tiny_classes() -> np.ndarray:
    """6 x 8 cells with an island and a shipping lane in the way, so a run meets all three classes."""
    c = np.zeros((6, 8), np.int8)
    c[2, 2:5] = LAND
    c[4, 3:6] = NO_SURFACE
    return c


def utm_grid(classes: np.ndarray, cell: float = 50.0) -> GridMap:
    """The same cells placed off Brewers Bay, St. Thomas, in UTM zone 20N (EPSG:32620)."""
    x0, y0 = Transformer.from_crs(4326, 32620, always_xy=True).transform(-64.97, 18.34)
    transform = Affine(cell, 0.0, x0, 0.0, -cell, y0)
    return GridMap(classes=classes, transform=transform, crs="EPSG:32620", cell_size=cell, name="stt-tiny")


@pytest.fixture(scope="module")
def synthetic_run():
    scenario = scenario_from_grid("tiny", GridMap.synthetic(tiny_classes(), name="tiny"), (0, 0), (5, 7))
    record = run_scenario(scenario, planner="cc-pomcp", seed=3, keep_particles=True, params=WHOLE)
    assert record.steps >= 8 and "localize" in record.actions  # the checks below need fixes to look at
    return scenario, record


@pytest.fixture(scope="module")
def geo_run():
    scenario = scenario_from_grid("stt-tiny", utm_grid(tiny_classes()), (0, 0), (5, 7))
    record = run_scenario(scenario, planner="cc-pomcp", seed=3, keep_particles=True, params=WHOLE)
    return scenario, record


def read_entities(path: Path) -> dict[str, dict]:
    """entity path -> {"static": {column: value}, "rows": [(step, {column: value}), ...] sorted by step}."""
    out: dict[str, dict] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n != "rerun.controls.RowId" and n != "step"]
        entry = out.setdefault(chunk.entity_path, {"static": {}, "rows": []})
        columns = {n: batch.column(n).to_pylist() for n in names}
        if chunk.is_static:
            for n, values in columns.items():
                entry["static"][n] = values[-1]
        else:
            steps = batch.column("step").to_pylist()
            for i, step in enumerate(steps):
                entry["rows"].append((step, {n: v[i] for n, v in columns.items() if v[i] is not None}))
    for entry in out.values():
        entry["rows"].sort(key=lambda r: r[0])
    return out


def column(entity: dict, name: str) -> tuple[list[int], list]:
    rows = [(s, r[name]) for s, r in entity["rows"] if name in r]
    return [s for s, _ in rows], [v for _, v in rows]


def blueprint_views(path: Path) -> list[str]:
    reader = RrdReader(path)
    assert reader.blueprints(), "no blueprint in the file"
    views = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            views += [v[0] for v in batch.column("ViewBlueprint:class_identifier").to_pylist()]
    return views


def centres(cells) -> list[list[float]]:
    cells = np.asarray(cells).reshape(-1, 2)
    return [[float(c) + 0.5, float(r) + 0.5] for r, c in cells]


# --- the run as recorded --------------------------------------------------------------------------------

def test_particles_per_step_match_the_record(tmp_path, synthetic_run):
    scenario, record = synthetic_run
    out = rv.write_review(tmp_path / "run.rrd", scenario, record)
    particles = read_entities(out)["/map/particles"]
    steps, frames = column(particles, "Points2D:positions")
    # One frame per state: before each of the steps, and the final one.
    assert steps == list(range(record.steps + 1))
    assert len(record.particles) == record.steps + 1
    for k, frame in enumerate(frames):
        assert len(frame) == len(record.particles[k])
        assert frame == centres(record.particles[k]), f"particles differ at step {k}"


def test_time_series_equal_the_record(tmp_path, synthetic_run):
    scenario, record = synthetic_run
    ent = read_entities(rv.write_review(tmp_path / "run.rrd", scenario, record))
    for entity, values in (
        ("/metrics/risk/failed_fraction", record.failed_fraction),
        ("/metrics/lambda", record.lam),
        ("/metrics/risk/c_hat", record.c_hat),
        ("/metrics/planning_time_s", record.planning_time_s),
    ):
        steps, logged = column(ent[entity], "Scalars:scalars")
        assert steps == list(range(record.steps)), entity
        assert [v[0] for v in logged] == list(values), entity  # exactly: float64 both ways
        assert ent[entity]["static"]["SeriesLines:names"]  # a legend name for the plot
    _, cumulative = column(ent["/metrics/collision/cumulative_pct"], "Scalars:scalars")
    np.testing.assert_allclose([v[0] for v in cumulative], 100 * np.cumsum(record.failed_fraction))
    assert cumulative[-1][0] == pytest.approx(record.cumulative_collision_pct)
    _, threshold = column(ent["/metrics/collision/threshold_pct"], "Scalars:scalars")
    assert len(threshold) == record.steps and {v[0] for v in threshold} == {100 * record.c_hat[0]}


def test_tracks_follow_the_true_and_dead_reckoned_cells(tmp_path, synthetic_run):
    scenario, record = synthetic_run
    ent = read_entities(rv.write_review(tmp_path / "run.rrd", scenario, record))
    for name, cells in (("true", record.true_cells), ("dead_reckoned", record.dr_cells)):
        steps, points = column(ent[f"/map/{name}/position"], "Points2D:positions")
        assert steps == list(range(record.steps + 1))
        assert [p[0] for p in points] == centres(cells)
        _, strips = column(ent[f"/map/{name}/track"], "LineStrips2D:strips")
        assert [len(s[0]) for s in strips] == list(range(1, record.steps + 2))  # the track grows
        assert strips[-1][0] == centres(cells)


def test_surfacings_are_points_and_info_events(tmp_path, synthetic_run):
    scenario, record = synthetic_run
    ent = read_entities(rv.write_review(tmp_path / "run.rrd", scenario, record))
    fixes = [t for t, a in enumerate(record.actions) if a == "localize"]
    steps, points = column(ent["/map/surfacings"], "Points2D:positions")
    assert steps == fixes
    assert points[-1] == centres(record.localize_cells)
    events = [(s, r["TextLog:level"][0], r["TextLog:text"][0]) for s, r in ent["/events"]["rows"]]
    surfaced = [s for s, level, text in events if "surfaced" in text]
    assert surfaced == fixes and all(level == "INFO" for s, level, text in events if "surfaced" in text)
    assert record.outcome == "goal"
    assert events[-1][0] == record.steps and "reached the goal" in events[-1][2]


def test_failure_deprivation_and_infinite_budget(tmp_path):
    """A hand-made failed run: the error, the belief-reset warning, and POMCP's inf budget left unplotted."""
    classes = np.zeros((3, 5), np.int8)
    classes[2, 3] = LAND
    grid = GridMap.synthetic(classes, name="strip")
    path = np.array([[1, c] for c in range(5)], np.int64)
    record = RunRecord(
        planner="pomcp", seed=0, scenario="strip", outcome="failed", failure_cause="grounding", steps=4,
        localizations=1, cumulative_collision_pct=100 * (0.25 + 0.0 + 1.0 + 0.125), total_return=-12.0,
        discounted_return=-12.0, start=(1, 0), goal=(1, 4),
        actions=["move", "localize", "move", "move"], commands=[3, -1, 3, 1],
        true_cells=np.array([[1, 0], [1, 1], [1, 1], [1, 2], [2, 3]]),
        dr_cells=np.array([[1, 0], [1, 1], [1, 1], [1, 2], [1, 3]]),
        failed_fraction=[0.25, 0.0, 1.0, 0.125], lam=[0.0, 0.5, 0.75, 1.5],
        c_hat=[float("inf"), 0.1, float("nan"), 0.05], rewards=[0, -5, 0, -10],
        planning_time_s=[0.01, 0.02, 0.03, 0.04], p_lo=[1, 1, 1, 1], deprived_steps=[2], particles=None,
    )
    out = rv.write_review(tmp_path / "fail.rrd", (grid, path), record)
    ent = read_entities(out)
    assert "/map/particles" not in ent  # the record kept none
    steps, values = column(ent["/metrics/risk/c_hat"], "Scalars:scalars")
    assert steps == [1, 3] and [v[0] for v in values] == [0.1, 0.05]
    # With no finite first budget the threshold falls back to the 10 % of docs/DESIGN.md, "Metrics".
    assert {v[0] for v in column(ent["/metrics/collision/threshold_pct"], "Scalars:scalars")[1]} == {10.0}
    events = [(s, r["TextLog:level"][0], r["TextLog:text"][0]) for s, r in ent["/events"]["rows"]]
    assert (2, "WARN") in [(s, lvl) for s, lvl, text in events if "every belief particle failed" in text]
    assert (0, "WARN") in [(s, lvl) for s, lvl, text in events if "25.0 %" in text]
    last = events[-1]
    assert last[0] == 4 and last[1] == "ERROR" and "grounding" in last[2] and "(2, 3)" in last[2]


# --- the map ------------------------------------------------------------------------------------------

def test_segmentation_image_is_the_grid_with_labelled_classes(tmp_path, synthetic_run):
    scenario, record = synthetic_run
    ent = read_entities(rv.write_review(tmp_path / "run.rrd", scenario, record))
    image = ent["/map/grid"]["static"]
    fmt = image["SegmentationImage:format"][0]
    h, w = scenario.grid.shape
    assert (fmt["height"], fmt["width"]) == (h, w)
    pixels = np.array(image["SegmentationImage:buffer"][0], np.uint8).reshape(h, w)
    np.testing.assert_array_equal(pixels, scenario.grid.classes)
    (context,) = ent["/map"]["static"]["AnnotationContext:context"]  # one context: a list of classes
    labels = {c["class_id"]: c["class_description"]["info"]["label"] for c in context}
    assert labels == {0: "water", 1: "land", 2: "no-surface"}
    colors = {c["class_id"]: c["class_description"]["info"]["color"] for c in context}  # 0xRRGGBBAA
    # distinct, and the palette of the grid's own files and pictures
    assert len(set(colors.values())) == 3
    assert {k: tuple((v >> s) & 0xFF for s in (24, 16, 8)) for k, v in colors.items()} == CLASS_COLOURS
    path_strip = ent["/map/path"]["static"]["LineStrips2D:strips"][0]
    assert path_strip == centres(scenario.path)
    assert ent["/notes"]["static"]["TextLog:text"][0].count("no geographic map")  # synthetic: said so
    assert not [e for e in ent if e.startswith("/geo")]


def test_schedule_points(tmp_path, synthetic_run):
    scenario, _ = synthetic_run
    schedule = [2, 5, len(scenario.path) - 2]
    ent = read_entities(rv.write_review(tmp_path / "plan.rrd", scenario, None, schedule=schedule))
    assert ent["/map/schedule"]["static"]["Points2D:positions"] == centres(scenario.path[schedule])
    assert "/map/particles" not in ent and "/events" not in ent  # a plan alone has no run
    with pytest.raises(ValueError, match="outside the path"):
        rv.write_review(tmp_path / "bad.rrd", scenario, None, schedule=[len(scenario.path)])


def test_blueprint_lays_out_the_views(tmp_path, synthetic_run, geo_run):
    synthetic = rv.write_review(tmp_path / "s.rrd", *synthetic_run)
    views = blueprint_views(synthetic)
    assert "2D" in views and "TextLog" in views and views.count("TimeSeries") == 5
    assert "Map" not in views
    assert "Map" in blueprint_views(rv.write_review(tmp_path / "g.rrd", *geo_run))


def test_geographic_entities_in_lat_lon_order(tmp_path, geo_run):
    scenario, record = geo_run
    fixes = [t for t, a in enumerate(record.actions) if a == "localize"]
    schedule = [1, 4]
    ent = read_entities(rv.write_review(tmp_path / "g.rrd", scenario, record, schedule=schedule))
    # Independent of the module: project the cell centres with pyproj ourselves.
    to_ll = Transformer.from_crs(32620, 4326, always_xy=True)

    def lat_lon(cells):
        cells = np.asarray(cells).reshape(-1, 2)
        x, y = scenario.grid.cell_to_xy(cells[:, 0], cells[:, 1])
        lon, lat = to_ll.transform(x, y)
        return np.column_stack([lat, lon])

    route = np.array(ent["/geo/route"]["static"]["GeoLineStrings:line_strings"][0])
    assert route.shape == (len(scenario.path), 2)
    assert np.all((route[:, 0] > 18.3) & (route[:, 0] < 18.4))    # latitude first: St. Thomas is at 18.3 N
    assert np.all((route[:, 1] > -65.0) & (route[:, 1] < -64.9))  # then longitude, 64.9 W
    np.testing.assert_allclose(route, lat_lon(scenario.path), rtol=0, atol=1e-9)
    for entity, cells in (("/geo/start", scenario.path[:1]), ("/geo/goal", scenario.path[-1:]),
                          ("/geo/schedule", scenario.path[schedule])):
        np.testing.assert_allclose(ent[entity]["static"]["GeoPoints:positions"], lat_lon(cells), atol=1e-9)
    steps, tracks = column(ent["/geo/true_track"], "GeoLineStrings:line_strings")
    assert steps == list(range(record.steps + 1))
    np.testing.assert_allclose(tracks[-1][0], lat_lon(record.true_cells), atol=1e-9)
    if fixes:
        steps, points = column(ent["/geo/surfacings"], "GeoPoints:positions")
        assert steps == fixes
        np.testing.assert_allclose(points[-1], lat_lon(record.localize_cells), atol=1e-9)


# --- the file ------------------------------------------------------------------------------------------

def test_file_is_complete_and_own_recording(tmp_path, synthetic_run):
    import rerun as rr

    a = rv.write_review(tmp_path / "a.rrd", *synthetic_run)
    b = rv.write_review(tmp_path / "b.rrd", *synthetic_run)
    reader_a, reader_b = RrdReader(a), RrdReader(b)
    assert len(reader_a.recordings()) == 1
    assert reader_a.recordings()[0].application_id == "w2l-mission"
    # The id is derived from the run, not drawn at random: the same review gets the same id, another name another.
    assert reader_a.recordings()[0].recording_id == reader_b.recordings()[0].recording_id
    c = rv.write_review(tmp_path / "c.rrd", *synthetic_run, recording_id="another plan")
    assert RrdReader(c).recordings()[0].recording_id != reader_a.recordings()[0].recording_id
    c.unlink()
    reader_a.store()  # needs the footer/manifest: the sink was closed before the rename
    assert rr.get_global_data_recording() is None  # nothing leaked into the process-global recording
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.rrd", "b.rrd"]  # no temporary files left


def test_failure_while_writing_keeps_the_old_file(tmp_path, synthetic_run, monkeypatch):
    target = tmp_path / "review.rrd"
    target.write_bytes(b"the user's old review")

    def boom(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(rv, "_log_run", boom)
    with pytest.raises(RuntimeError, match="disk on fire"):
        rv.write_review(target, *synthetic_run)
    assert target.read_bytes() == b"the user's old review"
    assert [p.name for p in tmp_path.iterdir()] == ["review.rrd"]


def test_mismatched_record_is_refused(tmp_path, synthetic_run):
    scenario, record = synthetic_run
    from dataclasses import replace

    broken = replace(record, lam=record.lam[:-1])
    with pytest.raises(ValueError, match="lam has"):
        rv.write_review(tmp_path / "x.rrd", scenario, broken)
    assert not list(tmp_path.iterdir())


def test_publish_modes(tmp_path, synthetic_run):
    assert rv.publish_review("none", tmp_path / "n.rrd", *synthetic_run) is None
    assert not (tmp_path / "n.rrd").exists()
    assert rv.publish_review("save", tmp_path / "s.rrd", *synthetic_run) == tmp_path / "s.rrd"
    assert RrdReader(tmp_path / "s.rrd").recordings()
    with pytest.raises(W2LError, match="unknown mode"):
        rv.publish_review("show", tmp_path / "x.rrd", *synthetic_run)


# --- the viewer and `w2l review` -------------------------------------------------------------------------

@pytest.fixture
def saved(tmp_path, synthetic_run) -> Path:
    return rv.write_review(tmp_path / "saved.rrd", *synthetic_run)


def test_viewer_without_display_is_a_clear_error(saved, monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is Linux-only")
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(var, raising=False)
    with pytest.raises(W2LError) as info:
        rv.open_in_viewer(saved)
    message = str(info.value)
    assert message.startswith("could not start the Rerun viewer: no display")
    assert f"`rerun {saved}`" in message and "\n" not in message


def fake_viewer(tmp_path: Path, body: str) -> str:
    exe = tmp_path / "fake-rerun"
    exe.write_text(f"#!/bin/sh\n{body}\n")
    exe.chmod(0o755)
    return str(exe)


@pytest.mark.skipif(sys.platform.startswith("win"), reason="shell-script stand-in for the viewer")
def test_viewer_that_exits_at_once_is_reported(saved, tmp_path):
    exe = fake_viewer(tmp_path, 'echo "INFO starting" >&2; echo "Error: no GPU adapter" >&2; exit 3')
    with pytest.raises(W2LError, match="could not start the Rerun viewer: Error: no GPU adapter"):
        rv.open_in_viewer(saved, executable=exe)


@pytest.mark.skipif(sys.platform.startswith("win"), reason="shell-script stand-in for the viewer")
def test_viewer_that_keeps_running_is_returned(saved, tmp_path):
    marker = tmp_path / "args"
    exe = fake_viewer(tmp_path, f'echo "$@" > {marker}; exec sleep 30')
    proc = rv.open_in_viewer(saved, executable=exe, wait_s=0.3)
    try:
        assert proc.poll() is None
        assert marker.read_text().strip() == str(saved)
    finally:
        proc.kill()
        proc.wait()


def test_real_viewer_binary_fails_cleanly_without_x_server(saved, monkeypatch):
    """The shipped `rerun` binary, pointed at a display that does not exist: its own error, one line."""
    exe = rv.rerun_executable()
    if exe is None or not sys.platform.startswith("linux") or os.path.exists("/tmp/.X11-unix/X97"):
        pytest.skip("needs the bundled rerun binary on Linux and no X server :97")
    monkeypatch.setenv("DISPLAY", ":97")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(W2LError) as info:
        rv.open_in_viewer(saved, executable=exe, wait_s=10.0)
    assert "could not start the Rerun viewer" in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("content", [None, b"not a recording at all", b"RRF2\x00\x01truncated"])
def test_w2l_review_bad_file_is_one_line(tmp_path, capsys, content):
    target = tmp_path / "missing.rrd"
    if content is not None:
        target.write_bytes(content)
    code = cli.main(["review", str(target)])
    err = capsys.readouterr().err
    assert code != 0
    assert err.count("\n") == 1 and str(target) in err and "Traceback" not in err


def test_w2l_review_summary(saved, capsys):
    assert cli.main(["review", str(saved), "--summary"]) == 0
    out = capsys.readouterr().out
    assert "/map/particles" in out and "/metrics/lambda" in out and "blueprint: yes" in out


def test_a_plan_review_shows_failing_executions_and_the_risk_against_the_budget(tmp_path):
    """The plan's review holds simulated executions of the schedule, failing ones drawn red and ending at the
    cause, the belief's risk so far against the budget, and fixes numbered 1..n as in the report."""
    from w2l_mission.cli import main

    out = tmp_path / "plan"
    assert main(["plan", "stt", "-o", str(out), "--runs", "300", "--simulations", "300", "--particles", "200",
                 "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    ent = read_entities(out / "review.rrd")
    executions = sorted({p.split("/")[3] for p in ent if p.startswith("/map/executions/")}, key=int)
    assert len(executions) >= 3
    failed_total = report["risk"]["failures"]
    ends = [p for p in ent if p.startswith("/map/executions/") and p.endswith("/end")]
    assert len(ends) == min(3, failed_total)      # every failing execution drawn has its end marked
    for path in ends:
        assert ent[path]["static"]["Points2D:labels"][0] in ("grounding", "left-map", "no-surface")
    n_fixes = len(report["schedule"]["surface_points"])
    labels = ent["/map/schedule"]["static"]["Points2D:labels"]
    assert labels == [f"fix {n}" for n in range(1, n_fixes + 1)]
    _, limit = column(ent["/metrics/budget/limit_pct"], "Scalars:scalars")
    assert {v[0] for v in limit} == {100 * report["budget"]["c_hat"]}
    _, risk = column(ent["/metrics/budget/risk_pct"], "Scalars:scalars")
    assert np.all(np.diff([v[0] for v in risk]) >= -1e-9)   # accumulated: never decreases
    # the review is the nominal run: its belief's risk as it accumulated along that run
    assert risk[-1][0] == pytest.approx(100 * report["planner"]["nominal_run"]["belief_p_fail"], rel=1e-6)


def test_rerun_connect_sends_the_review_to_a_running_viewer(tmp_path):
    """`w2l plan --rerun connect=URL` streams the review to a Rerun process that is already serving (here
    `rerun --save`, which writes what it receives), as a user's viewer would receive it."""
    import signal
    import socket
    import subprocess
    import time

    from w2l_mission.review.rerun_review import rerun_executable

    exe = rerun_executable()
    if exe is None:
        pytest.skip("no rerun executable")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    received = tmp_path / "received.rrd"
    server = subprocess.Popen([exe, "--save", str(received), "--port", str(port)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        time.sleep(3.0)   # the server binds its port
        out = tmp_path / "plan"
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        result = subprocess.run([sys.executable, "-m", "w2l_mission", "plan", "stt", "-o", str(out), "--runs", "200",
                                 "--simulations", "200", "--particles", "100", "--quiet", "--rerun",
                                 f"connect={url}"], capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        assert f"sent the review to the Rerun viewer at {url}" in result.stdout
        time.sleep(2.0)
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
    sent = read_entities(out / "review.rrd")
    got = read_entities(received)
    for entity in ("/map/grid", "/map/schedule", "/map/executions/1/true", "/metrics/budget/risk_pct"):
        assert entity in sent and entity in got, entity


@pytest.mark.parametrize("option", ["connect=http://example.org", "spawn=x", "show"])
def test_a_bad_rerun_option_is_one_line(tmp_path, capsys, option):
    from w2l_mission.cli import main

    assert main(["plan", "stt", "-o", str(tmp_path / "p"), "--rerun", option]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--rerun" in err, err
    assert not (tmp_path / "p").exists()


def test_the_map_view_opens_framed_on_the_route():
    """The web map's zoom fits the route's extent: a 4 km route at St. Thomas' latitude opens at street scale,
    a route ten times longer about three levels further out, and a single point does not zoom past the tiles."""
    from w2l_mission.review.rerun_review import map_zoom

    short = np.array([[18.33, -64.97], [18.335, -64.935]])          # about 3.7 km east-west
    long = np.array([[18.33, -64.97], [18.38, -64.62]])             # about 37 km
    assert 12.0 <= map_zoom(short) <= 14.0
    assert 2.5 <= map_zoom(short) - map_zoom(long) <= 4.0
    assert map_zoom(np.array([[18.33, -64.97]])) == 18.0
