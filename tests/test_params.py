"""The planner parameters' one rule per field, shared by the mission file, the command line, the study and the
solver; the three parameter groups; the registry of planners; the shared constants."""

import math
from dataclasses import fields
from pathlib import Path

import pytest

from w2l_mission import constants, params
from w2l_mission.cli import main
from w2l_mission.config import mission_from_dict
from w2l_mission.errors import W2LError
from w2l_mission.geo.grid import CLASS_NAMES, LAND, NO_SURFACE, WATER
from w2l_mission.params import (
    FIELD_GROUPS, GROUP_CLASSES, GROUP_RULES, PLANNER_REGISTRY, PLANNERS, PlannerConfig, PlannerParams,
    check_planner_params, default_params, paper_params,
)
from w2l_mission.sim import configs as cfg

REAL = {"start": [-64.95, 18.33], "goal": [-64.93, 18.32], "bounds": [-64.96, 18.31, -64.92, 18.34],
        "map": {"land": ["coast.geojson"]}}


def mission_error(planner_table) -> str:
    with pytest.raises(W2LError) as info:
        mission_from_dict({**REAL, "planner": planner_table}, source=Path("m.toml"), folder=Path("/tmp"))
    return str(info.value)


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


# --- one rule, four places ----------------------------------------------------------------------------------

@pytest.mark.parametrize("value", [1.5, -0.1, math.nan])
def test_a_bad_budget_is_refused_by_the_mission_file_the_command_line_the_study_and_the_solver(value, capsys):
    text = "in [0, 1]" if not math.isnan(value) else "finite number"
    assert "planner.pomcp.c_hat" in mission_error({"pomcp": {"c_hat": value}}) and text in mission_error({"c_hat": value})
    assert main(["run", "training", "--planner", "pomcp", "--c-hat", str(value)]) == 2
    err = one_line(capsys)
    assert "error: --c-hat: " in err and text in err
    with pytest.raises(W2LError, match=r"planner configuration 'pomcp-x': c_hat: .*" + text.replace("[", r"\[")):
        PlannerConfig("pomcp-x", "pomcp", {"c_hat": value}).params()
    with pytest.raises(W2LError, match="c_hat"):
        check_planner_params(default_params("pomcp").with_changes(c_hat=value))


def test_cc_pomcp_takes_a_budget_in_0_1_everywhere_and_pomcp_also_none(capsys):
    """The upper bound of 1 and CC-POMCP's open lower bound hold in the solver as in the mission file (the
    solver used to take any c_hat >= 0)."""
    for value in (0.0, math.inf, 1.0 + 1e-9):
        assert "c_hat" in mission_error({"cc-pomcp": {"c_hat": value}})
        with pytest.raises(W2LError, match="c_hat"):
            check_planner_params(default_params("cc-pomcp").with_changes(c_hat=value))
    assert main(["run", "training", "--c-hat", "0"]) == 2
    assert "error: --c-hat: CC-POMCP's failure budget must be in (0, 1]" in one_line(capsys)
    for name, value in (("cc-pomcp", 1.0), ("cc-pomcp", 1e-6), ("pomcp", math.inf), ("pomcp", 0.0)):
        checked = check_planner_params(default_params(name).with_changes(c_hat=value))
        assert checked.search.c_hat == value
        table = mission_from_dict({**REAL, "planner": {name: {"c_hat": value}}}, folder=Path("/tmp")).planners
        assert table[name].search.c_hat == value


def test_the_stored_types_are_the_rules_own_in_every_place():
    """A switch given as true and a count as a numpy integer come out as the compiled code stores them."""
    import numpy as np

    given = default_params("cc-pomcp").with_changes(fix_outside_no_surface=True, particles=np.int64(7), gamma=1)
    checked = check_planner_params(given)
    assert checked.rewards.fix_outside_no_surface == 1 and type(checked.rewards.fix_outside_no_surface) is int
    assert type(checked.belief.particles) is int and type(checked.search.gamma) is float
    assert check_planner_params(checked) is checked


# --- the three groups ------------------------------------------------------------------------------------------

def test_every_field_is_in_exactly_one_group_with_one_rule():
    grouped = [f.name for cls in GROUP_CLASSES.values() for f in fields(cls)]
    assert sorted(grouped) == sorted(FIELD_GROUPS) and len(grouped) == len(set(grouped))
    for group, cls in GROUP_CLASSES.items():
        assert {f.name for f in fields(cls)} == set(GROUP_RULES[group])
        assert all(FIELD_GROUPS[f.name] == group for f in fields(cls))


def test_flat_changes_and_the_flat_form_round_trip():
    params = PlannerParams.of(name="pomcp", c_hat=0.2, particles=12, r_fail=-5.0)
    assert (params.search.c_hat, params.belief.particles, params.rewards.r_fail) == (0.2, 12, -5.0)
    flat = params.flat()
    assert list(flat) == ["name", *FIELD_GROUPS]
    assert PlannerParams.of(**flat) == params
    with pytest.raises(ValueError, match="unknown PlannerParams field"):
        params.with_changes(budget=0.1)


def test_the_paper_and_the_product_differ_only_in_the_papers_overrides():
    changed = {k for k, v in paper_params("cc-pomcp").flat().items() if default_params("cc-pomcp").flat()[k] != v}
    assert changed == set(params.PAPER_CC_POMCP_OVERRIDES)


# --- the registry ----------------------------------------------------------------------------------------------

def test_one_registry_gives_the_commands_choices_and_the_kinds():
    assert cfg.PLAN_PLANNERS == tuple(PLANNER_REGISTRY)
    assert set(cfg.CONFIGS) == {n for n, c in PLANNER_REGISTRY.items() if not c.optimal}
    assert PLANNERS == ("cc-pomcp", "pomcp", "m1", "m2", "m3")
    assert params.ONLINE_PLANNERS == ("cc-pomcp", "pomcp")
    assert dict(params.STATIC_PLANNERS) == {"m1": 1, "m2": 2, "m3": 3}
    optimal = PLANNER_REGISTRY[cfg.OPTIMAL_PLANNER]
    assert optimal.optimal and optimal.planner == "cc-pomcp" and optimal.constrained
    paper = PLANNER_REGISTRY["cc-pomcp-paper"]
    assert paper.online and paper.constrained and not PLANNER_REGISTRY["pomcp"].constrained
    variant = PlannerConfig("m2-slow", "m2", {"particles": 10})
    assert variant.static and variant.every_k == 2


def test_the_optimal_schedule_is_a_planner_of_the_plan_only(capsys):
    assert main(["run", "training", "--planner", "optimal"]) == 2
    assert "'optimal' is a planner of `w2l plan` only" in one_line(capsys)
    # the study flies it as a fixed schedule of its own (study.spec.SCHEDULE_CONFIGS), not as a run of `w2l run`
    from w2l_mission.study import make_spec

    assert make_spec(envs=["training"], configs=["optimal"]).configs == ("optimal",)
    with pytest.raises(W2LError, match="unknown planner configuration 'm9'"):
        params.planner_entry("m9")


def test_a_bad_registry_entry_is_a_programming_error():
    with pytest.raises(ValueError, match="unknown base planner"):
        params.register_planner("x", "pomdp")
    with pytest.raises(ValueError, match="needs kind"):
        params.register_planner("x", "x")
    with pytest.raises(ValueError, match="already registered"):
        params.register_planner("pomcp", "pomcp", kind=params.ONLINE)
    assert "x" not in PLANNER_REGISTRY


# --- constants ---------------------------------------------------------------------------------------------------

def test_the_palette_covers_every_class():
    assert set(constants.CLASS_COLOURS) == set(CLASS_NAMES) == {WATER, LAND, NO_SURFACE}


def test_the_model_takes_the_motion_probabilities_the_mission_file_takes(lanes_grid):
    """One tolerance for the sum: a sum off by 5e-7 (decimals to six places) passes both checks, 2e-6 neither."""
    from w2l_mission.params import ModelParams
    from w2l_mission.problems.auv.grid.builder import build_grid_model

    classes, path, direction = lanes_grid
    for excess, accepted in ((5e-7, True), (2e-6, False)):
        probs = {"p_move_ok": 0.94 + excess, "p_overshoot": 0.03, "p_undershoot": 0.03}
        if accepted:
            mission_from_dict({**REAL, "model": probs}, folder=Path("/tmp"))
            build_grid_model(classes, direction, tuple(path[-1]), ModelParams(**probs), default_params("cc-pomcp"))
        else:
            with pytest.raises(W2LError, match="sum to 1"):
                mission_from_dict({**REAL, "model": probs}, folder=Path("/tmp"))
            with pytest.raises(W2LError, match="sum to 1"):
                build_grid_model(classes, direction, tuple(path[-1]), ModelParams(**probs), default_params("cc-pomcp"))
