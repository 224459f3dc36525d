"""What the AUV models' builders share: the traffic's risk as the compiled arrays carry it, and the search's
shortest horizon on a route (the longest stretch where a fix is unsafe)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.ndimage import binary_dilation

from w2l_mission.geo.grid import NO_SURFACE


def traffic_array(surface_risk, shape) -> np.ndarray:
    """The traffic's per-cell risk as the compiled arrays carry it: flat, checked to be probabilities; empty
    where there is none (then no look-up and no draw is made for it)."""
    if surface_risk is None:
        return np.zeros(0)
    risk = np.asarray(surface_risk, np.float64)
    if risk.shape != tuple(shape):
        raise ValueError(f"the surfacing risk is {risk.shape}, the grid {tuple(shape)}")
    if not (np.isfinite(risk).all() and (risk >= 0).all() and (risk <= 1).all()):
        raise ValueError("the surfacing risk must be probabilities in [0, 1]")
    return risk.ravel().copy() if (risk > 0).any() else np.zeros(0)


def with_route_horizon(auv, classes, leg_cells: float):
    """`auv` with the shortest horizon its route needs (`unsafe_stretch` + 1, docs/DESIGN.md, "The planners")."""
    cells = auv.point_cells(range(auv.n_points))
    return replace(auv, min_depth=unsafe_stretch(classes, cells, leg_cells) + 1)


def nearest_cells(point_cells):
    """The grid cell (row, col) of each decision point given as `point_cells`' fractional coordinates."""
    return np.floor(np.asarray(point_cells) + 0.5).astype(np.int64)


def unsafe_stretch(classes, point_cells, leg_cells: float) -> int:
    """The most consecutive decision points on the route where a fix is not safe: within one leg
    (`leg_cells`, in cells) of a no-surface zone, where a vehicle that surfaces after a leg of drift may be in it.

    The search's horizon must span such a stretch and the first safe fix after it, or the planner cannot see
    that a fix before the stretch is what makes it safe (docs/DESIGN.md, "The planners": the horizon in moves is
    at least this plus one).
    """
    zones = np.asarray(classes) == NO_SURFACE
    if not zones.any():
        return 0
    reach = max(1, int(np.ceil(leg_cells)))
    near = binary_dilation(zones, structure=np.ones((2 * reach + 1, 2 * reach + 1), bool))
    cells = nearest_cells(point_cells)
    longest = run = 0
    for unsafe in near[cells[:, 0], cells[:, 1]]:
        run = run + 1 if unsafe else 0
        longest = max(longest, run)
    return longest


def reward_bounds(rewards) -> tuple[float, float]:
    """The least and the most one step can earn under `rewards` (`params.AuvRewards`): a move, an arrival, a
    failure on a move, a fix, a failure on a fix. The search scales its exploration by this range."""
    outcomes = (rewards.r_move, rewards.r_move + rewards.r_goal, rewards.r_move + rewards.r_fail,
                rewards.r_localize, rewards.r_localize + rewards.r_fail)
    return min(outcomes), max(outcomes)
