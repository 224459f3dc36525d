"""The `w2l run` job: one simulated run of a planner along a mission (the paper's Algorithm 1), with the
mission's parameters for that planner (the paper's where the mission sets none) and the changes asked for."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from w2l_mission.params import PlannerParams, check_planner_params


@dataclass(frozen=True)
class RunRequest:
    mission: str                              # a mission file, or a bundled mission's name
    planner: str = "cc-pomcp"                 # a planner or a named configuration (`sim.configs.CONFIGS`)
    seed: int = 0
    reference_seed: int | None = None         # the allocation's optimal fixed schedule's (None: `seed`)
    max_steps: int | None = None              # None: the run's own step limit (`sim.record.step_limit`)
    changes: Mapping[str, object] = field(default_factory=dict)   # planner parameters by their flat names
    # The name a bad value of a change is reported under (a command's option), by the parameter's name.
    source_of: Callable[[str], str] = str


@dataclass(frozen=True)
class RunOutcome:
    record: object                            # `sim.record.RunRecord`
    planner: str                              # the base planner the configuration runs
    params: PlannerParams                     # the parameters the run used


def simulate_run(request: RunRequest, note: Callable[[str], None] | None = None) -> RunOutcome:
    """Build the mission, resolve the planner's parameters and fly one seeded run; `note(text)` hears what
    building the mission noted (a point moved to water, ...) before the run starts."""
    from w2l_mission.scenario import load_scenario, resolve_mission
    from w2l_mission.sim.configs import get_config, scenario_params
    from w2l_mission.plan.allocation import run_planner

    get_config(request.planner, "--planner")  # an unknown name fails before the map is built
    scenario = load_scenario(resolve_mission(request.mission))
    for text in scenario.notes:
        if note is not None:
            note(text)
    config, params = scenario_params(scenario, request.planner)
    if request.changes:
        params = check_planner_params(params.with_changes(**request.changes), field_name=request.source_of)
    # an allocating CC-POMCP's reference is planned as `w2l plan` plans it, on the run's seed by default
    reference_seed = request.seed if request.reference_seed is None else request.reference_seed
    record = run_planner(scenario, config.planner, params, seed=request.seed, max_steps=request.max_steps,
                         reference_seed=reference_seed)
    return RunOutcome(record=record, planner=config.planner, params=params)
