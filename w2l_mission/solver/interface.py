"""The contract between the generic solver and a problem (docs/DESIGN.md §3.1).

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

Two more signatures serve the simulators beyond the search (a fixed schedule's Monte-Carlo, docs/DESIGN.md §7):
`SIM_STEP_SIG` is `step` with the failure cause as a fifth value, `PROGRESS_SIG` tells how far along its
route a state is (a waypoint index).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numba import types
from numba.core.errors import NumbaExperimentalFeatureWarning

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
