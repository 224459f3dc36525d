"""The study's view of the registry of planners (`params.PLANNER_REGISTRY`): the configurations that run.

A configuration is a registry entry of kind online or static: a base planner, its parameter overrides, a
description. The optimal fixed schedule is an entry too, of kind optimal: `w2l plan` offers it, but it has no
search and no run of its own, so the study and `w2l run` refuse it.

The planners themselves are entries with no overrides: they run with the mission's parameters for their base
planner, which are the defaults (`params.default_params`) unless the mission file sets others (docs/DESIGN.md,
"The planners"), exactly what `w2l run` uses, so a study run can be replayed with `w2l run`.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

from w2l_mission.errors import input_error
from w2l_mission.params import PLANNER_REGISTRY, PlannerConfig, PlannerParams, register_planner

PAPER_CONFIGS = ("cc-pomcp-paper", "pomcp", "m1", "m2", "m3")
STUDY_CONFIGS = ("cc-pomcp", *PAPER_CONFIGS)
OPTIMAL_PLANNER = next(name for name, config in PLANNER_REGISTRY.items() if config.optimal)


class _Runnable(Mapping):
    """The registry's entries that run (online or static), read live: an entry registered later is in it."""

    def __getitem__(self, name: str) -> PlannerConfig:
        config = PLANNER_REGISTRY[name]
        if config.optimal:
            raise KeyError(name)
        return config

    def __iter__(self) -> Iterator[str]:
        return (name for name, config in PLANNER_REGISTRY.items() if not config.optimal)

    def __len__(self) -> int:
        return sum(1 for _ in self)


CONFIGS: Mapping[str, PlannerConfig] = _Runnable()
# What `w2l plan --planner` accepts: every entry of the registry, the optimal schedule included.
PLAN_PLANNERS = tuple(PLANNER_REGISTRY)


def register_config(name: str, planner: str, overrides: Mapping[str, object] | None = None,
                    description: str = "") -> PlannerConfig:
    """Add a variant of a base planner to the registry (a programming error, ValueError, for a bad entry)."""
    return register_planner(name, planner, overrides, description)


def get_config(name: str, source: str = "--planners") -> PlannerConfig:
    """The configuration called `name`, or a one-line W2LError listing the ones that run."""
    config = PLANNER_REGISTRY.get(name)
    if config is None or config.optimal:
        why = (f"{name!r} is a planner of `w2l plan` only (no search and no run of its own); "
               if config is not None else f"unknown planner configuration {name!r}; ")
        raise input_error(source, None, f"{why}choose from {', '.join(CONFIGS)}")
    return config


def scenario_params(scenario, name: str, source: str = "--planner", **overrides) -> tuple[PlannerConfig, PlannerParams]:
    """The configuration `name` and the parameters it runs with on `scenario`: the mission's for its base
    planner, the configuration's overrides, then `overrides` (None values ignored). What `w2l run`,
    `w2l plan` and `w2l study` all use, so that a study run replays with `w2l run --planner NAME`."""
    config = get_config(name, source)
    mission_params = dict(getattr(scenario, "planners", None) or {})
    return config, config.params(mission_params.get(config.planner), **overrides)


__all__ = ["PlannerConfig", "CONFIGS", "PLAN_PLANNERS", "OPTIMAL_PLANNER", "PAPER_CONFIGS", "STUDY_CONFIGS",
           "register_config", "get_config", "scenario_params"]
