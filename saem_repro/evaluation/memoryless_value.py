"""Exact value of memoryless policies ``pi(u|o)`` in a POMDP ("model-based policy evaluation
of finite state controllers (Hansen, 1998)", one controller node per observation; Section 6),
and :func:`policy_value` / :func:`make_value_function`, the values learning curves report
(an MDP model is evaluated as an MDP).

:class:`MemorylessEvaluator` solves a reduced system (dense, or on sparse arrays through
:class:`saem_repro.evaluation.memoryless_sparse.SparseMemorylessEvaluator`);
:class:`PairEvaluator` solves the literal (state, observation)-pair equations, as a check.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from saem_repro.evaluation.linear_systems import SOLVERS, choose_solver
from saem_repro.evaluation.mdp_value import expected_reward_table, mdp_policy_value
from saem_repro.evaluation.memoryless_sparse import SparseMemorylessEvaluator
from saem_repro.models.tabular import TabularModel, require_discounted
from saem_repro.policies.tabular import check_memoryless_policy

__all__ = [
    "MemorylessEvaluator",
    "PairEvaluator",
    "memoryless_policy_value",
    "memoryless_policy_value_pairs",
    "policy_value",
    "make_value_function",
]


class MemorylessEvaluator:
    """Exact value of stochastic memoryless policies ``pi(u|o)`` in a POMDP.

    A memoryless policy is a finite state controller with one node per observation
    (Section 6; Hansen 1998). Its value function on (state, observation) pairs solves

        V(s,o) = sum_u pi(u|o) [ r(s,u) + gamma sum_s' P[u,s,s'] sum_o' O[u,s',o'] V(s',o') ],

    and ``V(pi) = sum_s start(s) sum_o Z0(s,o) V(s,o)``. This class solves an exactly
    equivalent smaller system. With ``X(u,s') = sum_o' O[u,s',o'] V(s',o')`` (value on
    arrival in ``s'`` via ``u``, before the observation) and
    ``M[u,s',u'] = sum_o' O[u,s',o'] pi(u'|o')``,

        X(u,s) = sum_u' M[u,s,u'] [ r(s,u') + gamma sum_s'' P[u',s,s''] X(u',s'') ],

    an (A*S)-dimensional system (``reduction="state_action"``). When ``O`` does not
    depend on the action (Hallway), ``X`` does not either and, with the state-level
    policy ``pi_S = O @ pi``, ``X`` is the MDP value of ``pi_S`` (an S-dimensional
    system, ``reduction="state"``). In both cases ``W(s,u) = r(s,u) + gamma sum_s'
    P[u,s,s'] X(u,s')`` and ``V(s,o) = sum_u pi(u|o) W(s,u)`` in closed form.

    The policy-independent arrays are prepared once, so evaluating many policies along a
    learning curve costs one solve each. ``solver="auto"`` picks it by the system's size
    and density (:func:`choose_solver`): a dense LAPACK solve for small systems (the
    paper's problems), SuperLU on ``scipy.sparse`` arrays
    (:class:`~saem_repro.evaluation.memoryless_sparse.SparseMemorylessEvaluator`)
    for larger sparse ones with local structure, Jacobi-preconditioned BiCGSTAB to a relative
    residual of :data:`~saem_repro.evaluation.linear_systems.ITERATIVE_RTOL` for expander-like
    ones. For an MDP model the policy is state-conditioned and this is plain MDP policy evaluation.
    """

    def __init__(self, model: TabularModel, rewards=None, reduction: str = "auto", solver: str = "auto"):
        if reduction not in ("auto", "state", "state_action"):
            raise ValueError(f"reduction: expected 'auto', 'state' or 'state_action', got {reduction!r}")
        if solver not in SOLVERS:
            raise ValueError(f"solver: expected one of {', '.join(SOLVERS)}, got {solver!r}")
        require_discounted(model, "the infinite-horizon memoryless evaluator")
        self.model = model
        self.gamma = model.discount
        self._r = expected_reward_table(model, rewards)  # (S, A)
        if not model.has_dense_view:
            # A model without dense views: the sparse evaluator straight from its blocks.
            self.reduction = "sparse" if model.is_pomdp else "mdp"
            self._start = np.array(model.start)
            self._Z0 = model.initial_observation if model.is_pomdp else None
            self._sparse = SparseMemorylessEvaluator.from_model(model, self._r, solver)
            self.solver = self._sparse.solver
            return
        self._P = np.array(model.P)  # (A, S, S)
        self._start = np.array(model.start)
        S, A = model.n_states, model.n_actions
        if not model.is_pomdp:
            self.reduction = "mdp"
        elif reduction == "state" and not model.observations_ignore_action():
            raise ValueError(
                "reduction='state' needs an observation model O that does not depend on the action"
            )
        elif reduction == "auto":
            self.reduction = "state" if model.observations_ignore_action() else "state_action"
        else:
            self.reduction = reduction
        nnz_P = int(np.count_nonzero(model.P))
        n, nnz = (A * S, A * nnz_P) if self.reduction == "state_action" else (S, nnz_P)
        self.solver = choose_solver(n, nnz) if solver == "auto" else solver
        if self.reduction == "state":
            self._O0 = np.array(model.O[0])  # (S, Obs)
        elif self.reduction == "state_action":
            self._Z0 = np.array(model.initial_observation)
        self._sparse = None
        if self.solver != "dense":
            # Same equations on scipy.sparse arrays, with actions that observe alike merged;
            # no dense (n, n) array.
            self._sparse = SparseMemorylessEvaluator(
                list(model.P),
                None if model.O is None else list(model.O),
                self._r,
                self._start,
                self.gamma,
                solver=solver,
            )
            self.solver = self._sparse.solver
            return
        self._eye_S = np.eye(S)
        if self.reduction == "state_action":
            self._O_flat = np.array(model.O).reshape(A * S, model.n_observations)
            self._Pt = np.ascontiguousarray(self._P.transpose(1, 0, 2))  # (S, A', S'')
            self._eye_AS = np.eye(A * S)

    def _check(self, policy) -> np.ndarray:
        return check_memoryless_policy(self.model, policy)

    def _solve_W(self, pi: np.ndarray) -> np.ndarray:
        """``W(s,u)``: value of taking ``u`` in ``s`` (before the next observation)."""
        if self._sparse is not None:
            return self._sparse.action_values(pi)
        S, A = self.model.n_states, self.model.n_actions
        gamma, P, r = self.gamma, self._P, self._r
        if self.reduction in ("mdp", "state"):
            pi_s = pi if self.reduction == "mdp" else self._O0 @ pi  # (S, A)
            P_pi = np.einsum("sa,ast->st", pi_s, P)
            r_pi = np.einsum("sa,sa->s", pi_s, r)
            X = scipy.linalg.solve(self._eye_S - gamma * P_pi, r_pi, check_finite=False)
            return r + gamma * (P @ X).T  # (S, A)
        M = (self._O_flat @ pi).reshape(A, S, A)  # M[u, s, u']
        # K[(u,s), (u',s'')] = M[u,s,u'] P[u',s,s'']
        K = (M[:, :, :, None] * self._Pt[None, :, :, :]).reshape(A * S, A * S)
        c = np.einsum("asb,sb->as", M, r).reshape(A * S)
        X = scipy.linalg.solve(self._eye_AS - gamma * K, c, check_finite=False).reshape(A, S)
        return r + gamma * np.einsum("ast,at->sa", P, X)

    def action_values(self, policy) -> np.ndarray:
        """``W[s, u]`` (S, A) as defined above (``Q^pi`` for an MDP)."""
        return self._solve_W(self._check(policy))

    def state_observation_values(self, policy) -> np.ndarray:
        """``V[s, o]`` (S, n_policy_inputs); for an MDP only the diagonal is meaningful."""
        pi = self._check(policy)
        return self._solve_W(pi) @ pi.T

    def value(self, policy) -> float:
        """``V(pi) = sum_s start(s) sum_o Z0(s,o) V(s,o)``."""
        pi = self._check(policy)
        W = self._solve_W(pi)
        if self.reduction == "mdp":
            pi0 = pi
        elif self.reduction == "state":
            pi0 = self._O0 @ pi  # Z0 = O[0] when O ignores the action
        else:  # "state_action", or "sparse" (a model without dense views)
            pi0 = self._Z0 @ pi
        # sum_o Z0(s,o) V(s,o) = sum_u (Z0 pi)(s,u) W(s,u)
        return float(self._start @ np.einsum("su,su->s", pi0, W))


class PairEvaluator:
    """Direct sparse solve of the (state, observation)-pair equations (Hansen 1998).

    Unknowns are ``V(s,o)`` for the pairs reachable from the start distribution under
    *some* action sequence (a set closed under transitions, so the restricted system is
    exact): the initial pairs with ``start(s) Z0(s,o) > 0`` and every pair ``(s',o')``
    with ``P[u,s,s'] O[u,s',o'] > 0`` for a reachable state ``s``. The system is

        V(s,o) - gamma sum_u pi(u|o) sum_{s',o'} P[u,s,s'] O[u,s',o'] V(s',o')
            = sum_u pi(u|o) r(s,u),

    assembled in ``scipy.sparse`` from policy-independent index arrays prepared once.
    Slower than :class:`MemorylessEvaluator`; kept as the literal formulation to check it.
    """

    def __init__(self, model: TabularModel, rewards=None):
        if not model.is_pomdp:
            raise ValueError("PairEvaluator: model has no observation model O (use mdp_policy_value)")
        require_discounted(model, "PairEvaluator")
        self.model = model
        P, O = model.P, model.O
        S, _A, n_obs = model.n_states, model.n_actions, model.n_observations
        self._r = expected_reward_table(model, rewards)
        Z0 = model.initial_observation

        # States reachable from the start support under any actions.
        any_step = (P > 0).any(axis=0)  # (S, S)
        reach = model.start > 0
        while True:
            nxt = reach | any_step[reach].any(axis=0)
            if np.array_equal(nxt, reach):
                break
            reach = nxt
        # Pairs: initial ones, plus arrivals (s', o') from reachable states.
        from_reach = ((P > 0) & reach[None, :, None]).astype(np.float64)
        arrive = np.einsum("ast,ato->to", from_reach, (O > 0).astype(np.float64)) > 0
        pair_mask = arrive | ((model.start[:, None] > 0) & (Z0 > 0))
        ps, po = np.nonzero(pair_mask)
        n_pairs = ps.size
        index = -np.ones((S, n_obs), dtype=np.int64)
        index[ps, po] = np.arange(n_pairs)

        # Policy-independent transition entries e = (u, s, s', o') with P*O > 0, by s.
        T = P[:, :, :, None] * O[:, None, :, :]  # (A, S, S', O')
        eu, es, es2, eo2 = np.nonzero(T)
        coef = T[eu, es, es2, eo2]
        order = np.argsort(es, kind="stable")
        eu, es, es2, eo2, coef = eu[order], es[order], es2[order], eo2[order], coef[order]
        counts = np.bincount(es, minlength=S)
        offsets = np.concatenate(([0], np.cumsum(counts)[:-1]))
        n_e = counts[ps]
        rows = np.repeat(np.arange(n_pairs), n_e)
        first = np.repeat(np.cumsum(n_e) - n_e, n_e)
        idx = np.arange(rows.size) - first + np.repeat(offsets[ps], n_e)
        cols = index[es2[idx], eo2[idx]]
        if np.any(cols < 0):  # cannot happen: arrivals from reachable states are pairs
            raise AssertionError("PairEvaluator: successor pair outside the reachable set")
        self._rows, self._cols = rows, cols
        self._coef = model.discount * coef[idx]
        self._pol_o, self._pol_u = po[rows], eu[idx]
        self._ps, self._po = ps, po
        self._init_weight = model.start[ps] * Z0[ps, po]
        self.n_pairs = n_pairs
        self._eye = scipy.sparse.identity(n_pairs, format="csr")

    def pair_values(self, policy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(states, observations, V)`` for every reachable pair."""
        pi = check_memoryless_policy(self.model, policy)
        data = self._coef * pi[self._pol_o, self._pol_u]
        K = scipy.sparse.csr_matrix((data, (self._rows, self._cols)), shape=(self.n_pairs,) * 2)
        b = np.einsum("iu,iu->i", pi[self._po], self._r[self._ps])
        V = scipy.sparse.linalg.spsolve((self._eye - K).tocsc(), b)
        return self._ps, self._po, np.atleast_1d(V)

    def value(self, policy) -> float:
        _, _, V = self.pair_values(policy)
        return float(self._init_weight @ V)


def memoryless_policy_value(model: TabularModel, policy, rewards=None) -> float:
    """Exact value of a memoryless policy (see :class:`MemorylessEvaluator`).

    Builds the evaluator each call; for many policies on one model keep a
    :class:`MemorylessEvaluator` and call ``.value``.
    """
    return MemorylessEvaluator(model, rewards).value(policy)


def memoryless_policy_value_pairs(model: TabularModel, policy, rewards=None) -> float:
    """Same value from the direct (state, observation)-pair sparse solve."""
    return PairEvaluator(model, rewards).value(policy)


def policy_value(model: TabularModel, policy, rewards=None) -> float:
    """Scalar value of the start distribution, in the units of ``rewards`` (default:
    the original rewards): ``sum_s start(s) V^pi(s)`` for an MDP, the memoryless value
    for a POMDP. This is what learning curves report.

    Parameters
    ----------
    model : TabularModel
    policy : array_like, shape (model.n_policy_inputs, model.n_actions)
        A memoryless policy (rows: observations of a POMDP, states of an MDP).
    rewards : array_like, shape (A, S, S), optional
        Replaces ``model.R`` (e.g. ``model.scaled_rewards()``).

    Returns
    -------
    float
        ``V(pi)`` of eq. 1.
    """
    if model.is_pomdp:
        return memoryless_policy_value(model, policy, rewards)
    return float(model.start @ mdp_policy_value(model, policy, rewards))


def make_value_function(model: TabularModel, rewards=None):
    """A callable ``policy -> policy_value(model, policy, rewards)`` that prepares the
    policy-independent arrays once (a :class:`MemorylessEvaluator`), for evaluating
    every iterate of a learning curve.

    Parameters
    ----------
    model : TabularModel
    rewards : array_like, shape (A, S, S), optional
        Replaces ``model.R``.

    Returns
    -------
    callable
        ``policy (n_policy_inputs, n_actions) -> float``.
    """
    return MemorylessEvaluator(model, rewards).value
