"""The application layer: the jobs return named results, and what they return is what they wrote."""

from __future__ import annotations

import json
from dataclasses import replace

from w2l_mission.app.plan import PLAN_FILES, PlanRequest, plan_mission
from w2l_mission.app.study import StudyRequest, run_study_job
from w2l_mission.study import StudyOptions


def test_the_plan_job_returns_what_it_wrote(tmp_path):
    stages = []
    outcome = plan_mission(PlanRequest(mission="stt", output=tmp_path / "out", runs=200, simulations=100,
                                       particles=100, online_runs=0, review="none"),
                           progress=lambda stage, done, total: stages.append(stage))
    assert outcome.outdir == (tmp_path / "out") and not outcome.has_review
    assert sorted(p.name for p in outcome.outdir.iterdir()) == sorted(outcome.written.values())
    assert set(outcome.written.values()) <= set(PLAN_FILES) and "review.rrd" not in outcome.written.values()
    report = json.loads((outcome.outdir / "report.json").read_text())
    assert report["schedule"]["decision_points"] == outcome.result.schedule
    assert len(outcome.plan.waypoints) == report["path"]["mission_waypoints"]
    assert "nominal run" in stages and stages[-1] is None   # the planning's end is said


def test_the_study_job_resumes_with_the_options_the_study_was_started_with(tmp_path):
    quiet = StudyOptions(jobs=1, progress=False, figures=False, log=lambda text: None)
    first = run_study_job(StudyRequest(output=tmp_path / "s", envs=["training"], configs=["m1"], runs=2,
                                       options=replace(quiet, max_new_runs=1)))
    assert not first.complete and len(first.result.lines) == 1
    resumed = run_study_job(StudyRequest(output=tmp_path / "s", options=replace(quiet, resume=True)))
    assert resumed.complete and resumed.result.resumed == 1 and resumed.result.executed == 1
    assert resumed.result.spec == first.result.spec
