"""Exact value of state-conditioned policies in an MDP ("standard MDP policy evaluation",
Section 6 of the paper) and the expected immediate-reward table every exact evaluator uses.

Value (eq. 1): ``V(pi) = E[sum_t gamma^t r_t; pi]`` with ``r_t = r(x_t, u_t)``, the
expected immediate reward ``r[s, a] = sum_s2 P[a, s, s2] R[a, s, s2]``
(:func:`expected_reward_table`). An optional ``rewards`` array of the shape of ``model.R``
replaces ``model.R`` (e.g. ``model.scaled_rewards()`` for the likelihood in [0, 1]).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from saem_repro.errors import ModelError
from saem_repro.models.tabular import TabularModel, check_rewards, require_discounted
from saem_repro.policies.tabular import check_state_policy

__all__ = ["expected_reward_table", "mdp_solve", "mdp_policy_value", "mdp_policy_q"]


def expected_reward_table(model: TabularModel, rewards=None) -> np.ndarray:
    """``r[s, a] = sum_s2 P[a, s, s2] R[a, s, s2]`` for ``rewards`` (default ``model.R``).

    ``rewards`` is either an (A, S, S) array like ``model.R`` (models with dense views) or
    one reward per non-zero of ``model.transitions``, shape (nnz,), like
    ``model.scaled_transition_rewards()`` (any model).
    """
    if rewards is None:
        return np.array(model.r)
    if np.ndim(rewards) == 1:
        return _sparse_reward_table(model, rewards)
    if not model.has_dense_view:
        raise ModelError(
            f"rewards: replacing the rewards of a model without dense views ({model.n_states} states) "
            "is not supported; its own rewards (rewards=None) are"
        )
    return np.einsum("ast,ast->sa", model.P, check_rewards(model, rewards))


def _sparse_reward_table(model: TabularModel, rewards) -> np.ndarray:
    """:func:`expected_reward_table` for rewards aligned with ``model.transitions.data`` (nnz,)."""
    t = model.transitions
    vals = np.asarray(rewards, dtype=np.float64)
    if vals.shape != (t.nnz,):
        raise ModelError(f"rewards: expected one per transition non-zero, shape ({t.nnz},), got {vals.shape}")
    if not np.all(np.isfinite(vals)):
        raise ModelError("rewards: contains non-finite values")
    A, S = model.n_actions, model.n_states
    rows = np.repeat(np.arange(A * S), np.diff(t.indptr))
    return np.bincount(rows, weights=t.data * vals, minlength=A * S).reshape(A, S).T.copy()


def mdp_solve(P: np.ndarray, r: np.ndarray, gamma: float, policy: np.ndarray) -> np.ndarray:
    """Solve ``(I - gamma P_pi) V = r_pi`` (dense).

    Parameters
    ----------
    P : numpy.ndarray, shape (A, S, S)
    r : numpy.ndarray, shape (S, A)
        Expected immediate rewards ``r[s, a]``.
    gamma : float
    policy : numpy.ndarray, shape (S, A)
        A validated state-conditioned policy.

    Returns
    -------
    numpy.ndarray, shape (S,)
    """
    # P_pi[s, s2] = sum_a pi(a|s) P[a, s, s2];  r_pi[s] = sum_a pi(a|s) r[s, a]
    P_pi = np.einsum("sa,ast->st", policy, P)
    r_pi = np.einsum("sa,sa->s", policy, r)
    n = P_pi.shape[0]
    return np.linalg.solve(np.eye(n) - gamma * P_pi, r_pi)


def mdp_policy_value(model: TabularModel, policy, rewards=None) -> np.ndarray:
    """``V^pi`` (shape (S,)) of a state-conditioned policy by solving
    ``(I - gamma P_pi) V = r_pi`` (the Bellman equation of eq. 1).

    For a POMDP model this evaluates the underlying fully observable MDP (the policy
    sees the state), which gives e.g. an upper bound for memoryless policies.
    """
    require_discounted(model, "infinite-horizon MDP policy evaluation")
    pi = check_state_policy(model, policy)
    if not model.has_dense_view:
        return mdp_solve_sparse(
            model.transition_blocks(), expected_reward_table(model, rewards), model.discount, pi
        )
    return mdp_solve(model.P, expected_reward_table(model, rewards), model.discount, pi)


def mdp_solve_sparse(P_blocks, r: np.ndarray, gamma: float, policy: np.ndarray) -> np.ndarray:
    """:func:`mdp_solve` on the sparse blocks ``P[a]`` (SuperLU; no dense ``(S, S)`` array).

    Parameters
    ----------
    P_blocks : sequence of A scipy.sparse arrays, shape (S, S)
    r : numpy.ndarray, shape (S, A)
    gamma : float
    policy : numpy.ndarray, shape (S, A)

    Returns
    -------
    numpy.ndarray, shape (S,)
    """
    S = r.shape[0]
    P_pi = sum(scipy.sparse.diags_array(policy[:, a]) @ P_blocks[a] for a in range(len(P_blocks)))
    r_pi = np.einsum("sa,sa->s", policy, r)
    system = (scipy.sparse.eye_array(S, format="csc") - gamma * P_pi).tocsc()
    return scipy.sparse.linalg.spsolve(system, r_pi)


def mdp_policy_q(model: TabularModel, policy, rewards=None) -> np.ndarray:
    """``Q^pi[s, a] = r[s, a] + gamma sum_s2 P[a, s, s2] V^pi[s2]``, shape (S, A)."""
    r = expected_reward_table(model, rewards)
    V = mdp_policy_value(model, policy, rewards)
    return r + model.discount * np.einsum("ast,t->sa", model.P, V)
