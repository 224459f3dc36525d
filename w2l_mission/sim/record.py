"""What one run leaves behind (`sim.run`), and the bound on its length.

Kept apart from the run itself, free of numba and of the planner, so that the review, the study's store and
the reports read a record without compiling anything.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from w2l_mission.outputs import to_json_value


def step_limit(decision_points: int, max_steps: int = 0) -> int:
    """The most steps a run (or a simulated execution) takes: `max_steps` where it is given (> 0), else 4 x
    the decision points on the route + 50, a bound on a vehicle that goes round in circles."""
    return int(max_steps) if max_steps > 0 else 4 * int(decision_points) + 50


@dataclass
class RunRecord:
    """Everything about one run. Cell arrays have steps + 1 rows: row t is the state before step t, the last
    row the final state; per-step lists have `steps` entries."""

    planner: str
    seed: int
    scenario: str
    outcome: str                       # "goal" | "failed" | "timeout"
    failure_cause: str | None          # "grounding" | "left-map" | "no-surface" | "traffic" | None
    steps: int
    localizations: int
    cumulative_collision_pct: float    # 100 * sum over steps of the failed-particle fraction
    total_return: float                # sum of rewards
    discounted_return: float           # sum of gamma^t r_t with the planner's gamma
    start: tuple[int, int]
    goal: tuple[int, int]
    actions: list[str] = field(default_factory=list)             # "move" | "localize"
    commands: list[int] = field(default_factory=list)            # a move's command (paper-grid) or target
                                                                 # station (metric); -1 for localize
    true_cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    dr_cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    # positions in metres from the grid's north-west corner (row direction, col direction); cell centres
    # for the paper-grid model
    true_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    dr_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    model: str = "paper-grid"
    search_depth: int = 0              # the online planner's horizon (its depth or the route's); 0 static
    progress: list[int] = field(default_factory=list)           # waypoint / station index before each step
    failed_fraction: list[float] = field(default_factory=list)   # of the belief's particles, at that step
    lam: list[float] = field(default_factory=list)               # lambda after the step's search
    c_hat: list[float] = field(default_factory=list)             # the budget the step was planned under
    rewards: list[float] = field(default_factory=list)
    planning_time_s: list[float] = field(default_factory=list)
    p_lo: list[float] = field(default_factory=list)              # root mixture weight of a_lo (1 = no mix)
    deprived_steps: list[int] = field(default_factory=list)      # steps where no particle survived
    particles: list[np.ndarray] | None = None                    # (N, 2) belief before each step + final,
                                                                 # (row, col) cell coordinates, float32

    @property
    def predicted_risk(self) -> float:
        """The belief's probability of failing before the end of the run: 1 - prod(1 - failed fraction)."""
        return 1.0 - float(np.prod(1.0 - np.asarray(self.failed_fraction, float))) if self.failed_fraction else 0.0

    @property
    def localize_cells(self) -> np.ndarray:
        """The true cells where the vehicle surfaced."""
        idx = [t for t, a in enumerate(self.actions) if a == "localize"]
        return self.true_cells[idx] if idx else np.zeros((0, 2), np.int64)

    def to_json(self) -> dict:
        """A dict of plain Python values (json.dumps-able; inf/nan become None)."""
        return to_json_value(asdict(self))


__all__ = ["RunRecord", "step_limit"]
