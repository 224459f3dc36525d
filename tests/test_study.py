"""The study (issue 5): results file, metrics, figures, seeds and replay, resume after an interruption,
process pool and Dask giving the same runs, the configuration registry, and one-line errors for bad input.

The studies here are small (a few runs, reduced simulations and particles) so the default suite stays fast;
one covers all four environments at paper parameters with 3 runs each.
"""

import csv
import json
import math
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from w2l_mission.params import PLANNER_REGISTRY, paper_params
from w2l_mission.cli import main
from w2l_mission.errors import W2LError
from w2l_mission.scenario import builtin_scenario
from w2l_mission.sim import configs as cfg
from w2l_mission.sim import metrics as met
from w2l_mission.plan.allocation import run_planner
from w2l_mission.study import (
    RESULTS_NAME, StudyOptions, make_spec, read_results, record_summary, replay, replay_command, run_seed,
    run_study, spec_from_manifest, without_timing,
)
from w2l_mission.study.spec import schedule_seed
from w2l_mission.study.store import LINE_FIELDS

REPO = Path(__file__).resolve().parent.parent
ENVS = ("training", "tunnel")
CONFIGS = ("cc-pomcp", "pomcp", "m1", "m2")
RUNS = 3
SMALL = {"simulations": 60, "particles": 60}


def small_spec(**changes):
    args = {"envs": ENVS, "configs": CONFIGS, "runs": RUNS, "seed": 7, **SMALL, **changes}
    return make_spec(**args)


def lines_of(outdir: Path) -> list[dict]:
    return [json.loads(line) for line in (outdir / RESULTS_NAME).read_text().splitlines()]


def by_key(lines):
    return {(x["env"], x["config"], x["run"]): without_timing(x) for x in lines}


def summary_rows(outdir: Path, drop_timing=True) -> list[dict]:
    with open(outdir / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if drop_timing:
        for row in rows:
            for column in met.TIMING_COLUMNS:
                row.pop(column)
    return rows


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """The reference: a small study run uninterrupted, in this process."""
    outdir = tmp_path_factory.mktemp("study") / "out"
    result = run_study(small_spec(), outdir, StudyOptions(jobs=1, progress=False, log=lambda _: None))
    return outdir, result


# --- the results file, summary and figures ----------------------------------------------------------------


def test_results_file_has_one_valid_line_per_run(study):
    outdir, result = study
    lines = lines_of(outdir)
    assert len(lines) == len(ENVS) * len(CONFIGS) * RUNS == len(result.lines)
    assert set(by_key(lines)) == {(e, c, r) for e in ENVS for c in CONFIGS for r in range(RUNS)}
    for line in lines:
        assert set(line) == set(LINE_FIELDS)
        assert line["seed"] == run_seed(7, line["env"], line["config"], line["run"])
        assert line["planner"] == cfg.CONFIGS[line["config"]].planner
        assert line["outcome"] in ("goal", "failed", "timeout")
        assert (line["failure_cause"] is None) == (line["outcome"] != "failed")
        assert line["steps"] >= 1 and len(line["planning_ms"]) == line["steps"]
        assert line["localizations"] == len(line["localize_cells"])
        assert line["cumulative_collision_pct"] >= 0
        assert "particles" not in line
        if line["config"] in ("m1", "m2"):
            # a static policy surfaces every k-th step (at least until it fails)
            k = {"m1": 1, "m2": 2}[line["config"]]
            assert line["localizations"] >= line["steps"] // (k + 1)
    # Static policies cross a lane: at least one of the 12 static runs must fail by surfacing in it.
    assert any(x["failure_cause"] == "no-surface" for x in lines if x["config"] in ("m1", "m2"))


def test_summary_csv_columns_counts_and_ranges(study):
    outdir, result = study
    rows = summary_rows(outdir, drop_timing=False)
    assert tuple(rows[0]) == met.COLUMNS
    assert [(r["env"], r["config"]) for r in rows] == [(e, c) for e in ENVS for c in CONFIGS]
    lines = lines_of(outdir)
    for row in rows:
        mine = [x for x in lines if (x["env"], x["config"]) == (row["env"], row["config"])]
        assert int(row["runs"]) == RUNS == len(mine)
        rates = {k: float(row[k]) for k in row if k.endswith("_rate")}
        assert all(0.0 <= v <= 1.0 for v in rates.values())
        assert math.isclose(rates["success_rate"] + rates["failure_rate"] + rates["timeout_rate"], 1.0)
        assert math.isclose(rates["grounding_rate"] + rates["left_map_rate"] + rates["no_surface_rate"],
                            rates["failure_rate"])
        assert float(row["failure_ci95_lo"]) <= rates["failure_rate"] <= float(row["failure_ci95_hi"])
        assert math.isclose(rates["success_rate"], sum(x["outcome"] == "goal" for x in mine) / RUNS)
        assert math.isclose(float(row["localizations_mean"]), sum(x["localizations"] for x in mine) / RUNS,
                            rel_tol=1e-5)
        assert math.isclose(float(row["collision_pct_mean"]),
                            sum(x["cumulative_collision_pct"] for x in mine) / RUNS, rel_tol=1e-5)
        assert float(row["decision_ms_median"]) <= float(row["decision_ms_p90"])
    # where it surfaced: localizations.csv adds up to the localization counts
    with open(outdir / "localizations.csv", newline="") as f:
        counts = list(csv.DictReader(f))
    assert sum(int(c["count"]) for c in counts) == sum(x["localizations"] for x in lines)


def test_summary_markdown_and_figures(study):
    outdir, result = study
    text = (outdir / "summary.md").read_text()
    # a row per cell in the metrics table and in the intervals table
    assert text.count("\n| training |") == 2 * len(CONFIGS) and text.count("\n| tunnel |") == 2 * len(CONFIGS)
    assert "w2l run " in text and "--seed " in text
    names = {p.name for p in (outdir / "figures").iterdir()}
    stems = ["failure_rates", "collision", "localizations"] + [f"heatmap_{e}" for e in ENVS]
    assert names == {f"{s}.{ext}" for s in stems for ext in ("png", "pdf")}
    for stem in stems:
        assert (outdir / "figures" / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (outdir / "figures" / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-"


# --- seeds and replay -------------------------------------------------------------------------------------


def test_run_seed_is_stable_and_distinct():
    # Pinned: a change here silently changes every published study's runs.
    assert run_seed(0, "training", "cc-pomcp", 0) == 2918705880906172136
    seeds = {run_seed(s, e, c, r) for s in (0, 1) for e in ("training", "tunnel") for c in ("cc-pomcp", "pomcp")
             for r in range(20)}
    assert len(seeds) == 2 * 2 * 2 * 20
    assert all(0 <= s < 2 ** 63 for s in seeds)
    # Not Python's hash(): the same in a fresh interpreter (PYTHONHASHSEED differs per process).
    out = subprocess.run([sys.executable, "-c", "from w2l_mission.study import run_seed; "
                          "print(run_seed(3, 'stt', 'm2', 41))"], capture_output=True, text=True, check=True,
                         cwd=REPO, env={**os.environ, "PYTHONHASHSEED": "123"})
    assert int(out.stdout) == run_seed(3, "stt", "m2", 41)


def test_replay_with_the_api_and_w2l_run_gives_the_same_record(study, capsys):
    outdir, result = study
    spec = result.spec
    line = next(x for x in result.lines if x["env"] == "tunnel" and x["config"] == "cc-pomcp" and x["run"] == 2)
    # 1. the API with the recorded seed, its budget allocated by the schedule planned on the study's seed
    params = builtin_scenario("tunnel").planners["cc-pomcp"].with_changes(**SMALL)
    record = run_planner(builtin_scenario("tunnel"), "cc-pomcp", params, seed=line["seed"],
                         reference_seed=schedule_seed(spec.seed, "tunnel"))
    replayed = record_summary(record, env="tunnel", config="cc-pomcp", run=2, wall_s=0.0)
    assert without_timing(replayed) == without_timing(line)
    # 2. the study's replay()
    assert without_timing(record_summary(replay(outdir, "tunnel", "cc-pomcp", 2), env="tunnel",
                                         config="cc-pomcp", run=2, wall_s=0)) == without_timing(line)
    # 3. the printed command, literally
    command = shlex.split(replay_command(line, spec))
    assert command[:2] == ["w2l", "run"]
    assert main(command[1:] + ["--json"]) == 0
    full = json.loads(capsys.readouterr().out)
    assert (full["outcome"], full["failure_cause"], full["steps"], full["localizations"], full["seed"]) == \
        (line["outcome"], line["failure_cause"], line["steps"], line["localizations"], line["seed"])
    assert full["cumulative_collision_pct"] == line["cumulative_collision_pct"]
    assert full["total_return"] == line["total_return"]


# --- resume -----------------------------------------------------------------------------------------------


def test_interrupted_then_resumed_gives_the_same_summary(study, tmp_path):
    reference, _ = study
    outdir = tmp_path / "s"
    partial = run_study(small_spec(), outdir, StudyOptions(jobs=1, progress=False, log=lambda _: None, max_new_runs=5))
    assert len(lines_of(outdir)) == 5 and not (outdir / "summary.csv").exists()
    assert len(partial.lines) == 5
    # resume in two more slices, the last one on two processes
    run_study(small_spec(), outdir, StudyOptions(jobs=1, resume=True, progress=False, log=lambda _: None, max_new_runs=4))
    done = run_study(small_spec(), outdir, StudyOptions(jobs=2, resume=True, progress=False, log=lambda _: None))
    assert done.resumed == 9 and done.executed == len(ENVS) * len(CONFIGS) * RUNS - 9
    assert by_key(lines_of(outdir)) == by_key(lines_of(reference))
    assert summary_rows(outdir) == summary_rows(reference)
    sessions = json.loads((outdir / "study.json").read_text())["sessions"]
    assert [s["executed"] for s in sessions] == [5, 4, 15] and sessions[-1]["complete"]
    # resuming a finished study runs nothing and rewrites the same summary
    again = run_study(small_spec(), outdir, StudyOptions(jobs=1, resume=True, progress=False, log=lambda _: None, figures=False))
    assert again.executed == 0 and summary_rows(outdir) == summary_rows(reference)


def test_killed_study_resumes_from_its_results_file(study, tmp_path):
    """A real interruption: SIGKILL the `w2l study` process after a few lines, then --resume."""
    reference, _ = study
    outdir = tmp_path / "killed"
    argv = [sys.executable, "-m", "w2l_mission", "study", "--envs", *ENVS, "--planners", *CONFIGS, "--runs",
            str(RUNS), "--seed", "7", "--simulations", "60", "--particles", "60", "--jobs", "1", "--no-progress",
            "--no-figures", "-o", str(outdir)]
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    results = outdir / RESULTS_NAME
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if results.exists() and results.read_bytes().count(b"\n") >= 3:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kept = results.read_bytes().count(b"\n")
    assert 3 <= kept < len(ENVS) * len(CONFIGS) * RUNS   # killed mid-study, not after it
    assert proc.returncode == -signal.SIGKILL
    assert main(["study", "--resume", "--jobs", "1", "--no-progress", "--no-figures", "-o", str(outdir)]) == 0
    assert by_key(lines_of(outdir)) == by_key(lines_of(reference))
    assert summary_rows(outdir) == summary_rows(reference)


def test_truncated_or_corrupt_results_are_reported_with_the_line_number(study, tmp_path):
    reference, _ = study
    outdir = tmp_path / "t"
    run_study(small_spec(), outdir, StudyOptions(jobs=1, progress=False, log=lambda _: None, max_new_runs=6))
    results = outdir / RESULTS_NAME
    good = results.read_bytes()
    # a write cut off half way through line 7
    results.write_bytes(good + good.splitlines(keepends=True)[0][:40])
    with pytest.raises(W2LError, match=r"results\.jsonl: line 7: incomplete line"):
        run_study(small_spec(), outdir, StudyOptions(jobs=1, resume=True, progress=False, log=lambda _: None))
    assert results.read_bytes() == good + good.splitlines(keepends=True)[0][:40]  # never overwritten
    # garbage in the middle
    rows = good.splitlines(keepends=True)
    results.write_bytes(b"".join(rows[:2] + [b"{not json\n"] + rows[2:]))
    with pytest.raises(W2LError, match=r"line 3: not valid JSON"):
        run_study(small_spec(), outdir, StudyOptions(jobs=1, resume=True, progress=False, log=lambda _: None))
    # a line from another study (its seed does not match)
    doctored = json.loads(rows[1])
    doctored["seed"] += 1
    results.write_bytes(b"".join([rows[0], json.dumps(doctored).encode() + b"\n"] + rows[2:]))
    with pytest.raises(W2LError, match=r"line 2: run .* has seed"):
        run_study(small_spec(), outdir, StudyOptions(jobs=1, resume=True, progress=False, log=lambda _: None))
    # a missing field, and a duplicated run
    short = json.loads(rows[0])
    del short["steps"]
    results.write_bytes(json.dumps(short).encode() + b"\n")
    with pytest.raises(W2LError, match=r"line 1: missing field 'steps'"):
        read_results(results)
    results.write_bytes(rows[0] + rows[0])
    with pytest.raises(W2LError, match=r"line 2: run .* appears twice"):
        read_results(results)
    # repaired: the study completes with the reference's results
    results.write_bytes(good)
    run_study(small_spec(), outdir, StudyOptions(jobs=1, resume=True, progress=False, log=lambda _: None, figures=False))
    assert by_key(lines_of(outdir)) == by_key(lines_of(reference))


def test_resume_refuses_other_options_and_refuses_a_non_empty_folder_without_it(study, tmp_path):
    outdir = tmp_path / "r"
    run_study(small_spec(), outdir, StudyOptions(jobs=1, progress=False, log=lambda _: None, max_new_runs=2))
    with pytest.raises(W2LError, match=r"started with runs = 3, not 4"):
        run_study(small_spec(runs=4), outdir, StudyOptions(jobs=1, resume=True, progress=False, log=lambda _: None))
    with pytest.raises(W2LError, match=r"not empty; choose another folder or pass --force"):
        run_study(small_spec(), outdir, StudyOptions(jobs=1, progress=False, log=lambda _: None))
    # --resume with no options takes the study's own
    assert spec_from_manifest(outdir) == small_spec()
    # --force starts over
    run_study(small_spec(runs=1), outdir, StudyOptions(jobs=1, force=True, progress=False, log=lambda _: None, figures=False))
    assert len(lines_of(outdir)) == len(ENVS) * len(CONFIGS)
    # a folder that is not a study
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(W2LError, match=r"holds no study"):
        run_study(small_spec(), other, StudyOptions(jobs=1, resume=True, progress=False, log=lambda _: None))
    assert (other / "notes.txt").read_text() == "mine"


# --- executors: process pool and Dask give the same runs ---------------------------------------------------


def test_process_pool_gives_the_same_runs(study, tmp_path):
    reference, _ = study
    spec = small_spec(envs=("tunnel",), configs=("cc-pomcp", "m2"))
    result = run_study(spec, tmp_path / "pool", StudyOptions(jobs=2, progress=False, log=lambda _: None, figures=False))
    assert json.loads((tmp_path / "pool" / "study.json").read_text())["sessions"][0]["executor"] == "2 processes"
    expected = {k: v for k, v in by_key(lines_of(reference)).items() if k[0] == "tunnel" and k[1] in ("cc-pomcp", "m2")}
    assert by_key(result.lines) == expected


def test_dask_local_cluster_gives_the_same_runs(study, tmp_path):
    distributed = pytest.importorskip("distributed")
    reference, _ = study
    spec = small_spec(envs=("training",), configs=("cc-pomcp", "pomcp", "m1"), runs=2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                                  dashboard_address=None) as cluster:
        result = run_study(spec, tmp_path / "dask", StudyOptions(dask=cluster.scheduler_address, progress=False,
                           log=lambda _: None, figures=False))
    expected = {k: v for k, v in by_key(lines_of(reference)).items()
                if k[0] == "training" and k[1] in spec.configs and k[2] < 2}
    assert by_key(result.lines) == expected
    session = json.loads((tmp_path / "dask" / "study.json").read_text())["sessions"][0]
    assert session["executor"].startswith("Dask at tcp://")


# --- configurations ---------------------------------------------------------------------------------------


def test_paper_configurations_are_registered():
    assert cfg.PAPER_CONFIGS == ("cc-pomcp-paper", "pomcp", "m1", "m2", "m3")
    assert cfg.STUDY_CONFIGS == ("cc-pomcp", *cfg.PAPER_CONFIGS)
    for name in ("cc-pomcp", "pomcp", "m1", "m2", "m3"):
        config = cfg.CONFIGS[name]
        assert config.planner == name and not config.overrides and config.description
    paper = cfg.CONFIGS["cc-pomcp-paper"]
    assert paper.planner == "cc-pomcp" and paper.params() == paper_params("cc-pomcp")
    with pytest.raises(ValueError, match="unknown PlannerParams field"):
        cfg.register_config("bad", "cc-pomcp", {"budget": 0.1})
    with pytest.raises(ValueError, match="unknown base planner"):
        cfg.register_config("bad", "pomdp")
    assert "bad" not in cfg.CONFIGS


def test_a_variant_configuration_is_one_registry_entry(monkeypatch, tmp_path, capsys):
    # c_hat is an option of `w2l run`; kappa is not, so that variant is replayed through the API.
    tight = cfg.PlannerConfig("cc-pomcp-tight", "cc-pomcp", {"c_hat": 0.02}, "CC-POMCP with a 2 % budget")
    wide = cfg.PlannerConfig("cc-pomcp-k50", "cc-pomcp", {"kappa": 50.0}, "CC-POMCP, less exploration")
    monkeypatch.setitem(PLANNER_REGISTRY, tight.name, tight)
    monkeypatch.setitem(PLANNER_REGISTRY, wide.name, wide)
    spec = make_spec(["tunnel"], ["cc-pomcp", tight.name, wide.name], runs=2, seed=1, **SMALL)
    result = run_study(spec, tmp_path / "v", StudyOptions(jobs=1, progress=False, log=lambda _: None, figures=False))
    manifest = json.loads((tmp_path / "v" / "study.json").read_text())
    assert manifest["params"]["tunnel"][tight.name]["c_hat"] == 0.02
    assert manifest["params"]["tunnel"][wide.name]["kappa"] == 50.0
    assert manifest["params"]["tunnel"][wide.name]["c_hat"] == 0.1
    assert {x["planner"] for x in result.lines} == {"cc-pomcp"}
    assert len({x["seed"] for x in result.lines}) == 6  # the configuration's name is part of the seed
    line = next(x for x in result.lines if x["config"] == tight.name)
    command = replay_command(line, spec)
    assert f"--planner {tight.name}" in command
    assert main(shlex.split(command)[1:] + ["--json"]) == 0
    assert json.loads(capsys.readouterr().out)["steps"] == line["steps"]
    line = next(x for x in result.lines if x["config"] == wide.name)
    assert main(shlex.split(replay_command(line, spec))[1:] + ["--json"]) == 0
    assert json.loads(capsys.readouterr().out)["cumulative_collision_pct"] == line["cumulative_collision_pct"]
    again = replay(tmp_path / "v", "tunnel", wide.name, line["run"])
    assert without_timing(record_summary(again, env="tunnel", config=wide.name, run=line["run"], wall_s=0)) == \
        without_timing(line)


# --- metrics ----------------------------------------------------------------------------------------------


def _line(run, outcome="goal", cause=None, loc=(), pct=0.0, ret=100.0, steps=10, times=(1.0,)):
    return {"env": "e", "config": "c", "planner": "cc-pomcp", "run": run, "outcome": outcome,
            "failure_cause": cause, "steps": steps, "localizations": len(loc), "localize_cells": [list(c) for c in loc],
            "cumulative_collision_pct": pct, "total_return": ret, "deprived_steps": 0, "planning_ms": list(times),
            "wall_s": 0.1}


def test_cell_metrics_by_hand():
    lines = [_line(0, loc=[(1, 2), (1, 2)], pct=4.0, times=(1, 2, 3)),
             _line(1, "failed", "no-surface", loc=[(3, 3)], pct=20.0, ret=-100, steps=4, times=(4,)),
             _line(2, "failed", "grounding", pct=12.0, ret=-100, steps=6, times=(5, 6)),
             _line(3, "timeout", pct=0.0, ret=0, steps=50, times=(7, 8, 9, 10))]
    m = met.cell_metrics("e", "c", list(reversed(lines)))
    assert (m.runs, m.success_rate, m.failure_rate, m.timeout_rate) == (4, 0.25, 0.5, 0.25)
    assert (m.grounding_rate, m.left_map_rate, m.no_surface_rate) == (0.25, 0.0, 0.25)
    assert m.localizations_mean == 0.75 and math.isclose(m.localizations_std, 0.9574271077563381)
    assert m.collision_pct_mean == 9.0 and math.isclose(m.collision_pct_std, 8.86942313043338)
    assert m.collision_over_threshold_rate == 0.5 and not m.over_threshold
    assert m.decision_ms_median == 5.5 and math.isclose(m.decision_ms_p90, 9.1)   # pooled over 10 decisions
    assert m.localize_cells == {(1, 2): 2, (3, 3): 1}
    lo, hi = met.wilson_interval(2, 4)
    assert math.isclose(lo, 0.15003898915214947) and math.isclose(hi, 0.8499610108478506)
    assert met.wilson_interval(0, 100)[0] == 0.0 and 0.03 < met.wilson_interval(0, 100)[1] < 0.04


# --- bad input: one line each --------------------------------------------------------------------------------


@pytest.mark.parametrize("argv, message", [
    (["--envs", "lagoon"], "--envs: unknown environment 'lagoon'; choose from training, training-nolanes, tunnel, harbour, reef, stt"),
    (["--planners", "cc-pomcp,pomdp"], "--planners: unknown planner configuration 'pomdp'; choose from"),
    (["--runs", "0"], "--runs: must be >= 1, got 0"),
    (["--runs", "-3"], "--runs: must be >= 1, got -3"),
    (["--runs", "many"], "--runs: expected a whole number, got 'many'"),
    (["--jobs", "0"], "--jobs: must be >= 1, got 0"),
    (["--envs", "tunnel", "tunnel"], "--envs: tunnel given more than once"),
    (["--dask", "tcp://127.0.0.1:9", "--dask-timeout", "1"], "--dask: cannot reach a Dask scheduler at"),
])
def test_bad_input_is_one_line(tmp_path, capsys, argv, message):
    outdir = tmp_path / "o"
    began = time.monotonic()
    assert main(["study", *argv, "--runs", "1", "-o", str(outdir)] if "--runs" not in argv
                else ["study", *argv, "-o", str(outdir)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("w2l study: error: ") and message in err, err
    assert "\n" not in err
    assert time.monotonic() - began < 15
    assert not (outdir / RESULTS_NAME).exists()


def test_cli_small_study_and_list(tmp_path, capsys):
    assert main(["study", "--list-planners"]) == 0
    listed = capsys.readouterr().out
    assert all(f"\n{name} " in "\n" + listed for name in cfg.PAPER_CONFIGS)
    outdir = tmp_path / "cli"
    assert main(["study", "--envs", "training", "--planners", "m3", "cc-pomcp", "--runs", "2", "--simulations",
                 "40", "--particles", "40", "--jobs", "1", "--no-progress", "-o", str(outdir)]) == 0
    out = capsys.readouterr().out
    assert "study: 4 runs (4 now, 0 resumed)" in out and "replay a run, e.g.: w2l run training" in out
    assert main(["study", "--envs", "training", "--runs", "1", "-o", str(outdir)]) == 2
    assert "not empty" in capsys.readouterr().err


# --- the full set of environments at paper parameters ---------------------------------------------------------


def test_every_environment_at_paper_parameters(tmp_path):
    # About 10 s on 2 cores: every environment (St. Thomas's real map included) and planner, paper parameters.
    spec = make_spec(runs=3, seed=11)
    result = run_study(spec, tmp_path / "paper", StudyOptions(progress=False, log=lambda _: None))
    assert len(result.lines) == 4 * 6 * 3
    assert {p.name for p in (tmp_path / "paper" / "figures").iterdir()} >= {"heatmap_stt-paper.png", "heatmap_stt-paper.pdf"}
    for m in result.metrics:
        if m.config in ("cc-pomcp-paper", "pomcp"):
            assert m.no_surface_rate == 0.0  # online planners never surface in a lane (the paper's finding)
