"""Small constrained MDPs whose exact constrained optimum is known: the references for CC-POMCP (docs/DESIGN.md,
"The exact reference").

The stochastic one (`reference_cmdp`) is a transit of `horizon` legs (3 by default). On every leg the vehicle
takes a DETOUR (safe) or a SHORTCUT past a hazard, which fails with a probability q: a failure costs 1 and
ends the run, so the total cost of a run is 0 or 1 and its mean is the run's failure probability, as for
the AUV. A shortcut that succeeds leaves the vehicle AHEAD, where every leg pays more; BEHIND it stays where
it started. Defaults (reward on success, failure probability):

    BEHIND:  DETOUR +1 (q 0)  -> BEHIND      SHORTCUT +12 (q 0.20) -> AHEAD
    AHEAD:   DETOUR +3 (q 0)  -> AHEAD       SHORTCUT +10 (q 0.10) -> AHEAD         a failure: -10

With c_hat = 0.1 the first shortcut (Q_C 0.28 with the last one after it) does not fit the budget, so every
deterministic policy within it stays BEHIND and earns 3; the optimum takes the first shortcut with
probability 0.1/0.28 and, once AHEAD, detours and takes the last shortcut (7.786). The budget carried
between real steps matters: after a detour the remaining budget is 0, after a successful shortcut it is
what the last shortcut costs.

The deterministic ones (`deterministic_cmdp`) have no variance at all: a failure probability of 0 or 1 on
every action, the same tables otherwise (a failure's reward is then per action: a RUSH that finishes at once
with a sure violation). A search's estimates there are exact but for its own exploration, so whatever goes
wrong is the tolerance's or the bookkeeping's, never noise.

State: [t, position], fully observed (the observation of a step is the next position), terminal after a
failure or the last leg. Apart from the failure the transitions are deterministic, so a deterministic
policy's run is one fixed sequence of actions and the enumeration over Markov policies in
`best_deterministic` covers every deterministic policy, history-dependent ones included.

The exact solution is the occupancy-measure linear programme of a finite-horizon CMDP (Altman 1999, ch. 3):
variables x(t, s, a) >= 0, the probability of being alive in s at decision t and taking a; flow
sum_a x(0, s, a) = [s = start], sum_a x(t+1, s', a) = sum_{s, a: next(s, a) = s'} (1 - q(s, a)) x(t, s, a);
maximise sum x(t, s, a) E[r | s, a] subject to sum x(t, s, a) q(s, a) <= c_hat. Markov randomised policies
attain it, and one constraint needs randomisation in at most one (t, s).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.optimize import linprog

from w2l_mission.solver.interface import LEGAL_SIG, ROLLOUT_SIG, STEP_SIG, Problem

DETOUR, SHORTCUT = 0, 1
BEHIND, AHEAD = 0, 1
N_ACTIONS = 2
# state layout
T, POS = 0, 1
# mi layout: horizon, number of positions, number of actions, then next(s, a) row-major
MI_HORIZON, MI_N_POS, MI_N_ACT, MI_NEXT = 0, 1, 2, 3
# mf layout: the (S, A) tables q (failure probability), r (reward of a success) and r_fail (reward of a failure),
# each row-major, one after the other
MF_Q = 0


@dataclass(frozen=True)
class ReferenceCMDP:
    """The tables of the reference problem; (S, A) arrays indexed by position and action."""

    horizon: int
    q: np.ndarray        # failure probability of (s, a)
    r: np.ndarray        # reward of (s, a) when it does not fail
    next: np.ndarray     # position after (s, a) when it does not fail
    r_fail: float | np.ndarray   # reward of a failure (the run ends): one for all, or an (S, A) table
    start: int = BEHIND

    @property
    def n_pos(self) -> int:
        return self.q.shape[0]

    @property
    def n_actions(self) -> int:
        return self.q.shape[1]

    @property
    def fail_reward(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.r_fail, np.float64), self.q.shape)

    def expected_reward(self) -> np.ndarray:
        return (1.0 - self.q) * self.r + self.q * self.fail_reward


def reference_cmdp(horizon: int = 3, r_fail: float = -10.0) -> ReferenceCMDP:
    """The default reference problem (the table in the module's docstring)."""
    return ReferenceCMDP(horizon=horizon,
                         q=np.array([[0.0, 0.20], [0.0, 0.10]]),
                         r=np.array([[1.0, 12.0], [3.0, 10.0]]),
                         next=np.array([[BEHIND, AHEAD], [AHEAD, AHEAD]], np.int64),
                         r_fail=r_fail)


def deterministic_cmdp(rush: tuple[float, ...], safe: float = 1.0) -> ReferenceCMDP:
    """A deterministic reference: a transit of len(rush) legs, the position being the leg. On every leg the
    vehicle goes SAFE (+`safe`, cost 0) to the next, or RUSHes through a forbidden area to finish at once: a
    sure violation (cost 1, q = 1) that ends the run paying rush[leg]. Every run's return and cost are fixed
    by its actions, so a search's estimates have no variance, and with a budget below 1 the optimum needs a
    randomised root wherever it spends: RUSH at leg t buys rush[t] + t safe - len(rush) safe per unit of
    risk, and the optimum spends the whole budget on the leg that buys the most (`EARLY_RUSH`: the first,
    `LATE_RUSH`: the last, after two safe legs that must carry the budget untouched)."""
    h = len(rush)
    legs = np.arange(h)
    return ReferenceCMDP(horizon=h,
                         q=np.column_stack([np.zeros(h), np.ones(h)]),
                         r=np.column_stack([np.full(h, float(safe)), np.zeros(h)]),
                         next=np.column_stack([np.minimum(legs + 1, h - 1), legs]).astype(np.int64),
                         r_fail=np.column_stack([np.zeros(h), np.asarray(rush, np.float64)]),
                         start=0)


# RUSH buys 17, 10, 5 per unit of risk on legs 0, 1, 2: spend it all at once
EARLY_RUSH = (20.0, 12.0, 6.0)
# RUSH buys 5, 7, 11: go safe twice, then spend it all on the last leg
LATE_RUSH = (8.0, 9.0, 12.0)


def model_params(cmdp: ReferenceCMDP) -> tuple[np.ndarray, np.ndarray]:
    """(mi, mf) for the compiled model: the same tables the linear programme reads."""
    mi = np.concatenate([[cmdp.horizon, cmdp.n_pos, cmdp.n_actions], cmdp.next.ravel()]).astype(np.int64)
    mf = np.concatenate([cmdp.q.ravel(), cmdp.r.ravel(), cmdp.fail_reward.ravel()]).astype(np.float64)
    return mi, mf


def initial_state(cmdp: ReferenceCMDP) -> np.ndarray:
    return np.array([0.0, float(cmdp.start)])


# --- the compiled model -----------------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def transition(state, action, u, mi, mf):
    """One leg, deterministic given the uniform draw `u`: (reward, cost, observation, terminal).

    The observation is the next position, n_pos after a failure. A failed run is at position n_pos, and a run
    past its horizon stays there: a step from either ends at once and changes nothing, as a terminal state's."""
    n_pos, n_act = mi[MI_N_POS], mi[MI_N_ACT]
    s = np.int64(state[POS])
    if s >= n_pos or np.int64(state[T]) >= mi[MI_HORIZON]:
        return 0.0, 0.0, s, True
    k = s * n_act + action
    n = n_pos * n_act
    q = mf[MF_Q + k]
    state[T] += 1.0
    if u < q:
        state[POS] = n_pos
        return mf[MF_Q + 2 * n + k], 1.0, n_pos, True
    s_next = mi[MI_NEXT + k]
    state[POS] = s_next
    return mf[MF_Q + n + k], 0.0, s_next, np.int64(state[T]) >= mi[MI_HORIZON]


@njit(STEP_SIG, cache=True, nogil=True)
def reference_step(state, action, mi, mf):
    return transition(state, action, np.random.random(), mi, mf)


@njit(ROLLOUT_SIG, cache=True, nogil=True)
def reference_rollout(state, steps_left, gamma, mi, mf):
    """Uniformly random legs until the run ends or `steps_left` legs (the textbook rollout): it knows
    nothing of the answer, so the tree above it has to find the optimum."""
    g_r, g_c, discount = 0.0, 0.0, 1.0
    for _ in range(steps_left):
        r, c, o, terminal = transition(state, np.random.randint(mi[MI_N_ACT]), np.random.random(), mi, mf)
        g_r += discount * r
        g_c += discount * c
        discount *= gamma
        if terminal:
            break
    return g_r, g_c


@njit(LEGAL_SIG, cache=True, nogil=True)
def reference_legal(state, mi, mf):
    return np.int64((1 << mi[MI_N_ACT]) - 1)


def reference_problem(cmdp: ReferenceCMDP | None = None) -> Problem:
    """The reference CMDP as a `Problem` for `w2l_mission.solver.planner.OnlinePlanner`."""
    cmdp = reference_cmdp() if cmdp is None else cmdp
    mi, mf = model_params(cmdp)
    # the rewards a step can give: a success's where it can succeed, a failure's where it can fail
    rewards = np.concatenate([cmdp.r[cmdp.q < 1.0], cmdp.fail_reward[cmdp.q > 0.0]])
    return Problem(step=reference_step, rollout=reference_rollout, legal=reference_legal, mi=mi, mf=mf,
                   n_actions=cmdp.n_actions, r_min=float(rewards.min()), r_max=float(rewards.max()))


# --- the exact answers ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Optimum:
    value: float          # E[return] of the optimal policy
    cost: float           # its E[total cost] (the failure probability)
    x: np.ndarray         # occupancy x(t, s, a)
    policy: np.ndarray    # pi(a | t, s) = x / sum_a x; uniform where (t, s) is never reached


def occupancy_lp(cmdp: ReferenceCMDP, c_hat: float, t0: int = 0, s0: int | None = None) -> Optimum:
    """max E[return] s.t. E[total cost] <= c_hat from position s0 at decision t0, by the occupancy-measure LP."""
    s0 = cmdp.start if s0 is None else s0
    h, n_s, n_a = cmdp.horizon, cmdp.n_pos, cmdp.n_actions
    shape = (h, n_s, n_a)
    n = h * n_s * n_a
    survive = 1.0 - cmdp.q
    a_eq, b_eq = [], []
    for t in range(t0, h):
        for s_to in range(n_s):
            row = np.zeros(shape)
            row[t, s_to, :] = 1.0
            if t == t0:
                b_eq.append(1.0 if s_to == s0 else 0.0)
            else:
                row[t - 1][cmdp.next == s_to] -= survive[cmdp.next == s_to]
                b_eq.append(0.0)
            a_eq.append(row.ravel())
    # decisions before t0 are not variables of this problem
    bounds = [(0.0, 0.0) if t < t0 else (0.0, None) for t in range(h) for _ in range(n_s * n_a)]
    objective = np.broadcast_to(cmdp.expected_reward(), shape).ravel()
    cost = np.broadcast_to(cmdp.q, shape).ravel()
    res = linprog(-objective, A_ub=cost[None, :], b_ub=[c_hat], A_eq=np.array(a_eq), b_eq=b_eq,
                  bounds=bounds, method="highs")
    if res.status != 0:
        raise RuntimeError(f"occupancy LP failed: {res.message}")
    x = np.clip(res.x.reshape(shape), 0.0, None)
    mass = x.sum(axis=2, keepdims=True)
    policy = np.where(mass > 1e-12, x / np.where(mass > 1e-12, mass, 1.0), 1.0 / n_a)
    return Optimum(value=float(objective @ x.ravel()), cost=float(cost @ x.ravel()), x=x, policy=policy)


def action_values(cmdp: ReferenceCMDP, policy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Q_R(t, s, a) and Q_C(t, s, a) of taking a at (t, s) and following the Markov `policy` after, exact by
    backward recursion (gamma = 1: the expected return and the failure probability from there)."""
    h, n_s, n_a = cmdp.horizon, cmdp.n_pos, cmdp.n_actions
    q_r, q_c = np.zeros((h, n_s, n_a)), np.zeros((h, n_s, n_a))
    v_r, v_c = np.zeros(n_s), np.zeros(n_s)   # values of decision t + 1 (0 after the last leg)
    for t in range(h - 1, -1, -1):
        q_r[t] = cmdp.expected_reward() + (1.0 - cmdp.q) * v_r[cmdp.next]
        q_c[t] = cmdp.q + (1.0 - cmdp.q) * v_c[cmdp.next]
        v_r, v_c = (policy[t] * q_r[t]).sum(axis=1), (policy[t] * q_c[t]).sum(axis=1)
    return q_r, q_c


def evaluate(cmdp: ReferenceCMDP, policy: np.ndarray, t0: int = 0, s0: int | None = None) -> tuple[float, float]:
    """(E[return], E[total cost]) of a Markov policy pi(a | t, s), shape (horizon, n_pos, n_actions)."""
    s0 = cmdp.start if s0 is None else s0
    q_r, q_c = action_values(cmdp, policy)
    return float(policy[t0, s0] @ q_r[t0, s0]), float(policy[t0, s0] @ q_c[t0, s0])


def best_deterministic(cmdp: ReferenceCMDP, c_hat: float) -> tuple[float, float, np.ndarray]:
    """The best deterministic policy with E[total cost] <= c_hat, by enumerating every deterministic Markov
    policy over (t, s) (which covers every deterministic policy here, see the module's docstring):
    (value, cost, policy)."""
    h, n_s, n_a = cmdp.horizon, cmdp.n_pos, cmdp.n_actions
    best = (-np.inf, np.nan, None)
    for choice in itertools.product(range(n_a), repeat=h * n_s):
        policy = np.zeros((h, n_s, n_a))
        policy.reshape(-1, n_a)[np.arange(h * n_s), choice] = 1.0
        value, cost = evaluate(cmdp, policy)
        if cost <= c_hat + 1e-12 and value > best[0]:
            best = (value, cost, policy)
    return best


def replanning_value(cmdp: ReferenceCMDP, c_hat: float, carry, explore: float = 0.0) -> tuple[float, float]:
    """(E[return], E[total cost]) of CC-POMCP's scheme with exact values in place of a search: at every real
    step re-solve the LP from the true state under the carried budget, play its root policy (a_lo with
    probability p_lo, else a_hi; a_lo = the cheaper), and after a leg that did not fail carry the budget with
    `carry(budget, action, a_lo, a_hi, p_lo, q_c, c_t)` (q_c = Q_C of each action at this root under the
    LP's policy, c_t = the played action's expected immediate cost). Exact, by recursion over the run's
    branches; what it loses against `occupancy_lp` is lost by the budget rule, since nothing is searched.

    `explore` > 0 stands for a search whose estimate of the cheaper action's cost is its exploration's: at the
    first real step, if it mixes, Q_C(a_lo) is taken `explore` higher than it is, and p_lo and the carry are
    computed from that estimate, as the search computes both from its own (later steps are exact, so what
    the run spends shows what the first step's carry handed on).
    """
    gain = cmdp.expected_reward()

    def value(t: int, s: int, budget: float) -> tuple[float, float]:
        if t >= cmdp.horizon:
            return 0.0, 0.0
        opt = occupancy_lp(cmdp, budget, t, s)
        q_c = action_values(cmdp, opt.policy)[1][t, s]
        pi = opt.policy[t, s]
        played = [a for a in np.argsort(q_c, kind="stable") if pi[a] > 1e-9]
        a_lo, a_hi = played[0], played[-1]
        p = pi.copy()
        if a_lo != a_hi and explore and t == 0:
            q_c = q_c.copy()
            q_c[a_lo] += explore
            p[a_lo] = min(max((budget - q_c[a_hi]) / (q_c[a_lo] - q_c[a_hi]), 0.0), 1.0)
            p[a_hi] = 1.0 - p[a_lo]
        total_r = total_c = 0.0
        for a in played:
            after = carry(budget, a, a_lo, a_hi, float(p[a_lo]), q_c, float(cmdp.q[s, a]))
            v_r, v_c = value(t + 1, int(cmdp.next[s, a]), after)
            total_r += p[a] * (gain[s, a] + (1.0 - cmdp.q[s, a]) * v_r)
            total_c += p[a] * (cmdp.q[s, a] + (1.0 - cmdp.q[s, a]) * v_c)
        return total_r, total_c

    return value(0, cmdp.start, c_hat)


def planner_carry(params, cmdp: ReferenceCMDP | None = None):
    """`replanning_value`'s `carry` done by the solver itself: `OnlinePlanner.observe` on a `Decision` that
    holds the exact root values, after a leg that did not fail (cost 0; with `expected_cost_budget` the
    planner charges the leg's expected cost c_t instead)."""
    from w2l_mission.solver.interface import Decision, Outcome
    from w2l_mission.solver.planner import OnlinePlanner

    problem = reference_problem(cmdp)

    def carry(budget, action, a_lo, a_hi, p_lo, q_c, c_t):
        planner = OnlinePlanner(problem, params, source="cmdp-reference")
        planner.c_hat = float(budget)   # the running budget, state rather than a parameter: it may reach 0
        n = problem.n_actions
        decision = Decision(int(action), int(a_lo), int(a_hi), p_lo, 0.0, float(budget), 0, np.zeros(n, np.int64),
                            np.zeros(n), np.asarray(q_c, np.float64), np.zeros(n), np.asarray(q_c, np.float64),
                            np.zeros(n))
        planner.observe(decision, Outcome(0.0, 0.0, c_t))
        return planner.c_hat

    return carry


# --- CC-POMCP on it ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EpisodeStats:
    """What `run_episodes` measured; one entry per episode, or per real decision for the `decision_*` arrays."""

    returns: np.ndarray
    costs: np.ndarray             # total cost of each run: 1 = failed
    decision_t: np.ndarray        # the decision's leg
    decision_pos: np.ndarray      # the position it was taken in
    decision_action: np.ndarray
    decision_mixed: np.ndarray    # the root policy was a true mixture (Decision.mixed)
    decision_p_lo: np.ndarray
    decision_lam: np.ndarray      # lambda after the decision's search
    decision_c_hat: np.ndarray    # the budget the decision was planned under

    @property
    def mean_return(self) -> float:
        return float(self.returns.mean())

    @property
    def return_se(self) -> float:
        return float(self.returns.std(ddof=1) / np.sqrt(len(self.returns)))

    @property
    def mean_cost(self) -> float:
        return float(self.costs.mean())

    @property
    def mixed_share(self) -> float:
        return float(self.decision_mixed.mean())

    def report(self) -> str:
        """The totals and, per (leg, position), how often action 1 (SHORTCUT, RUSH) was played, the share of
        mixed root policies, lambda (median and range) and the median budget: what to compare with the LP's
        policy."""
        lo, hi = self.cost_interval()
        lines = [f"return {self.mean_return:.3f} +- {self.return_se:.3f} (SE), cost {self.mean_cost:.4f} "
                 f"(99 % CI {lo:.4f}-{hi:.4f}), mixed {self.mixed_share:.3f} of {len(self.decision_t)} decisions"]
        for t in np.unique(self.decision_t):
            for s in np.unique(self.decision_pos):
                sel = (self.decision_t == t) & (self.decision_pos == s)
                if sel.any():
                    lam = self.decision_lam[sel]
                    lines.append(f"  leg {t} pos {s}: n {sel.sum()}, "
                                 f"P(action 1) {self.decision_action[sel].mean():.3f}, "
                                 f"mixed {self.decision_mixed[sel].mean():.3f}, lambda {np.median(lam):.1f} "
                                 f"[{lam.min():.1f}, {lam.max():.1f}], c_hat {np.median(self.decision_c_hat[sel]):.4f}")
        return "\n".join(lines)

    def cost_interval(self, confidence: float = 0.99) -> tuple[float, float]:
        """Clopper-Pearson interval of the failure probability (the total cost of a run is 0 or 1)."""
        from scipy.stats import beta

        k, n = int(self.costs.sum()), len(self.costs)
        tail = (1.0 - confidence) / 2.0
        lo = 0.0 if k == 0 else float(beta.ppf(tail, k, n - k + 1))
        hi = 1.0 if k == n else float(beta.ppf(1.0 - tail, k + 1, n - k))
        return lo, hi


def run_episodes(params, episodes: int, seed: int, particles: int = 2000,
                 cmdp: ReferenceCMDP | None = None) -> EpisodeStats:
    """Seeded runs of `OnlinePlanner(reference_problem(cmdp), params)`: a fresh planner per run (lambda and the
    budget start from params), at each real step `decide` from `particles` copies of the true state (fully
    observed), the true leg drawn from numpy's stream `seed`, then `observe(decision, outcome)` with the leg's
    cost and C(b, a)."""
    from w2l_mission.solver.interface import Outcome
    from w2l_mission.solver.planner import OnlinePlanner
    from w2l_mission.solver.search import seed_numba

    cmdp = reference_cmdp() if cmdp is None else cmdp
    problem = reference_problem(cmdp)
    seed_numba(seed)
    rng = np.random.default_rng(seed)
    returns, costs, rows = np.zeros(episodes), np.zeros(episodes), []
    for e in range(episodes):
        planner = OnlinePlanner(problem, params, source="cmdp-reference")
        state = initial_state(cmdp)
        terminal = False
        while not terminal:
            t, pos = int(state[T]), int(state[POS])
            d = planner.decide(np.tile(state, (particles, 1)))
            q = cmdp.q[pos, d.action]   # C(b, a): the state is observed, so the leg's failure probability
            r, c, _, terminal = transition(state, d.action, rng.random(), problem.mi, problem.mf)
            planner.observe(d, Outcome(r, c, q, terminal))
            returns[e] += r
            costs[e] += c
            rows.append((t, pos, d.action, d.mixed, d.p_lo, d.lam, d.c_hat))
    cols = list(zip(*rows))
    return EpisodeStats(returns, costs, np.array(cols[0]), np.array(cols[1]), np.array(cols[2]),
                        np.array(cols[3], bool), np.array(cols[4]), np.array(cols[5]), np.array(cols[6]))
