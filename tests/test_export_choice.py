"""`w2l plan` never exports a schedule that its own reference beats (issue 20, item 3): of the planner's
repaired schedule, the optimum's and the trade-off curve's, the fewest fixes that certify within the budget,
then the least risk."""

from pathlib import Path

import pytest

from w2l_mission.plan.optimal import WITHIN
from w2l_mission.plan.pipeline import make_plan
from w2l_mission.plan.report import report_markdown, report_dict
from w2l_mission.plan.route import mission_plan
from w2l_mission.scenario import load_scenario

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
# Every bundled mission on a real map (lon/lat layers); the synthetic ASCII grids have no mission files.
REAL_MAP_MISSIONS = sorted(p.name for p in MISSIONS.glob("*.toml") if "ascii" not in p.read_text())


def dominates(row: dict, fixes: int, p_fail: float) -> bool:
    """A curve row beats (fixes, p_fail) on both counts, strictly on one."""
    return (row["fixes"] <= fixes and row["p_fail"] <= p_fail
            and (row["fixes"] < fixes or row["p_fail"] < p_fail))


def test_the_bundled_real_map_missions_are_found():
    assert {"stt.toml", "stt-chart.toml"} <= set(REAL_MAP_MISSIONS)


@pytest.mark.parametrize("mission", REAL_MAP_MISSIONS)
def test_the_exported_schedule_is_not_dominated_by_its_own_trade_off_curve(mission):
    scenario = load_scenario(MISSIONS / mission)
    result = make_plan(scenario, seed=0, keep_particles=False)
    fixes, p_fail = len(result.schedule), result.certified.risk.p_fail
    assert result.certified.verdict == WITHIN
    beaten_by = [row for row in result.optimum.curve if dominates(row, fixes, p_fail)]
    assert not beaten_by, f"{mission}: exported {fixes} fixes at {p_fail:.4f}, dominated by {beaten_by}"
    # nothing certified has fewer fixes: the optimum is the fewest the DP's search certifies
    assert result.optimum.fixes is None or fixes <= result.optimum.fixes


def test_the_report_says_which_schedule_it_exported_and_why(tmp_path):
    scenario = load_scenario(MISSIONS / "stt.toml")
    result = make_plan(scenario, seed=0, keep_particles=False)
    export = result.repair["export"]
    assert export["source"] in ("planner", "optimum", "trade-off curve")
    assert export["fixes"] == len(result.schedule)
    plan, _route = mission_plan(scenario, result.schedule, result.chosen.risk.cumulative_risk, result.auv)
    text = report_markdown(report_dict(result, plan, {}, tmp_path))
    assert f"Exported: the {export['source']}'s schedule, because" in text
    assert export["why"] in text


def test_the_report_gives_the_online_policy_on_the_vehicle_from_seeded_runs():
    """What CC-POMCP would do with the planner on board: seeded online runs, the same for the same seed
    (threads or not), their failures and fixes with 95 % intervals."""

    from w2l_mission.plan.allocation import allocated_planners
    from w2l_mission.sim.configs import scenario_params
    from w2l_mission.sim.run import default_max_steps, run_model

    scenario = load_scenario(MISSIONS / "stt.toml")
    _config, params = scenario_params(scenario, "cc-pomcp")
    params = params.with_changes(simulations=200, particles=200)
    first = make_plan(scenario, seed=5, runs=300, params=params, keep_particles=False, online_runs=4)
    again = make_plan(scenario, seed=5, runs=300, params=params, keep_particles=False, online_runs=4)
    assert first.online == again.online and first.online.runs == 4
    lo, hi = first.online.fixes_ci95
    assert lo <= first.online.fixes_mean <= hi
    # the summary is the runs themselves: replay them one by one
    allocated = allocated_planners(first.auv, "cc-pomcp", params, first.optimum)
    records = [run_model(first.auv, planner="cc-pomcp", params=params, seed=s, policy=allocated(),
                         max_steps=default_max_steps(first.auv.n_points, scenario.model))
               for s in range(first.online.seeds[0], first.online.seeds[1] + 1)]
    assert first.online.failures == sum(r.outcome == "failed" for r in records)
    assert first.online.fixes_mean == sum(r.localizations for r in records) / 4
