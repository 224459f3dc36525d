"""A third vehicle model from its own package (`examples/drift_line`), registered only there, planned and
reported by `w2l plan` like the built-in ones: adding a model is writing one package against the contract."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm

REPO = Path(__file__).resolve().parent.parent
MISSIONS = REPO / "missions"
SMALL = ["--runs", "400", "--simulations", "300", "--particles", "200", "--quiet", "--rerun", "none"]


@pytest.fixture(scope="module")
def drift_line():
    sys.path.insert(0, str(REPO / "examples"))
    try:
        import drift_line
    finally:
        sys.path.remove(str(REPO / "examples"))
    return drift_line


def drift_mission(tmp_path: Path) -> Path:
    """St. Thomas with the drift-line model: 2 % cross-track drift, a 100 m corridor (the route's clearance)."""
    text = (MISSIONS / "stt.toml").read_text().replace("../maps/", str(REPO / "maps") + "/")
    head, _sep, _tail = text.partition("\n[vehicle.navigation]")
    path = tmp_path / "drift.toml"
    path.write_text(head + '\n[vehicle.navigation]\nmodel = "drift-line"\ncross_track_pct = 2.0\n')
    return path


def test_an_unregistered_model_is_refused_in_one_line(tmp_path, capsys):
    from w2l_mission.cli import main

    mission = drift_mission(tmp_path)
    mission.write_text(mission.read_text().replace('"drift-line"', '"no-such-model"'))
    assert main(["plan", str(mission), "-o", str(tmp_path / "out"), *SMALL]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    assert "vehicle.navigation.model" in err and "'no-such-model'" in err and "'metric'" in err, err


def test_w2l_plan_plans_and_reports_a_mission_with_the_toy_model(drift_line, tmp_path):
    from w2l_mission.cli import main
    from w2l_mission.model_registry import MODELS
    from w2l_mission.plan.schedule import clopper_pearson

    assert "drift-line" in MODELS and MODELS["drift-line"] is drift_line.build
    out = tmp_path / "out"
    assert main(["plan", str(drift_mission(tmp_path)), "-o", str(out), "--seed", "5", *SMALL]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["navigation"]["model"] == "drift-line"
    for name in ("plan.plan", "plan.waypoints", "plan.geojson", "report.md"):
        assert (out / name).stat().st_size > 0, name
    # The certified risk is the model's own: a fix resets the error and draws a new rate, so a leg of L metres
    # is lost with P(|N(0, 1)| > w / (sigma L)), and the legs are independent.
    schedule = report["schedule"]["decision_points"]
    cell = report["grid"]["cell_size_m"]
    ends = [0, *schedule, report["path"]["decision_points"] - 1]
    legs_m = np.diff(ends) * cell
    exact = 1.0 - np.prod([1.0 - 2.0 * norm.sf(100.0 / (0.02 * leg)) for leg in legs_m])
    risk = report["risk"]
    # the corridor's losses; a surfacing off the track may also fall in a no-surface zone (cause no-surface)
    lo, hi = clopper_pearson(risk["by_cause"]["grounding"], risk["runs"])
    assert lo - 0.005 <= exact <= hi + 0.005, (exact, risk)
    assert report["certification"]["verdict"] == "within" and risk["p_fail"] <= report["budget"]["c_hat"], risk


def test_a_name_registered_twice_is_refused_and_the_built_in_names_come_first(drift_line):
    from w2l_mission.model_registry import MODELS, register

    assert list(MODELS)[:2] == ["metric", "paper-grid"] and "drift-line" in list(MODELS)
    assert register("drift-line", drift_line.build) is drift_line.build   # the same builder again: harmless
    with pytest.raises(ValueError, match="already registered"):
        register("drift-line", lambda scenario, params: None)
    assert "no-such-model" not in MODELS and ["a"] not in MODELS
    with pytest.raises(KeyError, match="no-such-model"):
        MODELS["no-such-model"]


def test_the_toy_model_keeps_the_contract(drift_line):
    from w2l_mission.problems.auv.contract import AuvModel
    from w2l_mission.scenario import load_scenario

    assert isinstance(drift_line.DriftLineModel, type)
    scenario = load_scenario(MISSIONS / "stt.toml")
    from w2l_mission.params import default_params

    auv = drift_line.build(scenario, default_params("cc-pomcp"))
    assert isinstance(auv, AuvModel)
    assert math.isclose(auv.route_length_m, (auv.n_points - 1) * scenario.grid.cell_size)


def test_an_installed_package_s_model_is_found_by_the_command_line_through_its_entry_point(tmp_path):
    """The package as pip would install it (its metadata naming the module that registers the model, group
    `w2l_mission.models`), in a fresh `w2l plan` process that nobody told about it."""
    site = tmp_path / "site"
    info = site / "drift_line_example-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: drift-line-example\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[w2l_mission.models]\ndrift-line = drift_line\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(REPO / "examples"), str(REPO)])}
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "w2l_mission", "plan", str(drift_mission(tmp_path)), "-o", str(out),
                           "--runs", "200", "--simulations", "100", "--particles", "100", "--quiet", "--rerun", "none"],
                          env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert json.loads((out / "report.json").read_text())["navigation"]["model"] == "drift-line"
