"""Named planner configurations for the study: a name -> (base planner, PlannerParams overrides, description).

The study compares *configurations*, not bare planners, so that a variant (say `cc-pomcp-paper`, CC-POMCP
with the paper's parameters) is one entry in `CONFIGS` and nothing else changes: the runner, the seeds (derived from the
configuration's name), the metrics, the figures and the replay command all follow from the entry.

The planners themselves are entries with no overrides: they run with the mission's parameters for their base
planner, which are the defaults (`params.default_params`) unless the mission file sets others (docs/DESIGN.md §3),
exactly what `w2l run` uses, so a study run can be replayed with `w2l run`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from types import MappingProxyType

from w2l_mission.errors import input_error
from w2l_mission.outputs import to_json_value
from w2l_mission.params import PAPER_CC_POMCP_OVERRIDES, PLANNERS, PlannerParams, default_params

_PARAM_FIELDS = tuple(f.name for f in fields(PlannerParams) if f.name != "name")


@dataclass(frozen=True)
class PlannerConfig:
    """One planner configuration of the study."""

    name: str
    planner: str                                  # base planner, one of params.PLANNERS
    overrides: Mapping[str, object] = field(default_factory=dict)   # PlannerParams field -> value
    description: str = ""

    def params(self, base: PlannerParams | None = None, **study_overrides) -> PlannerParams:
        """The parameters this configuration runs with: `base` (the mission's for the base planner; the
        paper's when None), then this configuration's overrides, then the study-wide ones (e.g. reduced
        simulations for a quick study); checked, one-line W2LError on a bad value."""
        from w2l_mission.sim.run import resolve_params

        params = base if base is not None else default_params(self.planner)
        changes = {**dict(self.overrides), **{k: v for k, v in study_overrides.items() if v is not None}}
        params = replace(params, name=self.planner, **changes)
        return resolve_params(self.planner, params, source=f"planner configuration {self.name!r}")

    def to_json(self) -> dict:
        return {"planner": self.planner, "overrides": to_json_value(dict(self.overrides), nonfinite="string"),
                "description": self.description}


def _check(config: PlannerConfig) -> PlannerConfig:
    if config.planner not in PLANNERS:
        raise ValueError(f"configuration {config.name!r}: unknown base planner {config.planner!r}")
    unknown = set(config.overrides) - set(_PARAM_FIELDS)
    if unknown:
        raise ValueError(f"configuration {config.name!r}: unknown PlannerParams field(s) {sorted(unknown)}; "
                         f"allowed: {', '.join(_PARAM_FIELDS)}")
    if not config.name or "," in config.name or any(c.isspace() for c in config.name):
        raise ValueError(f"configuration name {config.name!r} must be non-empty, without spaces or commas")
    return config


_REGISTRY: dict[str, PlannerConfig] = {}


def register_config(name: str, planner: str, overrides: Mapping[str, object] | None = None,
                    description: str = "") -> PlannerConfig:
    """Add a configuration to the registry (a programming error, ValueError, for a bad entry)."""
    if name in _REGISTRY:
        raise ValueError(f"configuration {name!r} is already registered")
    config = _check(PlannerConfig(name, planner, MappingProxyType(dict(overrides or {})), description))
    _REGISTRY[name] = config
    return config


# The study: the product's CC-POMCP, then the paper's five planners (docs/DESIGN.md §3).
register_config("cc-pomcp", "cc-pomcp",
                description="CC-POMCP bounding the whole mission's failure probability, c_hat = 0.10")
register_config("cc-pomcp-paper", "cc-pomcp", PAPER_CC_POMCP_OVERRIDES,
                description="CC-POMCP, the paper's parameters (discounted, c_hat = 0.10; docs/THRESHOLD.md)")
register_config("pomcp", "pomcp", description="POMCP, paper parameters (no cost constraint)")
register_config("m1", "m1", description="static: move 1, localize; repeat")
register_config("m2", "m2", description="static: move 2, localize; repeat")
register_config("m3", "m3", description="static: move 3, localize; repeat")

PAPER_CONFIGS = ("cc-pomcp-paper", "pomcp", "m1", "m2", "m3")
STUDY_CONFIGS = ("cc-pomcp", *PAPER_CONFIGS)

# `w2l plan` also offers the optimal fixed schedule (plan/optimal.py): no search and no run of its own, so it is
# no study configuration (a study of it would be its Monte-Carlo), only a planner of the plan.
OPTIMAL_PLANNER = "optimal"

# Read-only view of the registry for callers.
CONFIGS: Mapping[str, PlannerConfig] = MappingProxyType(_REGISTRY)
# What `w2l plan --planner` accepts: every configuration, then the optimal schedule.
PLAN_PLANNERS = (*_REGISTRY, OPTIMAL_PLANNER)


def get_config(name: str, source: str = "--planners") -> PlannerConfig:
    """The configuration called `name`, or a one-line W2LError listing the known ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise input_error(source, None, f"unknown planner configuration {name!r}; choose from "
                                        f"{', '.join(_REGISTRY)}") from None


def scenario_params(scenario, name: str, source: str = "--planner", **overrides) -> tuple[PlannerConfig, PlannerParams]:
    """The configuration `name` and the parameters it runs with on `scenario`: the mission's for its base
    planner, the configuration's overrides, then `overrides` (None values ignored). What `w2l run`,
    `w2l plan` and `w2l study` all use, so that a study run replays with `w2l run --planner NAME`."""
    config = get_config(name, source)
    mission_params = dict(getattr(scenario, "planners", None) or {})
    return config, config.params(mission_params.get(config.planner), **overrides)


__all__ = ["PlannerConfig", "CONFIGS", "PLAN_PLANNERS", "OPTIMAL_PLANNER", "PAPER_CONFIGS", "STUDY_CONFIGS", "register_config", "get_config", "scenario_params"]
