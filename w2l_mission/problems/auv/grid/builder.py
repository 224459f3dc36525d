"""Building the paper-grid model: the grid, its direction field, the path and the parameters packed into the
compiled arrays (layouts in `kernels.py`), and the registered builder of `[vehicle.navigation] model =
"paper-grid"`."""

from __future__ import annotations

import numpy as np

from w2l_mission.constants import PROBABILITY_SUM_TOLERANCE
from w2l_mission.errors import input_error
from w2l_mission.geo.grid import LAND
from w2l_mission.model_registry import register
from w2l_mission.params import ModelParams, PlannerParams
from w2l_mission.problems.auv.builders import reward_bounds, traffic_array, with_route_horizon
from w2l_mission.problems.auv.grid.model import GridModel

NAME = "paper-grid"


def build(scenario, params: PlannerParams) -> GridModel:
    """The paper-grid model of `scenario` for a planner with `params`, with the search's horizon its route
    needs (one move is one cell)."""
    auv = build_grid_model(scenario.grid.classes, scenario.direction, scenario.goal, scenario.model, params,
                           scenario.grid.cell_size, path=scenario.path, surface_risk=_surface_risk(scenario))
    return with_route_horizon(auv, scenario.grid.classes, 1.0)


def _surface_risk(scenario):
    traffic = getattr(scenario, "traffic", None)
    return traffic.risk if traffic is not None else None


def build_grid_model(classes: np.ndarray, direction: np.ndarray, goal, model: ModelParams,
                     planner: PlannerParams, cell_size: float = 1.0, path=None, surface_risk=None) -> GridModel:
    """Pack a grid, its direction field, the path and the parameters into the compiled model's arrays.

    Probabilities are checked here, in Python, because the compiled code trusts them. `path` (the (N, 2)
    waypoint cells) gives each path cell its waypoint index, what a fixed schedule counts by (docs/DESIGN.md,
    "The schedule").
    `surface_risk` (H, W) is the traffic's P(a surfacing fails) per cell (docs/DESIGN.md, "Traffic"); None or all 0:
    no graded risk, the model and its draws exactly as without it.
    """
    classes = np.asarray(classes)
    direction = np.asarray(direction)
    if classes.ndim != 2 or classes.shape != direction.shape:
        raise ValueError("classes and direction must be 2-D arrays of the same shape")
    probs = (model.p_move_ok, model.p_overshoot, model.p_undershoot)
    names = ("p_move_ok", "p_overshoot", "p_undershoot")
    for name, p in zip(names, probs):
        if not (0.0 <= p <= 1.0):
            raise input_error("model", name, f"must be a probability in [0, 1], got {p}")
    if abs(sum(probs) - 1.0) > PROBABILITY_SUM_TOLERANCE:
        raise input_error("model", "p_move_ok + p_overshoot + p_undershoot",
                          f"must sum to 1, got {sum(probs):.6g}")
    if model.gps_noise_m < 0:
        raise input_error("model", "gps_noise_m", f"must be >= 0, got {model.gps_noise_m}")
    if not (0.0 <= model.reinvigoration <= 1.0):
        raise input_error("model", "reinvigoration", f"must be in [0, 1], got {model.reinvigoration}")
    h, w = classes.shape
    gr, gc = int(goal[0]), int(goal[1])
    if not (0 <= gr < h and 0 <= gc < w) or classes[gr, gc] == LAND:
        raise input_error("model", "goal", f"cell {(gr, gc)} is not a navigable cell of the {h}x{w} grid")
    path_index = np.full((h, w), -1, np.int64)
    if path is not None:
        path = np.asarray(path, np.int64)
        path_index[path[:, 0], path[:, 1]] = np.arange(len(path))
    mi = np.concatenate([np.array([h, w, gr, gc], np.int64), classes.astype(np.int64).ravel(),
                         direction.astype(np.int64).ravel(), path_index.ravel()])
    sigma_cells = model.gps_noise_m / cell_size if cell_size > 0 else 0.0
    traffic = traffic_array(surface_risk, (h, w))
    r = planner.rewards
    mf = np.concatenate([np.array([model.p_move_ok, model.p_overshoot, model.p_undershoot, r.r_goal, r.r_move,
                                   r.r_localize, r.r_fail, sigma_cells, float(r.fix_outside_no_surface),
                                   float(traffic.size > 0),
                                   model.reinvigoration if r.filter_spread_in_model else 0.0], np.float64),
                         traffic])
    r_min, r_max = reward_bounds(r)
    start = (int(path[0, 0]), int(path[0, 1])) if path is not None else (gr, gc)
    return GridModel(mi=mi, mf=mf, shape=(h, w), goal=(gr, gc), start=start, r_min=r_min,
                     r_max=r_max, cell_size=float(cell_size), reinvigoration=float(model.reinvigoration),
                     path=np.zeros((0, 2), np.int64) if path is None else path)


register(NAME, build)
