"""The vehicle models by name: `[vehicle.navigation] model` -> the builder of that model (`MODELS`).

A model registers itself from its own package with `register(name, builder)`, where `builder(scenario, params)`
returns an object with the operations of `w2l_mission.problems.auv.contract.AuvModel`, built for the scenario
and the planner's `PlannerParams`. From then on the mission file accepts its name and `build_auv_model` builds
it.

This module sits below the configuration, which checks the mission's model name against `MODELS`, so it
imports no model. A model is known by name before its module is imported: the built-in ones are named here
with the module that registers each, and an installed package names its own in its metadata, as an entry point
of the group `w2l_mission.models` (`name = "module"`: the module whose import registers it), so that the
command line finds a third package's model with nothing else to configure. The module is imported the first
time its builder is asked for, so that reading a mission loads no compiled code.
"""

from __future__ import annotations

import importlib
import importlib.metadata
from collections.abc import Callable, Iterator, Mapping

Builder = Callable[..., object]
ENTRY_POINTS = "w2l_mission.models"


class ModelRegistry(Mapping):
    """Model name -> builder. `in` and iteration (the names: built-in, then installed packages', then any
    other registered, each in order) import no model; looking a name up imports the module that registers it
    where it is not registered yet."""

    def __init__(self, providers: Mapping[str, str]):
        self._built_in = dict(providers)   # name -> the module whose import registers it
        self._named: dict[str, str] | None = None   # the same with the installed packages' entry points
        self._builders: dict[str, Builder] = {}

    @property
    def _providers(self) -> dict[str, str]:
        if self._named is None:   # read once: the installed packages do not change while a command runs
            points = importlib.metadata.entry_points(group=ENTRY_POINTS)
            # a package cannot take a built-in's name
            self._named = {**self._built_in,
                           **{point.name: point.module for point in points if point.name not in self._built_in}}
        return self._named

    def register(self, name: str, builder: Builder) -> Builder:
        """Make `name` build with `builder(scenario, params)`. Registering a name again with another builder
        is refused: two packages claiming one name would make which model a mission gets an accident of
        import order."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"a model's name must be a non-empty string, got {name!r}")
        if not callable(builder):
            raise TypeError(f"the builder of model {name!r} must be callable, got {builder!r}")
        known = self._builders.get(name)
        if known is not None and known is not builder:
            raise ValueError(f"model {name!r} is already registered (by {known.__module__}.{known.__qualname__})")
        self._builders[name] = builder
        return builder

    def __getitem__(self, name: str) -> Builder:
        if name not in self._builders and name in self._providers:
            importlib.import_module(self._providers[name])
        try:
            return self._builders[name]
        except KeyError:
            raise KeyError(f"unknown model {name!r}; registered: {', '.join(map(repr, self))}") from None

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and (name in self._builders or name in self._providers)

    def __iter__(self) -> Iterator[str]:
        yield from self._providers
        yield from (name for name in self._builders if name not in self._providers)

    def __len__(self) -> int:
        return len(self._providers.keys() | self._builders.keys())


MODELS = ModelRegistry({
    "metric": "w2l_mission.problems.auv.metric.builder",
    "paper-grid": "w2l_mission.problems.auv.grid.builder",
})
register = MODELS.register

__all__ = ["MODELS", "ModelRegistry", "register"]
