"""Exact finite-horizon reward expectations ``E[r_t; pi]`` and the finite-horizon value
``V_H(pi) = sum_{t=0}^{H} E[r_t; pi]`` (eq. 32), by forward propagation of the state (MDP)
or (state, observation) (POMDP) distribution -- no linear solve, which makes
:func:`expected_rewards` an independent check on the infinite-horizon evaluators (the
Theorem 1 checks use it).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse

from saem_repro.evaluation.mdp_value import expected_reward_table
from saem_repro.models import sparse
from saem_repro.models.sparse import dense_bytes
from saem_repro.models.tabular import TabularModel
from saem_repro.policies.tabular import check_memoryless_policy, check_state_policy

__all__ = ["expected_rewards", "FiniteHorizonEvaluator", "finite_horizon_value"]


def expected_rewards(model: TabularModel, policy, horizon: int, rewards=None) -> np.ndarray:
    """``E[r_t; pi]`` for ``t = 0..horizon`` (shape ``(horizon + 1,)``).

    Forward propagation of the state distribution ``d_t(s)`` (MDP, policy on states) or
    of the joint ``d_t(s, o)`` (POMDP, memoryless policy on observations), starting from
    ``d_0(s, o) = start(s) Z0(s, o)``:

        E[r_t] = sum_{s,o} d_t(s,o) sum_u pi(u|o) r(s,u),
        d_{t+1}(s',o') = sum_{s,o,u} d_t(s,o) pi(u|o) P[u,s,s'] O[u,s',o'].

    These are the terms ``E[r_t; pi]`` of eqs. (8) and (22). Independent of the linear
    solves of the infinite-horizon evaluators, which makes it a check on them.
    """
    horizon = int(horizon)
    if horizon < 0:
        raise ValueError(f"horizon: must be >= 0, got {horizon}")
    if not model.has_dense_view:
        # the same propagation on the sparse blocks P[u]
        return FiniteHorizonEvaluator(model, horizon, rewards).expected_rewards(policy)
    r = expected_reward_table(model, rewards)
    P = model.P
    out = np.empty(horizon + 1)
    if not model.is_pomdp:
        pi = check_state_policy(model, policy)
        P_pi = np.einsum("sa,ast->st", pi, P)
        r_pi = np.einsum("sa,sa->s", pi, r)
        d = np.array(model.start)
        for t in range(horizon + 1):
            out[t] = d @ r_pi
            d = d @ P_pi
        return out
    pi = check_memoryless_policy(model, policy)
    O = model.O
    d = model.start[:, None] * model.initial_observation  # (S, Obs)
    for t in range(horizon + 1):
        q = d @ pi  # q(s,u) = P(x_t = s, u_t = u)
        out[t] = np.einsum("su,su->", q, r)
        arrive = np.einsum("su,ust->ut", q, P)  # P(u_t = u, x_{t+1} = s')
        d = np.einsum("ut,uto->to", arrive, O)
    return out


class FiniteHorizonEvaluator:
    """Exact finite-horizon value ``V_H(pi) = sum_{t=0}^{H} E[r_t; pi]`` (eq. 32).

    This is the objective of the finite-horizon SAEM variant (Section 5.1): its kernel
    weights ``w_t = r_t`` carry no discount, so ``V_H`` does not use ``model.discount``
    and is defined for any discount in [0, 1], including undiscounted (``gamma = 1``)
    models. ``E[r_t; pi]`` is computed by the forward propagation of
    :func:`expected_rewards` (``d_{t+1}(s',o') = sum_{s,u} (d_t pi)(s,u) P[u,s,s']
    O[u,s',o']``) with ``P[u]`` as ``scipy.sparse`` CSR matrices prepared once, so one
    evaluation costs ``O(H (A nnz(P) + A S N))``.

    Parameters
    ----------
    model : TabularModel
    horizon : int
        ``H >= 0``; ``H + 1`` rewards ``r_0 .. r_H`` are summed.
    rewards : array (A, S, S) or (nnz,), optional
        Replaces ``model.R`` (default: original units); see
        :func:`~saem_repro.evaluation.mdp_value.expected_reward_table`.
    """

    def __init__(self, model: TabularModel, horizon: int, rewards=None) -> None:
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 0:
            raise ValueError(f"horizon: expected an integer >= 0, got {horizon!r}")
        self.model = model
        self.horizon = int(horizon)
        self._r = expected_reward_table(model, rewards)  # (S, A)
        self._P = [scipy.sparse.csr_matrix(block) for block in model.transition_blocks()]
        # O[u] (S, N) as dense rows (CSR beyond the view limit): no (A, S, N) view needed
        blocks = model.observation_blocks()
        small = blocks is not None and dense_bytes(model.n_actions, model.n_states, model.n_observations) <= (
            sparse.DENSE_VIEW_MAX_BYTES
        )
        self._O = None if blocks is None else [b.toarray() if small else b for b in blocks]

    def expected_rewards(self, policy) -> np.ndarray:
        """``E[r_t; pi]`` for ``t = 0..H``, shape ``(H + 1,)``."""
        model, r, H = self.model, self._r, self.horizon
        out = np.empty(H + 1)
        if self._O is None:
            pi = check_state_policy(model, policy)
            d = np.array(model.start)
            for t in range(H + 1):
                q = d[:, None] * pi  # q(s,u) = P(x_t = s, u_t = u)
                out[t] = np.einsum("su,su->", q, r)
                d = sum(self._P[u].T @ q[:, u] for u in range(model.n_actions))
            return out
        pi = check_memoryless_policy(model, policy)
        d = model.start[:, None] * model.initial_observation  # (S, N)
        for t in range(H + 1):
            q = d @ pi
            out[t] = np.einsum("su,su->", q, r)
            # d(s',o') = sum_u (q[:, u] P[u])(s') O[u, s', o']
            d = sum(_scale_rows(self._O[u], self._P[u].T @ q[:, u]) for u in range(model.n_actions))
        return out

    def value(self, policy) -> float:
        """``V_H(pi) = sum_{t=0}^{H} E[r_t; pi]``."""
        return float(self.expected_rewards(policy).sum())


def _scale_rows(O_u, v: np.ndarray) -> np.ndarray:
    """``v[:, None] * O_u`` as a dense (S, N) array, for a dense or CSR ``O_u``."""
    if scipy.sparse.issparse(O_u):
        return O_u.multiply(v[:, None]).toarray()
    return v[:, None] * O_u


def finite_horizon_value(model: TabularModel, policy, horizon: int, rewards=None) -> float:
    """``sum_{t=0}^{H} E[r_t; pi]`` (see :class:`FiniteHorizonEvaluator`)."""
    return FiniteHorizonEvaluator(model, horizon, rewards).value(policy)
