"""Building the metric model: the map, the route and the vehicle packed into the compiled arrays (layouts in
`kernels.py`), and the registered builder of `[vehicle.navigation] model = "metric"`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from w2l_mission.errors import input_error
from w2l_mission.geo.grid import LAND, NO_SURFACE
from w2l_mission.geo.path import route_indices
from w2l_mission.model_registry import register
from w2l_mission.params import NavigationParams, PlannerParams
from w2l_mission.problems.auv.builders import reward_bounds, traffic_array, with_route_horizon
from w2l_mission.problems.auv.metric.kernels import (
    FIX_BINS, LAND_CODE, MF_CELL, MF_CURRENT_DRIFTS_DR, MF_CURRENT_E, MF_CURRENT_N, MF_CURRENT_SIGMA,
    MF_CURRENT_VARIES, MF_FINE_CELL, MF_FIX_BINS, MF_FIX_OUTSIDE_NS, MF_GOAL_RADIUS, MF_GPS_SIGMA, MF_HEADER,
    MF_INV_CELL, MF_INV_CORRELATION_TIME, MF_INV_FINE, MF_INV_SPEED, MF_LEARN, MF_MIX, MF_MIX_AXIS_C, MF_MIX_AXIS_R,
    MF_MIX_COV_EE, MF_MIX_COV_EN, MF_MIX_COV_NN, MF_MIX_N, MF_MIX_VARIANCE, MF_NO_REPEAT_FIX, MF_R_FAIL, MF_R_GOAL,
    MF_R_LOC, MF_R_MOVE, MF_RANDOM_WALK, MF_RATE_VARIANCE_SCALE, MF_RATES_PERSIST, MF_SCALE_HIGH, MF_SCALE_LOW,
    MF_SCALED, MF_SIGMA_ALONG, MF_SIGMA_CROSS, MF_SPEED, MF_SURFACE_DRIFT_SIGMA, MF_SURFACE_TIME, MF_WEIGH_FIX,
    NO_SURFACE_BASE, SCALED_STATE_DIM, STATE_DIM,
)
from w2l_mission.problems.auv.metric.model import MetricModel
from w2l_mission.problems.auv.metric.navigator import NAVIGATED_STATE_DIM
from w2l_mission.problems.auv.metric.route import end_with_standoff, stations_along

NAME = "metric"
CEP50_PER_SIGMA = math.sqrt(2.0 * math.log(2.0))   # circular error probable of a 2-D N(0, s^2 I) is 1.1774 s


def build(scenario, params: PlannerParams) -> MetricModel:
    """The metric model of `scenario` for a planner with `params`, with the search's horizon its route needs
    (one move is one leg of up to `decision_spacing_m`)."""
    auv = build_metric_model(scenario, params)
    leg_cells = scenario.navigation.decision_spacing_m / float(scenario.grid.cell_size)
    return with_route_horizon(auv, scenario.grid.classes, leg_cells)


def build_metric_model(scenario, planner: PlannerParams, source: str = "vehicle.navigation") -> MetricModel:
    """Pack the scenario's map, route and vehicle into the compiled model's arrays.

    The route is the scenario's `route` (its vertices as path cells: start, turns, goal), or the path's turns
    where it has none; the collision raster is its `hazard` (a whole number of times finer than the grid over
    the same extent; the grid itself where None); the current its `current` (2, H, W) east and north m/s, or the
    navigation's constant; the traffic's P(a surfacing fails) per planning cell its `traffic.risk`
    (docs/DESIGN.md, "Traffic"). `source` names the mission's table in an error.
    """
    nav, grid = scenario.navigation, scenario.grid
    classes = np.asarray(grid.classes)
    cell_size = float(grid.cell_size)
    collision = collision_raster(classes, getattr(scenario, "hazard", None), cell_size)
    speed = float(scenario.vehicle.speed_m_s)
    current = _current(nav, classes.shape, getattr(scenario, "current", None), speed, source)
    route = getattr(scenario, "route", None)
    route_cells = route if route is not None else scenario.path[route_indices(grid, scenario.path, [])]
    stations, is_vertex, nearest = _stations(np.asarray(route_cells, np.int64), np.asarray(scenario.path, np.int64),
                                             cell_size, collision, nav)
    traffic = getattr(scenario, "traffic", None)
    mi, mf = _arrays(collision, stations, current, traffic_array(traffic.risk if traffic is not None else None,
                                                                 classes.shape),
                     _scalars(nav, scenario.vehicle, planner, collision, current))
    r_min, r_max = reward_bounds(planner.rewards)
    return MetricModel(mi=mi, mf=mf, shape=classes.shape, cell_size=cell_size, r_min=r_min,
                       r_max=r_max, stations=stations, station_is_vertex=is_vertex,
                       station_path_index=nearest, state_dim=_state_dim(nav))


@dataclass(frozen=True)
class CollisionRaster:
    """The collision raster as the compiled look-ups read it (`kernels.hazard_code`): one code per raster cell,
    and per planning cell the least clearance of its raster cells (no-surface where any of them is)."""

    codes: np.ndarray       # (HF, WF)
    coarse: np.ndarray      # (H, W)
    clearance: np.ndarray   # (HF, WF) m, `clearance_field`
    fine: float             # the raster's cell size, m
    cell_size: float        # the planning grid's, m


def collision_raster(classes: np.ndarray, hazard_classes, cell_size: float) -> CollisionRaster:
    """The collision raster of the classes `hazard_classes` (the planning grid's `classes` where None)."""
    h, w = classes.shape
    hazard_classes = classes if hazard_classes is None else np.asarray(hazard_classes)
    hf, wf = hazard_classes.shape
    if hf % h or wf % w or hf // h != wf // w:
        raise ValueError("the collision raster must be a whole number of times finer than the grid")
    fine = cell_size * h / hf
    land = hazard_classes == LAND
    zone = hazard_classes == NO_SURFACE
    clearance = clearance_field(land, fine)
    k = hf // h
    coarse = hazard_codes(clearance.reshape(h, k, w, k).min(axis=(1, 3)), None,
                          zone.reshape(h, k, w, k).any(axis=(1, 3)))
    return CollisionRaster(codes=hazard_codes(clearance, land, zone), coarse=coarse, clearance=clearance, fine=fine,
                           cell_size=cell_size)


def hazard_codes(clearance: np.ndarray, land: np.ndarray | None, zone: np.ndarray) -> np.ndarray:
    """The raster's one float per cell (`kernels.hazard_code`): the clearance (`clearance_field`, >= 0) in water,
    LAND_CODE on `land`, NO_SURFACE_BASE - clearance in a no-surface `zone`."""
    code = clearance.copy()
    if land is not None:
        code[land] = LAND_CODE
    code[zone] = NO_SURFACE_BASE - clearance[zone]
    return code


def clearance_field(blocked: np.ndarray, fine: float) -> np.ndarray:
    """Per raster cell, a lower bound (m) on the distance from any point of the cell to the nearest blocked
    cell (land, or beyond the map's edge): centre-to-centre distance less a cell diagonal (half for the
    point's offset in its cell, half for the blocked cell's extent)."""
    padded = np.pad(~blocked, 1, constant_values=False)
    distance = distance_transform_edt(padded)[1:-1, 1:-1] * fine
    return np.maximum(distance - fine * math.sqrt(2.0), 0.0)


def _current(nav: NavigationParams, shape, current, speed: float, source: str) -> np.ndarray:
    """(2, H, W) east and north m/s, refused where it reaches the vehicle's speed through the water."""
    if current is None:
        current = np.empty((2, *shape))
        current[0], current[1] = mixture_mean(nav)
    current = np.asarray(current, np.float64)
    fastest = float(np.max(np.hypot(current[0], current[1]))) + 2.0 * nav.current_sigma_m_s
    if nav.current_mixture:
        fastest = (max(math.hypot(east, north) for east, north, _weight in nav.current_mixture)
                   + 2.0 * nav.current_sigma_m_s)
    if nav.velocity_reference == "water" and fastest >= speed:
        raise input_error(source, "current", f"the current reaches {fastest:.2f} m/s (forecast plus twice its "
                          f"uncertainty), at or above the vehicle's speed of {speed:g} m/s: it cannot make way. "
                          "Lower the current or raise vehicle.speed_m_s")
    return current


def _stations(route_cells: np.ndarray, path: np.ndarray, cell_size: float, collision: CollisionRaster,
              nav: NavigationParams):
    """(stations (M, 2) m, is a vertex of the route (M,), the nearest path waypoint of each (M,))."""
    vertices = (route_cells.astype(np.float64) + 0.5) * cell_size
    vertices = end_with_standoff(vertices, collision.clearance, collision.fine, float(nav.goal_radius_m))
    stations, is_vertex = stations_along(vertices, float(nav.decision_spacing_m))
    centres = (path.astype(np.float64) + 0.5) * cell_size
    nearest = np.argmin(((stations[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2), axis=1)
    return stations, is_vertex, nearest


def _arrays(collision: CollisionRaster, stations: np.ndarray, current: np.ndarray, traffic: np.ndarray,
            scalars: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`mi` (the header) and `mf` (the scalars, then the stations, the raster's codes, the current, the coarse
    codes, the legs and the traffic), as `kernels.py` lays them out."""
    h, w = collision.coarse.shape
    hf, wf = collision.codes.shape
    m = len(stations)
    off_stations = MF_HEADER
    off_hazard = off_stations + 2 * m
    off_current = off_hazard + hf * wf
    off_coarse = off_current + 2 * h * w
    off_legs = off_coarse + h * w
    off_traffic = off_legs + 3 * m if traffic.size else -1
    mi = np.array([h, w, hf, wf, m, off_stations, off_hazard, off_current, off_coarse, off_legs, off_traffic],
                  np.int64)
    legs = np.zeros((m, 3))
    steps = np.diff(stations, axis=0)
    legs[1:, 0] = np.hypot(steps[:, 0], steps[:, 1])
    legs[1:, 1:] = steps / np.where(legs[1:, :1] > 0.0, legs[1:, :1], 1.0)
    mf = np.concatenate([scalars, stations.ravel(), collision.codes.ravel(), current[0].ravel(), current[1].ravel(),
                         collision.coarse.ravel(), legs.ravel(), traffic])
    return mi, mf


def sigma_rates(nav: NavigationParams) -> tuple[float, float]:
    """The 1-sigma error rates per axis (fractions of distance) from the spec as given."""
    scale = 1.0 / CEP50_PER_SIGMA if nav.error_spec == "CEP50" else 1.0
    return nav.along_track_pct / 100.0 * scale, nav.cross_track_pct / 100.0 * scale


def _scalars(nav: NavigationParams, vehicle, planner: PlannerParams, collision: CollisionRaster,
             current: np.ndarray) -> np.ndarray:
    """The scalars at the head of `mf` (`kernels.MF_*`)."""
    speed = float(vehicle.speed_m_s)
    fine, cell_size = collision.fine, collision.cell_size
    scalars = np.zeros(MF_HEADER)
    scalars[MF_R_GOAL], scalars[MF_R_MOVE] = planner.rewards.r_goal, planner.rewards.r_move
    scalars[MF_R_LOC], scalars[MF_R_FAIL] = planner.rewards.r_localize, planner.rewards.r_fail
    scalars[MF_FIX_OUTSIDE_NS] = float(planner.rewards.fix_outside_no_surface)
    scalars[MF_NO_REPEAT_FIX] = float(planner.search.horizon == "steps")
    scalars[MF_SIGMA_ALONG], scalars[MF_SIGMA_CROSS] = sigma_rates(nav)
    scalars[MF_RANDOM_WALK] = nav.random_walk_m_per_sqrt_m
    scalars[MF_SPEED], scalars[MF_INV_SPEED] = speed, 1.0 / speed
    scalars[MF_CURRENT_DRIFTS_DR] = 1.0 if nav.velocity_reference == "water" else 0.0
    scalars[MF_CURRENT_SIGMA] = nav.current_sigma_m_s
    scalars[MF_GPS_SIGMA] = nav.gps_error_m
    scalars[MF_SURFACE_TIME] = float(vehicle.gps_fix_hold_s) + float(vehicle.surface_time_s)
    scalars[MF_SURFACE_DRIFT_SIGMA] = nav.surface_drift_sigma_m_s
    scalars[MF_GOAL_RADIUS] = nav.goal_radius_m
    scalars[MF_FINE_CELL], scalars[MF_CELL] = fine, cell_size
    scalars[MF_INV_FINE], scalars[MF_INV_CELL] = 1.0 / fine, 1.0 / cell_size
    varies = bool(np.ptp(current[0]) > 0 or np.ptp(current[1]) > 0)
    scalars[MF_CURRENT_VARIES] = 1.0 if varies else 0.0
    scalars[MF_CURRENT_E], scalars[MF_CURRENT_N] = float(current[0].flat[0]), float(current[1].flat[0])
    scalars[MF_LEARN] = float(nav.learn_from_fixes)
    scalars[MF_INV_CORRELATION_TIME] = 1.0 / nav.current_correlation_time_s
    scalars[MF_RATES_PERSIST] = float(nav.error_rates_persist)
    low, high = (float(v) for v in nav.error_scale_range)
    scalars[MF_SCALE_LOW], scalars[MF_SCALE_HIGH], scalars[MF_SCALED] = low, high, float(_scaled(nav))
    # the root mean square of a uniform scale: what a navigator that does not know the run's scale expects
    scalars[MF_RATE_VARIANCE_SCALE] = math.sqrt((low * low + low * high + high * high) / 3.0)
    teaches = _scaled(nav) or bool(nav.current_mixture)
    scalars[MF_FIX_BINS] = float(FIX_BINS) if teaches else 0.0
    scalars[MF_WEIGH_FIX] = float(teaches)
    _mixture_scalars(nav, scalars)
    return scalars


def _mixture_scalars(nav: NavigationParams, scalars: np.ndarray) -> None:
    """A current forecast that may be wrong in kind (`kernels.MAX_MIXTURE`): each component's offset from the
    mixture's mean, the cumulative weights, the covariance and its principal axis in the model's frame."""
    if not nav.current_mixture:
        return
    components = np.array(nav.current_mixture, np.float64)   # east, north, weight
    weights = components[:, 2] / components[:, 2].sum()
    offsets = components[:, :2] - weights @ components[:, :2]
    covariance = (offsets * weights[:, None]).T @ offsets
    scalars[MF_MIX_N] = len(components)
    scalars[MF_MIX_COV_EE], scalars[MF_MIX_COV_EN], scalars[MF_MIX_COV_NN] = (covariance[0, 0], covariance[0, 1],
                                                                             covariance[1, 1])
    scalars[MF_MIX_VARIANCE] = 0.5 * np.trace(covariance)
    _values, vectors = np.linalg.eigh(covariance)
    east, north = vectors[:, -1]
    scalars[MF_MIX_AXIS_R], scalars[MF_MIX_AXIS_C] = -north, east   # (east, north) -> (row, col)
    for k, (offset, cumulative) in enumerate(zip(offsets, np.cumsum(weights))):
        scalars[MF_MIX + 3 * k: MF_MIX + 3 * k + 3] = offset[0], offset[1], cumulative


def mixture_mean(nav: NavigationParams) -> tuple[float, float]:
    """The constant forecast: the mixture's mean where the forecast may be wrong in kind, else as given."""
    if not nav.current_mixture:
        return nav.current_east_m_s, nav.current_north_m_s
    components = np.array(nav.current_mixture, np.float64)
    weights = components[:, 2] / components[:, 2].sum()
    east, north = weights @ components[:, :2]
    return float(east), float(north)


def _scaled(nav: NavigationParams) -> bool:
    """The errors are known only as a range: the run's factor on them is drawn, and the state holds it."""
    low, high = (float(v) for v in nav.error_scale_range)
    return not low == high == 1.0


def _state_dim(nav: NavigationParams) -> int:
    teaches = _scaled(nav) or bool(nav.current_mixture)
    return NAVIGATED_STATE_DIM if nav.learn_from_fixes else SCALED_STATE_DIM if teaches else STATE_DIM


register(NAME, build)
