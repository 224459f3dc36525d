"""The contract between the generic solver and a problem (docs/DESIGN.md, "The solver's interface").

A problem plugs in as three compiled functions over a numeric state and two parameter arrays (`mi` int64,
`mf` float64) that the solver passes through untouched:

    step(state, action, mi, mf) -> (reward, cost, observation, terminal)   mutates `state` in place;
                                                                            observation -1 = none
    rollout(state, steps_left, gamma, mi, mf) -> (G_R, G_C)                 the discounted return and cost
                                                                            of the problem's default policy
    legal(state, mi, mf) -> bitmask                                         bit a set = action a allowed

They must be compiled with exactly STEP_SIG / ROLLOUT_SIG / LEGAL_SIG (`w2l_mission.problems.tiger` is a
small example). The state is a 1-D float64 array, fixed here once for every problem: it holds grid cells
exactly (integers up to 2**53) and positions in metres alike.

Why first-class function *types* rather than numba's usual specialization on a dispatcher argument: numba
0.68 types a dispatcher argument by the dispatcher object itself, so the cached specialization never matches
in a new process (the cache misses and grows by one file per process), and a function that closes over a
dispatcher is refused by the cache ("dynamic globals"). A `FunctionType` argument has a stable type, so the
search is compiled once, cached once and shared by every problem; the price is an indirect call (~50 ns),
which is why the rollout is one call rather than one call per rollout step.

Two more signatures serve the simulators beyond the search (a fixed schedule's Monte-Carlo, docs/DESIGN.md,
"The schedule, its risk and the mission files"): `SIM_STEP_SIG` is `step` with the failure cause as a fifth value,
`PROGRESS_SIG` tells how far along its route a state is (a waypoint index). `SIMULATOR_T` packs what those simulators
fly (`sim_step`, `legal`, `progress` and the two parameter arrays) into one argument.

The other half of the contract is the policy's (`Policy` below): whatever decides a real step -- the online
planner, a static baseline, a fixed schedule -- is asked `decide(belief, state)` and told
`observe(decision, outcome)`, so that a run (`sim.run`) flies every one of them the same way.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numba import types
from numba.core.errors import NumbaExperimentalFeatureWarning

# How a problem compiles the functions above (and any helper of theirs not inlined): without numba's reference
# counting. They allocate nothing and keep no array they are given, and the search passes them arrays it holds
# for the call; counted, every call would increment and decrement each array's count on entry and exit (a call
# into the runtime each, even for the search's uncounted views): a fifth of a decision (docs/DESIGN.md,
# "The planners"). Only arithmetic on references disappears, so the results are bit for bit the same.
KERNEL_OPTIONS = {"cache": True, "nogil": True, "_nrt": False}

STATE_DTYPE = np.float64
STATE_T = types.float64[::1]
MI_T = types.int64[::1]
MF_T = types.float64[::1]
STEP_SIG = types.Tuple((types.float64, types.float64, types.int64, types.boolean))(
    STATE_T, types.int64, MI_T, MF_T
)
ROLLOUT_SIG = types.UniTuple(types.float64, 2)(STATE_T, types.int64, types.float64, MI_T, MF_T)
LEGAL_SIG = types.int64(STATE_T, MI_T, MF_T)
SIM_STEP_SIG = types.Tuple((types.float64, types.float64, types.int64, types.boolean, types.int64))(
    STATE_T, types.int64, MI_T, MF_T
)
PROGRESS_SIG = types.int64(STATE_T, MI_T, MF_T)
STEP_T = types.FunctionType(STEP_SIG)
ROLLOUT_T = types.FunctionType(ROLLOUT_SIG)
LEGAL_T = types.FunctionType(LEGAL_SIG)
SIM_STEP_T = types.FunctionType(SIM_STEP_SIG)
PROGRESS_T = types.FunctionType(PROGRESS_SIG)

NO_OBSERVATION = -1

# The function types above are the design (see the module docstring); numba warns that they are experimental
# whenever it compiles a call that passes them on, which the search does (`search._simulate`).
warnings.filterwarnings("ignore", message="First-class function type feature is experimental",
                        category=NumbaExperimentalFeatureWarning)

# (after the filter: building a tuple type of function types warns as well)
SIMULATOR_T = types.Tuple((SIM_STEP_T, LEGAL_T, PROGRESS_T, MI_T, MF_T))


def first_class(dispatcher, signature):
    """`dispatcher`'s compiled `signature` as a first-class function value with its address resolved once.

    Passing the dispatcher itself costs numba a compile-result lookup per argument and call (about 30-60 us
    each, measured: three of them were a fifth of a decision); the wrapper-address object is unboxed by
    reading the address."""
    from numba.core.types.function_type import CompileResultWAP

    return CompileResultWAP(dispatcher.overloads[signature.args])


def entry_point(dispatcher, signature):
    """The compiled `signature` of `dispatcher`, called without the dispatcher's type resolution (which costs
    more than a small search does; the arguments must then have exactly the signature's types)."""
    return dispatcher.overloads[signature.args].entry_point


@dataclass(frozen=True)
class Problem:
    """A compiled problem for `w2l_mission.solver.planner.OnlinePlanner`."""

    step: object          # compiled with STEP_SIG
    rollout: object       # compiled with ROLLOUT_SIG
    legal: object         # compiled with LEGAL_SIG
    mi: np.ndarray
    mf: np.ndarray
    n_actions: int
    r_min: float          # smallest and largest one-step reward, for lambda_max and the exploration's scale
    r_max: float
    c_max: float = 1.0    # largest one-step cost (the smallest is 0): a failure probability costs 1
    horizon_actions: int = -1   # bitmask of the actions that advance the search's horizon; -1 = all
    min_depth: int = 0    # the shortest horizon (in horizon steps) that sees the problem's longest risky stretch


def _no_values() -> np.ndarray:
    return np.zeros(0, np.float64)


@dataclass
class Decision:
    """What a policy decided for one real step: the action, and for a search what it was drawn from."""

    action: int
    a_lo: int
    a_hi: int
    p_lo: float           # the root mixture's weight of a_lo (1: no mixture)
    lam: float            # lambda after this search (carried to the next step); 0 without a search
    c_hat: float          # the budget this decision was planned under; nan for a policy without one
    nodes: int
    root_n: np.ndarray = field(repr=False)
    # The root's Q_R and Q_C the policy was computed from: with the stderr tolerance those under the top of the
    # bracket that holds the multiplier of the root's values, which may differ from `lam` (docs/DESIGN.md,
    # "The planners")
    root_qr: np.ndarray = field(repr=False)
    root_qc: np.ndarray = field(repr=False)
    root_se: np.ndarray = field(repr=False)   # the mixture's tolerance width per action (a standard error)
    # Q_C under the most cautious continuation the tree holds (its greedy values for lambda_max): whether the
    # action can be followed by steps that keep within a budget, which Q_C under the policy's multiplier does not say
    root_qc_cautious: np.ndarray = field(repr=False)
    root_cost_se: np.ndarray = field(repr=False)   # the standard errors of Q_C that costs are told apart by

    @classmethod
    def only(cls, action: int) -> Decision:
        """A decision taken without a search (a static policy's): `action`, with probability 1."""
        action = int(action)
        return cls(action, action, action, 1.0, 0.0, math.nan, 0, np.zeros(0, np.int64), _no_values(),
                   _no_values(), _no_values(), _no_values(), _no_values())

    @property
    def mixed(self) -> bool:
        return 0.0 < self.p_lo < 1.0 and self.a_lo != self.a_hi

    @property
    def p_played(self) -> float:
        if not self.mixed:
            return 1.0
        return self.p_lo if self.action == self.a_lo else 1.0 - self.p_lo

    @property
    def other(self) -> int:
        return self.a_hi if self.action == self.a_lo else self.a_lo


@dataclass(frozen=True)
class Outcome:
    """What a real step gave, as the policy is told it after the step."""

    reward: float
    cost: float                      # c_t, what the step cost the vehicle (1: it failed)
    expected_cost: float = math.nan  # C(b, a): the belief's expected immediate cost of the played action
    terminal: bool = False
    state: object = None             # what the vehicle knows after the step: the same kind as `decide`'s `state`


class Policy(Protocol):
    """Whatever decides a real step.

    `belief`: the belief as states of the planner's model, one row per particle (an (N, state_dim) float64
    array): the slots the vehicle knows of itself are the same in every row, the rest are each particle's
    hypothesis. `state`: what the vehicle knows of itself and nothing else -- for the AUV a
    `problems.auv.policies.VehicleView`, whose state array has the true position blanked; None where the
    belief says everything (the tiger, the CMDP references). No policy is ever given the true state.
    `depth`: the horizon it searches to (0: it does not search)."""

    depth: int

    def decide(self, belief: np.ndarray, state) -> Decision: ...

    def observe(self, decision: Decision, outcome: Outcome) -> None: ...
