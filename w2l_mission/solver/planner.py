"""Planner objects over the compiled search: parameter checks, lambda and budget carried between real steps.

A `Problem` (`solver.interface`) bundles a compiled model with the reward range; `OnlinePlanner(problem,
params)` is POMCP or CC-POMCP depending on `params.name`, and `decide(belief)` plans one real step from the
root particles, `observe(decision, outcome)` updates the budget after it (CC-POMCP only, docs/DESIGN.md,
"The planners"): the policy protocol of `solver.interface`. Every parameter is checked here, in Python, before
anything reaches compiled code.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from w2l_mission.errors import input_error
from w2l_mission.params import HORIZONS, ONLINE_PLANNERS, ROOT_VALUES, PLANNERS, PlannerParams
from w2l_mission.solver.interface import (
    LEGAL_SIG, ROLLOUT_SIG, STATE_DTYPE, STEP_SIG, Decision, Outcome, Problem, entry_point, first_class,
)
from w2l_mission.solver.search import (
    LAMBDA_CONSTANT, LAMBDA_HARMONIC, SEARCH_SIG, TOLERANCE_STDERR, TOLERANCE_UCB, search, steps_cap, ucb_tables,
    update_c_hat,
)

LAMBDA_SCHEDULES = {"constant": LAMBDA_CONSTANT, "harmonic": LAMBDA_HARMONIC}
TOLERANCES = {"stderr": TOLERANCE_STDERR, "ucb": TOLERANCE_UCB}


def check_planner_params(params: PlannerParams, source: str = "planner") -> PlannerParams:
    """Raise W2LError (one line, naming the field) for a parameter the planners cannot use."""

    def bad(name: str, message: str):
        return input_error(source, name, message)

    if params.name not in PLANNERS:
        raise bad("name", f"unknown planner {params.name!r}; choose one of {', '.join(PLANNERS)}")
    for name in ("particles", "simulations", "depth"):
        value = getattr(params, name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise bad(name, f"must be a whole number >= 1, got {value!r}")
    if not (isinstance(params.gamma, (int, float)) and 0.0 < params.gamma <= 1.0):
        raise bad("gamma", f"must be in (0, 1], got {params.gamma!r}")
    if not isinstance(params.c_hat, (int, float)) or math.isnan(params.c_hat) or params.c_hat < 0:
        raise bad("c_hat", f"must be >= 0 (a probability of failure), got {params.c_hat!r}")
    for name in ("kappa", "alpha", "nu", "tau", "lambda_init"):
        value = getattr(params, name)
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise bad(name, f"must be a finite number >= 0, got {value!r}")
    for name, choices in (("lambda_step", LAMBDA_SCHEDULES), ("mixture_tolerance", TOLERANCES),
                          ("root_values", ROOT_VALUES), ("horizon", HORIZONS)):
        value = getattr(params, name)
        if value not in choices:
            raise bad(name, f"unknown {name.replace('_', ' ')} {value!r}; choose one of {', '.join(choices)}")
    for name in ("fix_outside_no_surface", "expected_cost_budget", "filter_spread_in_model"):
        value = getattr(params, name)
        if not isinstance(value, (bool, int, np.integer)) or value not in (0, 1):
            raise bad(name, f"must be 0 (the paper's behaviour) or 1, got {value!r}")
    for name in ("r_goal", "r_localize", "r_fail", "r_move"):
        value = getattr(params, name)
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise bad(name, f"must be a finite number, got {value!r}")
    return params


def lambda_max(params: PlannerParams, r_min: float, r_max: float) -> float:
    """The bound on lambda (docs/DESIGN.md §3): the range of a simulation's return over the Slater margin tau
    (tau defaulting to c_hat), as in Lee et al. (2018)'s lambda* <= (V_R_max - V_R_min) / tau.

    A simulation has at most `depth` horizon steps, discounted, and `steps_cap(depth)` others, each worth at most
    (R_max - R_min): the range is (R_max - R_min) (sum_{k<depth} gamma^k + 2 depth + 1), finite for gamma = 1.
    With an infinite budget (POMCP's c_hat) lambda never needs to grow, so its bound is 0.
    """
    tau = params.tau if params.tau > 0 else params.c_hat
    if math.isinf(tau):
        return 0.0
    if tau <= 0:
        return math.inf
    depth = int(params.depth)
    gamma = float(params.gamma)
    discounted = depth if gamma == 1.0 else (1.0 - gamma ** depth) / (1.0 - gamma)
    other_steps = steps_cap(depth)
    return (r_max - r_min) * (discounted + other_steps) / tau


class OnlinePlanner:
    """POMCP or CC-POMCP over a `Problem`; keeps lambda and the budget c_hat from one real step to the next."""

    def __init__(self, problem: Problem, params: PlannerParams, source: str = "planner"):
        check_planner_params(params, source)
        if params.name not in ONLINE_PLANNERS:
            raise input_error(source, "name", f"{params.name!r} is not an online planner")
        self.problem = problem
        self.params = params
        self.constrained = params.name == "cc-pomcp"
        self.lam = float(params.lambda_init) if self.constrained else 0.0
        self.c_hat = float(params.c_hat)
        # A horizon in moves is at least the problem's longest risky stretch (docs/DESIGN.md §3); the paper's
        # horizon in steps is its depth as given.
        self.depth = max(int(params.depth), int(problem.min_depth)) if params.horizon == "moves" else int(params.depth)
        self.lam_max = (lambda_max(replace(params, depth=self.depth), problem.r_min, problem.r_max)
                        if self.constrained else 0.0)
        self._n = np.zeros(problem.n_actions, np.int64)
        self._qr = np.zeros(problem.n_actions, np.float64)
        self._qc = np.zeros(problem.n_actions, np.float64)
        self._se = np.zeros(problem.n_actions, np.float64)
        # Resolved once: the problem's functions as first-class values, and the compiled search.
        self._step = first_class(problem.step, STEP_SIG)
        self._rollout = first_class(problem.rollout, ROLLOUT_SIG)
        self._legal = first_class(problem.legal, LEGAL_SIG)
        self._search = entry_point(search, SEARCH_SIG)
        every_action = (1 << problem.n_actions) - 1
        self.horizon_mask = (int(problem.horizon_actions) if params.horizon == "moves" and problem.horizon_actions >= 0
                             else every_action)
        # Exploration on the scale of Q_R - lambda*Q_C: kappa is given for the rewards' range, and a step's
        # scalarized reward spans (R_max - R_min) + lambda*C_max.
        r_range = problem.r_max - problem.r_min
        self.kappa_lambda = float(params.kappa) * problem.c_max / r_range if r_range > 0 else 0.0
        self.schedule = LAMBDA_SCHEDULES[params.lambda_step]
        self._ucb_tables = ucb_tables(params.simulations)

    def decide(self, belief: np.ndarray, state=None) -> Decision:
        """One real step planned from `belief`, the root particles (one state of the problem per row). The
        search needs nothing else: for the AUV the vehicle's own slots are already in every particle, so
        `state` (what the vehicle knows, `solver.interface.Policy`) is not read."""
        p, pr = self.params, self.problem
        particles = np.ascontiguousarray(belief, dtype=STATE_DTYPE)
        if particles.ndim != 2 or particles.shape[0] == 0:
            raise ValueError("root particles must be a non-empty (N, state_dim) array")
        action, a_lo, a_hi, p_lo, lam, nodes = self._search(
            self._step, self._rollout, self._legal, pr.mi, pr.mf, particles, pr.n_actions, self.horizon_mask,
            int(p.simulations), self.depth, float(p.gamma), float(p.kappa), self.kappa_lambda, self.constrained,
            self.lam, self.lam_max, float(p.alpha), self.schedule, self.c_hat, float(p.nu),
            TOLERANCES[p.mixture_tolerance], p.root_values == "greedy", *self._ucb_tables, self._n, self._qr, self._qc,
            self._se)
        self.lam = lam
        return Decision(int(action), int(a_lo), int(a_hi), float(p_lo), float(lam), self.c_hat, int(nodes),
                        self._n.copy(), self._qr.copy(), self._qc.copy(), self._se.copy())

    def observe(self, decision: Decision, outcome: Outcome) -> None:
        """The budget update after the real step (CC-POMCP; POMCP keeps c_hat as it is).

        `outcome.cost` is what the real step cost the vehicle (the paper's c_t). With `expected_cost_budget`
        the budget is charged with `outcome.expected_cost` instead: C(b, a), the belief's expected immediate
        cost of the played action, which in the belief MDP that CC-POMCP plans on is the step's cost. For the
        AUV it is the fraction of the belief that fails on the step -- what the particle filter counts as it
        moves the belief (`sim.run` passes it, the increment of the study's cumulative collision), so no
        second pass over the particles is made for it; with the state observed it is the step's failure
        probability (`problems.cmdp_reference`). A vehicle that is still running has always paid c_t = 0, so
        charging c_t never spends the budget on the risk a surviving run took (docs/THRESHOLD.md).
        """
        if not self.constrained:
            return
        cost = outcome.cost
        if self.params.expected_cost_budget:
            if math.isnan(outcome.expected_cost):
                raise ValueError("expected_cost_budget: observe() needs the step's expected cost C(b, a)")
            cost = outcome.expected_cost
        self.c_hat = float(update_c_hat(self.c_hat, float(cost), float(self.params.gamma), decision.mixed,
                                        decision.p_played, float(decision.root_qc[decision.other])))
