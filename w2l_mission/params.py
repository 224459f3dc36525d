"""Vehicle, navigation, model and planner parameters with their defaults, the rules they obey, and the registry
of planners (docs/DESIGN.md, "The planners").

One place for every default and every planner parameter's rule: the mission file (`w2l_mission.config`), the
command line, the study's configurations and the solver all check a planner's parameters with
`check_planner_params`, so a value one of them accepts the others accept too. Numba-free, so that checking a
value never compiles anything.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from dataclasses import field as dataclass_field
from types import MappingProxyType
from typing import Any

from w2l_mission.constants import FAILURE_THRESHOLD
from w2l_mission.errors import input_error

LAMBDA_STEPS = ("harmonic", "constant")
HORIZONS = ("moves", "steps")
MIXTURE_TOLERANCES = ("stderr", "ucb")
ROOT_VALUES = ("greedy", "mean")
# "reference": a look-ahead short of the mission's end spends its share of the budget by the optimal fixed
# schedule's risk profile (docs/DESIGN.md, "The budget allocated along the mission"); "whole": all of it
BUDGET_ALLOCATIONS = ("reference", "whole")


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


MAX_CURRENT_COMPONENTS = 4   # the kinds a current forecast may be (`current_mixture`)


@dataclass(frozen=True)
class NavigationParams:
    """The vehicle's navigation error and the sea, in physical units (docs/DESIGN.md,
    "`metric`: the vehicle's navigation in metres", sources of the defaults).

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
    current_mixture: tuple = ()           # a forecast that may be wrong in kind: ((east, north, weight), ...) m/s,
                                          # one component drawn per run by weight (weights sum to 1); replaces
                                          # current_east/north_m_s; () = the one forecast


@dataclass(frozen=True)
class ModelParams:
    p_move_ok: float = 0.94           # advance exactly one cell
    p_overshoot: float = 0.03         # advance two cells
    p_undershoot: float = 0.03        # stay in the cell
    reinvigoration: float = 0.05      # fraction of resampled particles moved one cell at random
    gps_noise_m: float = 0.0          # standard deviation of a fix; 0 = the fix is the true cell
    max_steps: int = 0                # 0 = 4 x path length + 50, a bound on a run that goes round in circles


# --- one value against its rule -------------------------------------------------------------------------

# A rule is (unit, kind, bounds): kind "float", "int", "choice" or "switch" (checked here), or "file" and
# "range" (which need the mission's folder: `config` reads them); bounds are the keyword arguments of
# `check_number` / `check_integer`, or {"choices": (...)}.
Rule = tuple[str, str, dict]


class BadValue(ValueError):
    """A value outside its rule; the message says what is allowed and what was given, the caller adds where."""


def format_number(value: float) -> str:
    return f"{value:g}"


def show_value(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def range_text(minimum=None, maximum=None, min_open=False, max_open=False) -> str:
    if minimum is not None and maximum is not None:
        return (f"in {'(' if min_open else '['}{format_number(minimum)}, {format_number(maximum)}"
                f"{')' if max_open else ']'}")
    if minimum is not None:
        return f"{'>' if min_open else '>='} {format_number(minimum)}"
    if maximum is not None:
        return f"{'<' if max_open else '<='} {format_number(maximum)}"
    return ""


def check_number(value: Any, unit: str = "", *, minimum: float | None = None, maximum: float | None = None,
                 min_open: bool = False, max_open: bool = False, allow_inf: bool = False) -> float:
    allowed = " ".join(t for t in (range_text(minimum, maximum, min_open, max_open), unit) if t)
    allowed_text = f" {allowed}" if allowed else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise BadValue(f"must be a number{allowed_text}, got {show_value(value)}")
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise BadValue(f"must be a finite number{allowed_text}, got {value}")
    too_low = minimum is not None and (value <= minimum if min_open else value < minimum)
    too_high = maximum is not None and (value >= maximum if max_open else value > maximum) \
        and not (allow_inf and value == math.inf)   # c_hat = inf: POMCP, no constraint
    if too_low or too_high:
        raise BadValue(f"must be{allowed_text}, got {format_number(value)}")
    return value


def check_integer(value: Any, *, minimum: int | None = None) -> int:
    # A count given as 10.0 is refused too: TOML tells integers from floats, and so should the user.
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise BadValue(f"must be a whole number >= {minimum}, got {show_value(value)}")
    if minimum is not None and value < minimum:
        raise BadValue(f"must be a whole number >= {minimum}, got {value}")
    return int(value)


def check_value(value: Any, rule: Rule) -> Any:
    """`value` checked against `rule` and in its stored form (a float, an int, a choice, a switch as 0/1)."""
    unit, kind, bounds = rule
    if kind == "int":
        return check_integer(value, **bounds)
    if kind == "choice":
        if not isinstance(value, str) or value not in bounds["choices"]:
            raise BadValue(f"must be one of {', '.join(map(repr, bounds['choices']))}, got {show_value(value)}")
        return value
    if kind == "switch":
        # true/false in TOML, 0/1 also taken (the parameters store 0/1 for the compiled code)
        if isinstance(value, bool) or (isinstance(value, numbers.Integral) and value in (0, 1)):
            return int(value)
        raise BadValue(f"must be true or false (or 1 / 0) {unit}, got {value!r}")
    if kind == "float":
        return check_number(value, unit, **bounds)
    raise ValueError(f"rule kind {kind!r} is read by the mission file's loader, not here")


# --- the planners' parameters: three groups ---------------------------------------------------------------


@dataclass(frozen=True)
class SearchParams:
    """The tree search's settings (POMCP and CC-POMCP, docs/DESIGN.md, "The planners"); `solver.search` packs
    them into its compiled settings record under the same names."""

    simulations: int = 2000
    depth: int = 8                    # horizon; at least the mission's longest stretch without a safe fix
    horizon: str = "moves"            # what depth counts: "moves" (a fix does not advance it) or "steps" (paper)
    gamma: float = 1.0                # undiscounted: the cost return is a probability of failure
    kappa: float = 200.0              # UCB exploration constant, on the rewards' scale
    c_hat: float = FAILURE_THRESHOLD  # cost budget: probability of failure (inf: none, POMCP)
    alpha: float = 1.0                # lambda step size: the harmonic schedule's scale, or the constant step
    lambda_step: str = "harmonic"     # "harmonic" (sign steps alpha*lambda_max/(n+1)) or "constant" (the paper's)
    tau: float = 0.0                  # Slater margin for lambda_max; 0 = use c_hat
    lambda_init: float = 0.0
    nu: float = 1.0                   # root mixture tolerance, in widths
    mixture_tolerance: str = "stderr"  # the width: "stderr" (of Q_R - lambda Q_C) or "ucb" (the paper's u(a))
    root_values: str = "greedy"       # the root's Q: "greedy" (every node below at its best action) or "mean"
    expected_cost_budget: int = 1     # 1 = a real step charges c_hat with the belief's expected cost C(b, a)
    budget_allocation: str = "reference"  # what of the mission's budget one look-ahead may spend (BUDGET_ALLOCATIONS)


@dataclass(frozen=True)
class AuvRewards:
    """The AUV problem's rewards and its switches (docs/DESIGN.md, "The planners").

    The paper's rewards (+100 on arrival, -100 on failure, -3 a fix) with the goal's reward moved into the
    failure's: with gamma = 1 the same objective over whole missions (the shaping by the potential "an active
    vehicle is worth r_goal", Ng, Harada & Russell 1999), but a look-ahead cut short does not pay only the
    runs that arrive within it, as +100 on arrival does."""

    r_goal: float = 0.0
    r_localize: float = -3.0
    r_fail: float = 0.0               # no price on a failure: the budget c_hat bounds it (a price is an option)
    r_move: float = 0.0
    fix_outside_no_surface: int = 1   # 1 = no fix planned where the dead-reckoned position is in a no-surface zone
    filter_spread_in_model: int = 1   # 1 = the search's model spreads the position as the particle filter does


@dataclass(frozen=True)
class BeliefParams:
    """The belief the vehicle carries: its particles are also the search's root particles."""

    particles: int = 1000


# The group each flat field of the mission file's [planner] table belongs to, in the table's order (which is
# also the order report.json and study.json write them in).
FIELD_GROUPS: Mapping[str, str] = MappingProxyType({
    "r_goal": "rewards", "r_localize": "rewards", "r_fail": "rewards", "r_move": "rewards",
    "particles": "belief", "alpha": "search", "lambda_step": "search", "gamma": "search", "kappa": "search",
    "depth": "search", "horizon": "search", "simulations": "search", "c_hat": "search", "nu": "search",
    "mixture_tolerance": "search", "root_values": "search", "tau": "search", "lambda_init": "search",
    "fix_outside_no_surface": "rewards", "expected_cost_budget": "search", "filter_spread_in_model": "rewards",
    "budget_allocation": "search",
})
GROUP_CLASSES = {"search": SearchParams, "rewards": AuvRewards, "belief": BeliefParams}
# flat field -> its type's name ("int", "float", "str"), for tools that read a field from text
FIELD_TYPES: Mapping[str, str] = MappingProxyType(
    {f.name: str(f.type) for cls in GROUP_CLASSES.values() for f in fields(cls)})


@dataclass(frozen=True)
class PlannerParams:
    """A planner's parameters: its name (a base planner of `PLANNERS`) and the three groups. The defaults are
    the product's CC-POMCP, which bounds the probability that the whole mission fails; the paper's
    configuration is `paper_params`. The mission file writes the groups' fields flat in [planner]
    (`with_changes` and `flat` read and write that form)."""

    name: str = "cc-pomcp"
    search: SearchParams = SearchParams()
    rewards: AuvRewards = AuvRewards()
    belief: BeliefParams = BeliefParams()

    def with_changes(self, **changes) -> PlannerParams:
        """These parameters with flat fields (`c_hat=0.05`, `particles=500`, `name=...`) replaced, unchecked."""
        unknown = set(changes) - set(FIELD_GROUPS) - {"name"}
        if unknown:
            raise ValueError(f"unknown PlannerParams field(s) {sorted(unknown)}; allowed: {', '.join(FIELD_GROUPS)}")
        groups = {}
        for group in GROUP_CLASSES:
            own = {k: v for k, v in changes.items() if FIELD_GROUPS.get(k) == group}
            if own:
                groups[group] = replace(getattr(self, group), **own)
        if "name" in changes:
            groups["name"] = changes["name"]
        return replace(self, **groups) if groups else self

    @classmethod
    def of(cls, **flat) -> PlannerParams:
        """The defaults with flat fields replaced: `PlannerParams.of(name="pomcp", gamma=0.95)`."""
        return cls().with_changes(**flat)

    def flat(self) -> dict[str, Any]:
        """name, then every field under its mission-file name, in the [planner] table's order."""
        return {"name": self.name, **{key: getattr(getattr(self, group), key) for key, group in FIELD_GROUPS.items()}}


# One rule per field: the mission file, the command line, the study and the solver check with these.
SEARCH_RULES: dict[str, Rule] = {
    "simulations": ("(per decision)", "int", {"minimum": 1}),
    "depth": ("(horizon)", "int", {"minimum": 1}),
    "horizon": ("(what depth counts)", "choice", {"choices": HORIZONS}),
    "gamma": ("(discount)", "float", {"minimum": 0, "maximum": 1, "min_open": True}),
    "kappa": ("(exploration constant)", "float", {"minimum": 0}),
    # POMCP's paper value is inf (no constraint); TOML writes it `inf`. CC-POMCP's is narrower: `check_budget`.
    "c_hat": ("(probability of failure; inf = none)", "float", {"minimum": 0, "maximum": 1, "allow_inf": True}),
    "alpha": ("(lambda step size)", "float", {"minimum": 0}),
    "lambda_step": ("(lambda step schedule)", "choice", {"choices": LAMBDA_STEPS}),
    "tau": ("(Slater margin, 0 = c_hat)", "float", {"minimum": 0}),
    "lambda_init": ("(Lagrange multiplier)", "float", {"minimum": 0}),
    "nu": ("(root tolerance)", "float", {"minimum": 0}),
    "mixture_tolerance": ("(the tolerance's width)", "choice", {"choices": MIXTURE_TOLERANCES}),
    "root_values": ("(the root's Q values)", "choice", {"choices": ROOT_VALUES}),
    "expected_cost_budget": ("(true = charge c_hat with the expected cost, false = paper)", "switch", {}),
    "budget_allocation": ("(the look-ahead's share of the budget)", "choice", {"choices": BUDGET_ALLOCATIONS}),
}
REWARD_RULES: dict[str, Rule] = {
    "r_goal": ("(reward)", "float", {}),
    "r_localize": ("(reward)", "float", {}),
    "r_fail": ("(reward)", "float", {}),
    "r_move": ("(reward)", "float", {}),
    "fix_outside_no_surface": ("(true = no planned fix in a no-surface zone, false = paper)", "switch", {}),
    "filter_spread_in_model": ("(true = the search spreads the position as the filter does, false = paper)",
                               "switch", {}),
}
BELIEF_RULES: dict[str, Rule] = {
    "particles": ("", "int", {"minimum": 1}),
}
GROUP_RULES = {"search": SEARCH_RULES, "rewards": REWARD_RULES, "belief": BELIEF_RULES}
# every planner field's rule, in the [planner] table's order
PLANNER_RULES: Mapping[str, Rule] = MappingProxyType({key: GROUP_RULES[group][key]
                                                      for key, group in FIELD_GROUPS.items()})


def minimum_of(key: str) -> float:
    """The least value a planner field's rule allows (for an option parsed before the parameters exist)."""
    return PLANNER_RULES[key][2]["minimum"]

# Where a field's bad value is reported: its dotted name in the mission file, or the command-line option.
FieldName = Callable[[str], str]


def _check_group(values, rules: Mapping[str, Rule], source, field_name: FieldName):
    changes = {}
    for key, rule in rules.items():
        try:
            changes[key] = check_value(getattr(values, key), rule)
        except BadValue as exc:
            raise input_error(source, field_name(key), str(exc)) from None
    if all(type(v) is type(getattr(values, k)) and v == getattr(values, k) for k, v in changes.items()):
        return values   # already in the stored types: the same object, as a frozen value should be
    return replace(values, **changes)


def check_search(search: SearchParams, source=None, field_name: FieldName = str) -> SearchParams:
    """The search settings in their stored types, or a one-line W2LError naming `source` and the field."""
    return _check_group(search, SEARCH_RULES, source, field_name)


def check_rewards(rewards: AuvRewards, source=None, field_name: FieldName = str) -> AuvRewards:
    """The AUV's rewards and switches in their stored types, or a one-line W2LError naming the field."""
    return _check_group(rewards, REWARD_RULES, source, field_name)


def check_belief(belief: BeliefParams, source=None, field_name: FieldName = str) -> BeliefParams:
    """The belief settings in their stored types, or a one-line W2LError naming the field."""
    return _check_group(belief, BELIEF_RULES, source, field_name)


def check_budget(c_hat: float, source=None, field: str = "c_hat") -> float:
    """A constrained planner's budget (CC-POMCP's, also the optimal schedule's): a probability of failure in
    (0, 1]. 0 asks for a mission that cannot fail, which no schedule is (the search would run for minutes
    before saying so); inf is POMCP's "no budget", which has no certificate to give."""
    if 0 < c_hat <= 1:
        return c_hat
    why = ("0 allows no failure at all, which no schedule can promise" if c_hat == 0 else
           "inf is POMCP's (no budget), and a plan under cc-pomcp or optimal is certified against its budget")
    raise input_error(source, field, f"CC-POMCP's failure budget must be in (0, 1], got {format_number(c_hat)}: "
                                     f"{why}; give e.g. c_hat = 0.05 in [planner.cc-pomcp], or plan with "
                                     "--planner pomcp for no budget")


def check_planner_fields(params: PlannerParams, source=None, field_name: FieldName = str) -> PlannerParams:
    """The planner's name and the field rules of its three groups (not yet the budget, which the mission file
    checks once its shared and its own table both apply)."""
    if params.name not in PLANNERS:
        raise input_error(source, field_name("name"),
                          f"unknown planner {params.name!r}; choose one of {', '.join(PLANNERS)}")
    groups = {"search": check_search(params.search, source, field_name),
              "rewards": check_rewards(params.rewards, source, field_name),
              "belief": check_belief(params.belief, source, field_name)}
    if all(checked is getattr(params, group) for group, checked in groups.items()):
        return params
    return replace(params, **groups)


def check_planner_params(params: PlannerParams, source=None, field_name: FieldName = str) -> PlannerParams:
    """`params` in their stored types, or a one-line W2LError naming `source` and `field_name(field)`: the
    field rules of the three groups, then a constrained planner's budget. What the mission file, the command
    line, the study and the solver all call."""
    params = check_planner_fields(params, source, field_name)
    if PLANNER_REGISTRY[params.name].constrained:
        check_budget(params.search.c_hat, source, field_name("c_hat"))
    return params


# --- the registry of planners -----------------------------------------------------------------------------

ONLINE, STATIC, OPTIMAL = "online", "static", "optimal"   # a tree search; move k, localize; the DP's schedule
KINDS = (ONLINE, STATIC, OPTIMAL)


@dataclass(frozen=True)
class PlannerConfig:
    """One planner of the registry: a base planner, whose parameters the mission's [planner.<base>] table sets,
    or a variant of one (different parameters, or the optimal fixed schedule over its budget).

    The study compares configurations, so that a variant (say `cc-pomcp-paper`, CC-POMCP with the paper's
    parameters) is one entry and nothing else changes: the runner, the seeds (derived from the name), the
    metrics, the figures and the replay command all follow from it."""

    name: str
    planner: str                                  # the base planner: its parameters, its kind
    overrides: Mapping[str, object] = dataclass_field(default_factory=dict)   # flat PlannerParams field -> value
    description: str = ""
    kind: str = ""                                # ONLINE, STATIC or OPTIMAL; "" = the base planner's
    every_k: int = 0                              # a static planner's k: move k times, then localize
    constrained: bool = False                     # a budget c_hat bounds it (`check_budget`)

    def __post_init__(self):
        base = PLANNER_REGISTRY.get(self.planner)
        if not self.kind and base is not None:
            object.__setattr__(self, "kind", base.kind)
        if base is not None and self.planner != self.name:
            object.__setattr__(self, "every_k", base.every_k)
            object.__setattr__(self, "constrained", base.constrained)

    @property
    def online(self) -> bool:
        return self.kind == ONLINE

    @property
    def static(self) -> bool:
        return self.kind == STATIC

    @property
    def optimal(self) -> bool:
        return self.kind == OPTIMAL

    def params(self, base: PlannerParams | None = None, **study_overrides) -> PlannerParams:
        """The parameters this configuration runs with: `base` (the mission's for the base planner; the
        product's defaults when None), then this configuration's overrides, then the study-wide ones (e.g.
        reduced simulations for a quick study; None values ignored); checked, one-line W2LError on a bad value."""
        params = base if base is not None else default_params(self.planner)
        changes = {**dict(self.overrides), **{k: v for k, v in study_overrides.items() if v is not None}}
        return check_planner_params(params.with_changes(name=self.planner, **changes),
                                    source=f"planner configuration {self.name!r}")

    def to_json(self) -> dict:
        """The entry as a study's manifest records it (compared on resume): inf/nan as the strings float()
        reads back, as `outputs.to_json_value(nonfinite="string")` writes them."""
        overrides = {k: str(v) if isinstance(v, float) and not math.isfinite(v) else v
                     for k, v in self.overrides.items()}
        return {"planner": self.planner, "overrides": overrides, "description": self.description}


PLANNER_REGISTRY: dict[str, PlannerConfig] = {}


def register_planner(name: str, planner: str, overrides: Mapping[str, object] | None = None,
                     description: str = "", *, kind: str = "", every_k: int = 0,
                     constrained: bool = False) -> PlannerConfig:
    """Add a planner to the registry (a programming error, ValueError, for a bad entry). A base planner names
    itself as `planner` and gives its kind; a variant names a registered base planner."""
    if name in PLANNER_REGISTRY:
        raise ValueError(f"configuration {name!r} is already registered")
    if not name or "," in name or any(c.isspace() for c in name):
        raise ValueError(f"configuration name {name!r} must be non-empty, without spaces or commas")
    if planner != name and planner not in PLANNER_REGISTRY:
        raise ValueError(f"configuration {name!r}: unknown base planner {planner!r}")
    if planner == name and kind not in (ONLINE, STATIC):
        raise ValueError(f"base planner {name!r} needs kind {ONLINE!r} or {STATIC!r}")
    if kind not in ("", *KINDS):
        raise ValueError(f"configuration {name!r}: unknown kind {kind!r}; one of {', '.join(KINDS)}")
    PlannerParams().with_changes(**dict(overrides or {}))   # unknown fields: ValueError naming them
    config = PlannerConfig(name, planner, MappingProxyType(dict(overrides or {})), description, kind=kind,
                           every_k=every_k, constrained=constrained)
    PLANNER_REGISTRY[name] = config
    return config


def planner_entry(name: str, source: str = "--planner") -> PlannerConfig:
    """The registry's entry called `name` (any kind), or a one-line W2LError listing them."""
    try:
        return PLANNER_REGISTRY[name]
    except KeyError:
        raise input_error(source, None, f"unknown planner configuration {name!r}; choose from "
                                        f"{', '.join(PLANNER_REGISTRY)}") from None


# The paper's CC-POMCP ("When to Localize?"): discounted, its constant lambda step, the budget charged with the
# cost the vehicle paid; the study's `cc-pomcp-paper` row (docs/THRESHOLD.md says why it misses the threshold).
PAPER_CC_POMCP_OVERRIDES = MappingProxyType({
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
    "budget_allocation": "whole",
})

PAPER_PLANNER_PARAMS = {
    "cc-pomcp": PlannerParams.of(**PAPER_CC_POMCP_OVERRIDES),
    "pomcp": PlannerParams.of(name="pomcp", r_goal=100.0, r_localize=-5.0, r_fail=-10.0, alpha=0.0,
                              lambda_step="constant", gamma=0.999, kappa=150.0, horizon="steps",
                              mixture_tolerance="ucb", root_values="mean", c_hat=float("inf"),
                              fix_outside_no_surface=0, expected_cost_budget=0, filter_spread_in_model=0),
}
# The product has no POMCP of its own: the paper's is the unconstrained comparison.
DEFAULT_PLANNER_PARAMS = {"cc-pomcp": PlannerParams(), "pomcp": PAPER_PLANNER_PARAMS["pomcp"]}


# The base planners (docs/DESIGN.md, "The planners") and their variants, in the order the commands list them.
register_planner("cc-pomcp", "cc-pomcp", kind=ONLINE, constrained=True,
                 description="CC-POMCP: the fewest surfacings within the whole mission's failure budget, c_hat = "
                             "0.10, each look-ahead spending its share by the optimal fixed schedule")
register_planner("cc-pomcp-paper", "cc-pomcp", PAPER_CC_POMCP_OVERRIDES,
                 description="CC-POMCP, the paper's parameters (discounted, c_hat = 0.10; docs/THRESHOLD.md)")
register_planner("cc-pomcp-priced", "cc-pomcp", {"r_fail": -200.0, "budget_allocation": "whole"},
                 description="CC-POMCP with a failure price of -200 and the whole budget in every look-ahead "
                             "(the product's planner before the budget was allocated)")
register_planner("pomcp", "pomcp", kind=ONLINE, description="POMCP, paper parameters (no cost constraint)")
for _k in (1, 2, 3):
    register_planner(f"m{_k}", f"m{_k}", kind=STATIC, every_k=_k,
                     description=f"static: move {_k}, localize; repeat")
# The optimal fixed schedule (plan/optimal.py) over CC-POMCP's budget: no search and no run of its own, so
# `w2l plan` offers it and the study and `w2l run` do not (a study of it would be its Monte-Carlo).
register_planner("optimal", "cc-pomcp", kind=OPTIMAL,
                 description="the optimal fixed schedule within CC-POMCP's budget (w2l plan only)")

# The names the mission file's [planner.<name>] tables take, and views by kind, all read from the registry.
PLANNERS = tuple(n for n, c in PLANNER_REGISTRY.items() if c.planner == n)
ONLINE_PLANNERS = tuple(n for n in PLANNERS if PLANNER_REGISTRY[n].online)
STATIC_PLANNERS = MappingProxyType({n: PLANNER_REGISTRY[n].every_k for n in PLANNERS if PLANNER_REGISTRY[n].static})


def _params(table, planner: str) -> PlannerParams:
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}")
    return replace(table.get(planner, table["cc-pomcp"]), name=planner)


def allocates_budget(planner: str, params: PlannerParams) -> bool:
    """CC-POMCP asking for its budget allocated by the mission's optimal fixed schedule (docs/DESIGN.md, "The
    budget allocated along the mission"): only a caller that has that schedule can fly it."""
    return planner == "cc-pomcp" and params.search.budget_allocation == "reference"


def default_params(planner: str) -> PlannerParams:
    """The product's parameters for a base planner; static planners share CC-POMCP's rewards."""
    return _params(DEFAULT_PLANNER_PARAMS, planner)


def paper_params(planner: str) -> PlannerParams:
    """The paper's parameters for an online planner; static planners share CC-POMCP's rewards."""
    return _params(PAPER_PLANNER_PARAMS, planner)


def field_names(cls) -> tuple[str, ...]:
    return tuple(f.name for f in fields(cls))
