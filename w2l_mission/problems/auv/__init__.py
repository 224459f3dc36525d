"""The AUV problem: vehicle models behind one contract (docs/DESIGN.md, "The model").

`paper-grid` (`grid/`) is the paper's cell model, kept by name for the study; `metric` (`metric/`) is the
vehicle's navigation in metres, the model of a real mission. Each offers the operations of
`contract.AuvModel` to the run, the plan, the schedule's Monte-Carlo, the exports and the review, and
registers its builder by name in `w2l_mission.model_registry.MODELS`; `build_auv_model(scenario, params)`
builds the one the scenario's `[vehicle.navigation] model` names. Importing this package loads no compiled
code (`w2l --help` stays quick): a model's modules are imported when it is first built.
"""

from __future__ import annotations

from w2l_mission.model_registry import MODELS

DEFAULT_MODEL = "paper-grid"   # a scenario without navigation settings: the study's synthetic grids


def build_auv_model(scenario, params):
    """The model of `scenario` for a planner with `params` (its rewards and planner switches): the builder
    `MODELS` holds for the scenario's `[vehicle.navigation] model`."""
    nav = getattr(scenario, "navigation", None)
    return MODELS[nav.model if nav is not None else DEFAULT_MODEL](scenario, params)
