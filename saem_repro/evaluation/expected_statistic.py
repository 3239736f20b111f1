"""Exact expectation of the SAEM statistic ``S`` (eq. 38) under a known model.

The kernels estimate ``S`` by sampling; this module computes ``E[S]`` by propagating
occupancies: an exact, model-based evaluation like :mod:`saem_repro.evaluation.exact`. It
is the E-step of exact ("expected") EM, the ``m -> infinity`` limit of SAEM
(:func:`saem_repro.analysis.beyond.exact_em`), and the exact mean the kernels' Monte Carlo
tests compare against. Since
the length ``T`` is drawn before, and independently of, the trajectory, the prefix up to
``t`` has the same law for every ``T >= t``, hence for every variant

    E[S[x, u]] = sum_t coef_t e_t[x, u],   e_t[x, u] = E[r_t c_t^{xu}]

with

* ``"infinite"`` (eqs. 30-31, 38): ``coef_t = b(t) A_t``, ``b(t) = (gamma/delta)^t`` and
  ``A_t = sum_{T >= t} a(T) / (T + 1)``, ``a(T) = (1 - delta) delta^T``;
* ``"finite"`` (eqs. 33-34): ``coef_t = 1/(H + 1)`` for ``t <= H``;
* ``"terminal"`` (eqs. 15-16): ``coef_t = (1 - gamma) gamma^t`` (``e_T`` then is the
  final reward times the whole-trajectory count).

``e_t`` is obtained by a forward recursion over the joint law of ``(s_t, o_t)`` (``o`` is
the policy input: the observation of a POMDP, the state itself for an MDP) and a
*marker* tensor ``M_t[s, o, x, u] = E[#{k < t: (x_k, u_k) = (x, u)}; s_t = s, o_t = o]``.

Truncation. The infinite-length sums are cut at ``t_max``. Because ``0 <= r_t <= 1`` and
``c_t^{xu} <= t + 1``, the neglected part of every entry is at most
``sum_{t > t_max} coef_t (t + 1)``. For ``"infinite"``, ``A_t <= delta^t / (t + 1)`` gives
``coef_t (t + 1) <= gamma^t`` and the bound ``gamma^(t_max+1) / (1 - gamma)``; for
``"terminal"`` the bound is ``gamma^n (n + 1 + gamma / (1 - gamma))`` with
``n = t_max + 1``; ``"finite"`` is exact. ``t_max`` is the smallest value whose bound is
``<= tol``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse

from saem_repro.errors import ModelError
from saem_repro.models import sparse
from saem_repro.models.sparse import dense_bytes, format_bytes
from saem_repro.models.tabular import TabularModel


@dataclass(frozen=True)
class ExpectedStatistic:
    """``S`` = E[statistic] (shape ``(n_inputs, n_actions)``), ``truncation_bound`` (an
    upper bound on ``|S_exact - S|`` for every entry) and the last time step ``t_max``."""

    S: np.ndarray
    truncation_bound: float
    t_max: int


def _terminal_tail(gamma: float, n: int) -> float:
    """``sum_{t >= n} (1 - gamma) gamma^t (t + 1) = gamma^n (n + 1 + gamma / (1 - gamma))``."""
    return gamma**n * (n + 1 + gamma / (1.0 - gamma))


def _coefficients(variant: str, gamma: float, delta: float, horizon: int | None, tol: float):
    if variant == "finite":
        return np.full(horizon + 1, 1.0 / (horizon + 1)), 0.0
    if variant == "terminal":
        t_max = 0
        while _terminal_tail(gamma, t_max + 1) > tol:
            t_max += 1
        t = np.arange(t_max + 1)
        return (1.0 - gamma) * gamma**t, _terminal_tail(gamma, t_max + 1)
    if variant != "infinite":
        raise ValueError(f"variant: unknown {variant!r}")
    # gamma^(t_max+1) / (1 - gamma) <= tol
    t_max = max(0, math.ceil(math.log(tol * (1.0 - gamma)) / math.log(gamma)) - 1)
    bound = gamma ** (t_max + 1) / (1.0 - gamma)
    # A_t by backward summation from far enough that the omitted tail of a(T)/(T+1) is
    # below 1e-17 relative to A_t (omitted/A_t <= delta^(T_hi - t)).
    t_hi = t_max + math.ceil(math.log(1e-17) / math.log(delta)) + 1
    T = np.arange(t_hi + 1)
    terms = (1.0 - delta) * delta**T / (T + 1)
    A = np.cumsum(terms[::-1])[::-1][: t_max + 1]
    t = np.arange(t_max + 1)
    return (gamma / delta) ** t * A, bound


def expected_statistic(
    model: TabularModel,
    policy: np.ndarray,
    variant: str = "infinite",
    delta: float | None = None,
    horizon: int | None = None,
    tol: float = 1e-10,
) -> ExpectedStatistic:
    """Exact ``E[S]`` for ``policy`` (module docstring), truncated with error ``<= tol``.

    Parameters mirror :class:`saem_repro.sampling.sampler.SaemSampler` (``delta`` defaults to the
    model's discount; ``horizon`` is required for ``"finite"``). Each time step costs
    ``O(n_states * n_inputs * A * (n_states + n_inputs + A))`` dense operations (well
    under a millisecond for Hallway, whose ``t_max`` is about 500 at ``tol = 1e-10``); a
    model without dense views takes the sparse blocks, ``O(nnz(P) * n_inputs * A)`` per
    step for the transition. The marker tensor ``(S, n_inputs, n_inputs * A)`` is
    intrinsically dense (for an MDP ``n_inputs = S``); beyond
    :data:`~saem_repro.models.sparse.DENSE_VIEW_MAX_BYTES` the function stops with a
    one-line :class:`~saem_repro.errors.ModelError`.
    """
    gamma = float(model.discount)
    delta = gamma if delta is None else float(delta)
    if variant == "infinite" and not gamma <= delta < 1.0:
        raise ValueError(f"delta: {delta!r} must satisfy gamma <= delta < 1 (gamma = {gamma!r})")
    if variant == "finite" and (horizon is None or horizon <= 0):
        raise ValueError("horizon: variant 'finite' requires a horizon H > 0")
    coef, bound = _coefficients(variant, gamma, delta, horizon, tol)

    pi = np.asarray(policy, dtype=np.float64)
    nS, A = model.n_states, model.n_actions
    nI = model.n_policy_inputs
    if pi.shape != (nI, A):
        raise ValueError(f"policy: expected shape {(nI, A)}, got {pi.shape}")
    IA = nI * A
    # The marker tensor and its two intermediates are (S, n_inputs, n_inputs * A) each.
    need = dense_bytes(nS, nI, IA)
    if need > sparse.DENSE_VIEW_MAX_BYTES:
        raise ModelError(
            f"expected_statistic: the marker tensor (states, inputs, inputs*actions) = {(nS, nI, IA)} "
            f"needs {format_bytes(need)} (limit {format_bytes(sparse.DENSE_VIEW_MAX_BYTES)}); "
            "the exact E-step is intrinsically dense in it"
        )
    Z0 = model.initial_observation if model.is_pomdp else np.eye(nS)
    step = _DenseStep(model) if model.has_dense_view else _SparseStep(model)
    r01 = step.r01  # (S, A): expected r_t given (s_t, u_t)

    alpha = model.start[:, None] * Z0  # (S, O): law of (s_t, o_t)
    M = np.zeros((nS, nI, IA))  # marker tensor, (x, u) flattened
    W = r01 @ pi.T  # W[s, o] = sum_v pi[o, v] r01[s, v]
    S_exp = np.zeros(IA)
    for t in range(len(coef)):
        J = alpha[:, :, None] * pi[None, :, :]  # (S, O, A): law of (s_t, o_t, u_t)
        # e_t: visits before t (marker) plus the visit at t itself, times r_t.
        e_t = np.einsum("soj,so->j", M, W) + (J * r01[:, None, :]).sum(axis=0).reshape(IA)
        S_exp += coef[t] * e_t
        # Marker after choosing u_t: N[s, v, (x, u)], including the visit at t.
        N = np.matmul(pi.T[None, :, :], M)  # (S, A, IA)
        Nv = N.reshape(nS, A, nI, A)
        for v in range(A):
            Nv[:, v, :, v] += J[:, :, v]
        M, alpha = step(N, J.sum(axis=1))
    return ExpectedStatistic(S=S_exp.reshape(nI, A), truncation_bound=float(bound), t_max=len(coef) - 1)


class _DenseStep:
    """One transition of the recursion on the dense views ``P`` (A, S, S) and ``O``."""

    def __init__(self, model: TabularModel) -> None:
        nS, A = model.n_states, model.n_actions
        P = model.P
        O = model.O if model.is_pomdp else np.broadcast_to(np.eye(nS), (A, nS, nS))
        self.r01 = np.einsum("ast,ast->sa", P, model.scaled_rewards())
        self._P_T = P.transpose(0, 2, 1)  # (A, S', S)
        self._O_T = O.transpose(1, 2, 0)  # (S', O, A)

    def __call__(self, N: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(M_{t+1}, alpha_{t+1})`` from the marker ``N`` (S, A, IA) after ``u_t`` and the
        law ``q[s, v]`` (S, A) of ``(s_t, u_t)``."""
        # s_{t+1} ~ P[v, s, :], then o_{t+1} ~ O[v, s_{t+1}, :].
        N2 = np.matmul(self._P_T, N.transpose(1, 0, 2))  # (A, S', IA)
        M = np.matmul(self._O_T, N2.transpose(1, 0, 2))  # (S', O, IA)
        mass = np.matmul(self._P_T, q.T[:, :, None])[:, :, 0]  # (A, S'): law of (u_t, s_{t+1})
        return M, np.einsum("tov,vt->to", self._O_T, mass)


class _SparseStep:
    """:class:`_DenseStep` on the sparse blocks ``P[v]`` and ``O[v]`` (models without dense views).

    ``M_{t+1}[s', o, :] = sum_v O[v, s', o] (P[v]^T N[:, v, :])[s', :]``: ``A`` sparse
    products of ``nnz(P[v]) * IA`` operations each and ``nnz(O[v]) * IA`` for the
    observation, no ``(A, S, S)`` array.
    """

    def __init__(self, model: TabularModel) -> None:
        nS, A = model.n_states, model.n_actions
        t = model.transitions
        rewarded = scipy.sparse.csr_array(
            (t.data * model.scaled_transition_rewards(), t.indices, t.indptr), shape=t.shape
        )
        self.r01 = np.asarray(rewarded.sum(axis=1)).reshape(A, nS).T
        self._P_T = [p.T.tocsr() for p in model.transition_blocks()]
        blocks = model.observation_blocks()
        # O[v]'s non-zeros (flat index s' * n_inputs + o, state s', value): the update
        # touches nnz(O[v]) rows of the marker tensor, not S * n_inputs
        self._O = None
        if blocks is not None:
            self._O = []
            for b in blocks:
                rows = np.repeat(np.arange(nS), np.diff(b.indptr))
                self._O.append((rows * b.shape[1] + b.indices, rows, b.data))

    def __call__(self, N: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`_DenseStep.__call__`."""
        nS, A, IA = N.shape
        nI = IA // A
        M, alpha, diag = np.zeros((nS, nI, IA)), np.zeros((nS, nI)), np.arange(nS)
        for v, p_t in enumerate(self._P_T):
            N2 = p_t @ N[:, v, :]  # (S', IA)
            mass = p_t @ q[:, v]  # (S',)
            if self._O is None:  # an MDP observes the state: o_{t+1} = s_{t+1}
                M[diag, diag, :] += N2
                alpha[diag, diag] += mass
            else:
                flat, rows, val = self._O[v]  # (s', o) pairs are distinct within O[v]
                M.reshape(nS * nI, IA)[flat] += val[:, None] * N2[rows]
                alpha.reshape(-1)[flat] += val * mass[rows]
        return M, alpha
