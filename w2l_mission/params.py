"""Vehicle, navigation, model and planner parameters, with their defaults (docs/DESIGN.md §2-3).

One place for every default; the mission file (`w2l_mission.config`) overrides them field by field.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

PLANNERS = ("cc-pomcp", "pomcp", "m1", "m2", "m3")
ONLINE_PLANNERS = ("cc-pomcp", "pomcp")
STATIC_PLANNERS = {"m1": 1, "m2": 2, "m3": 3}  # move k times, then localize
LAMBDA_STEPS = ("harmonic", "constant")
HORIZONS = ("moves", "steps")
MIXTURE_TOLERANCES = ("stderr", "ucb")
ROOT_VALUES = ("greedy", "mean")


@dataclass(frozen=True)
class VehicleParams:
    speed_m_s: float = 1.0            # transit speed over ground
    transit_depth_m: float = 10.0     # depth of the underwater legs
    gps_fix_hold_s: float = 60.0      # time on the surface for one GPS fix
    surface_time_s: float = 60.0      # ascent + descent for one surfacing, on top of the hold
    surface_hold_depth_m: float = 0.1  # target depth of the exported surfacing hold (docs/ARDUSUB.md)
    final_surfacing: int = 1          # 1 = the exported mission ends with a surfacing at the goal, for recovery


ERROR_SPECS = ("1-sigma", "CEP50")
VELOCITY_REFERENCES = ("water", "ground")


@dataclass(frozen=True)
class NavigationParams:
    """The vehicle's navigation error and the sea, in physical units (docs/DESIGN.md §2.2, sources of the defaults).

    The defaults are a small AUV without a Doppler velocity log: dead reckoning from its compass and its speed
    through the water, 2 % of distance travelled per axis, set off its track by a current it does not know
    (0.05 m/s per axis); GPS 3 m per axis. A DVL in bottom lock: velocity_reference = "ground" and a few
    tenths of a percent."""

    model: str = "metric"                 # "metric" (metres) or "paper-grid" (the paper's cells, the study's)
    along_track_pct: float = 2.0          # dead-reckoning error along the track, % of distance since the fix
    cross_track_pct: float = 2.0          # ... across the track
    error_spec: str = "1-sigma"           # how the two % figures are stated: "1-sigma" per axis or "CEP50"
    random_walk_m_per_sqrt_m: float = 0.0  # 1-sigma position random walk per axis, m per sqrt(m travelled)
    velocity_reference: str = "water"     # "water": dead reckoning through the water (speed log, DVL water
                                          # track), the current sets the vehicle off its track; "ground": a DVL
                                          # in bottom lock measures the velocity over ground, current included
    current_east_m_s: float = 0.0         # forecast current (towards east / north), m/s
    current_north_m_s: float = 0.0
    current_sigma_m_s: float = 0.05       # 1-sigma per axis of the current's error, constant over a run
    current_raster: str = ""              # GeoTIFF, bands 1-2 = east, north m/s; replaces the constant forecast
    gps_error_m: float = 3.0              # 1-sigma per axis of a surface GPS fix
    surface_drift_sigma_m_s: float = 0.05  # 1-sigma per axis of the wind drift on the surface, besides the current
    decision_spacing_m: float = 100.0     # longest leg between two decisions (stations) along the route
    goal_radius_m: float = 25.0           # within this of the goal, the vehicle has arrived
    hazard_cell_m: float = 10.0           # collision raster at most this fine cell (a divisor of cell_size_m)
    learn_from_fixes: int = 0             # 1 = at every fix the navigator's Kalman filter estimates the current's
                                          # error (and the rates where they persist) and the vehicle steers with it
    current_correlation_time_s: float = float("inf")  # the current's error as first-order Gauss-Markov with this
                                          # correlation time, s; inf = constant over the run
    error_rates_persist: int = 0          # 1 = the along/cross error rates are a speed scale factor and a heading
                                          # bias, constant over the run; 0 = drawn anew at every fix
    error_scale_range: tuple[float, float] = (1.0, 1.0)  # the run's factor on along/cross_track_pct, known only
                                          # as this range: drawn uniformly once per run; (1, 1) = the figures as given


@dataclass(frozen=True)
class ModelParams:
    p_move_ok: float = 0.94           # advance exactly one cell
    p_overshoot: float = 0.03         # advance two cells
    p_undershoot: float = 0.03        # stay in the cell
    reinvigoration: float = 0.05      # fraction of resampled particles moved one cell at random
    gps_noise_m: float = 0.0          # standard deviation of a fix; 0 = the fix is the true cell
    max_steps: int = 0                # 0 = 4 x path length + 50, a bound on a run that goes round in circles


@dataclass(frozen=True)
class PlannerParams:
    """The planners' parameters; the defaults are the product's CC-POMCP, which bounds the probability that
    the whole mission fails (docs/DESIGN.md §3). The paper's configuration is `paper_params`."""

    name: str = "cc-pomcp"
    # The paper's rewards (+100 on arrival, -100 on failure, -3 a fix) with the goal's reward moved into the
    # failure's: with gamma = 1 the same objective over whole missions (the shaping by the potential "an active
    # vehicle is worth r_goal", Ng, Harada & Russell 1999), but a look-ahead cut short no longer pays only the
    # runs that arrive within it (docs/DESIGN.md §3).
    r_goal: float = 0.0
    r_localize: float = -3.0
    r_fail: float = -200.0
    r_move: float = 0.0
    particles: int = 1000
    alpha: float = 1.0                # lambda step size: the harmonic schedule's scale, or the constant step
    lambda_step: str = "harmonic"     # "harmonic" (sign steps alpha*lambda_max/(n+1)) or "constant" (the paper's)
    gamma: float = 1.0                # undiscounted: the cost return is a probability of failure
    kappa: float = 200.0              # UCB exploration constant, on the rewards' scale
    depth: int = 8                    # horizon; at least the mission's longest stretch without a safe fix
    horizon: str = "moves"            # what depth counts: "moves" (a fix does not advance it) or "steps" (paper)
    simulations: int = 2000
    c_hat: float = 0.10               # cost budget: probability of failure
    nu: float = 1.0                   # root mixture tolerance, in widths
    mixture_tolerance: str = "stderr"  # the width: "stderr" (of Q_R - lambda Q_C) or "ucb" (the paper's u(a))
    root_values: str = "greedy"       # the root's Q: "greedy" (every node below at its best action) or "mean"
    tau: float = 0.0                  # Slater margin for lambda_max; 0 = use c_hat
    lambda_init: float = 0.0
    fix_outside_no_surface: int = 1   # 1 = no fix planned where the dead-reckoned position is in a no-surface zone
    expected_cost_budget: int = 1     # 1 = a real step charges c_hat with the belief's expected cost C(b, a)
    filter_spread_in_model: int = 1   # 1 = the search's model spreads the position as the particle filter does


# The paper's CC-POMCP ("When to Localize?"): discounted, its constant lambda step, the budget charged with the
# cost the vehicle paid; the study's `cc-pomcp-paper` row (docs/THRESHOLD.md says why it misses the threshold).
PAPER_CC_POMCP_OVERRIDES = {
    "r_goal": 100.0,
    "r_fail": -100.0,
    "alpha": 0.001,
    "lambda_step": "constant",
    "gamma": 0.9,
    "horizon": "steps",
    "mixture_tolerance": "ucb",
    "root_values": "mean",
    "fix_outside_no_surface": 0,
    "expected_cost_budget": 0,
    "filter_spread_in_model": 0,
}

PAPER_PLANNER_PARAMS = {
    "cc-pomcp": PlannerParams(**PAPER_CC_POMCP_OVERRIDES),
    "pomcp": PlannerParams(name="pomcp", r_goal=100.0, r_localize=-5.0, r_fail=-10.0, alpha=0.0, lambda_step="constant",
                           gamma=0.999, kappa=150.0, horizon="steps", mixture_tolerance="ucb", root_values="mean",
                           c_hat=float("inf"),
                           fix_outside_no_surface=0, expected_cost_budget=0, filter_spread_in_model=0),
}
# The product has no POMCP of its own: the paper's is the unconstrained comparison.
DEFAULT_PLANNER_PARAMS = {"cc-pomcp": PlannerParams(), "pomcp": PAPER_PLANNER_PARAMS["pomcp"]}


def _params(table, planner: str) -> PlannerParams:
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}")
    return replace(table.get(planner, table["cc-pomcp"]), name=planner)


def default_params(planner: str) -> PlannerParams:
    """The product's parameters for a planner; static planners share CC-POMCP's rewards."""
    return _params(DEFAULT_PLANNER_PARAMS, planner)


def paper_params(planner: str) -> PlannerParams:
    """The paper's parameters for an online planner; static planners share CC-POMCP's rewards."""
    return _params(PAPER_PLANNER_PARAMS, planner)


def field_names(cls) -> tuple[str, ...]:
    return tuple(f.name for f in fields(cls))
