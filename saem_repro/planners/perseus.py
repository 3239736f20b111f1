"""Perseus (Spaan & Vlassis 2005) with point-based policy iteration, for any tabular POMDP.

A model-based reference for the memoryless policies SAEM learns: the value a planner with
the model and full belief tracking reaches on the same problem, in the same units.

Value convention (the project's, eq. 1)
---------------------------------------
``V = E[sum_{t>=0} gamma^t R[u_t, x_t, x_{t+1}]]`` in the model's *original* reward units
(:class:`~saem_repro.models.tabular.TabularModel` scales rewards into [0, 1] only for the
SAEM likelihood; values are reported unscaled everywhere), ``x_0 ~ start``. Two starts:

* ``"o0"`` -- the project's: a first observation ``o_0 ~ Z0[x_0, :]``
  (``model.initial_observation``) arrives *before* the first action, so the agent starts
  from ``b_0^{o}(s) ∝ start(s) Z0(s, o)`` and ``V = sum_o P(o_0 = o) V(b_0^{o})``. This is
  the value :class:`~saem_repro.evaluation.exact.MemorylessEvaluator` gives a memoryless
  policy, so the two are directly comparable (a memoryless policy is one particular
  belief-free policy, hence ``V_memoryless <= V*``).
* ``"b0"`` -- the literature's (Cassandra's solvers, SARSOP, the Perseus paper): the first
  action is taken at ``b_0 = start`` with no observation; ``V = V(b_0)``.

For Hallway ``Z0`` is the ordinary wall reading, so the ``o0`` value is somewhat higher.
For Tiger ``Z0`` averages the listen and open observation rows (a hint that is right with
probability 0.617), so the literature's optimum 19.37 is the ``b0`` value.

Algorithm
---------
Alpha vectors ``alpha_i`` (shape ``(S,)``) with actions ``a_i`` represent the lower bound
``V(b) = max_i b . alpha_i``. The point-based backup at belief ``b`` (shape ``(S,)``) is

    p_a(s')            = sum_s b(s) P[a, s, s']                      (sparse over supp b)
    i*(a, o)           = argmax_i sum_s' p_a(s') O[a, s', o] alpha_i(s')
    backup(b)          = alpha^{a*},  a* = argmax_a b . alpha^a,
    alpha^a(s)         = r(s, a) + gamma sum_s' P[a, s, s'] sum_o O[a, s', o] alpha_{i*(a,o)}(s'),

costing ``n_alpha * sum_{s' in supp p_a} |supp O[a, s', :]|`` per action, the sparsity
the Numba kernels exploit (observations with ``P(o | b, a) = 0`` take the vector that is
best on ``O[a, :, o]``, which keeps the new vector good away from ``b``). One Perseus stage
backs up randomly chosen beliefs of the fixed set ``B`` until every ``b in B`` has
``V_new(b) >= V_old(b)`` (Spaan & Vlassis 2005, Section 4).

Point-based policy iteration (Ji et al. 2007): the stage's vectors define a policy graph
(node ``n``: do ``a_n``; on ``o`` go to the node best at ``tau(b_n, a_n, o)``, ``b_n`` the
node's witness belief). Its exact value solves

    W(n, s) = r(s, a_n) + gamma sum_s' P[a_n, s, s'] sum_o O[a_n, s', o] W(succ(n, o), s'),

computed by Gauss-Seidel sweeps to ``gamma/(1-gamma) ||W_k - W_{k-1}|| <= tol`` and then
lowered by that error bound, so each ``W(n, :)`` is a guaranteed lower bound of what node
``n``'s controller earns. Backed-up vectors and ``W`` are both valid lower bounds; the new
set is their union, pruned to the vectors best at some belief of ``B``.

Upper bound: the fast informed bound (Hauskrecht 2000),
``Q(s,a) = r(s,a) + gamma sum_o max_a' sum_s' P[a,s,s'] O[a,s',o] Q(s',a')``, iterated
downwards from ``max r / (1 - gamma)`` (every iterate is an upper bound), and
``V_up(b) = max_a b . Q[:, a]``.

Determinism: everything is serial and a pure function of ``(model, options, seed)``
except the number of stages a ``seconds`` budget allows; ``stages=`` fixes it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numba import njit, prange

from saem_repro.errors import ArgumentError, check_int, check_real
from saem_repro.models.tabular import TabularModel
from saem_repro.sampling.rng import next_word, stream_state, to_unit

__all__ = [
    "SparseModel",
    "PerseusResult",
    "sparse_model",
    "collect_beliefs",
    "start_beliefs",
    "point_backup",
    "fast_informed_bound",
    "blind_policy_vectors",
    "evaluate_policy_graph",
    "policy_graph_successors",
    "perseus",
    "simulate_greedy",
    "CONVENTIONS",
]

#: Start conventions (module docstring): project ("o0") and literature ("b0").
CONVENTIONS = ("o0", "b0")

NEG_INF = -np.inf


# -- model in sparse form ----------------------------------------------------------------------


@dataclass(frozen=True)
class SparseModel:
    """The model's arrays in the CSR form the kernels read.

    ``p_ptr`` (A*S + 1,), ``p_idx``, ``p_val``: row ``a*S + s`` lists the ``s'`` with
    ``P[a, s, s'] > 0``. ``o_ptr`` (A*S + 1,), ``o_idx``, ``o_val``: row ``a*S + s'``
    lists the ``o`` with ``O[a, s', o] > 0``. ``r`` (S, A) expected rewards, ``R`` (A, S, S)
    transition rewards (for simulation), ``O`` (A, S, n_obs) dense, ``start`` (S,),
    ``Z0`` (S, n_obs).
    """

    S: int
    A: int
    n_obs: int
    gamma: float
    p_ptr: np.ndarray
    p_idx: np.ndarray
    p_val: np.ndarray
    o_ptr: np.ndarray
    o_idx: np.ndarray
    o_val: np.ndarray
    r: np.ndarray
    R: np.ndarray
    O: np.ndarray
    start: np.ndarray
    Z0: np.ndarray

    @property
    def kernel_args(self) -> tuple:
        return (
            self.S,
            self.A,
            self.n_obs,
            self.gamma,
            self.r,
            self.p_ptr,
            self.p_idx,
            self.p_val,
            self.o_ptr,
            self.o_idx,
            self.o_val,
        )


def _csr(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mask = rows > 0.0
    ptr = np.zeros(rows.shape[0] + 1, dtype=np.int64)
    np.cumsum(mask.sum(axis=1), out=ptr[1:])
    r_idx, c_idx = np.nonzero(mask)
    return ptr, c_idx.astype(np.int64), np.ascontiguousarray(rows[r_idx, c_idx])


def sparse_model(model: TabularModel) -> SparseModel:
    """CSR arrays of ``model`` (a POMDP; an MDP is treated as observing its state)."""
    S, A = model.n_states, model.n_actions
    O = np.array(model.O) if model.is_pomdp else np.broadcast_to(np.eye(S), (A, S, S)).copy()
    p_ptr, p_idx, p_val = _csr(np.asarray(model.P).reshape(A * S, S))
    o_ptr, o_idx, o_val = _csr(O.reshape(A * S, O.shape[2]))
    return SparseModel(
        S=S,
        A=A,
        n_obs=O.shape[2],
        gamma=float(model.discount),
        p_ptr=p_ptr,
        p_idx=p_idx,
        p_val=p_val,
        o_ptr=o_ptr,
        o_idx=o_idx,
        o_val=o_val,
        r=np.ascontiguousarray(model.r),
        R=np.ascontiguousarray(model.R),
        O=np.ascontiguousarray(O),
        start=np.array(model.start),
        Z0=np.ascontiguousarray(model.initial_observation),
    )


# -- kernels -------------------------------------------------------------------------------------


@njit(cache=True)
def _support(b, out):
    n = 0
    for s in range(b.size):
        if b[s] > 0.0:
            out[n] = s
            n += 1
    return n


@njit(cache=True)
def O_entry(o_ptr, o_idx, o_val, row, o):
    """``O`` entry ``o`` of CSR row ``row`` (rows are short: a linear scan)."""
    for j in range(o_ptr[row], o_ptr[row + 1]):
        if o_idx[j] == o:
            return o_val[j]
    return 0.0


@njit(cache=True)
def _dot_sparse(alpha, b, supp, n_supp):
    acc = 0.0
    for k in range(n_supp):
        s = supp[k]
        acc += alpha[s] * b[s]
    return acc


@njit(cache=True)
def _propagate(b, supp, n_supp, a, S, p_ptr, p_idx, p_val, pa, mark, touched):
    """``pa[s'] = sum_s b(s) P[a, s, s']`` into a zeroed workspace; returns |touched|."""
    n_t = 0
    for k in range(n_supp):
        s = supp[k]
        bs = b[s]
        row = a * S + s
        for j in range(p_ptr[row], p_ptr[row + 1]):
            s2 = p_idx[j]
            if not mark[s2]:
                mark[s2] = True
                touched[n_t] = s2
                n_t += 1
            pa[s2] += bs * p_val[j]
    return n_t


@njit(cache=True)
def _clear(pa, mark, touched, n_t):
    for t in range(n_t):
        s2 = touched[t]
        pa[s2] = 0.0
        mark[s2] = False


@njit(cache=True)
def _argmax_row(row, n):
    """``(max, argmax)`` of ``row[:n]`` (``n >= 1``); ties go to the first index."""
    best = row[0]
    arg = 0
    for i in range(1, n):
        if row[i] > best:
            best = row[i]
            arg = i
    return best, arg


@njit(cache=True)
def _best_successors(a, alphaT, n_alpha, S, n_obs, o_ptr, o_idx, o_val, ws, n_t, fallback, best_i):
    """``best_i[o] = i*(a, o)`` and ``best_sc[o]`` = its score (module docstring); returns
    ``sum_o best_sc[o]`` over observations possible at ``pa``.

    ``alphaT`` is (S, n_alpha), so the innermost loop runs over vectors contiguously (SIMD);
    ``ws`` is :func:`_backup_workspace`'s tuple: ``pa`` and ``touched`` as
    :func:`_propagate` left them, ``SC`` (n_obs, >= n_alpha) holding ``score[o, i]``,
    ``prob`` and ``best_sc`` (n_obs,).
    """
    pa, _mark, touched, SC, prob, best_sc, _best_i = ws
    for o in range(n_obs):
        prob[o] = 0.0
        best_sc[o] = NEG_INF
        best_i[o] = fallback[a, o]
    for t in range(n_t):
        s2 = touched[t]
        row = a * S + s2
        for j in range(o_ptr[row], o_ptr[row + 1]):
            prob[o_idx[j]] += pa[s2] * o_val[j]
    for o in range(n_obs):
        if prob[o] > 0.0:
            SC[o, :n_alpha] = 0.0
    for t in range(n_t):
        s2 = touched[t]
        p = pa[s2]
        if p == 0.0:
            continue
        arow = alphaT[s2]
        row = a * S + s2
        for j in range(o_ptr[row], o_ptr[row + 1]):
            w = p * o_val[j]
            srow = SC[o_idx[j]]
            for i in range(n_alpha):
                srow[i] += w * arow[i]
    total = 0.0
    for o in range(n_obs):
        if prob[o] > 0.0:
            m, best_i[o] = _argmax_row(SC[o], n_alpha)
            best_sc[o] = m
            total += m
    return total


@njit(cache=True)
def _backup_vector(a, succ, alphas, S, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val, out):
    """``out[s] = r(s,a) + gamma sum_s' P[a,s,s'] sum_o O[a,s',o] alphas[succ[o], s']``."""
    for s in range(S):
        acc = 0.0
        row = a * S + s
        for j in range(p_ptr[row], p_ptr[row + 1]):
            s2 = p_idx[j]
            row2 = a * S + s2
            inner = 0.0
            for jj in range(o_ptr[row2], o_ptr[row2 + 1]):
                inner += o_val[jj] * alphas[succ[o_idx[jj]], s2]
            acc += p_val[j] * inner
        out[s] = r[s, a] + gamma * acc


@njit(cache=True)
def _fallback_successors(alphas, n_alpha, S, A, n_obs, o_ptr, o_idx, o_val):
    """``argmax_i sum_s' O[a, s', o] alpha_i(s')`` per ``(a, o)``: the successor used for
    observations that have probability zero at the backed-up belief."""
    out = np.zeros((A, n_obs), dtype=np.int64)
    best = np.full((A, n_obs), NEG_INF)
    sc = np.empty(n_obs)
    for a in range(A):
        for i in range(n_alpha):
            for o in range(n_obs):
                sc[o] = 0.0
            for s2 in range(S):
                row = a * S + s2
                for j in range(o_ptr[row], o_ptr[row + 1]):
                    sc[o_idx[j]] += o_val[j] * alphas[i, s2]
            for o in range(n_obs):
                if sc[o] > best[a, o]:
                    best[a, o] = sc[o]
                    out[a, o] = i
    return out


@njit(cache=True)
def _backup_workspace(S, n_obs, n_alpha):
    """Scratch arrays of :func:`_backup`: ``pa`` (S,), ``mark`` (S,), ``touched`` (S,),
    ``SC`` (n_obs, n_alpha), ``prob``, ``best_sc``, ``best_i`` (n_obs,)."""
    return (
        np.zeros(S),
        np.zeros(S, dtype=np.bool_),
        np.empty(S, dtype=np.int64),
        np.empty((n_obs, n_alpha)),
        np.empty(n_obs),
        np.empty(n_obs),
        np.empty(n_obs, dtype=np.int64),
    )


@njit(cache=True)
def _backup(b, supp, n_supp, alphas, alphaT, n_alpha, fallback, model, ws, succ_out, vec_out):
    """Point-based backup at ``b``: fills ``vec_out`` (S,) and ``succ_out`` (n_obs,),
    returns the chosen action. ``model`` is :attr:`SparseModel.kernel_args`, ``ws`` the
    tuple of :func:`_backup_workspace`."""
    S, A, n_obs, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val = model
    ws_pa, ws_mark, ws_touched, _SC, _prob, _best_sc, best_i = ws
    best_val = NEG_INF
    best_a = 0
    for a in range(A):
        n_t = _propagate(b, supp, n_supp, a, S, p_ptr, p_idx, p_val, ws_pa, ws_mark, ws_touched)
        total = _best_successors(a, alphaT, n_alpha, S, n_obs, o_ptr, o_idx, o_val, ws, n_t, fallback, best_i)
        _clear(ws_pa, ws_mark, ws_touched, n_t)
        val = 0.0
        for k in range(n_supp):
            s = supp[k]
            val += b[s] * r[s, a]
        val += gamma * total
        if val > best_val:
            best_val = val
            best_a = a
            for o in range(n_obs):
                succ_out[o] = best_i[o]
    _backup_vector(best_a, succ_out, alphas, S, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val, vec_out)
    return best_a


@njit(cache=True)
def _backup_many(beliefs, alphas, S, A, n_obs, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val):
    """Backups at each row of ``beliefs`` (n, S): ``(vectors (n, S), actions, succ (n, n_obs))``."""
    n = beliefs.shape[0]
    n_alpha = alphas.shape[0]
    fallback = _fallback_successors(alphas, n_alpha, S, A, n_obs, o_ptr, o_idx, o_val)
    vecs = np.empty((n, S))
    acts = np.empty(n, dtype=np.int64)
    succ = np.empty((n, n_obs), dtype=np.int64)
    supp = np.empty(S, dtype=np.int64)
    alphaT = np.ascontiguousarray(alphas.T)
    model = (S, A, n_obs, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val)
    ws = _backup_workspace(S, n_obs, n_alpha)
    for k in range(n):
        b = beliefs[k]
        ns = _support(b, supp)
        acts[k] = _backup(b, supp, ns, alphas, alphaT, n_alpha, fallback, model, ws, succ[k], vecs[k])
    return vecs, acts, succ


@njit(cache=True)
def _argmax_dot(alphaT, n_alpha, b, supp, n_supp, tmp):
    """``(max_i b . alpha_i, argmax)`` with ``alphaT`` (S, n_alpha): the loop over vectors
    is innermost and contiguous (SIMD); ``tmp`` is an (n_alpha,) workspace."""
    tmp[:n_alpha] = 0.0
    for k in range(n_supp):
        s = supp[k]
        w = b[s]
        arow = alphaT[s]
        for i in range(n_alpha):
            tmp[i] += w * arow[i]
    return _argmax_row(tmp, n_alpha)


@njit(cache=True)
def _values(beliefs, b_ptr, b_idx, alphas, n_alpha):
    """``max_i b . alpha_i`` and its argmax for every belief (CSR supports)."""
    n = beliefs.shape[0]
    vals = np.empty(n)
    arg = np.zeros(n, dtype=np.int64)
    alphaT = np.ascontiguousarray(alphas[:n_alpha].T)
    tmp = np.empty(n_alpha)
    for k in range(n):
        lo = b_ptr[k]
        hi = b_ptr[k + 1]
        vals[k], arg[k] = _argmax_dot(alphaT, n_alpha, beliefs[k], b_idx[lo:hi], hi - lo, tmp)
    return vals, arg


@njit(cache=True)
def _perseus_stage(beliefs, b_ptr, b_idx, alphas, actions, order, model):
    """One Perseus stage over the belief set: ``(vectors, actions, witnesses, n_backups)``.

    Beliefs are visited in ``order`` (a random permutation), skipping those already
    improved; this draws uniformly from the not-yet-improved set as the paper does.
    ``model`` is :attr:`SparseModel.kernel_args`.
    """
    S, A, n_obs, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val = model
    n_b = beliefs.shape[0]
    n_alpha = alphas.shape[0]
    vold, arg = _values(beliefs, b_ptr, b_idx, alphas, n_alpha)
    fallback = _fallback_successors(alphas, n_alpha, S, A, n_obs, o_ptr, o_idx, o_val)
    vnew = np.full(n_b, NEG_INF)
    new = np.empty((n_b, S))
    new_act = np.empty(n_b, dtype=np.int64)
    new_wit = np.empty(n_b, dtype=np.int64)
    n_new = 0
    n_backups = 0
    alphaT = np.ascontiguousarray(alphas.T)
    ws = _backup_workspace(S, n_obs, n_alpha)
    succ = np.empty(n_obs, dtype=np.int64)
    for k in range(n_b):
        idx = order[k]
        if vnew[idx] >= vold[idx]:
            continue
        b = beliefs[idx]
        lo = b_ptr[idx]
        ns = b_ptr[idx + 1] - lo
        supp = b_idx[lo : lo + ns]
        vec = new[n_new]
        a = _backup(b, supp, ns, alphas, alphaT, n_alpha, fallback, model, ws, succ, vec)
        n_backups += 1
        if _dot_sparse(vec, b, supp, ns) >= vold[idx]:
            new_act[n_new] = a
        else:
            # The backup did not improve b: keep the old vector that was best there.
            vec[:] = alphas[arg[idx]]
            new_act[n_new] = actions[arg[idx]]
        new_wit[n_new] = idx
        for j in range(n_b):
            if vnew[j] < vold[j]:
                v = _dot_sparse(vec, beliefs[j], b_idx[b_ptr[j] : b_ptr[j + 1]], b_ptr[j + 1] - b_ptr[j])
                if v > vnew[j]:
                    vnew[j] = v
        n_new += 1
    return new[:n_new].copy(), new_act[:n_new].copy(), new_wit[:n_new].copy(), n_backups


@njit(cache=True)
def _graph_successors(
    beliefs, witness, node_actions, alphas, S, A, n_obs, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val
):
    """``succ[n, o]``: the node best at ``tau(b_n, a_n, o)`` (fallback rule if ``P(o)=0``)."""
    n_alpha = alphas.shape[0]
    fallback = _fallback_successors(alphas, n_alpha, S, A, n_obs, o_ptr, o_idx, o_val)
    succ = np.empty((n_alpha, n_obs), dtype=np.int64)
    supp = np.empty(S, dtype=np.int64)
    ws = _backup_workspace(S, n_obs, n_alpha)
    pa, mark, touched = ws[0], ws[1], ws[2]
    alphaT = np.ascontiguousarray(alphas.T)
    for n in range(n_alpha):
        b = beliefs[witness[n]]
        ns = _support(b, supp)
        a = node_actions[n]
        n_t = _propagate(b, supp, ns, a, S, p_ptr, p_idx, p_val, pa, mark, touched)
        _best_successors(a, alphaT, n_alpha, S, n_obs, o_ptr, o_idx, o_val, ws, n_t, fallback, succ[n])
        _clear(pa, mark, touched, n_t)
    return succ


@njit(cache=True)
def _evaluate_graph(
    W, node_actions, succ, tol, max_sweeps, S, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val
):
    """Gauss-Seidel evaluation of the policy graph in place; returns ``(error bound, sweeps)``.

    ``X(s') = sum_o O[a_n,s',o] W(succ(n,o), s')`` per node first (the value on arrival,
    before the observation), then ``W(n, s) = r(s,a_n) + gamma sum_s' P[a_n,s,s'] X(s')``:
    ``n * S * (|supp O| + |supp P|)`` per sweep. The sweep is a gamma-contraction in the
    sup norm, so ``||W_k - W*|| <= gamma/(1-gamma) ||W_k - W_{k-1}||``.
    """
    n_nodes = W.shape[0]
    X = np.empty(S)
    err = np.inf
    sweeps = 0
    while sweeps < max_sweeps:
        delta = 0.0
        for n in range(n_nodes):
            a = node_actions[n]
            for s2 in range(S):
                row = a * S + s2
                acc = 0.0
                for j in range(o_ptr[row], o_ptr[row + 1]):
                    acc += o_val[j] * W[succ[n, o_idx[j]], s2]
                X[s2] = acc
            for s in range(S):
                row = a * S + s
                acc = 0.0
                for j in range(p_ptr[row], p_ptr[row + 1]):
                    acc += p_val[j] * X[p_idx[j]]
                v = r[s, a] + gamma * acc
                d = abs(v - W[n, s])
                if d > delta:
                    delta = d
                W[n, s] = v
        sweeps += 1
        err = gamma / (1.0 - gamma) * delta
        if err <= tol:
            break
    return err, sweeps


@njit(cache=True)
def _fib(Q, tol, max_sweeps, S, A, n_obs, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val):
    """Fast informed bound sweeps (Jacobi, from an upper bound): ``(Q, sweeps)``."""
    Qn = np.empty_like(Q)
    acc = np.empty((n_obs, A))
    sweeps = 0
    while sweeps < max_sweeps:
        delta = 0.0
        for s in range(S):
            for a in range(A):
                acc[:, :] = 0.0
                row = a * S + s
                for j in range(p_ptr[row], p_ptr[row + 1]):
                    s2 = p_idx[j]
                    p = p_val[j]
                    row2 = a * S + s2
                    for jj in range(o_ptr[row2], o_ptr[row2 + 1]):
                        w = p * o_val[jj]
                        o = o_idx[jj]
                        for a2 in range(A):
                            acc[o, a2] += w * Q[s2, a2]
                tot = 0.0
                for o in range(n_obs):
                    m = acc[o, 0]
                    for a2 in range(1, A):
                        if acc[o, a2] > m:
                            m = acc[o, a2]
                    tot += m
                v = r[s, a] + gamma * tot
                d = abs(v - Q[s, a])
                if d > delta:
                    delta = d
                Qn[s, a] = v
        Q[:, :] = Qn
        sweeps += 1
        if delta <= tol:
            break
    return sweeps


@njit(cache=True)
def _draw(ptr, idx, val, row, u):
    """Inverse-CDF draw from CSR row ``row`` (rounding falls on the last positive entry)."""
    lo = ptr[row]
    hi = ptr[row + 1]
    acc = 0.0
    for j in range(lo, hi - 1):
        acc += val[j]
        if u < acc:
            return idx[j]
    return idx[hi - 1]


@njit(cache=True)
def _simulate_block(lo, hi, key, horizon, with_o0, alphas, alpha_actions, sim, out):
    """Episodes ``lo .. hi - 1`` of :func:`_simulate_kernel` into ``out[lo:hi]``; ``sim``
    is the tuple :func:`simulate_greedy` builds (start and first-observation CSR rows,
    ``Z0``, ``R``, ``O``, ``S``, ``gamma``, transition and observation CSR)."""
    (
        start_ptr,
        start_idx,
        start_val,
        z_ptr,
        z_idx,
        z_val,
        Z0,
        R,
        O,
        S,
        gamma,
        p_ptr,
        p_idx,
        p_val,
        o_ptr,
        o_idx,
        o_val,
    ) = sim
    n_alpha = alphas.shape[0]
    alphaT = np.ascontiguousarray(alphas.T)
    tmp = np.empty(n_alpha)
    b = np.zeros(S)
    supp = np.empty(S, dtype=np.int64)
    pa = np.zeros(S)
    mark = np.zeros(S, dtype=np.bool_)
    touched = np.empty(S, dtype=np.int64)
    for i in range(lo, hi):
        s0, s1, s2_, s3 = stream_state(key, i)
        w, s0, s1, s2_, s3 = next_word(s0, s1, s2_, s3)
        u = to_unit(w)
        s = _draw(start_ptr, start_idx, start_val, 0, u)
        b[:] = 0.0
        total = 0.0
        for k in range(S):
            b[k] = start_val_dense(start_ptr, start_idx, start_val, k)
        if with_o0:
            w, s0, s1, s2_, s3 = next_word(s0, s1, s2_, s3)
            u = to_unit(w)
            o = _draw(z_ptr, z_idx, z_val, s, u)
            for k in range(S):
                b[k] *= Z0[k, o]
        for k in range(S):
            total += b[k]
        for k in range(S):
            b[k] /= total
        ns = _support(b, supp)
        ret = 0.0
        disc = 1.0
        for _t in range(horizon):
            _, j = _argmax_dot(alphaT, n_alpha, b, supp, ns, tmp)
            a = alpha_actions[j]
            w, s0, s1, s2_, s3 = next_word(s0, s1, s2_, s3)
            u = to_unit(w)
            s_next = _draw(p_ptr, p_idx, p_val, a * S + s, u)
            ret += disc * R[a, s, s_next]
            disc *= gamma
            w, s0, s1, s2_, s3 = next_word(s0, s1, s2_, s3)
            u = to_unit(w)
            o = _draw(o_ptr, o_idx, o_val, a * S + s_next, u)
            s = s_next
            n_t = _propagate(b, supp, ns, a, S, p_ptr, p_idx, p_val, pa, mark, touched)
            for k in range(ns):
                b[supp[k]] = 0.0
            total = 0.0
            for t in range(n_t):
                s2 = touched[t]
                v = pa[s2] * O[a, s2, o]
                b[s2] = v
                total += v
            _clear(pa, mark, touched, n_t)
            ns = 0
            for t in range(n_t):
                s2 = touched[t]
                if b[s2] > 0.0:
                    b[s2] /= total
                    supp[ns] = s2
                    ns += 1
        out[i] = ret


@njit(cache=True)
def start_val_dense(ptr, idx, val, k):
    """Entry ``k`` of CSR row 0 (the start distribution; tiny rows, linear scan)."""
    for j in range(ptr[0], ptr[1]):
        if idx[j] == k:
            return val[j]
    return 0.0


#: Fixed number of simulation blocks: the per-episode returns do not depend on it, and
#: they are summed in episode order, so the mean is bit-identical for any thread count.
SIM_BLOCKS = 64


@njit(parallel=True, cache=True)
def _simulate_kernel(key, n_episodes, horizon, with_o0, alphas, alpha_actions, sim):
    out = np.empty(n_episodes)
    n_blocks = min(SIM_BLOCKS, n_episodes)
    for blk in prange(n_blocks):
        lo = (blk * n_episodes) // n_blocks
        hi = ((blk + 1) * n_episodes) // n_blocks
        _simulate_block(lo, hi, key, horizon, with_o0, alphas, alpha_actions, sim, out)
    return out


@njit(cache=True)
def _sawtooth_value(b, supp, n_supp, corner, pts, pt_ptr, pt_idx, pt_gap, n_pts, fib_q, A):
    """Upper bound at ``b``: ``min(FIB(b), c.b + min_k phi_k(b) gap_k)`` with
    ``phi_k(b) = min_{s in supp b_k} b(s) / b_k(s)`` and ``gap_k = v_k - c.b_k <= 0``."""
    cb = 0.0
    for k in range(n_supp):
        s = supp[k]
        cb += corner[s] * b[s]
    best = 0.0
    for k in range(n_pts):
        gap = pt_gap[k]
        if gap >= best:
            continue
        phi = np.inf
        for j in range(pt_ptr[k], pt_ptr[k + 1]):
            s = pt_idx[j]
            ratio = b[s] / pts[k, s]
            if ratio < phi:
                phi = ratio
                if phi == 0.0:
                    break
        v = phi * gap
        if v < best:
            best = v
    fib = NEG_INF
    for a in range(A):
        acc = 0.0
        for k in range(n_supp):
            s = supp[k]
            acc += b[s] * fib_q[s, a]
        if acc > fib:
            fib = acc
    return min(fib, cb + best)


@njit(cache=True)
def _sawtooth_sweeps(pts, pt_ptr, pt_idx, values, corner, fib_q, max_sweeps, tol, model):
    """Gauss-Seidel upper-bound backups at the points (HSVI-style sawtooth, Hauskrecht 2000):
    ``v_k <- min(v_k, max_a [r(b_k,a) + gamma sum_o P(o|b_k,a) UB(tau(b_k,a,o))])``. Every
    update keeps ``v_k >= V*(b_k)`` because the backup of an upper bound is one.
    ``model`` is :attr:`SparseModel.kernel_args`."""
    S, A, n_obs, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val = model
    n_pts = pts.shape[0]
    gap = np.empty(n_pts)
    for k in range(n_pts):
        cb = 0.0
        for j in range(pt_ptr[k], pt_ptr[k + 1]):
            s = pt_idx[j]
            cb += corner[s] * pts[k, s]
        gap[k] = min(values[k] - cb, 0.0)
    pa = np.zeros(S)
    mark = np.zeros(S, dtype=np.bool_)
    touched = np.empty(S, dtype=np.int64)
    nb = np.zeros(S)
    nsupp = np.empty(S, dtype=np.int64)
    prob = np.empty(n_obs)
    sweeps = 0
    while sweeps < max_sweeps:
        delta = 0.0
        for k in range(n_pts):
            b = pts[k]
            lo = pt_ptr[k]
            ns = pt_ptr[k + 1] - lo
            supp = pt_idx[lo : lo + ns]
            best = NEG_INF
            for a in range(A):
                n_t = _propagate(b, supp, ns, a, S, p_ptr, p_idx, p_val, pa, mark, touched)
                for o in range(n_obs):
                    prob[o] = 0.0
                for t in range(n_t):
                    s2 = touched[t]
                    row = a * S + s2
                    for j in range(o_ptr[row], o_ptr[row + 1]):
                        prob[o_idx[j]] += pa[s2] * o_val[j]
                val = 0.0
                for q in range(ns):
                    s = supp[q]
                    val += b[s] * r[s, a]
                fut = 0.0
                for o in range(n_obs):
                    if prob[o] <= 0.0:
                        continue
                    m = 0
                    for t in range(n_t):
                        s2 = touched[t]
                        w = pa[s2] * O_entry(o_ptr, o_idx, o_val, a * S + s2, o)
                        if w > 0.0:
                            nb[s2] = w / prob[o]
                            nsupp[m] = s2
                            m += 1
                    fut += prob[o] * _sawtooth_value(
                        nb, nsupp, m, corner, pts, pt_ptr, pt_idx, gap, n_pts, fib_q, A
                    )
                    for q in range(m):
                        nb[nsupp[q]] = 0.0
                _clear(pa, mark, touched, n_t)
                val += gamma * fut
                if val > best:
                    best = val
            if best < values[k]:
                d = values[k] - best
                if d > delta:
                    delta = d
                values[k] = best
                cb = 0.0
                for q in range(ns):
                    s = supp[q]
                    cb += corner[s] * b[s]
                gap[k] = min(best - cb, 0.0)
        sweeps += 1
        if delta <= tol:
            break
    return sweeps


# -- Python API --------------------------------------------------------------------------------------


def _check_beliefs(beliefs, S: int) -> np.ndarray:
    arr = np.ascontiguousarray(np.asarray(beliefs, dtype=np.float64))
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != S:
        raise ArgumentError(f"beliefs: expected shape (n, {S}), got {np.shape(beliefs)}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(np.abs(arr.sum(axis=1) - 1.0) > 1e-8):
        raise ArgumentError("beliefs: every row must be a finite probability distribution")
    return arr


def _check_alphas(alphas, S: int) -> np.ndarray:
    arr = np.ascontiguousarray(np.asarray(alphas, dtype=np.float64))
    if arr.ndim != 2 or arr.shape[1] != S or arr.shape[0] == 0:
        raise ArgumentError(f"alphas: expected shape (n >= 1, {S}), got {np.shape(alphas)}")
    if not np.all(np.isfinite(arr)):
        raise ArgumentError("alphas: values must be finite")
    return arr


def point_backup(model: TabularModel | SparseModel, beliefs, alphas):
    """Point-based backups (module docstring) of the set ``alphas`` (n, S) at each row of
    ``beliefs`` (k, S): ``(vectors (k, S), actions (k,), successors (k, n_obs))``."""
    sm = model if isinstance(model, SparseModel) else sparse_model(model)
    B = _check_beliefs(beliefs, sm.S)
    al = _check_alphas(alphas, sm.S)
    return _backup_many(B, al, *_kernel_args_no_ao(sm))


def _kernel_args_no_ao(sm: SparseModel) -> tuple:
    return (sm.S, sm.A, sm.n_obs, sm.gamma, sm.r, sm.p_ptr, sm.p_idx, sm.p_val, sm.o_ptr, sm.o_idx, sm.o_val)


def _graph_args(sm: SparseModel) -> tuple:
    return (sm.S, sm.gamma, sm.r, sm.p_ptr, sm.p_idx, sm.p_val, sm.o_ptr, sm.o_idx, sm.o_val)


def blind_policy_vectors(model: TabularModel) -> tuple[np.ndarray, np.ndarray]:
    """Values of the A blind policies "always do a": ``(I - gamma P_a) v_a = r[:, a]``;
    shape (A, S), and the actions ``0..A-1``. Each is a valid lower bound (a policy's value)."""
    S, A = model.n_states, model.n_actions
    vecs = np.stack(
        [np.linalg.solve(np.eye(S) - model.discount * model.P[a], model.r[:, a]) for a in range(A)]
    )
    return vecs, np.arange(A, dtype=np.int64)


def fast_informed_bound(
    model: TabularModel | SparseModel, tol: float = 1e-9, max_sweeps: int = 100_000
) -> np.ndarray:
    """The fast informed bound ``Q`` (S, A) (module docstring); ``max_a b . Q[:, a] >= V*(b)``."""
    sm = model if isinstance(model, SparseModel) else sparse_model(model)
    r_max = float(sm.r.max())
    Q = np.full((sm.S, sm.A), r_max / (1.0 - sm.gamma))
    _fib(Q, tol, max_sweeps, *_kernel_args_no_ao(sm))
    return Q


def policy_graph_successors(model, beliefs, witness, node_actions, alphas) -> np.ndarray:
    """``succ[n, o]`` of the policy graph of ``alphas`` (module docstring)."""
    sm = model if isinstance(model, SparseModel) else sparse_model(model)
    return _graph_successors(
        _check_beliefs(beliefs, sm.S),
        np.asarray(witness, dtype=np.int64),
        np.asarray(node_actions, dtype=np.int64),
        _check_alphas(alphas, sm.S),
        *_kernel_args_no_ao(sm),
    )


def evaluate_policy_graph(model, node_actions, succ, W0=None, tol: float = 1e-10, max_sweeps: int = 100_000):
    """Exact value ``W`` (n, S) of the policy graph ``(node_actions (n,), succ (n, n_obs))``
    (module docstring), and the bound on ``||W - W_exact||_inf`` of the returned iterate."""
    sm = model if isinstance(model, SparseModel) else sparse_model(model)
    acts = np.ascontiguousarray(node_actions, dtype=np.int64)
    succ = np.ascontiguousarray(succ, dtype=np.int64)
    n = acts.size
    if succ.shape != (n, sm.n_obs):
        raise ArgumentError(f"succ: expected shape ({n}, {sm.n_obs}), got {succ.shape}")
    if n == 0 or acts.min() < 0 or acts.max() >= sm.A or succ.min() < 0 or succ.max() >= n:
        raise ArgumentError("policy graph: actions or successor indices out of range")
    W = np.zeros((n, sm.S)) if W0 is None else np.array(W0, dtype=np.float64, order="C")
    err, sweeps = _evaluate_graph(W, acts, succ, tol, max_sweeps, *_graph_args(sm))
    return W, float(err)


def sawtooth_upper_bound(
    model: TabularModel | SparseModel, points, Q=None, max_sweeps: int = 20, tol: float = 1e-9
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tighten the fast informed bound at ``points`` (k, S) by sawtooth backups.

    Returns ``(values (k,), corner (S,), Q (S, A))``; the upper bound at any belief ``b`` is
    :func:`sawtooth_at` ``(b, ...)`` = ``min(max_a b.Q[:, a], c.b + min_k phi_k(b) (v_k - c.b_k))``
    with corner values ``c(s) = max_a Q(s, a)`` (the bound at the belief ``e_s``).
    """
    sm = model if isinstance(model, SparseModel) else sparse_model(model)
    pts = _check_beliefs(points, sm.S)
    Q = fast_informed_bound(sm) if Q is None else np.ascontiguousarray(Q, dtype=np.float64)
    values, corner = _sawtooth_run(sm, np.vstack([np.eye(sm.S), pts]), Q, max_sweeps, None, tol)
    return values[sm.S :], corner, Q


def _sawtooth_run(sm: SparseModel, pts, Q, max_sweeps: int, deadline=None, tol: float = 1e-9):
    """Sawtooth sweeps over ``pts`` whose first ``S`` rows are the corners ``e_s``; after
    each sweep the corner values become the backed-up ones (they bound every belief through
    the interpolation). Stops after ``max_sweeps``, at convergence (no value moved by more
    than ``tol`` relative) or after ``deadline`` (``time.perf_counter``; one sweep at least)."""
    values = np.max(pts @ Q, axis=1)
    corner = Q.max(axis=1)
    ptr, idx = _csr_support(pts)
    ka = _kernel_args_no_ao(sm)
    sweep_time = 0.0
    for k in range(max_sweeps):
        if deadline is not None and k > 0 and time.perf_counter() + sweep_time > deadline:
            break
        before = values.copy()
        ts = time.perf_counter()
        _sawtooth_sweeps(pts, ptr, idx, values, corner, Q, 1, 0.0, ka)
        sweep_time = time.perf_counter() - ts
        corner = np.minimum(corner, values[: sm.S])
        if np.max(before - values) <= tol * max(1.0, float(np.abs(values).max())):
            break
    return values, corner


def sawtooth_at(beliefs, points, values, corner, Q) -> np.ndarray:
    """The sawtooth upper bound (see :func:`sawtooth_upper_bound`) at each row of ``beliefs``."""
    B = np.atleast_2d(np.asarray(beliefs, dtype=np.float64))
    pts = np.asarray(points, dtype=np.float64)
    ptr, idx = _csr_support(pts)
    cb = pts @ corner
    gap = np.minimum(np.asarray(values) - cb, 0.0)
    out = np.empty(B.shape[0])
    supp = np.empty(B.shape[1], dtype=np.int64)
    for k, b in enumerate(B):
        ns = _support(b, supp)
        out[k] = _sawtooth_value(b, supp, ns, corner, pts, ptr, idx, gap, pts.shape[0], Q, Q.shape[1])
    return out


def start_beliefs(model: TabularModel) -> tuple[np.ndarray, np.ndarray]:
    """``(beliefs (k, S), weights (k,))``: ``b_0^{o}`` and ``P(o_0 = o)`` over possible ``o``."""
    joint = np.asarray(model.start)[:, None] * np.asarray(model.initial_observation)  # (S, n_obs)
    p_o = joint.sum(axis=0)
    keep = np.flatnonzero(p_o > 0)
    return np.ascontiguousarray((joint[:, keep] / p_o[keep]).T), p_o[keep]


def _belief_key(b: np.ndarray) -> bytes:
    return np.round(b, 9).tobytes()


def collect_beliefs(
    model: TabularModel, n_beliefs: int, seed: int = 0, episode_length: int = 50, explore: float = 0.5, Q=None
) -> np.ndarray:
    """A set of ``n_beliefs`` distinct reachable beliefs (n, S) by simulation.

    Starts with ``start`` and every ``b_0^{o}``; then runs episodes of ``episode_length``
    steps from a start drawn with either convention, taking a uniformly random action with
    probability ``explore`` and otherwise the action greedy for ``Q`` (default: the fast
    informed bound), so that both the neighbourhood of good behaviour and the rest of the
    reachable space are covered. NumPy ``Generator(seed)``: a pure function of the arguments.
    """
    n_beliefs = check_int("n_beliefs", n_beliefs, low=1)
    rng = np.random.default_rng(seed)
    S, A = model.n_states, model.n_actions
    P = np.asarray(model.P)
    O = np.asarray(model.O) if model.is_pomdp else np.broadcast_to(np.eye(S), (A, S, S))
    Z0 = np.asarray(model.initial_observation)
    Q = fast_informed_bound(model) if Q is None else Q
    b0 = np.asarray(model.start, dtype=np.float64)
    starts, _ = start_beliefs(model)
    out: list[np.ndarray] = []
    seen: set[bytes] = set()

    def add(b):
        k = _belief_key(b)
        if k not in seen:
            seen.add(k)
            out.append(b)

    add(b0.copy())
    for b in starts:
        add(b.copy())
    stall = 0
    while len(out) < n_beliefs and stall < 20 * episode_length:
        s = rng.choice(S, p=b0)
        if rng.random() < 0.5:
            o = rng.choice(Z0.shape[1], p=Z0[s])
            b = b0 * Z0[:, o]
            b /= b.sum()
        else:
            b = b0.copy()
        for _ in range(episode_length):
            a = int(rng.integers(A)) if rng.random() < explore else int(np.argmax(b @ Q))
            s = rng.choice(S, p=P[a, s])
            o = rng.choice(O.shape[2], p=O[a, s])
            b = (b @ P[a]) * O[a, :, o]
            b /= b.sum()
            before = len(out)
            add(b)
            stall = 0 if len(out) > before else stall + 1
            if len(out) >= n_beliefs:
                break
    return np.array(out)


def _csr_support(B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ptr, idx, _ = _csr(B)
    return ptr, idx


@dataclass
class PerseusResult:
    """Output of :func:`perseus`.

    ``alphas`` (n, S) and ``actions`` (n,): the lower bound ``max_i b . alphas[i]``, each
    vector a guaranteed lower bound. ``lower_bound`` / ``upper_bound`` map each convention
    (``"o0"``, ``"b0"``) to the bound at the start. ``Q_upper`` (S, A): the fast informed
    bound. ``trace``: one row per stage (stage, seconds, lower bounds, n_alpha, backups).
    ``seconds``: solve time (JIT compilation excluded: kernels are compiled, or loaded from
    Numba's cache, before the clock starts).
    """

    alphas: np.ndarray
    actions: np.ndarray
    lower_bound: dict
    upper_bound: dict
    Q_upper: np.ndarray
    trace: pd.DataFrame
    n_beliefs: int
    stages: int
    seconds: float


def bounds_at_start(model: TabularModel, alphas: np.ndarray, Q: np.ndarray | None = None) -> dict:
    """Value of the vector set ``alphas`` (or ``Q``'s columns) at the start, per convention."""
    vecs = alphas if Q is None else Q.T
    starts, w = start_beliefs(model)
    return {
        "o0": float(w @ np.max(starts @ vecs.T, axis=1)),
        "b0": float(np.max(vecs @ np.asarray(model.start))),
    }


def _prune(B, b_ptr, b_idx, vecs, acts, wits, extra_beliefs):
    """Keep the vectors that are best at some belief of ``B`` or of ``extra_beliefs``."""
    _, arg = _values(B, b_ptr, b_idx, vecs, vecs.shape[0])
    keep = set(arg.tolist())
    keep.update(np.argmax(extra_beliefs @ vecs.T, axis=1).tolist())
    idx = np.array(sorted(keep), dtype=np.int64)
    return vecs[idx], acts[idx], wits[idx]


def perseus(
    model: TabularModel,
    seconds: float | None = None,
    stages: int | None = None,
    n_beliefs: int = 1500,
    seed: int = 0,
    policy_iteration: bool = True,
    beliefs: np.ndarray | None = None,
    progress=None,
    upper_points: int = 200,
    upper_sweeps: int = 100,
) -> PerseusResult:
    """Run Perseus stages (with point-based policy iteration) until ``stages`` stages are
    done or the next would start after ``seconds`` (at least one of the two is required).

    Parameters
    ----------
    model : TabularModel
        Any POMDP (an MDP is solved as a POMDP that observes its state).
    seconds, stages : float, int
        Budget. Time includes belief collection and the upper bound.
    n_beliefs : int
        Size of the belief set (:func:`collect_beliefs`), unless ``beliefs`` (n, S) is given.
    seed : int
        Seeds belief collection and the stage orders.
    upper_points, upper_sweeps : int
        The upper bound: the fast informed bound, tightened by sawtooth backups
        (:func:`sawtooth_upper_bound`) at the start beliefs and the first ``upper_points``
        beliefs of the set, for ``upper_sweeps`` sweeps; with a ``seconds`` budget the
        stages stop at 85 % of it and the sweeps run while time remains (at least one).
    policy_iteration : bool
        Evaluate each stage's policy graph exactly and add its values (module docstring).
    progress : callable, optional
        Called with each trace row (a dict).
    """
    if seconds is None and stages is None:
        raise ArgumentError("perseus: give seconds, stages or both")
    if seconds is not None:
        seconds = check_real("seconds", seconds, low=0.0, low_open=True)
    if stages is not None:
        stages = check_int("stages", stages, low=1)
    n_beliefs = check_int("n_beliefs", n_beliefs, low=1)
    warm_perseus_kernels()
    t0 = time.perf_counter()
    c0 = time.process_time()
    sm = sparse_model(model)
    Q = fast_informed_bound(sm)
    if beliefs is None:
        B = collect_beliefs(model, n_beliefs, seed=seed, Q=Q)
    else:
        B = _check_beliefs(beliefs, sm.S)
    b_ptr, b_idx = _csr_support(B)
    starts, _ = start_beliefs(model)
    extra = np.vstack([starts, np.asarray(model.start)[None, :]])
    vecs, acts = blind_policy_vectors(model)
    wits = np.zeros(acts.size, dtype=np.int64)
    rng = np.random.default_rng([seed, 1])
    ka = _kernel_args_no_ao(sm)
    trace = []
    upper = bounds_at_start(model, None, Q)
    stage = 0
    last_stage_time = 0.0
    while True:
        elapsed = time.perf_counter() - t0
        if stages is not None and stage >= stages:
            break
        if seconds is not None and stage > 0 and elapsed + last_stage_time > 0.85 * seconds:
            break
        ts = time.perf_counter()
        order = rng.permutation(B.shape[0]).astype(np.int64)
        new, new_act, new_wit, n_backups = _perseus_stage(B, b_ptr, b_idx, vecs, acts, order, ka)
        graph_err = np.nan
        if policy_iteration:
            succ = _graph_successors(B, new_wit, new_act, new, *ka)
            W = new.copy()
            err, _ = _evaluate_graph(
                W, new_act, succ, 1e-9 * max(1.0, float(np.abs(new).max())), 100_000, *_graph_args(sm)
            )
            W -= err
            graph_err = err
            vecs, acts, wits = _prune(
                B,
                b_ptr,
                b_idx,
                np.vstack([new, W]),
                np.concatenate([new_act, new_act]),
                np.concatenate([new_wit, new_wit]),
                extra,
            )
        else:
            vecs, acts = new, new_act
        vecs = np.ascontiguousarray(vecs)
        stage += 1
        last_stage_time = time.perf_counter() - ts
        lb = bounds_at_start(model, vecs)
        row = {
            "stage": stage,
            "seconds": time.perf_counter() - t0,
            "cpu_seconds": time.process_time() - c0,
            "lower_bound_o0": lb["o0"],
            "lower_bound_b0": lb["b0"],
            "n_alpha": int(vecs.shape[0]),
            "n_backups": int(n_backups),
            "graph_error_bound": graph_err,
        }
        trace.append(row)
        if progress is not None:
            progress(row)
    pts = np.vstack([np.eye(sm.S), extra, B[: check_int("upper_points", upper_points, low=0)]])
    deadline = None if seconds is None else t0 + seconds
    ub_vals, corner = _sawtooth_run(sm, pts, Q, check_int("upper_sweeps", upper_sweeps, low=0), deadline)
    ub_start = sawtooth_at(starts, pts, ub_vals, corner, Q)
    _, w0 = start_beliefs(model)
    upper = {
        "o0": float(w0 @ ub_start),
        "b0": float(sawtooth_at(np.asarray(model.start), pts, ub_vals, corner, Q)[0]),
    }
    seconds_used = time.perf_counter() - t0
    return PerseusResult(
        alphas=vecs,
        actions=acts,
        lower_bound=bounds_at_start(model, vecs),
        upper_bound=upper,
        Q_upper=Q,
        trace=pd.DataFrame(trace),
        n_beliefs=int(B.shape[0]),
        stages=stage,
        seconds=seconds_used,
    )


def default_horizon(model: TabularModel, rel_tol: float = 1e-4) -> int:
    """Smallest ``H`` with ``gamma^H / (1 - gamma) <= rel_tol``: the truncation bias of a
    discounted return over ``H`` steps is at most ``rel_tol * max|R|``."""
    g = model.discount
    return int(math.ceil(math.log(rel_tol * (1.0 - g)) / math.log(g)))


def simulate_greedy(
    model: TabularModel,
    alphas,
    actions,
    n_episodes: int = 10_000,
    seed: int = 0,
    convention: str = "o0",
    horizon: int | None = None,
) -> tuple[float, float, float]:
    """Simulate the greedy policy ``u_t = actions[argmax_i b_t . alphas[i]]`` with exact
    belief tracking: ``(mean, 95 % half-width, truncation bound)`` of the discounted return
    ``sum_{t<H} gamma^t R[u_t, x_t, x_{t+1}]``.

    Episode ``i`` draws from the project's xoshiro256** stream ``i`` under a key derived
    from ``seed`` (:mod:`saem_repro.sampling.rng`' ``stream_state``/``next_word``, a word ``w``
    read as the uniform ``(w >> 11) 2^-53``): one uniform for
    ``x_0``, one for ``o_0`` (convention ``"o0"`` only), then per step one for ``x_{t+1}``
    and one for ``o_{t+1}``. The half-width is ``1.96 s / sqrt(n)``; the truncation bound
    ``gamma^H max|R| / (1 - gamma)`` is returned separately.
    """
    from saem_repro.sampling.sampler import iteration_key

    if convention not in CONVENTIONS:
        raise ArgumentError(f"convention: expected one of {CONVENTIONS}, got {convention!r}")
    n_episodes = check_int("n_episodes", n_episodes, low=2)
    sm = sparse_model(model)
    al = _check_alphas(alphas, sm.S)
    acts = np.ascontiguousarray(actions, dtype=np.int64)
    if acts.shape != (al.shape[0],) or acts.min() < 0 or acts.max() >= sm.A:
        raise ArgumentError("actions: expected one action index in range per alpha vector")
    H = default_horizon(model) if horizon is None else check_int("horizon", horizon, low=1)
    key = np.uint64(iteration_key(seed, 0) ^ 0x5045525345555331)  # "PERSEUS1": a stream family of its own
    # The CSR rows of the start distribution and of Z0, then the model (see _simulate_block).
    sim = (*_csr(sm.start[None, :]), *_csr(sm.Z0), sm.Z0, sm.R, sm.O, sm.S, sm.gamma)
    sim = sim + (sm.p_ptr, sm.p_idx, sm.p_val, sm.o_ptr, sm.o_idx, sm.o_val)
    ret = _simulate_kernel(key, int(n_episodes), H, convention == "o0", al, acts, sim)
    mean = float(np.mean(ret))
    ci = 1.96 * float(np.std(ret, ddof=1)) / math.sqrt(ret.size)
    trunc = model.discount**H * float(np.abs(model.R).max()) / (1.0 - model.discount)
    return mean, ci, trunc


_WARM = False


def warm_perseus_kernels() -> None:
    """Compile (or load from Numba's cache) every kernel on a 2-state problem."""
    global _WARM
    if _WARM:
        return
    from saem_repro.models.tiger import tiger

    m = tiger()
    sm = sparse_model(m)
    ka = _kernel_args_no_ao(sm)
    B = np.array([[0.5, 0.5], [0.85, 0.15]])
    b_ptr, b_idx = _csr_support(B)
    vecs, acts = blind_policy_vectors(m)
    new, new_act, new_wit, _ = _perseus_stage(B, b_ptr, b_idx, vecs, acts, np.arange(2, dtype=np.int64), ka)
    succ = _graph_successors(B, new_wit, new_act, new, *ka)
    _evaluate_graph(new.copy(), new_act, succ, 1e-6, 10, *_graph_args(sm))
    _backup_many(B, vecs, *ka)
    fast_informed_bound(sm, max_sweeps=2)
    sawtooth_upper_bound(sm, B, max_sweeps=1)
    sawtooth_at(B, B, np.zeros(2), np.zeros(2), np.zeros((2, 3)))
    simulate_greedy(m, vecs, acts, n_episodes=2, horizon=2)
    _WARM = True


# -- the ``saem-repro solve`` outputs ---------------------------------------------------------------

#: Columns of ``solve.csv`` (one row per start convention, the project's ``o0`` first).
SOLVE_COLUMNS = (
    "convention",
    "lower_bound",
    "upper_bound",
    "simulated_mean",
    "simulated_ci95",
    "seconds",
    "n_alpha",
    "n_beliefs",
    "stages",
    "episodes",
    "horizon",
    "truncation_bound",
    "seed",
)


def solve_table(
    model: TabularModel, result: PerseusResult, n_episodes: int = 10_000, seed: int = 0
) -> pd.DataFrame:
    """``solve.csv``: bounds at the start and the greedy policy simulated, per convention."""
    rows = []
    H = default_horizon(model)
    for conv in CONVENTIONS:
        mean, ci, trunc = simulate_greedy(
            model, result.alphas, result.actions, n_episodes=n_episodes, seed=seed, convention=conv, horizon=H
        )
        rows.append(
            {
                "convention": conv,
                "lower_bound": result.lower_bound[conv],
                "upper_bound": result.upper_bound[conv],
                "simulated_mean": mean,
                "simulated_ci95": ci,
                "seconds": result.seconds,
                "n_alpha": int(result.alphas.shape[0]),
                "n_beliefs": result.n_beliefs,
                "stages": result.stages,
                "episodes": int(n_episodes),
                "horizon": H,
                "truncation_bound": trunc,
                "seed": int(seed),
            }
        )
    return pd.DataFrame(rows, columns=list(SOLVE_COLUMNS))


def alpha_table(model: TabularModel, result: PerseusResult) -> pd.DataFrame:
    """``alpha.csv``: one row per vector, its action (index and name), one column per state."""
    frame = pd.DataFrame(result.alphas, columns=[f"s:{name}" for name in model.state_names])
    frame.insert(0, "action_name", [model.action_names[a] for a in result.actions])
    frame.insert(0, "action", result.actions.astype(np.int64))
    return frame


def write_solution(out_dir, tables: dict) -> None:
    """Write each ``name -> DataFrame`` as ``out_dir/name`` atomically (after all are built)."""
    from pathlib import Path

    from saem_repro.io import write_csv

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ArgumentError(f"--out {str(out_dir)!r}: exists and is not a directory")
    for name, frame in tables.items():
        write_csv(frame, out / name)
