"""The AUV problem: two navigation models behind one interface (docs/DESIGN.md §2).

`paper-grid` (`grid.py`) is the paper's cell model, kept by name for the study; `metric` (`metric.py`) is
the vehicle's navigation in metres, the model of a real mission. `build_auv_model(scenario, params)` gives
the one the scenario's `[vehicle.navigation] model` names; both offer the same operations to the run, the
schedule's Monte-Carlo and the review (initial state, real step, belief, compiled step/legal/progress).
Import is lazy, so that `w2l --help` does not load compiled code.
"""

from __future__ import annotations

MODELS = ("metric", "paper-grid")


def build_auv_model(scenario, params):
    """The compiled model of `scenario` for a planner with `params` (its rewards and planner switches)."""
    nav = getattr(scenario, "navigation", None)
    traffic = getattr(scenario, "traffic", None)
    risk = traffic.risk if traffic is not None else None
    kind = nav.model if nav is not None else "paper-grid"
    if kind == "paper-grid":
        from w2l_mission.problems.auv.grid import build_model

        return build_model(scenario.grid.classes, scenario.direction, scenario.goal, scenario.model, params,
                           scenario.grid.cell_size, path=scenario.path, surface_risk=risk)
    from w2l_mission.geo.path import route_indices
    from w2l_mission.problems.auv.metric import build_metric_model

    indices = route_indices(scenario.grid, scenario.path, [])
    return build_metric_model(classes=scenario.grid.classes, cell_size=float(scenario.grid.cell_size),
                              route_cells=scenario.path[indices], path=scenario.path, nav=nav,
                              vehicle=scenario.vehicle, planner=params,
                              hazard_classes=getattr(scenario, "hazard", None),
                              current=getattr(scenario, "current", None), surface_risk=risk)
