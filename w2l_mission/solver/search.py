"""Monte-Carlo tree search over action-observation histories: POMCP and CC-POMCP (docs/DESIGN.md, "The planners").

The search knows nothing about the AUV: a problem plugs in through `w2l_mission.solver.interface`.

The compiled search takes records, not long lists of values (`search` seven arguments): the problem's functions
and arrays (`GenerativeModel`), the settings (`PackedSettings`, packed once per planner), the root's outputs
(`RootValues`) and the tree (`Tree`, kept by the planner from one search to the next), all named tuples, which
numba reads field by field at no cost and caches.

The tree is flat, preallocated arrays: each simulation adds at most one node, so `simulations + 1` nodes
always suffice. Per node: N(h) and the legal-action mask; per (node, action): N(ha), Q_R, Q_C and the head
of a linked list of its children, one per observation (a move has a single child, observation -1; a localize
one per observed cell), which the root values walk; the walk down the tree finds a child by (node, action,
observation) in an open-addressing table (`child_table_size`). States are not stored in the nodes: every
simulation draws its start state from the root particles (POMCP's root sampling) and the belief between real
steps is kept by the problem's particle filter (docs/DESIGN.md, "The model"), so the tree is rebuilt at every real step
while lambda is carried over by the caller. Where no action can be chosen (the problem allows none at the
root), the search says so by its status instead of returning an action.

The small pieces (UCB choice, root mixture and its tolerance widths, lambda and budget updates, the greedy
root values, the bracket of the multiplier they are computed for) are separate compiled functions so that
they can be tested against the formulas of docs/DESIGN.md, "The planners" on hand-made statistics.
"""

from __future__ import annotations

from typing import NamedTuple, get_type_hints

import numpy as np
from numba import njit, typeof, types

from w2l_mission.solver.interface import LEGAL_T, MF_T, MI_T, ROLLOUT_T, STATE_DTYPE, STEP_T


@njit(cache=True)
def seed_numba(seed: int) -> None:
    """Seed numba's own random stream (separate from numpy's; one per thread), used by all compiled code."""
    np.random.seed(seed)


# --- the pieces of docs/DESIGN.md, "The planners" ---------------------------------------------------------------------
def ucb_tables(simulations: int) -> tuple[np.ndarray, np.ndarray]:
    """The UCB bonus's two factors for every count a search of `simulations` can reach: sqrt(ln(n + 1)) and
    1/sqrt(n) (1 at n = 0, never used). Looked up instead of computed, they save a log and two roots per step
    of the walk, about a tenth of a decision (benchmarks/bench_planner.py)."""
    n = np.arange(int(simulations) + 2, dtype=np.float64)
    return np.sqrt(np.log(n + 1.0)), 1.0 / np.sqrt(np.maximum(n, 1.0))


@njit(cache=True, nogil=True, inline="always")
def ucb_select(n_h, n_ha, q_r, q_c, legal_mask, lam, kappa, sqrt_log, inv_sqrt):
    """In-tree action: argmax Q_R - lam*Q_C + kappa*sqrt(ln(N(h)+1)/N(ha)) over legal actions.

    Unvisited legal actions come first (the lowest-numbered one), so a division by N(ha) = 0 never happens.
    Ties go to the lowest action number, which keeps the search deterministic given its random stream.
    `kappa` is the exploration on the scale of Q_R - lam*Q_C (the search passes kappa + lam*kappa_lambda);
    `sqrt_log`, `inv_sqrt` are `ucb_tables`, long enough for N(h). -1 where no action is legal.
    """
    n_actions = n_ha.shape[0]
    for a in range(n_actions):
        if (legal_mask >> a) & 1 and n_ha[a] == 0:
            return a
    bonus = kappa * sqrt_log[n_h]
    best, best_value = -1, -np.inf
    for a in range(n_actions):
        if (legal_mask >> a) & 1:
            value = q_r[a] - lam * q_c[a] + bonus * inv_sqrt[n_ha[a]]
            if value > best_value:
                best, best_value = a, value
    return best


@njit(cache=True, nogil=True, inline="always")
def root_mixture(n_ha, q_r, q_c, legal_mask, lam, c_hat, nu, std_err, cost_err, lam_width):
    """CC-POMCP's greedy root policy without exploration: (a_lo, a_hi, p_lo).

    A* = visited legal actions whose Q_R - lam*Q_C is within nu*(s(a) + s(a*)) + lam_width*max(Q_C(a) -
    Q_C(a*), 0) of the best a*, with s(a) = `std_err[a]`, the standard error of a's estimate of Q_R - lam*Q_C
    (`root_std_errs`): two actions are near-best when their estimates cannot be told apart at nu standard
    errors, a tolerance on the scale of the values whatever the rewards, or when a multiplier down to
    lam - lam_width would make them equal -- `lam` is the top of the bracket [lam - lam_width, lam] that holds
    the multiplier (`bracket_multiplier`), and only a costlier action gains on a* as lambda falls. Without
    the second term, returns with no variance give a tolerance of 0 and the root's policy is whichever
    action one step of lambda favours, never a mixture. a_lo / a_hi = the lowest- / highest-cost action of
    A*, where two costs within nu*(e(a) + e(a')) of each other (e = `cost_err`, the standard errors of Q_C)
    count as equal and the better Q_R decides, then the lower number: an action is not the safer one for a
    difference its estimate cannot show (with a large lambda that noise would otherwise pick the action). If
    Q_C(a_hi) <= c_hat the policy is a_hi (p_lo = 0); elif Q_C(a_lo) >= c_hat it is a_lo (p_lo = 1: the
    constraint cannot be met, take the safest near-best action); else a_lo with p_lo = (c_hat - Q_C(a_hi)) /
    (Q_C(a_lo) - Q_C(a_hi)), which makes the expected cost exactly c_hat. In that branch Q_C(a_lo) < c_hat <
    Q_C(a_hi), so the denominator is never zero. With no visited legal action, returns the lowest legal
    action with p_lo = 1.
    """
    n_actions = n_ha.shape[0]
    best, best_value = -1, -np.inf
    for a in range(n_actions):
        if (legal_mask >> a) & 1 and n_ha[a] > 0:
            value = q_r[a] - lam * q_c[a]
            if value > best_value:
                best, best_value = a, value
    if best < 0:
        for a in range(n_actions):
            if (legal_mask >> a) & 1:
                return a, a, 1.0
        return 0, 0, 1.0
    a_lo, a_hi = best, best
    for a in range(n_actions):
        if not ((legal_mask >> a) & 1) or n_ha[a] == 0 or a == best:
            continue
        value = q_r[a] - lam * q_c[a]
        dearer = q_c[a] - q_c[best]
        if value < best_value - nu * (std_err[a] + std_err[best]) - lam_width * (dearer if dearer > 0.0 else 0.0):
            continue
        tie = nu * (cost_err[a] + cost_err[a_lo])
        if q_c[a] < q_c[a_lo] - tie or (q_c[a] <= q_c[a_lo] + tie and q_r[a] > q_r[a_lo]):
            a_lo = a
        tie = nu * (cost_err[a] + cost_err[a_hi])
        if q_c[a] > q_c[a_hi] + tie or (q_c[a] >= q_c[a_hi] - tie and q_r[a] > q_r[a_hi]):
            a_hi = a
    if q_c[a_hi] <= c_hat:
        return a_lo, a_hi, 0.0
    if q_c[a_lo] >= c_hat or q_c[a_lo] >= q_c[a_hi]:
        return a_lo, a_hi, 1.0
    return a_lo, a_hi, (c_hat - q_c[a_hi]) / (q_c[a_lo] - q_c[a_hi])


@njit(cache=True, nogil=True)
def root_std_errs(n_ha, q_r, q_c, s_rr, s_rc, s_cc, lam, out, out_cost):
    """The standard errors of each root action's estimates of Q_R - lam*Q_C (`out`) and of Q_C (`out_cost`),
    from the sums of G_R^2, G_R*G_C and G_C^2 of its returns: sqrt(var / N(ha)), 0 for an action seen fewer
    than twice."""
    for a in range(n_ha.shape[0]):
        n = n_ha[a]
        out[a] = 0.0
        out_cost[a] = 0.0
        if n < 2:
            continue
        mean = q_r[a] - lam * q_c[a]
        second = (s_rr[a] - 2.0 * lam * s_rc[a] + lam * lam * s_cc[a]) / n
        var = (second - mean * mean) * n / (n - 1.0)
        if var > 0.0:
            out[a] = np.sqrt(var / n)
        var = (s_cc[a] / n - q_c[a] * q_c[a]) * n / (n - 1.0)
        if var > 0.0:
            out_cost[a] = np.sqrt(var / n)


@njit(cache=True, nogil=True, inline="always")
def draw_from_mixture(a_lo, a_hi, p_lo):
    """Play the root policy. Consumes a random number only for a true mixture (0 < p_lo < 1), so that a
    search whose policy is always deterministic draws exactly what POMCP draws."""
    if p_lo >= 1.0:
        return a_lo
    if p_lo <= 0.0:
        return a_hi
    return a_lo if np.random.random() < p_lo else a_hi


LAMBDA_CONSTANT, LAMBDA_HARMONIC = 0, 1  # the lambda step schedules (PlannerParams.lambda_step)


@njit(cache=True, nogil=True, inline="always")
def update_lambda(lam, q_c_played, c_hat, alpha, lam_max, schedule, n):
    """One step of lambda after the n-th simulation (n >= 1), clipped to [0, lambda_max].

    LAMBDA_CONSTANT, the paper's: lambda + alpha*(Q_C(root, a~) - c_hat). LAMBDA_HARMONIC: lambda +
    alpha*lambda_max/(n+1) * sign(Q_C(root, a~) - c_hat), the step of Lee et al. (2018)'s implementation, by the
    sign with a size that shrinks with the simulations: sum a_n diverges (lambda can reach any value of its
    range, from anywhere, within the search) and sum a_n^2 converges (Robbins-Monro), so lambda settles where
    the greedy action's cost crosses the budget, whatever the scale of the rewards.
    """
    diff = q_c_played - c_hat
    if schedule == LAMBDA_HARMONIC:
        step = alpha * lam_max / (n + 1.0)
        if diff > 0.0:
            lam = lam + step
        elif diff < 0.0:
            lam = lam - step
    else:
        lam = lam + alpha * diff
    if lam < 0.0:
        return 0.0
    if lam > lam_max:
        return lam_max
    return lam


@njit(cache=True, nogil=True)
def update_c_hat(c_hat, c_t, gamma, mixed, p_played, q_c_other):
    """The budget after a real step with immediate cost c_t (docs/DESIGN.md, "The planners"), for the run that goes on.

    The constraint is on the expected cost of the rest: c_hat >= c_t + (1 - c_t) gamma c_hat', where a cost
    is the probability of failing (a failure ends the run and spends nothing after it), so the surviving
    branch gets c_hat' = (c_hat - c_t) / (gamma (1 - c_t)). From a mixture, where the played action had
    probability p and the other action a' the cost value Q_C(root, a'): (c_hat - p c_t - (1-p) Q_C(a')) /
    (gamma p (1 - c_t)), the budget that makes p (c_t + (1 - c_t) gamma c_hat') + (1-p) Q_C(a') = c_hat. The
    paper's realized cost c_t is 0 for a run that goes on, which leaves its formula (c_hat - c_t)/gamma.
    Never below 0; 0 once c_t = 1.
    """
    if c_t >= 1.0:
        return 0.0
    if mixed and p_played > 0.0:
        value = (c_hat - p_played * c_t - (1.0 - p_played) * q_c_other) / (gamma * p_played * (1.0 - c_t))
    else:
        value = (c_hat - c_t) / (gamma * (1.0 - c_t))
    return value if value > 0.0 else 0.0


@njit(cache=True)
def child_table_size(max_nodes):
    """(size, shift) of the walk's table of children: a power of two at least twice the edges a search can
    make (one per node but the root), so that it is at most half full, and 64 - log2(size) for `_child_slot`.
    A child's lookup by a linked list of its siblings cost 6 % of a decision (a localize has one child per
    observed cell; perf on benchmarks/bench_planner.py)."""
    size, shift = 16, 60
    while size < 2 * max_nodes:
        size, shift = 2 * size, shift - 1
    return size, shift


@njit(cache=True, nogil=True, inline="always")
def _child_slot(key, obs, shift):
    """The first slot of (key = node * actions + action, observation) in the table: Fibonacci hashing of both
    (Knuth's multiplicative hash, the top bits of the 64-bit product)."""
    mixed = np.uint64(key) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(obs) * np.uint64(0xC2B2AE3D27D4EB4F)
    return np.int64(mixed >> np.uint64(shift))


# --- the records the compiled search takes --------------------------------------------------------------
# Named tuples: numba compiles a field's read to a register, caches functions over them (their types pickle by
# the class's name), and a caller cannot swap two same-typed values by their position.
class GenerativeModel(NamedTuple):
    """The problem as the search simulates it (`solver.interface`): its compiled functions as first-class
    values (`interface.first_class`) and the parameter arrays passed to them untouched."""

    step: object        # STEP_SIG
    rollout: object     # ROLLOUT_SIG
    legal: object       # LEGAL_SIG
    mi: np.ndarray      # int64, C-contiguous
    mf: np.ndarray      # float64, C-contiguous


MODEL_T = types.NamedTuple((STEP_T, ROLLOUT_T, LEGAL_T, MI_T, MF_T), GenerativeModel)


class PackedSettings(NamedTuple):
    """A search's settings, fixed for a planner (`pack_settings` builds it from checked values)."""

    n_actions: int
    horizon_mask: int       # bit a set = action a advances the horizon
    simulations: int
    depth: int              # horizon-advancing steps a simulation looks ahead
    gamma: float
    kappa: float            # exploration on the rewards' scale ...
    kappa_lambda: float     # ... and its growth per unit of lambda
    constrained: bool       # CC-POMCP, else POMCP (no lambda)
    lam_max: float
    alpha: float            # lambda's step size
    schedule: int           # LAMBDA_CONSTANT or LAMBDA_HARMONIC
    nu: float               # the root mixture's tolerance, in standard errors
    tolerance: int          # TOLERANCE_STDERR or TOLERANCE_UCB
    greedy: bool            # root values under the greedy subtree policy, else the running means
    sqrt_log: np.ndarray    # ucb_tables(simulations)
    inv_sqrt: np.ndarray


SETTINGS_T = types.NamedTuple((types.int64,) * 4 + (types.float64,) * 3 + (types.boolean,) + (types.float64,) * 2
                              + (types.int64, types.float64, types.int64, types.boolean)
                              + (types.float64[::1],) * 2, PackedSettings)


def pack_settings(**scalars) -> PackedSettings:
    """The record from its scalar fields by name (every field but the UCB tables, which follow from
    `simulations`), each converted to its compiled type: the entry point unboxes by its signature, so a
    Python int where a float64 is expected must not reach it as an int. The values are the caller's to check
    (`planner.check_planner_params`)."""
    hints = get_type_hints(PackedSettings)   # int, float or bool: each is its own conversion
    unknown = set(scalars) - set(hints) | set(scalars) & {"sqrt_log", "inv_sqrt"}
    if unknown:
        raise TypeError(f"pack_settings: no scalar field {', '.join(sorted(unknown))}")
    typed = {name: hints[name](value) for name, value in scalars.items()}
    sqrt_log, inv_sqrt = ucb_tables(typed["simulations"])
    return PackedSettings(**typed, sqrt_log=sqrt_log, inv_sqrt=inv_sqrt)


class Tree(NamedTuple):
    """The search tree (`new_tree`): per node, per (node, action), the children's lists and the walk's table.

    A planner keeps one for all its searches (`clear_tree`): allocated afresh for each, its third of a
    megabyte cost 3 % of a decision on ENV-TRAINING (benchmarks/bench_planner.py)."""

    node_n: np.ndarray      # N(h)
    node_legal: np.ndarray  # the legal-action bitmask
    n_ha: np.ndarray        # N(ha), (nodes, actions)
    q_r: np.ndarray         # running means of the return and the cost, (nodes, actions)
    q_c: np.ndarray
    edge_head: np.ndarray   # (node, action)'s first edge to a child, -1 = none
    edge_child: np.ndarray  # per edge: the child node and the next sibling's edge (-1 = the last)
    edge_next: np.ndarray
    child_key: np.ndarray   # the walk's table: node * actions + action (-1 = a free slot), observation, child
    child_obs: np.ndarray
    child_node: np.ndarray
    child_shift: int        # `_child_slot`'s shift for the table's size
    s_rr: np.ndarray        # the root's sums of G_R^2, G_R*G_C and G_C^2 per action
    s_rc: np.ndarray
    s_cc: np.ndarray
    in_use: np.ndarray      # int64[1]: the nodes the last search made, which `clear_tree` clears


@njit(cache=True, nogil=True)
def new_tree(max_nodes, n_actions):
    """An empty tree for `max_nodes` nodes (a search adds at most one a simulation: simulations + 1)."""
    table_size, shift = child_table_size(max_nodes)
    return Tree(np.zeros(max_nodes, np.int64), np.zeros(max_nodes, np.int64),
                np.zeros((max_nodes, n_actions), np.int64), np.zeros((max_nodes, n_actions), np.float64),
                np.zeros((max_nodes, n_actions), np.float64), np.full((max_nodes, n_actions), -1, np.int64),
                np.empty(max_nodes, np.int64), np.empty(max_nodes, np.int64), np.full(table_size, -1, np.int64),
                np.empty(table_size, np.int64), np.empty(table_size, np.int64), shift,
                np.zeros(n_actions, np.float64), np.zeros(n_actions, np.float64), np.zeros(n_actions, np.float64),
                np.zeros(1, np.int64))


@njit(cache=True, nogil=True)
def clear_tree(tree):
    """`tree` as `new_tree` made it, for a search of at most as many nodes: only the nodes the last search
    made are cleared (the arrays a search writes before it reads them are left as they are)."""
    used = tree.in_use[0]
    tree.node_n[:used] = 0
    tree.n_ha[:used] = 0
    tree.q_r[:used] = 0.0
    tree.q_c[:used] = 0.0
    tree.edge_head[:used] = -1
    if used > 0:
        tree.child_key[:] = -1
    tree.s_rr[:] = 0.0
    tree.s_rc[:] = 0.0
    tree.s_cc[:] = 0.0
    tree.in_use[0] = 0


TREE_T = typeof(new_tree(2, 2))


class Walk(NamedTuple):
    """One simulation's scratch: its steps in the tree (at most `steps_cap(depth)`) and the state it moves."""

    node: np.ndarray
    action: np.ndarray
    r: np.ndarray
    c: np.ndarray
    g: np.ndarray           # the discount factor applied to what follows the step
    state: np.ndarray
    no_se: np.ndarray       # zeros per action: the lambda update's root policy takes exact estimates


@njit(cache=True, nogil=True)
def new_walk(max_len, n_actions, state_dim):
    return Walk(np.empty(max_len, np.int64), np.empty(max_len, np.int64), np.empty(max_len, np.float64),
                np.empty(max_len, np.float64), np.empty(max_len, np.float64), np.empty(state_dim, STATE_DTYPE),
                np.zeros(n_actions, np.float64))


class RootValues(NamedTuple):
    """What the search leaves of the root, per action: N(ha), and the Q_R, Q_C and standard errors of
    Q_R - lam Q_C and of Q_C that its policy was computed from."""

    n: np.ndarray           # int64
    q_r: np.ndarray
    q_c: np.ndarray
    se: np.ndarray
    # Q_C under the most cautious policy the tree holds below each action (its greedy values for lam_max):
    # whether any continuation of the action keeps within the budget, which the values at the policy's own
    # multiplier do not say
    q_c_cautious: np.ndarray
    cost_se: np.ndarray     # the widths two costs are told apart by (`root_mixture`'s cost_err)


ROOT_T = types.NamedTuple((types.int64[::1],) + (types.float64[::1],) * 5, RootValues)

# The search's outcome: a decision, or why none was possible (then no action is returned: -1).
DECIDED, NO_LEGAL_ACTION, NOT_SIMULATED = 0, 1, 2

# --- the search -----------------------------------------------------------------------------------------
SEARCH_SIG = types.Tuple((types.int64, types.int64, types.int64, types.int64, types.float64, types.float64,
                          types.int64))(   # status, action, a_lo, a_hi, p_lo, lambda, nodes
    MODEL_T,
    types.float64[:, ::1],          # root particles, one state per row
    SETTINGS_T,
    types.float64, types.float64,   # lambda, c_hat
    ROOT_T,                         # out: the root's statistics
    TREE_T,                         # the tree, reused (`new_tree` for simulations + 1 nodes)
)


TOLERANCE_STDERR, TOLERANCE_UCB = 0, 1  # the root mixture's near-best tolerance (PlannerParams.mixture_tolerance)


@njit(cache=True, nogil=True)
def ucb_widths(n_ha, out, out_cost):
    """The paper's tolerance widths u(a) = sqrt(ln(N(ha)+1)/(N(ha)+1)), on an absolute scale, and no cost
    tolerance (costs are equal only when equal)."""
    for a in range(n_ha.shape[0]):
        out[a] = np.sqrt(np.log(n_ha[a] + 1.0) / (n_ha[a] + 1.0))
        out_cost[a] = 0.0


@njit(cache=True, nogil=True)
def greedy_root_values(tree, n_nodes, horizon_mask, gamma, lam, root_qr, root_qc):
    """The root's Q_R and Q_C under the greedy policy below it, instead of the running means.

    A running mean Q(h, a) averages every simulation through (h, a), the exploratory ones deeper in the tree
    included: a subtree that explores a risky action now and then makes a that much costlier than it is when
    played well (with a cost budget, the exploration's risk is what the root's mixture is computed from). Here
    every node's value V(c) is that of its best action by the same values, Q_R - lam Q_C (lam the search's
    final lambda): the Bellman backup of the tree's own estimates. Not its most visited action: with the
    exploration on the scale of the returns' range, a node's visits stay close to even (the root's are about
    55/45), so the most visited action is nearly a coin toss between continuations, and a subtree that would
    surface before the next turn is valued half the time as if it drove on blind -- which makes putting a fix
    off look worse than taking it now (docs/THRESHOLD.md, "The search fixed at its causes" has the measurements).
    N(h, a) Q(h, a) sums a's immediate rewards, plus g_a (g_a = gamma for a horizon step, else 1) times the
    continuations: the leaves of the simulations that ended at (h, a), and for each child c the returns backed up
    through it, N(c) times its running mean V_mean(c) = sum_a' N(c, a') Q(c, a') / N(c). Replacing those by N(c) V(c)
    gives Q(h, a) + g_a / N(h, a) * sum_c N(c) (V(c) - V_mean(c)): the running means are all it needs. Children are
    created after their parents, so one pass from the last node back to the root suffices.

    A node seen once has V = V_mean: its one simulation took its one action, and below it hangs at most the
    node that simulation made, never seen. Its term N(c) (V(c) - V_mean(c)) in its parent's sum is then +0.0,
    and adding +0.0 changes no sum here (a sum is -0.0 only if all its terms are, and none is: a running mean
    starts at +0.0 and never becomes -0.0), so such nodes, half of a search's, are skipped with every value
    bit for bit the same (a sixth less time a pass on ENV-TRAINING).
    """
    node_n, n_ha, q_r, q_c = tree.node_n, tree.n_ha, tree.q_r, tree.q_c
    edge_head, edge_child, edge_next = tree.edge_head, tree.edge_child, tree.edge_next
    n_actions = n_ha.shape[1]
    v_r = np.zeros(n_nodes, np.float64)   # V - V_mean, per node
    v_c = np.zeros(n_nodes, np.float64)
    for node in range(n_nodes - 1, -1, -1):
        if node_n[node] == 0 or (node_n[node] == 1 and node > 0):
            continue   # unseen, or V - V_mean = 0 (the docstring's last paragraph): v_r, v_c stay +0.0
        best_value = -np.inf   # of Q_R - lam Q_C, over the node's visited actions
        mean_r = mean_c = 0.0
        best_r = best_c = 0.0
        for a in range(n_actions):
            n = n_ha[node, a]
            if n == 0:
                continue
            shift_r = shift_c = 0.0
            e = edge_head[node, a]
            while e >= 0:
                child = edge_child[e]
                if node_n[child] >= 2:
                    shift_r += node_n[child] * v_r[child]
                    shift_c += node_n[child] * v_c[child]
                e = edge_next[e]
            g = gamma if (horizon_mask >> a) & 1 else 1.0
            value_r = q_r[node, a] + g * shift_r / n
            value_c = q_c[node, a] + g * shift_c / n
            mean_r += n * q_r[node, a]
            mean_c += n * q_c[node, a]
            if value_r - lam * value_c > best_value:
                best_value, best_r, best_c = value_r - lam * value_c, value_r, value_c
            if node == 0:
                root_qr[a] = value_r
                root_qc[a] = value_c
        v_r[node] = best_r - mean_r / node_n[node]
        v_c[node] = best_c - mean_c / node_n[node]


@njit(cache=True, nogil=True)
def root_values_at(tree, n_nodes, settings, lam, root_qr, root_qc):
    """The root's Q_R and Q_C into `root_qr`, `root_qc`: under the greedy policy below it for the multiplier
    `lam` (`greedy_root_values`), or the running means, which do not depend on lambda."""
    if settings.greedy:
        greedy_root_values(tree, n_nodes, settings.horizon_mask, settings.gamma, lam, root_qr, root_qc)
    else:
        for a in range(tree.q_r.shape[1]):
            root_qr[a] = tree.q_r[0, a]
            root_qc[a] = tree.q_c[0, a]


@njit(cache=True, nogil=True, inline="always")
def best_root_cost(n_ha, root_qr, root_qc, legal_mask, lam):
    """Q_C of the root's best visited legal action under Q_R - lam Q_C (the lowest number on a tie)."""
    best_value, cost = -np.inf, 0.0
    for a in range(n_ha.shape[0]):
        if (legal_mask >> a) & 1 and n_ha[a] > 0:
            value = root_qr[a] - lam * root_qc[a]
            if value > best_value:
                best_value, cost = value, root_qc[a]
    return cost


@njit(cache=True, nogil=True)
def bracket_multiplier(tree, n_nodes, settings, lam, resolution, c_hat, root_qr, root_qc):
    """The multiplier of the tree's own values, bracketed: (lam_hi, width), with the root's values under lam_hi
    left in `root_qr`, `root_qc` (docs/DESIGN.md, "The planners").

    The search's lambda is set by the running means at the root, which average in the subtree's exploration,
    while the policy is computed from the greedy values (`greedy_root_values`); where the returns have no
    variance nothing else separates the two, and the greedy values' multiplier can lie many steps of lambda
    away. Valued greedily for a multiplier l, the tree's best root action is that of the best policy in the
    tree for Q_R - l Q_C, so its cost does not grow with l: from the search's lambda, steps that double
    (starting at `resolution`, the last step of the harmonic schedule) find lam_lo < lam_hi with the cost
    above c_hat at lam_lo and at most c_hat at lam_hi, and halving closes them to within `resolution`; the
    constrained optimum mixes the best policies of the two ends. width = lam_hi - lam_lo; (0, 0) when the
    budget is slack at lambda 0, (lam_max, 0) when even lam_max cannot meet it. A search that ends at lambda
    0 with the budget met takes no pass more than the root's values did before, one that ends within a step
    of the multiplier one more.
    """
    n_ha, legal_mask, lam_max = tree.n_ha, tree.node_legal[0], settings.lam_max
    root_values_at(tree, n_nodes, settings, lam, root_qr, root_qc)
    at = lam   # the multiplier the values in root_qr, root_qc are for
    step = resolution if resolution > 0.0 else lam_max
    if best_root_cost(n_ha[0], root_qr, root_qc, legal_mask, lam) <= c_hat:
        hi = lam
        while True:
            if hi <= 0.0:
                return 0.0, 0.0
            lo = hi - step if hi - step > 0.0 else 0.0
            root_values_at(tree, n_nodes, settings, lo, root_qr, root_qc)
            at = lo
            if best_root_cost(n_ha[0], root_qr, root_qc, legal_mask, lo) > c_hat:
                break
            hi = lo
            step *= 2.0
    else:
        lo = lam
        while True:
            if lo >= lam_max:
                return lam_max, 0.0
            hi = lo + step if lo + step < lam_max else lam_max
            root_values_at(tree, n_nodes, settings, hi, root_qr, root_qc)
            at = hi
            if best_root_cost(n_ha[0], root_qr, root_qc, legal_mask, hi) <= c_hat:
                break
            lo = hi
            step *= 2.0
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        root_values_at(tree, n_nodes, settings, mid, root_qr, root_qc)
        at = mid
        if best_root_cost(n_ha[0], root_qr, root_qc, legal_mask, mid) <= c_hat:
            hi = mid
        else:
            lo = mid
    if at != hi:
        root_values_at(tree, n_nodes, settings, hi, root_qr, root_qc)
    return hi, hi - lo


@njit(cache=True)
def steps_cap(depth):
    """The most steps of one simulation's walk in the tree: `depth` horizon-advancing steps and as many others
    again plus one (a fix before every move and at the end). Only a walk that repeats a step advancing nothing
    reaches it; the default policy then completes the horizon."""
    return 2 * int(depth) + 1


@njit(cache=True, nogil=True, inline="always")
def _find_child(tree, key, obs):
    """(child, slot) of (key = node * actions + action, observation) in the walk's table: child -1 and the
    free slot the probe ended on where there is none yet."""
    child_key, child_obs = tree.child_key, tree.child_obs
    table_mask = child_key.shape[0] - 1
    slot = _child_slot(key, obs, tree.child_shift)
    while child_key[slot] >= 0:
        if child_key[slot] == key and child_obs[slot] == obs:
            return tree.child_node[slot], slot
        slot = (slot + 1) & table_mask
    return -1, slot


@njit(cache=True, nogil=True, inline="always")
def _backup(tree, walk, length, g_r, g_c):
    """Back the simulation's return and cost up its `length` steps from the leaf's (g_r, g_c), and add them, as
    they are at the root, to the root's sums of squares and products."""
    node_n, n_ha, q_r, q_c = tree.node_n, tree.n_ha, tree.q_r, tree.q_c
    for i in range(length - 1, -1, -1):
        g_r = walk.r[i] + walk.g[i] * g_r
        g_c = walk.c[i] + walk.g[i] * g_c
        nd = walk.node[i]
        a = walk.action[i]
        node_n[nd] += 1
        n_ha[nd, a] += 1
        q_r[nd, a] += (g_r - q_r[nd, a]) / n_ha[nd, a]
        q_c[nd, a] += (g_c - q_c[nd, a]) / n_ha[nd, a]
    a = walk.action[0]
    tree.s_rr[a] += g_r * g_r
    tree.s_rc[a] += g_r * g_c
    tree.s_cc[a] += g_c * g_c


@njit(cache=True, nogil=True, _nrt=False)
def _simulate(model, particles, settings, tree, walk, update_lam, lam, c_hat):
    """`search`'s simulations on its preallocated `tree` (node 0, the root, set up); returns (lambda, nodes).

    The walk binds its arrays at every step -- the problem's step and default policy take the state and the
    parameter arrays, the inlined UCB choice takes rows of the tree and the bonus tables -- and numba would
    count a reference at each binding: an atomic increment and decrement, which made a quarter of a decision
    (perf on benchmarks/bench_planner.py's ENV-TRAINING: 26 % of the samples in NRT_incref / NRT_decref). So
    it is compiled without reference counting (`_nrt=False`, as the problem's functions are:
    `interface.KERNEL_OPTIONS`): it allocates nothing, and the caller holds every array for the length of the
    call. The walk's loop stays in one piece (over 60 lines) for speed: its helpers are inlined, and what is
    left of it is the step, its record and the expansion.
    """
    step, rollout, legal = model.step, model.rollout, model.legal
    mi, mf = model.mi, model.mf
    sqrt_log, inv_sqrt = settings.sqrt_log, settings.inv_sqrt
    horizon_mask, depth, gamma = settings.horizon_mask, settings.depth, settings.gamma
    node_n, node_legal, n_ha, q_r, q_c = tree.node_n, tree.node_legal, tree.n_ha, tree.q_r, tree.q_c
    path_node, path_action, path_r, path_c, path_g, state = walk.node, walk.action, walk.r, walk.c, walk.g, walk.state
    n_particles, state_dim = particles.shape
    max_len = path_node.shape[0]
    n_actions = n_ha.shape[1]
    n_nodes = 1
    n_edges = 0
    n_updates = 0
    for _ in range(settings.simulations):
        k = np.random.randint(n_particles)
        for i in range(state_dim):
            state[i] = particles[k, i]
        node = 0
        length = 0
        horizon = 0
        leaf_r = 0.0
        leaf_c = 0.0
        explore = settings.kappa + lam * settings.kappa_lambda
        while length < max_len:
            a = ucb_select(node_n[node], n_ha[node], q_r[node], q_c[node], node_legal[node], lam, explore,
                           sqrt_log, inv_sqrt)
            if a < 0:
                break   # a state below the root where the problem allows nothing ends there, as a terminal one
            r, c, obs, terminal = step(state, a, mi, mf)
            advances = (horizon_mask >> a) & 1
            horizon += advances
            path_node[length] = node
            path_action[length] = a
            path_r[length] = r
            path_c[length] = c
            path_g[length] = gamma if advances else 1.0
            length += 1
            if terminal or horizon >= depth:
                break
            if length >= max_len:
                # The walk's cap: the default policy completes the horizon, which a walk that repeats a
                # step outside it must not end early (it would look safer for having looked less far).
                leaf_r, leaf_c = rollout(state, depth - horizon, gamma, mi, mf)
                break
            key = node * n_actions + a
            child, slot = _find_child(tree, key, obs)
            if child < 0:
                # Expand one node per simulation, then estimate its value by the model's default policy.
                child = n_nodes
                n_nodes += 1
                node_legal[child] = legal(state, mi, mf)
                tree.child_key[slot] = key
                tree.child_obs[slot] = obs
                tree.child_node[slot] = child
                tree.edge_child[n_edges] = child
                tree.edge_next[n_edges] = tree.edge_head[node, a]
                tree.edge_head[node, a] = n_edges
                n_edges += 1
                leaf_r, leaf_c = rollout(state, depth - horizon, gamma, mi, mf)
                break
            node = child
        _backup(tree, walk, length, leaf_r, leaf_c)
        if update_lam:
            lo, hi, p = root_mixture(n_ha[0], q_r[0], q_c[0], node_legal[0], lam, c_hat, 0.0, walk.no_se,
                                     walk.no_se, 0.0)
            a_tilde = draw_from_mixture(lo, hi, p)
            n_updates += 1
            lam = update_lambda(lam, q_c[0, a_tilde], c_hat, settings.alpha, settings.lam_max, settings.schedule,
                                n_updates)
    return lam, n_nodes


@njit(cache=True, nogil=True)
def _root_policy(tree, n_nodes, settings, update_lam, lam, c_hat, root):
    """The root's policy after the simulations, (action, a_lo, a_hi, p_lo), and into `root` the values and
    standard errors it was computed from; `lam` is the search's. Some legal root action has been visited."""
    n_actions, n_ha, root_legal, simulations = settings.n_actions, tree.n_ha, tree.node_legal[0], settings.simulations
    constrained = settings.constrained
    # the multiplier the root's policy is computed for, and the width of the bracket that holds it
    policy_lam, lam_width = lam, 0.0
    schedule, lam_max = settings.schedule, settings.lam_max
    resolution = (settings.alpha if schedule == LAMBDA_HARMONIC else 1.0) * lam_max / (simulations + 1.0)
    if update_lam and settings.tolerance == TOLERANCE_STDERR and 0.0 < resolution < np.inf:
        policy_lam, lam_width = bracket_multiplier(tree, n_nodes, settings, lam, resolution, c_hat, root.q_r,
                                                   root.q_c)
    else:
        root_values_at(tree, n_nodes, settings, lam, root.q_r, root.q_c)
    cost_err = root.cost_se
    cost_err[:] = 0.0
    if settings.tolerance == TOLERANCE_UCB:
        ucb_widths(n_ha[0], root.se, cost_err)
    else:
        root_std_errs(n_ha[0], tree.q_r[0], tree.q_c[0], tree.s_rr, tree.s_rc, tree.s_cc, policy_lam, root.se,
                      cost_err)

    if constrained:
        root_values_at(tree, n_nodes, settings, lam_max, np.zeros(n_actions, np.float64), root.q_c_cautious)
        lo, hi, p = root_mixture(n_ha[0], root.q_r, root.q_c, root_legal, policy_lam, c_hat, settings.nu, root.se,
                                 cost_err, lam_width)
        action = draw_from_mixture(lo, hi, p)
        return action, lo, hi, p
    best, best_value = -1, -np.inf
    for a in range(n_actions):
        if (root_legal >> a) & 1 and n_ha[0, a] > 0 and root.q_r[a] > best_value:
            best, best_value = a, root.q_r[a]
    return best, best, best, 1.0


@njit(cache=True, nogil=True, inline="always")
def _visited(n_ha, legal_mask):
    """Whether some legal action has a simulation."""
    for a in range(n_ha.shape[0]):
        if (legal_mask >> a) & 1 and n_ha[a] > 0:
            return True
    return False


@njit(SEARCH_SIG, cache=True, nogil=True)
def search(model, particles, settings, lam, c_hat, root, tree):
    """Plan one real step from the root belief `particles`.

    Returns (status, action, a_lo, a_hi, p_lo, lambda, nodes). POMCP (`settings.constrained` false) ignores
    lambda and plays argmax Q_R (returned as a_lo = a_hi = action, p_lo = 1). CC-POMCP updates lambda after
    every simulation with a~ drawn from the greedy root policy -- only where the root has a choice: with one
    legal action the constraint cannot change what is played, and lambda would only wind up -- and plays the
    root mixture, with the stderr tolerance at the top of the bracket that holds the multiplier of the root's
    values (`bracket_multiplier`; the lambda returned, carried to the next step, stays the search's). `root`
    receives the root's visits and the values and standard errors the policy was computed from. `tree` is the
    caller's, kept from one search to the next (`Tree` says why) and cleared here; one too small for
    `settings` is replaced by a new one for this search.

    The status is DECIDED, or why no action could be chosen, with action -1 and nothing drawn from the random
    stream: NO_LEGAL_ACTION where the problem allows nothing at the root (`particles[0]`'s legal mask is 0),
    NOT_SIMULATED where no simulation reached a legal root action (`settings.simulations` 0).

    The horizon (docs/DESIGN.md, "The planners"): a simulation ends after `depth` steps of the actions in
    `horizon_mask` (for the AUV a move: the horizon is a stretch of route), and the discount acts on those
    steps only. A step outside the mask (a fix) does not bring the end of the look-ahead closer, so it cannot
    make the risk ahead look smaller by pushing part of it beyond the horizon or further into the discounted
    future; a shorter remaining window is never what makes an action look safer. The walk in the tree takes
    at most `steps_cap(depth)` steps, the rollout then the rest of the horizon.
    """
    root_state = np.ascontiguousarray(particles[0])
    root_legal = model.legal(root_state, model.mi, model.mf)
    if root_legal == 0:
        return NO_LEGAL_ACTION, -1, -1, -1, 1.0, lam, 1
    n_actions, constrained, simulations = settings.n_actions, settings.constrained, settings.simulations
    if tree.node_n.shape[0] < simulations + 1 or tree.n_ha.shape[1] != n_actions:
        tree = new_tree(simulations + 1, n_actions)
    clear_tree(tree)
    walk = new_walk(steps_cap(settings.depth), n_actions, particles.shape[1])
    tree.node_legal[0] = root_legal
    root_choice = (root_legal & (root_legal - 1)) != 0   # two or more legal actions
    update_lam = constrained and root_choice
    use_lam, n_nodes = _simulate(model, particles, settings, tree, walk, update_lam, lam if constrained else 0.0,
                                 c_hat)
    tree.in_use[0] = n_nodes
    n_ha = tree.n_ha
    for a in range(n_actions):
        root.n[a] = n_ha[0, a]
    if not _visited(n_ha[0], root_legal):
        return NOT_SIMULATED, -1, -1, -1, 1.0, lam, n_nodes

    action, lo, hi, p = _root_policy(tree, n_nodes, settings, update_lam, use_lam, c_hat, root)
    return DECIDED, action, lo, hi, p, use_lam if constrained else lam, n_nodes
