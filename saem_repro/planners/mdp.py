"""Model-based solution of the fully observable MDP: ``V*`` and an optimal policy.

For a POMDP model these solve the underlying MDP (the agent sees the state), an upper
bound on what any memoryless policy reaches. Used for the chain's reference ``V*``
(Fig. 1, the claims) and Hallway's fully observable optimum (the summary).
"""

from __future__ import annotations

import numpy as np

from saem_repro.errors import ArgumentError
from saem_repro.evaluation.mdp_value import expected_reward_table, mdp_solve
from saem_repro.models.tabular import TabularModel, require_discounted

__all__ = ["optimal_mdp"]


def _one_hot(actions: np.ndarray, n_actions: int) -> np.ndarray:
    pol = np.zeros((actions.size, n_actions))
    pol[np.arange(actions.size), actions] = 1.0
    return pol


def optimal_mdp(
    model: TabularModel,
    method: str = "policy_iteration",
    rewards=None,
    tol: float = 1e-10,
    max_iter: int = 100_000,
) -> tuple[np.ndarray, np.ndarray]:
    """Optimal value ``V*`` (S,) and a deterministic optimal policy (S, A) of the MDP.

    ``policy_iteration`` (default, exact): evaluate by a linear solve, improve greedily;
    an action is replaced only if another one is better by more than a relative
    ``1e-12`` (so ties cannot make the iteration cycle), and it stops when the policy is
    stable -- then ``V`` satisfies the Bellman optimality equation up to solver rounding.

    ``value_iteration``: iterate ``V <- max_a Q`` from ``V = 0`` until
    ``||V_{k+1} - V_k||_inf < tol (1 - gamma) / (2 gamma)``; the greedy policy is then
    ``tol``-optimal (Puterman 1994, Thm 6.3.1). The returned value is the *exact* value
    of that greedy policy (one linear solve), hence within ``tol`` of ``V*``.

    For a POMDP model this solves the underlying fully observable MDP.

    Parameters
    ----------
    model : TabularModel
        Needs ``gamma < 1``.
    method : {"policy_iteration", "value_iteration"}
    rewards : array_like, shape (A, S, S), optional
        Replaces ``model.R``.
    tol : float
        Target accuracy of ``value_iteration``.
    max_iter : int
        Iteration limit of either method.

    Returns
    -------
    V : numpy.ndarray, shape (S,)
        ``V*`` (the exact value of the returned policy).
    policy : numpy.ndarray, shape (S, A)
        A deterministic optimal policy (one-hot rows).
    """
    require_discounted(model, "optimal_mdp")
    gamma = model.discount
    P = model.P
    r = expected_reward_table(model, rewards)
    S, A = model.n_states, model.n_actions
    if method == "policy_iteration":
        actions = np.argmax(r, axis=1)
        for _ in range(max_iter):
            V = mdp_solve(P, r, gamma, _one_hot(actions, A))
            Q = r + gamma * np.einsum("ast,t->sa", P, V)
            best = np.argmax(Q, axis=1)
            q_cur = Q[np.arange(S), actions]
            q_best = Q[np.arange(S), best]
            tie = 1e-12 * max(1.0, float(np.max(np.abs(Q))))
            improve = q_best > q_cur + tie
            if not improve.any():
                return V, _one_hot(actions, A)
            actions = np.where(improve, best, actions)
        raise RuntimeError(f"optimal_mdp: policy iteration did not converge in {max_iter} iterations")
    if method == "value_iteration":
        if not tol > 0:
            raise ArgumentError(f"tol: must be positive, got {tol!r}")
        threshold = tol * (1.0 - gamma) / (2.0 * gamma)
        V = np.zeros(S)
        for _ in range(max_iter):
            V_new = np.max(r + gamma * np.einsum("ast,t->sa", P, V), axis=1)
            done = np.max(np.abs(V_new - V)) < threshold
            V = V_new
            if done:
                actions = np.argmax(r + gamma * np.einsum("ast,t->sa", P, V), axis=1)
                pol = _one_hot(actions, A)
                return mdp_solve(P, r, gamma, pol), pol
        raise RuntimeError(f"optimal_mdp: value iteration did not reach tol={tol:g} in {max_iter} iterations")
    raise ArgumentError(f"method: expected 'policy_iteration' or 'value_iteration', got {method!r}")
