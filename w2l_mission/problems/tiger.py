"""The Tiger problem (Kaelbling, Littman & Cassandra 1998) as a check of the generic tree search.

State: [tiger side], 0 = left, 1 = right, OPENED once a door is open. Actions: LISTEN (hear the correct side
with probability p), OPEN_LEFT, OPEN_RIGHT. Opening a door ends the episode here (the finite-horizon, episodic
variant), which makes the exact value a short belief-space dynamic programme (see `exact_value`); a step after
it changes nothing and ends at once, as a terminal state's does.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from w2l_mission.solver.interface import LEGAL_SIG, ROLLOUT_SIG, STEP_SIG, Problem

LISTEN, OPEN_LEFT, OPEN_RIGHT = 0, 1, 2
N_ACTIONS = 3
HEAR_LEFT, HEAR_RIGHT = 0, 1
OPENED = 2   # the state's side once a door is open: the episode is over
# mf layout
P_CORRECT, R_LISTEN, R_TREASURE, R_TIGER = 0, 1, 2, 3


def tiger_params(p_correct: float = 0.85, r_listen: float = -1.0, r_treasure: float = 10.0,
                 r_tiger: float = -100.0) -> tuple[np.ndarray, np.ndarray]:
    """(mi, mf) for the compiled model."""
    return np.zeros(1, np.int64), np.array([p_correct, r_listen, r_treasure, r_tiger], dtype=np.float64)


@njit(cache=True, nogil=True)
def transition(state, action, u, mf):
    """Deterministic given the uniform draw `u` (used for the observation noise of LISTEN)."""
    if np.int64(state[0]) == OPENED:
        return 0.0, 0.0, np.int64(-1), True
    if action == LISTEN:
        tiger = np.int64(state[0])
        heard = tiger if u < mf[P_CORRECT] else 1 - tiger
        return mf[R_LISTEN], 0.0, np.int64(heard), False
    opened = 0 if action == OPEN_LEFT else 1
    reward = mf[R_TIGER] if opened == np.int64(state[0]) else mf[R_TREASURE]
    state[0] = OPENED
    return reward, 0.0, np.int64(-1), True


@njit(STEP_SIG, cache=True, nogil=True)
def tiger_step(state, action, mi, mf):
    return transition(state, action, np.random.random(), mf)


@njit(ROLLOUT_SIG, cache=True, nogil=True)
def tiger_rollout(state, steps_left, gamma, mi, mf):
    """Uniformly random actions until a door opens or the horizon ends (the textbook POMCP rollout)."""
    g_r, discount = 0.0, 1.0
    for _ in range(steps_left):
        r, c, o, terminal = transition(state, np.random.randint(N_ACTIONS), np.random.random(), mf)
        g_r += discount * r
        discount *= gamma
        if terminal:
            break
    return g_r, 0.0


@njit(LEGAL_SIG, cache=True, nogil=True)
def tiger_legal(state, mi, mf):
    return np.int64(0b111)


def exact_value(horizon: int, gamma: float, p_correct: float = 0.85, r_listen: float = -1.0,
                r_treasure: float = 10.0, r_tiger: float = -100.0, b_left: float = 0.5) -> tuple[float, int]:
    """Optimal expected discounted return of the episodic Tiger with `horizon` decisions, and the optimal
    first action, by exhaustive recursion over beliefs (the reachable beliefs are a binary tree of depth
    `horizon`, so this is exact, not a grid approximation)."""

    def value(h: int, b: float) -> tuple[float, int]:
        if h == 0:
            return 0.0, LISTEN
        open_left = b * r_tiger + (1 - b) * r_treasure
        open_right = (1 - b) * r_tiger + b * r_treasure
        p_hear_left = b * p_correct + (1 - b) * (1 - p_correct)
        b_after_left = b * p_correct / p_hear_left
        b_after_right = b * (1 - p_correct) / (1 - p_hear_left)
        listen = r_listen + gamma * (p_hear_left * value(h - 1, b_after_left)[0]
                                     + (1 - p_hear_left) * value(h - 1, b_after_right)[0])
        values = [listen, open_left, open_right]
        best = int(np.argmax(values))
        return values[best], best

    return value(horizon, b_left)


def tiger_problem(p_correct: float = 0.85, r_listen: float = -1.0, r_treasure: float = 10.0,
                  r_tiger: float = -100.0):
    """The Tiger problem as a `Problem` for `w2l_mission.solver.planner.OnlinePlanner`."""

    mi, mf = tiger_params(p_correct, r_listen, r_treasure, r_tiger)
    return Problem(step=tiger_step, rollout=tiger_rollout, legal=tiger_legal, mi=mi, mf=mf,
                   n_actions=N_ACTIONS, r_min=min(r_listen, r_tiger), r_max=max(r_listen, r_treasure))
