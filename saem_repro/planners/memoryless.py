"""Model-based optimisation of memoryless policies ``pi(u | o)`` (reference values).

SAEM's Hallway runs are judged against the best *memoryless* policy, the class SAEM
searches (Section 6), not against the best run. This module computes it with the model:

* :class:`MemorylessGradient` -- the exact value ``V(pi)`` and its exact gradient
  ``dV/dpi[o, a]`` from the same linear systems as
  :class:`saem_repro.evaluation.exact.MemorylessEvaluator` (one forward and one adjoint
  solve; derivation below);
* :func:`best_stochastic_memoryless` -- gradient ascent of ``V`` on softmax parameters
  ``pi(.|o) = softmax(theta[o, :])`` from many random restarts (L-BFGS with the exact
  gradient), reporting the best value and the spread across restarts;
* :func:`best_deterministic_memoryless` -- local search over one-observation changes
  (best improvement) from many random deterministic starts.

Gradient. Write the value as ``V = d^T x`` with ``x = (I - gamma K)^{-1} c`` and
``K``, ``c`` linear in ``pi``. Then ``dV = d(d)^T x + y^T (dc + gamma dK x)`` with the
adjoint ``y = (I - gamma K)^{-T} d``.

* Observations independent of the action (``reduction = "state"``, Hallway) and MDPs:
  ``pi_S = Z pi`` (``Z = O[0]``, resp. the identity), ``x = X`` is the MDP value of
  ``pi_S``, ``V = start^T X`` and

      dV/dpi[o, a] = sum_s Z[s, o] y(s) W(s, a),   y = (I - gamma P_pi)^{-T} start,

  with ``W(s, a) = r(s, a) + gamma sum_s' P[a, s, s'] X(s')`` (``y`` is the discounted
  state occupancy).
* General POMDPs (``reduction = "state_action"``): ``X(u, s)`` solves the (A*S) system of
  the evaluator, ``(c + gamma K X)(u, s) = sum_u' M[u, s, u'] W(s, u')`` with
  ``M[u, s, u'] = sum_o O[u, s, o] pi(u'|o)``, and ``V = sum_s start(s) sum_u pi0(s, u)
  W(s, u)``, ``pi0 = Z0 pi``. Hence, with ``g(u, s') = gamma sum_s start(s) pi0(s, u)
  P[u, s, s']`` and ``y = (I - gamma K)^{-T} g``,

      dV/dpi[o, a] = sum_s start(s) Z0[s, o] W(s, a) + sum_{u, s} y(u, s) O[u, s, o] W(s, a).

A model without dense views (:attr:`TabularModel.has_dense_view`) is differentiated on its
sparse matrices by
:meth:`saem_repro.evaluation.memoryless_sparse.SparseMemorylessEvaluator.value_and_gradient`
(the same adjoint algebra on the evaluator's merged unknowns, one sparse LU of
``I - gamma K`` per evaluation, solved with it and its transpose); ``reduction`` is then
``"sparse"`` (``"mdp"`` for an MDP).

Softmax chain rule: ``dV/dtheta[o, a] = pi[o, a] (G[o, a] - sum_b pi[o, b] G[o, b])``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from saem_repro.errors import check_int
from saem_repro.evaluation.mdp_value import expected_reward_table
from saem_repro.evaluation.memoryless_sparse import SparseMemorylessEvaluator
from saem_repro.evaluation.memoryless_value import MemorylessEvaluator
from saem_repro.models.tabular import TabularModel, require_discounted
from saem_repro.policies.tabular import check_memoryless_policy

__all__ = [
    "MemorylessGradient",
    "softmax_policy",
    "StochasticSearch",
    "best_stochastic_memoryless",
    "DeterministicSearch",
    "best_deterministic_memoryless",
]


def softmax_policy(theta: np.ndarray) -> np.ndarray:
    """Row-wise softmax ``pi[o, a] = exp(theta[o, a]) / sum_b exp(theta[o, b])``, shape of ``theta``."""
    z = np.exp(theta - theta.max(axis=1, keepdims=True))
    return z / z.sum(axis=1, keepdims=True)


class MemorylessGradient:
    """Exact value and gradient of a memoryless policy (module docstring for the algebra).

    ``reduction`` is chosen as in :class:`MemorylessEvaluator` (``"mdp"``, ``"state"`` or
    ``"state_action"``); ``rewards`` optionally replaces ``model.R``. Policies have shape
    ``(model.n_policy_inputs, model.n_actions)``. ``solver`` (``"auto"``, ``"dense"``,
    ``"direct"``, ``"iterative"``) is the sparse path's linear solver
    (:class:`SparseMemorylessEvaluator`); a model with dense views uses dense LU.
    """

    def __init__(self, model: TabularModel, rewards=None, solver: str = "auto"):
        self.model = model
        self.gamma = model.discount
        self._r = expected_reward_table(model, rewards)  # (S, A)
        self._sparse = None
        if not model.has_dense_view:
            require_discounted(model, "the memoryless gradient")
            self.reduction = "sparse" if model.is_pomdp else "mdp"
            self._sparse = SparseMemorylessEvaluator.from_model(model, self._r, solver)
            return
        self.reduction = MemorylessEvaluator(model, rewards).reduction
        self._P = np.array(model.P)  # (A, S, S)
        self._start = np.array(model.start)
        S, A = model.n_states, model.n_actions
        if self.reduction == "mdp":
            self._Z = np.eye(S)
        elif self.reduction == "state":
            self._Z = np.array(model.O[0])  # (S, Obs)
        else:
            self._O = np.array(model.O)  # (A, S, Obs)
            self._Z0 = np.array(model.initial_observation)  # (S, Obs)
            self._Pt = np.ascontiguousarray(self._P.transpose(1, 0, 2))  # (S, A', S'')
            self._eye_AS = np.eye(A * S)
        self._eye_S = np.eye(S)

    def value_and_gradient(self, policy) -> tuple[float, np.ndarray]:
        """``(V(pi), dV/dpi)``; the gradient has the policy's shape ``(inputs, actions)``."""
        return self._value_and_gradient(check_memoryless_policy(self.model, policy))

    def _value_unchecked(self, pi: np.ndarray) -> float:
        # V as a function of the table off the simplex too (finite-difference tests).
        return self._value_and_gradient(np.asarray(pi, dtype=np.float64))[0]

    def _value_and_gradient(self, pi: np.ndarray) -> tuple[float, np.ndarray]:
        if self._sparse is not None:
            return self._sparse.table_value_and_gradient(pi)
        gamma, P, r = self.gamma, self._P, self._r
        S, A = self.model.n_states, self.model.n_actions
        if self.reduction in ("mdp", "state"):
            pi_s = self._Z @ pi  # (S, A)
            lhs = self._eye_S - gamma * np.einsum("sa,ast->st", pi_s, P)
            lu = scipy.linalg.lu_factor(lhs, check_finite=False)
            X = scipy.linalg.lu_solve(lu, np.einsum("sa,sa->s", pi_s, r), check_finite=False)
            y = scipy.linalg.lu_solve(lu, self._start, trans=1, check_finite=False)
            W = r + gamma * (P @ X).T  # (S, A)
            return float(self._start @ X), self._Z.T @ (y[:, None] * W)
        O = self._O
        M = np.einsum("uso,ob->usb", O, pi)  # M[u, s, u']
        K = (M[:, :, :, None] * self._Pt[None, :, :, :]).reshape(A * S, A * S)
        c = np.einsum("usb,sb->us", M, r).reshape(A * S)
        lu = scipy.linalg.lu_factor(self._eye_AS - gamma * K, check_finite=False)
        X = scipy.linalg.lu_solve(lu, c, check_finite=False).reshape(A, S)
        W = r + gamma * np.einsum("ast,at->sa", P, X)  # (S, A)
        pi0 = self._Z0 @ pi  # (S, A)
        value = float(self._start @ np.einsum("su,su->s", pi0, W))
        g = gamma * np.einsum("s,su,ust->ut", self._start, pi0, P).reshape(A * S)
        y = scipy.linalg.lu_solve(lu, g, trans=1, check_finite=False).reshape(A, S)
        direct = (self._start[:, None] * self._Z0).T @ W  # (Obs, A)
        through = np.einsum("us,uso->so", y, O).T @ W  # sum_{u,s} y(u,s) O[u,s,o] W(s,a)
        return value, direct + through

    def value(self, policy) -> float:
        """``V(pi)`` (same number as :class:`MemorylessEvaluator` up to rounding)."""
        return self.value_and_gradient(policy)[0]

    def softmax_value_and_gradient(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        """``(V(softmax(theta)), dV/dtheta)``, both for ``theta`` of the policy's shape."""
        pi = softmax_policy(theta)
        v, G = self.value_and_gradient(pi)
        return v, pi * (G - np.sum(pi * G, axis=1, keepdims=True))


@dataclass(frozen=True)
class StochasticSearch:
    """Outcome of :func:`best_stochastic_memoryless`: ``values`` per restart, the best policy."""

    values: np.ndarray
    policy: np.ndarray
    n_restarts: int

    @property
    def best(self) -> float:
        return float(self.values.max())

    @property
    def median(self) -> float:
        return float(np.median(self.values))


def best_stochastic_memoryless(
    model: TabularModel,
    n_restarts: int = 40,
    seed: int = 0,
    scale: float = 1.0,
    max_iter: int = 2000,
    rewards=None,
    solver: str = "auto",
) -> StochasticSearch:
    """Best stochastic memoryless policy by exact-gradient ascent from random restarts.

    Each restart draws ``theta ~ N(0, scale^2)`` (shape ``(inputs, actions)``) from
    ``SeedSequence([seed, restart])`` and maximises ``V(softmax(theta))`` with L-BFGS
    (``scipy.optimize.minimize``) on the exact gradient of :class:`MemorylessGradient`.
    The optimum may lie on the boundary of the simplex (``theta`` then grows without
    bound); L-BFGS stops on its gradient tolerance with the value within rounding of the
    supremum along that path. Returns every restart's final value (exact, re-evaluated).
    ``solver`` is the sparse path's linear solver (:class:`MemorylessGradient`).
    """
    n_restarts = check_int("n_restarts", n_restarts, low=1)
    grad = MemorylessGradient(model, rewards, solver)
    shape = (model.n_policy_inputs, model.n_actions)

    def objective(flat):
        v, g = grad.softmax_value_and_gradient(flat.reshape(shape))
        return -v, -g.ravel()

    values = np.empty(n_restarts)
    best_policy = None
    for i in range(n_restarts):
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), i]))
        theta0 = scale * rng.standard_normal(shape)
        res = scipy.optimize.minimize(
            objective,
            theta0.ravel(),
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": max_iter, "gtol": 1e-10},
        )
        pi = softmax_policy(res.x.reshape(shape))
        values[i] = grad.value(pi)
        if best_policy is None or values[i] > values[:i].max():
            best_policy = pi
    return StochasticSearch(values=values, policy=best_policy, n_restarts=n_restarts)


@dataclass(frozen=True)
class DeterministicSearch:
    """Outcome of :func:`best_deterministic_memoryless`: local optima per start, the best one."""

    values: np.ndarray
    actions: np.ndarray  # (inputs,) best action per observation

    @property
    def best(self) -> float:
        return float(self.values.max())

    def policy(self, n_actions: int) -> np.ndarray:
        pol = np.zeros((self.actions.size, n_actions))
        pol[np.arange(self.actions.size), self.actions] = 1.0
        return pol


def best_deterministic_memoryless(
    model: TabularModel, n_starts: int = 100, seed: int = 0, rewards=None
) -> DeterministicSearch:
    """Best deterministic memoryless policy by local search over one-observation changes.

    From each of ``n_starts`` uniformly random deterministic policies (stream
    ``SeedSequence([seed, start])``), repeatedly move to the best policy that differs in
    the action of one observation while that improves the exact value by more than a
    relative 1e-12, i.e. until the policy is a local optimum of this neighbourhood.
    Returns each start's local optimum value and the best policy found.
    """
    n_starts = check_int("n_starts", n_starts, low=1)
    value_of = MemorylessEvaluator(model, rewards).value
    n_in, n_act = model.n_policy_inputs, model.n_actions
    eye = np.eye(n_act)
    values = np.empty(n_starts)
    best_actions = None
    for i in range(n_starts):
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), i]))
        actions = rng.integers(n_act, size=n_in)
        current = value_of(eye[actions])
        while True:
            best_move, best_value = None, current
            for o in range(n_in):
                for a in range(n_act):
                    if a == actions[o]:
                        continue
                    trial = actions.copy()
                    trial[o] = a
                    v = value_of(eye[trial])
                    if v > best_value + 1e-12 * max(1.0, abs(best_value)):
                        best_move, best_value = (o, a), v
            if best_move is None:
                break
            actions[best_move[0]] = best_move[1]
            current = best_value
        values[i] = current
        if best_actions is None or current > values[:i].max():
            best_actions = actions.copy()
    return DeterministicSearch(values=values, actions=best_actions)
