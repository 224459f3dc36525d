"""The study of the product (docs/DESIGN.md, "The environments of the study"): the real-map missions in their own
model, with online CC-POMCP, the optimal fixed schedule, the re-planning baseline and the static policies, and
the fixes and failures with 95 % intervals."""

import json
import math

import pytest
from scipy import stats

from w2l_mission.cli import main
from w2l_mission.sim import metrics as met
from w2l_mission.study import StudyOptions, make_spec, replay, run_study
from w2l_mission.study.spec import DEFAULT_CONFIGS, PRODUCT_CONFIGS, SCHEDULE_CONFIGS

SMALL = {"simulations": 100, "particles": 100}


def test_the_environments_are_the_bundled_missions_by_name_and_pick_their_configurations():
    assert make_spec(envs=["stt", "stt-chart", "stt-west", "stt-traffic"]).configs == PRODUCT_CONFIGS
    # ENV-STT of the paper is the paper-grid mission of its own name: the paper's configurations
    assert make_spec(envs=["stt-paper"]).configs == DEFAULT_CONFIGS
    assert make_spec(envs=["stt", "tunnel"]).configs == DEFAULT_CONFIGS
    assert make_spec().envs == ("training", "training-nolanes", "tunnel", "stt-paper")


@pytest.mark.parametrize("argv, message", [
    (["--envs", "st-thomas"], "--envs: unknown environment 'st-thomas'; choose from training, training-nolanes, "
                              "tunnel, harbour, reef, stt, stt-paper, stt-chart, stt-west, stt-traffic"),
    (["--envs", "stt", "--planners", "optimum"], "--planners: unknown planner configuration 'optimum'; choose from "
                                                 "cc-pomcp, cc-pomcp-paper, cc-pomcp-priced, pomcp, m1, m2, m3, "
                                                 "optimal, replan"),
])
def test_an_unknown_name_is_one_line_listing_the_valid_ones(tmp_path, capsys, argv, message):
    assert main(["study", *argv, "--runs", "1", "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"w2l study: error: {message}", err
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def product(tmp_path_factory):
    outdir = tmp_path_factory.mktemp("product") / "out"
    spec = make_spec(envs=["stt"], runs=4, seed=3, **SMALL)
    result = run_study(spec, outdir, StudyOptions(jobs=1, progress=False, figures=False, log=lambda _: None))
    return outdir, result


def test_the_product_study_flies_every_policy_on_the_mission_in_metres(product):
    outdir, result = product
    assert result.spec.configs == PRODUCT_CONFIGS
    manifest = json.loads((outdir / "study.json").read_text())
    flown = manifest["schedules"]["stt"]
    assert flown["verdict"] == "within" and flown["fixes"] == len(flown["schedule"]) >= 1
    lines = {(x["config"], x["run"]): x for x in result.lines}
    for run in range(4):
        # the fixed schedules fly the online planner's seeds: the same vehicle noise run for run
        assert lines[("optimal", run)]["seed"] == lines[("replan", run)]["seed"] == lines[("cc-pomcp", run)]["seed"]
        assert lines[("optimal", run)]["localizations"] >= flown["fixes"] or lines[("optimal", run)]["outcome"] == "failed"
    for config in SCHEDULE_CONFIGS:
        record = replay(outdir, "stt", config, 1)
        line = lines[(config, 1)]
        assert (record.steps, record.localizations, record.outcome) == (line["steps"], line["localizations"],
                                                                       line["outcome"])


def test_fixes_and_failures_carry_95_percent_intervals(product):
    outdir, result = product
    manifest = json.loads((outdir / "study.json").read_text())
    rows = {r["config"]: r for r in manifest["intervals"]}
    assert set(rows) == set(PRODUCT_CONFIGS)
    for config, row in rows.items():
        fixes = [x["localizations"] for x in result.lines if x["config"] == config]
        failed = sum(x["outcome"] == "failed" for x in result.lines if x["config"] == config)
        mean = sum(fixes) / len(fixes)
        sd = math.sqrt(sum((f - mean) ** 2 for f in fixes) / (len(fixes) - 1))
        half = stats.t.ppf(0.975, len(fixes) - 1) * sd / math.sqrt(len(fixes))
        assert row["runs"] == 4 and row["fixes_mean"] == pytest.approx(mean)
        assert row["fixes_ci95"] == pytest.approx([mean - half, mean + half])
        assert row["failure_ci95"] == pytest.approx(list(met.wilson_interval(failed, 4)))
    text = (outdir / "summary.md").read_text()
    assert "| stt | replan | 4 |" in text and "failure % [95 % CI, Wilson]" in text
