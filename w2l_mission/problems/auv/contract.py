"""The vehicle-model contract: every operation and attribute the run (`sim/run.py`), the plan (`plan/`), the
schedule's Monte-Carlo, the exports and the review use on a model object, with its units and shapes.

A model is built by the builder registered under its name (`w2l_mission.model_registry.MODELS`) and is then
used only through `AuvModel`; `GridModel` (`grid/model.py`) and `MetricModel` (`metric/model.py`) implement it,
and `tests/test_model_contract.py` checks that they (and a third model from another package) do.

Conventions. A *state* is a 1-D float64 array of `state_dim` slots; every model keeps the true position in
slots 0-1, the dead-reckoned position in 2-3, the status (ACTIVE, GOAL, FAILED) in 4 and the just-fixed flag in
5 (`layout.py`), in its own unit (cells for paper-grid, metres for metric: `slot_cells` converts). Actions are
`layout.MOVE` and `layout.LOCALIZE`. *Decision points* are the places along the route where a decision is
taken (path cells, stations), numbered 0 (the start) to `n_points` - 1 (the last). *Cell coordinates* are
(row, col) on the planning grid, fractional, cell centres at whole numbers. Positions in metres are (row
direction, southwards; col direction, eastwards) from the grid's north-west corner. A *belief* is whatever
array the model's particle filter keeps; only the model reads it. A step's draws are one float64 array of the
model's own length, drawn by `draws` from the true vehicle's generator.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from w2l_mission.solver.interface import Problem


@runtime_checkable
class AuvModel(Protocol):
    """What `build_auv_model(scenario, params)` returns, whichever model the mission names."""

    kind: str
    """The model's registered name; the run record keeps it (`RunRecord.model`) and the review reads positions in
    metres where it is "metric"."""

    mi: np.ndarray
    """int64 (1-D, C-contiguous): the compiled functions' integer parameters, passed through untouched."""

    mf: np.ndarray
    """float64 (1-D, C-contiguous): the compiled functions' real parameters, passed through untouched."""

    state_dim: int
    """The number of float64 slots in one state (at least 6)."""

    @property
    def n_points(self) -> int:
        """The decision points on the route, start and last included."""

    @property
    def route_length_m(self) -> float:
        """The route's length flown by the nominal vehicle, metres."""

    @property
    def start_cell(self) -> tuple[int, int]:
        """The start's grid cell (row, col)."""

    @property
    def goal_cell(self) -> tuple[int, int]:
        """The goal's grid cell (row, col) (the last decision point's)."""

    @property
    def sim_step(self):
        """The compiled step with the failure cause, `solver.interface.SIM_STEP_SIG`: (state, action, mi, mf) ->
        (reward, cost, observation, terminal, cause), the state mutated in place, its draws from numba's stream.
        The schedule's Monte-Carlo and the optimal schedule's passes fly it."""

    @property
    def search_sim_step(self):
        """`sim_step` as the search's own model (`problem().step`) moves the state, where the two differ (the
        paper-grid search spreads the position as its particle filter does); else `sim_step` itself. The
        reference that allocates CC-POMCP's budget flies it (`plan.allocation`), so that its risks are counted
        as the search's Q_C, and the belief's charge to the budget, count them."""

    @property
    def legal(self):
        """The compiled legal-action mask, `solver.interface.LEGAL_SIG`: (state, mi, mf) -> int64 bitmask, bit
        `a` set where action `a` is allowed, never 0 on an active state."""

    @property
    def progress(self):
        """The compiled progress, `solver.interface.PROGRESS_SIG`: (state, mi, mf) -> int64, the decision point
        the dead-reckoned position has reached (-1 before the first)."""

    def problem(self) -> Problem:
        """The search's problem: the compiled step, rollout and legal mask with `mi`, `mf`, the one-step reward
        range and the shortest horizon this route needs (`solver.interface.Problem`)."""

    def initial_state(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """(state_dim,) the vehicle at the start; errors that hold for a whole run drawn from `rng` (their mean
        with None: the nominal vehicle)."""

    def initial_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, state_dim) start states, the same numbers as `n` calls of `initial_state(rng)`."""

    def fixed_at(self, states: np.ndarray, index: int) -> np.ndarray:
        """`states` ((state_dim,) or (n, state_dim); each run's persistent errors kept) moved to decision point
        `index` as a leg of the optimal schedule starts there with a fix (`plan/optimal.py`): true and
        dead-reckoned position both that point, the fix flag set. A new array."""

    def draws(self, rng: np.random.Generator) -> np.ndarray:
        """(n_draws,) float64 the true vehicle's draws for one step, from its own generator."""

    def nominal_draws(self) -> np.ndarray:
        """The draws of a step that goes exactly as commanded (every error its mean)."""

    def true_step(self, state: np.ndarray, action: int, draws: np.ndarray) -> tuple[float, float, int, bool, int]:
        """One step of the true vehicle with `draws`, `state` mutated in place: (reward, cost, observation,
        terminal, cause), cost 1 on entering failure, cause a `layout.CAUSE_*`. A terminal state does not
        change."""

    def can_move(self, state: np.ndarray) -> bool:
        """Whether MOVE is available (a command exists from the dead-reckoned position)."""

    def command(self, state: np.ndarray) -> int:
        """What a move from `state` is commanded to do: a direction code (paper-grid) or the target decision
        point (metric), for the run record."""

    def cells(self, state: np.ndarray) -> tuple[tuple[int, int], tuple[int, int]]:
        """(true cell, dead-reckoned cell), each (row, col) whole grid cells."""

    def positions_m(self, state: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
        """(true position, dead-reckoned position), each (row, col) metres from the grid's north-west corner."""

    def initial_belief(self, n: int, rng: np.random.Generator | None = None):
        """The belief at the start, `n` particles, drawn from numba's stream."""

    def root_states(self, belief, state: np.ndarray, out: np.ndarray) -> None:
        """Write into `out` ((n, state_dim)) the search's root particles: the belief's particles with the
        vehicle's own slots (dead-reckoned position, fix flag...) from `state`."""

    def belief_move(self, belief, state: np.ndarray) -> tuple[int, int, bool]:
        """Propagate the belief, in place, through the move the vehicle makes from `state` (before it moves):
        (particles failed, particles that reached the goal, whether none survived: then it is reset)."""

    def fix_risk(self, belief, state: np.ndarray) -> float:
        """The fraction of the belief a surfacing now would lose, in [0, 1] (the step's C(b, a))."""

    def belief_fix(self, belief, state: np.ndarray) -> None:
        """The belief, in place, after a fix that left the vehicle in `state`."""

    def belief_cells(self, belief) -> np.ndarray:
        """(N, 2) float32 the particles' true positions as cell coordinates, for the review."""

    def slot_cells(self, values: np.ndarray) -> np.ndarray:
        """(n, 2) float64 cell coordinates of positions given as the state holds them ((n, 2), slots 0-1 or
        2-3)."""

    def point_cells(self, indices) -> np.ndarray:
        """(n, 2) float64 cell coordinates of the decision points `indices` (an iterable of ints)."""

    def path_waypoints(self, indices) -> list[int]:
        """The decision points `indices` as waypoints of the scenario's path (the nearest one), for the review's
        map, which draws the path."""

    def mission_points(self, grid, schedule) -> list[int]:
        """The decision points that become the exported mission's waypoints, in order along the route: the
        start, the route's turns, the last point and the surfacings of `schedule` (decision points); `grid` is
        the scenario's `GridMap`."""


__all__ = ["AuvModel"]
