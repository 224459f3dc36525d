"""`w2l plan` end to end on the bundled St. Thomas mission (small budgets), and the pieces it is made of."""

import json
import math

import numpy as np
import pytest
import shapely
from pyogrio.raw import read as ogr_read

from w2l_mission.cli import main
from w2l_mission.errors import NoSchedule
from w2l_mission.plan.pipeline import make_plan
from w2l_mission.problems.auv import build_auv_model
from w2l_mission.geo.path import route_indices
from w2l_mission.params import paper_params
from w2l_mission.scenario import builtin_scenario
from w2l_mission.sim.run import run_scenario
from dataclasses import replace

SMALL = ["--runs", "300", "--simulations", "300", "--particles", "200", "--quiet"]
FILES = ("plan.geojson", "plan.plan", "plan.waypoints", "plan.gpx", "plan.kml", "plan.csv", "plan.png",
         "tradeoff.png", "review.rrd", "report.json", "report.md")


@pytest.fixture(scope="module")
def stt():
    return builtin_scenario("stt")


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "stt"
    assert main(["plan", "stt", "-o", str(out), "--seed", "3", *SMALL]) == 0
    return out


def test_plan_writes_every_file(planned):
    for name in FILES:
        assert (planned / name).is_file() and (planned / name).stat().st_size > 0, name
    assert not list(planned.glob("*.part")) and not list(planned.glob(".*"))


def test_geojson_surface_points_are_the_scheduled_cells(planned, stt):
    report = json.loads((planned / "report.json").read_text())
    schedule = report["schedule"]["decision_points"]
    assert schedule == sorted(schedule) and len(set(schedule)) == len(schedule)
    meta, _fids, geometry, fields = ogr_read(planned / "plan.geojson")
    names = list(meta["fields"])
    geoms = shapely.from_wkb(geometry)
    points = [(g, {n: fields[i][k] for i, n in enumerate(names)}) for k, g in enumerate(geoms) if g.geom_type == "Point"]
    surfaced = [g for g, props in points if props["action"] == "surface"]
    # The stations of the metric model depend on the route and the navigation settings, not on the planner.
    cells = build_auv_model(stt, paper_params("cc-pomcp")).point_cells(schedule)
    lon, lat = stt.grid.cell_to_lonlat(cells[:, 0], cells[:, 1])
    assert len(surfaced) == len(schedule)
    for g, x, y in zip(surfaced, lon, lat):
        assert abs(g.x - x) < 1e-6 and abs(g.y - y) < 1e-6
    route = [g for g in geoms if g.geom_type == "LineString"][0]
    assert route.coords[0] == pytest.approx((points[0][0].x, points[0][0].y), abs=1e-9)
    start_lon, start_lat = stt.grid.cell_to_lonlat(*stt.start)
    goal_lon, goal_lat = stt.grid.cell_to_lonlat(*stt.goal)
    assert route.coords[0] == pytest.approx((float(start_lon), float(start_lat)), abs=1e-6)
    assert route.coords[-1] == pytest.approx((float(goal_lon), float(goal_lat)), abs=1e-6)
    # ETA and predicted risk never go backwards along the route.
    etas = [props["eta_s"] for _, props in points]
    risks = [props["cumulative_risk"] for _, props in points]
    assert etas == sorted(etas) and risks == sorted(risks)


def test_waypoints_file_surfaces_with_land_then_hold(planned):
    from pymavlink import mavwp

    loader = mavwp.MAVWPLoader()
    loader.load(str(planned / "plan.waypoints"))
    items = [loader.wp(i) for i in range(loader.count())]
    report = json.loads((planned / "report.json").read_text())
    lands = [i for i, wp in enumerate(items) if wp.command == 21]
    # One LAND per planned fix, then the final one at the goal (the last item), for recovery.
    assert len(lands) == len(report["schedule"]["surface_points"]) + 1 and lands[-1] == len(items) - 1
    hold = report["vehicle"]["gps_fix_hold_s"]
    for i in lands[:-1]:
        # The hold: a waypoint at the same point, p1 = the hold in whole seconds, just under the surface.
        after = items[i + 1]
        assert after.command == 16 and after.param1 == pytest.approx(math.ceil(hold))
        assert (after.x, after.y) == (items[i].x, items[i].y) and -1 <= after.z < 0
    transit = [wp for wp in items[1:] if wp.command == 16 and wp.param1 == 0]
    assert transit and all(wp.z == pytest.approx(-report["vehicle"]["transit_depth_m"]) for wp in transit)


def test_report_risk_figures_are_consistent(planned):
    report = json.loads((planned / "report.json").read_text())
    risk = report["risk"]
    # the exported schedule's executions: --runs, doubled until its interval decided against the budget
    cert = report["certification"]
    assert cert["runs_tried"][0] == 300 and risk["runs"] == cert["runs"] == cert["runs_tried"][-1]
    assert all(b == min(2 * a, cert["max_runs"]) for a, b in zip(cert["runs_tried"], cert["runs_tried"][1:]))
    assert all(c["runs"] == 300 for c in report["comparison"])
    assert risk["failures"] == sum(risk["by_cause"].values())
    assert risk["failures"] + risk["successes"] + risk["timeouts"] == risk["runs"]
    lo, hi = risk["p_fail_ci95"]
    assert 0 <= lo <= risk["p_fail"] <= hi <= 1
    policies = [c["policy"] for c in report["comparison"]]
    assert policies == ["no planned fix", "m1", "m2", "m3"]
    assert report["planner"]["seed"] == 3 and report["versions"]["numba"]
    # within the budget means certified: the interval's upper end at or under c_hat, never the point estimate
    assert report["budget"]["within"] == (hi <= report["budget"]["c_hat"]) == (cert["verdict"] == "within")
    md = (planned / "report.md").read_text()
    assert f"Surfaces {len(report['schedule']['surface_points'])} times" in md


def test_review_holds_one_particle_frame_per_step(planned):
    from rerun.chunk import RrdReader

    reader = RrdReader(planned / "review.rrd")
    rows = 0
    for chunk in reader.stream():
        if chunk.entity_path == "/map/particles" and not chunk.is_static:
            rows += chunk.num_rows
    report = json.loads((planned / "report.json").read_text())
    assert rows == report["planner"]["nominal_run"]["steps"] + 1


def test_nominal_run_keeps_the_vehicle_where_it_believes_it_is(stt):
    params = paper_params("cc-pomcp").with_changes(simulations=200, particles=200)
    record = run_scenario(stt, "cc-pomcp", seed=1, params=params, nominal=True)
    assert record.outcome == "goal"
    assert np.array_equal(record.true_cells, record.dr_cells)


def test_same_seed_same_plan(stt):
    params = paper_params("cc-pomcp").with_changes(simulations=200, particles=200)
    a = make_plan(stt, seed=5, runs=200, params=params, keep_particles=False)
    b = make_plan(stt, seed=5, runs=200, params=params, keep_particles=False)
    assert a.schedule == b.schedule
    assert a.chosen.risk.to_json() == b.chosen.risk.to_json()


def test_the_runs_in_flight_give_the_same_figures_on_one_thread_or_four(stt, monkeypatch):
    """The belief's prediction and the online runs fly on threads beside the rest of the plan (`start_plan`),
    the leg passes and the optimum's refinement trials and curve rows on threads of their own; every run, pass
    and count seeds its own stream, so one thread or four, waited for at once (`make_plan`) or after other work
    (`finish`), give the same plan bit for bit."""
    import os

    from w2l_mission.plan import pipeline

    params = paper_params("cc-pomcp").with_changes(simulations=100, particles=100)
    options = dict(seed=2, runs=100, params=params, keep_particles=False, online_runs=3)
    monkeypatch.setattr(os, "cpu_count", lambda: 1)
    one = make_plan(stt, **options)
    monkeypatch.setattr(os, "cpu_count", lambda: 4)
    flying = pipeline.start_plan(stt, **options)
    assert set(flying.pending) == {"predicted", "online"} and flying.predicted is None and flying.online is None
    assert flying.schedule == one.schedule   # what does not need them is there before they end
    four = flying.finish()
    assert not four.pending and four.threads is None and four.finish() is four
    assert four.predicted == one.predicted and four.online == one.online and four.online.runs == 3
    assert four.chosen.risk.to_json() == one.chosen.risk.to_json() and four.optimum.curve == one.optimum.curve
    assert four.optimum.tried == one.optimum.tried
    assert {"prediction_s", "online_s"} <= set(four.timings_s)


def test_route_keeps_start_goal_and_surfacings_and_its_legs_stay_off_land(stt):
    from w2l_mission.geo.path import _leg_touches_land

    schedule = [10, 40, 80]
    indices = route_indices(stt.grid, stt.path, schedule)
    assert indices[0] == 0 and indices[-1] == len(stt.path) - 1
    assert set(schedule) <= set(indices) and indices == sorted(indices)
    assert len(indices) < len(stt.path) / 2
    for a, b in zip(indices[:-1], indices[1:]):
        assert not _leg_touches_land(stt.grid, stt.path[a], stt.path[b])


def test_refuses_a_non_empty_folder_and_keeps_what_is_there(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "plan.geojson").write_text("mine")
    assert main(["plan", "stt", "-o", str(out), *SMALL]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not empty" in err[0] and "--force" in err[0]
    assert (out / "plan.geojson").read_text() == "mine"


@pytest.mark.parametrize("argv, expected", [
    (["plan", "no/such/mission.toml"], "mission.toml"),
    (["plan", "training"], "synthetic grid"),
    (["plan", "stt", "--runs", "0"], "--runs"),
])
def test_bad_input_is_one_line_and_non_zero(tmp_path, capsys, argv, expected):
    code = main([*argv, "-o", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and expected in err[0] and "Traceback" not in err[0]


def test_an_output_path_under_a_file_is_refused(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["plan", "stt", "-o", str(blocker / "out"), *SMALL]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "output folder" in err[0]


def test_an_interrupted_plan_leaves_no_half_written_file(tmp_path, monkeypatch):
    import w2l_mission.plan.report as report

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "write_report", boom)
    out = tmp_path / "out"
    assert main(["plan", "stt", "-o", str(out), *SMALL, "--rerun", "none"]) == 130
    assert not (out / "report.json").exists()
    # Nothing was complete, so no folder appears (not even an empty one), and no staging folder stays.
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".") or p.suffix == ".part"]


def test_a_named_configuration_plans_with_its_own_parameters(tmp_path):
    out = tmp_path / "paper"
    assert main(["plan", "stt", "-o", str(out), "--planner", "cc-pomcp-paper", "--rerun", "none", *SMALL]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["planner"]["name"] == "cc-pomcp-paper" and report["planner"]["base_planner"] == "cc-pomcp"
    params = report["planner"]["params"]
    assert params["horizon"] == "steps" and params["gamma"] == 0.9 and params["simulations"] == 300
    assert report["risk"]["policy"] == "cc-pomcp-paper"


def test_surfacing_points_are_at_depth_zero_and_transit_points_at_transit_depth(planned):
    meta, _fids, geometry, fields = ogr_read(planned / "plan.geojson")
    names = list(meta["fields"])
    action, depth = fields[names.index("action")], fields[names.index("depth_m")]
    report = json.loads((planned / "report.json").read_text())
    points = [(a, d) for a, d in zip(action, depth) if a]
    assert {d for a, d in points if a == "surface"} == {0.0}
    assert {d for a, d in points if a == "transit"} == {report["vehicle"]["transit_depth_m"]}


def test_a_nominal_run_that_never_arrives_is_not_exported(stt):
    limited = replace(stt, model=replace(stt.model, max_steps=5))
    params = paper_params("cc-pomcp").with_changes(simulations=50, particles=50)
    with pytest.raises(NoSchedule, match="did not bring the vehicle to the goal.*timeout after 5 steps"):
        make_plan(limited, seed=1, runs=10, params=params, keep_particles=False)


def test_spawn_without_a_display_still_writes_the_report(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_SOCKET", raising=False)
    out = tmp_path / "spawn"
    # The plan succeeded: a viewer that cannot start is a note, not a failed command (issue 11, item 9).
    assert main(["plan", "stt", "-o", str(out), "--rerun", "spawn", *SMALL]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("note: ") and "Rerun viewer" in err[0]
    for name in FILES:
        assert (out / name).is_file(), name


def test_over_budget_warning_goes_to_stderr(tmp_path, capsys, monkeypatch):
    import w2l_mission.plan.report as report

    monkeypatch.setattr(report, "within_budget", lambda result: False)
    assert main(["plan", "stt", "-o", str(tmp_path / "out"), "--rerun", "none", *SMALL]) == 0
    captured = capsys.readouterr()
    warning = [line for line in captured.err.splitlines() if line.startswith("warning:")]
    assert len(warning) == 1 and "above the planner's failure budget" in warning[0]
    assert not any(line.lstrip().startswith("warning") for line in captured.out.splitlines())


def test_report_json_has_one_schema_for_every_policy_a_version_and_a_relative_mission(planned):
    """report.json as another program reads it: a format version; the mission file relative to the output
    folder (the folder can move with it); every policy, the exported one and the comparison, with the same keys
    and the Monte-Carlo figures at the top level; timings apart from the results."""
    from pathlib import Path

    report = json.loads((planned / "report.json").read_text())
    assert report["format_version"] == 2
    mission = Path(report["mission"]["file"])
    assert not mission.is_absolute()
    assert (planned / mission).resolve() == (Path(__file__).resolve().parent.parent / "missions" / "stt.toml")
    policies = [report["risk"], *report["comparison"]]
    keys = {frozenset(p) for p in policies}
    assert len(keys) == 1, keys
    for p in policies:
        assert "risk" not in p and isinstance(p["decision_points"], list) and isinstance(p["every_k_moves"], int)
        assert 0.0 <= p["p_fail_ci95"][0] <= p["p_fail"] <= p["p_fail_ci95"][1] <= 1.0
    kinds = {p["policy"]: (p["kind"], p["every_k_moves"]) for p in policies}
    assert kinds["m2"] == ("every k moves", 2) and kinds["no planned fix"] == ("fixed schedule", 0)
    assert report["risk"]["decision_points"] == report["schedule"]["decision_points"]
    assert "stages_s" in report["timings"] and "timings_s" not in report
    assert "median_decision_ms" not in report["planner"]["nominal_run"]
