"""Planner objects over the compiled search: parameter checks, lambda and budget carried between real steps.

A `Problem` (`solver.interface`) bundles a compiled model with the reward range; `OnlinePlanner(problem,
params)` is POMCP or CC-POMCP depending on `params.name`, and `decide(belief)` plans one real step from the
root particles (or raises `NoDecision` where the search could choose no action), `observe(decision, outcome)`
updates the budget after it (CC-POMCP only, docs/DESIGN.md, "The planners"): the policy protocol of
`solver.interface`. Every parameter is checked (`params.check_planner_params`), in Python, and packed once into
the search's settings record (`search.pack_settings`) before anything reaches compiled code.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Protocol

import numpy as np

from w2l_mission.errors import input_error
# One validator for every planner parameter, shared with the mission file, the command line and the study.
from w2l_mission.params import ONLINE_PLANNERS, PlannerParams, check_planner_params
from w2l_mission.solver.interface import (
    LEGAL_SIG, ROLLOUT_SIG, STATE_DTYPE, STEP_SIG, Decision, Outcome, Problem, entry_point, first_class,
)
from w2l_mission.solver.search import (
    DECIDED, LAMBDA_CONSTANT, LAMBDA_HARMONIC, NO_LEGAL_ACTION, SEARCH_SIG, TOLERANCE_STDERR, TOLERANCE_UCB,
    GenerativeModel, RootValues, new_tree, pack_settings, search, steps_cap, update_c_hat,
)

LAMBDA_SCHEDULES = {"constant": LAMBDA_CONSTANT, "harmonic": LAMBDA_HARMONIC}
TOLERANCES = {"stderr": TOLERANCE_STDERR, "ucb": TOLERANCE_UCB}


def lambda_max(params: PlannerParams, r_min: float, r_max: float) -> float:
    """The bound on lambda (docs/DESIGN.md, "The planners"): the range of a simulation's return over the Slater margin
    tau (tau defaulting to c_hat), as in Lee et al. (2018)'s lambda* <= (V_R_max - V_R_min) / tau.

    A simulation has at most `depth` horizon steps, discounted, and `steps_cap(depth)` others, each worth at most
    (R_max - R_min): the range is (R_max - R_min) (sum_{k<depth} gamma^k + 2 depth + 1), finite for gamma = 1.
    With an infinite budget (POMCP's c_hat) lambda never needs to grow, so its bound is 0.
    """
    tau = params.search.tau if params.search.tau > 0 else params.search.c_hat
    if math.isinf(tau):
        return 0.0
    if tau <= 0:
        return math.inf
    depth = int(params.search.depth)
    gamma = float(params.search.gamma)
    discounted = depth if gamma == 1.0 else (1.0 - gamma ** depth) / (1.0 - gamma)
    other_steps = steps_cap(depth)
    return (r_max - r_min) * (discounted + other_steps) / tau


class NoDecision(RuntimeError):
    """The search could not choose an action, so `decide` has none to return (as BasicPOMCP's
    AllSamplesTerminal): the problem allows no action at the root belief, or no simulation reached one.

    Every problem promises a legal action in every state it can reach (`solver.interface`), so this is a
    problem's bug, and a run stops on it rather than being handed an action the problem did not allow."""


_NO_DECISION_REASONS = {
    NO_LEGAL_ACTION: "the problem allows no action at the root belief (its legal mask is 0 at {state})",
}


class Reference(Protocol):
    """A reference policy for a constrained search whose look-ahead ends short of the mission's end
    (docs/DESIGN.md, "The budget allocated along the mission"); the AUV's is the optimal fixed schedule, solved
    again after every fix (`plan.allocation`)."""

    def share(self, belief: np.ndarray, state, depth: int, budget: float) -> float:
        """In [0, 1]: the share of the mission's remaining `budget` that the next `depth` horizon steps may
        spend: the reference's risk within them over its risk from here to the end."""

    def action(self, belief: np.ndarray, state, budget: float) -> int:
        """The reference's action now."""


def guided(decision: Decision, reference_action: int, c_hat: float, nu: float) -> Decision:
    """The reference's action, played outright, unless the search finds it over the look-ahead's budget `c_hat`
    by more than `nu` standard errors even when followed by the most cautious steps the tree knows (its Q_C for
    lambda_max), and its own choice is cheaper: then the search's decision stands, since the constraint comes
    first. Where they agree, the search's decision. Within the noise the reference decides: a share the legs
    estimate at 0 is not exceeded by a risk the search's particles can barely resolve.

    The search does not overrule the reference on value (docs/DESIGN.md, "The budget allocated along the
    mission"): its look-ahead counts a fix the same wherever it falls within it and nothing beyond its end, so
    by its values a fix now beats the same fix later, and no fix beats one that pays off after the look-ahead;
    the reference sees the whole mission."""
    a, ref = decision.action, int(reference_action)
    if a == ref or decision.root_qr.shape[0] <= max(a, ref) or decision.root_n[ref] == 0:
        return decision
    over = decision.root_qc_cautious[ref] - nu * decision.root_cost_se[ref] > c_hat
    if over and decision.root_qc[a] < decision.root_qc[ref]:
        return decision
    return replace(decision, action=ref, a_lo=ref, a_hi=ref, p_lo=1.0)


class OnlinePlanner:
    """POMCP or CC-POMCP over a `Problem`; keeps lambda and the budget c_hat from one real step to the next.

    With a `reference` (CC-POMCP), `mission_c_hat` is the whole remaining mission's budget, each search is given
    its look-ahead's share of it and the reference's action stands unless the search finds it over that share
    (`guided`);
    without one, the search is given the whole of it."""

    def __init__(self, problem: Problem, params: PlannerParams, source: str = "planner",
                 reference: Reference | None = None):
        params = check_planner_params(params, source)
        if params.name not in ONLINE_PLANNERS:
            raise input_error(source, "name", f"{params.name!r} is not an online planner")
        self.problem = problem
        self.params = params
        self.constrained = params.name == "cc-pomcp"
        self.lam = float(params.search.lambda_init) if self.constrained else 0.0
        self.c_hat = float(params.search.c_hat)
        self.mission_c_hat = self.c_hat
        self.reference = reference if self.constrained else None
        # A horizon in moves is at least the problem's longest risky stretch (docs/DESIGN.md, "The planners"); the
        # paper's horizon in steps is its depth as given.
        self.depth = (max(int(params.search.depth), int(problem.min_depth)) if params.search.horizon == "moves"
                      else int(params.search.depth))
        lam_bound = (lambda_max(params.with_changes(depth=self.depth), problem.r_min, problem.r_max)
                     if self.constrained else 0.0)
        every_action = (1 << problem.n_actions) - 1
        self.horizon_mask = (int(problem.horizon_actions)
                             if params.search.horizon == "moves" and problem.horizon_actions >= 0 else every_action)
        # Exploration on the scale of Q_R - lambda*Q_C: kappa is given for the rewards' range, and a step's
        # scalarized reward spans (R_max - R_min) + lambda*C_max.
        r_range = problem.r_max - problem.r_min
        self.kappa_lambda = float(params.search.kappa) * problem.c_max / r_range if r_range > 0 else 0.0
        # Resolved once: the problem's functions as first-class values, the settings as the search's record,
        # and the compiled search.
        self._model = GenerativeModel(first_class(problem.step, STEP_SIG), first_class(problem.rollout, ROLLOUT_SIG),
                                      first_class(problem.legal, LEGAL_SIG), problem.mi, problem.mf)
        p = params.search
        self.settings = pack_settings(
            n_actions=problem.n_actions, horizon_mask=self.horizon_mask, simulations=p.simulations,
            depth=self.depth, gamma=p.gamma, kappa=p.kappa, kappa_lambda=self.kappa_lambda,
            constrained=self.constrained, lam_max=lam_bound, alpha=p.alpha,
            schedule=LAMBDA_SCHEDULES[p.lambda_step], nu=p.nu,
            tolerance=TOLERANCES[p.mixture_tolerance], greedy=p.root_values == "greedy")
        self._root = RootValues(np.zeros(problem.n_actions, np.int64),
                                *(np.zeros(problem.n_actions, np.float64) for _ in range(5)))
        self._tree = new_tree(p.simulations + 1, problem.n_actions)
        self._search = entry_point(search, SEARCH_SIG)

    @property
    def lam_max(self) -> float:
        return self.settings.lam_max

    def decide(self, belief: np.ndarray, state=None) -> Decision:
        """One real step planned from `belief`, the root particles (one state of the problem per row); raises
        NoDecision where the search has none. The search needs nothing else: for the AUV the vehicle's own slots
        are already in every particle, so `state` (what the vehicle knows, `solver.interface.Policy`) is not read."""
        particles = np.ascontiguousarray(belief, dtype=STATE_DTYPE)
        if particles.ndim != 2 or particles.shape[0] == 0:
            raise ValueError("root particles must be a non-empty (N, state_dim) array")
        if self.reference is not None:
            self.c_hat = self.mission_c_hat * float(self.reference.share(belief, state, self.depth,
                                                                         self.mission_c_hat))
        status, action, a_lo, a_hi, p_lo, lam, nodes = self._search(self._model, particles, self.settings, self.lam,
                                                                    self.c_hat, self._root, self._tree)
        if status != DECIDED:
            reason = _NO_DECISION_REASONS.get(status, "no simulation reached a legal action")
            raise NoDecision(f"no decision possible: {reason.format(state=particles[0].tolist())}")
        self.lam = lam
        root = self._root
        decision = Decision(int(action), int(a_lo), int(a_hi), float(p_lo), float(lam), self.c_hat, int(nodes),
                            root.n.copy(), root.q_r.copy(), root.q_c.copy(), root.se.copy(), root.q_c_cautious.copy(),
                            root.cost_se.copy())
        if self.reference is None:
            return decision
        return guided(decision, self.reference.action(belief, state, self.mission_c_hat), self.c_hat,
                      float(self.params.search.nu))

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
        if self.params.search.expected_cost_budget:
            if math.isnan(outcome.expected_cost):
                raise ValueError("expected_cost_budget: observe() needs the step's expected cost C(b, a)")
            cost = outcome.expected_cost
        gamma = float(self.params.search.gamma)
        if self.reference is not None:
            # The mission's budget pays the step's expected cost, and the next search gets its share of it
            # afresh: a mixture's correction is exact for one look-ahead's budget, not for the mission's.
            self.mission_c_hat = float(update_c_hat(self.mission_c_hat, float(cost), gamma, False, 1.0, 0.0))
            self.c_hat = self.mission_c_hat
            return
        self.c_hat = self.mission_c_hat = float(update_c_hat(self.c_hat, float(cost), gamma, decision.mixed,
                                                             decision.p_played,
                                                             float(decision.root_qc[decision.other])))
