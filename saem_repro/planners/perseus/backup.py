"""Point-based backups (the package docstring's ``backup(b)``) and one Perseus stage.

Every kernel reads the CSR model of :mod:`.sparse`; workspaces are allocated once per
call and reused across beliefs, so the inner loops allocate nothing.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from saem_repro.models.tabular import TabularModel
from saem_repro.planners.perseus.sparse import (
    NEG_INF,
    SparseModel,
    _check_alphas,
    _check_beliefs,
    _kernel_args_no_ao,
    sparse_model,
)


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


#: Beliefs whose products :func:`_values_full_rows` accumulates per pass over ``alphaT``.
VALUE_BLOCK = 8


@njit(cache=True)
def _values_full_rows(beliefs, alphaT, n_alpha, vals, arg):
    """``vals[k], arg[k] = max, argmax_i sum_s beliefs[k, s] alphaT[s, i]`` for beliefs read
    over all states, :data:`VALUE_BLOCK` beliefs per pass over ``alphaT`` (S, n_alpha): each
    sum still runs over ``s`` ascending (the numbers of :func:`_argmax_dot` over all
    states), zero entries skipped (they add ``+-0.0``), and ``alphaT`` is read once per
    block rather than once per belief (it is ``8 S n_alpha`` bytes)."""
    n, S = beliefs.shape
    acc = np.empty((VALUE_BLOCK, n_alpha))
    for k0 in range(0, n, VALUE_BLOCK):
        m = min(VALUE_BLOCK, n - k0)
        acc[:, :] = 0.0
        for s in range(S):
            arow = alphaT[s]
            for q in range(m):
                w = beliefs[k0 + q, s]
                if w == 0.0:
                    continue
                row = acc[q]
                for i in range(n_alpha):
                    row[i] += w * arow[i]
        for q in range(m):
            vals[k0 + q], arg[k0 + q] = _argmax_row(acc[q], n_alpha)


@njit(cache=True)
def _values(beliefs, b_lo, b_hi, b_idx, alphas, n_alpha):
    """``max_i b . alpha_i`` and its argmax for every belief, row ``k`` read over the
    states ``b_idx[b_lo[k]:b_hi[k]]`` (:func:`~.sparse._belief_supports`)."""
    n = beliefs.shape[0]
    vals = np.empty(n)
    arg = np.zeros(n, dtype=np.int64)
    alphaT = np.ascontiguousarray(alphas[:n_alpha].T)
    if b_idx.size == beliefs.shape[1] and np.all(b_hi - b_lo == b_idx.size):
        _values_full_rows(beliefs, alphaT, n_alpha, vals, arg)
        return vals, arg
    tmp = np.empty(n_alpha)
    for k in range(n):
        lo = b_lo[k]
        hi = b_hi[k]
        vals[k], arg[k] = _argmax_dot(alphaT, n_alpha, beliefs[k], b_idx[lo:hi], hi - lo, tmp)
    return vals, arg


@njit(cache=True)
def _perseus_stage(beliefs, b_lo, b_hi, b_idx, alphas, actions, order, model):
    """One Perseus stage over the belief set: ``(vectors, actions, witnesses, n_backups)``.

    Beliefs are visited in ``order`` (a random permutation), skipping those already
    improved; this draws uniformly from the not-yet-improved set as the paper does.
    Row ``k`` is read over ``b_idx[b_lo[k]:b_hi[k]]`` (:func:`~.sparse._belief_supports`);
    a backup works on the belief's support (its positive entries, ascending).
    ``model`` is :attr:`SparseModel.kernel_args`.
    """
    S, A, n_obs, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val = model
    n_b = beliefs.shape[0]
    n_alpha = alphas.shape[0]
    vold, arg = _values(beliefs, b_lo, b_hi, b_idx, alphas, n_alpha)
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
    supp_ws = np.empty(S, dtype=np.int64)
    for k in range(n_b):
        idx = order[k]
        if vnew[idx] >= vold[idx]:
            continue
        b = beliefs[idx]
        lo = b_lo[idx]
        ns = b_hi[idx] - lo
        if ns == S:  # a row read over all states: its support proper
            ns = _support(b, supp_ws)
            supp = supp_ws[:ns]
        else:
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
                v = _dot_sparse(vec, beliefs[j], b_idx[b_lo[j] : b_hi[j]], b_hi[j] - b_lo[j])
                if v > vnew[j]:
                    vnew[j] = v
        n_new += 1
    return new[:n_new].copy(), new_act[:n_new].copy(), new_wit[:n_new].copy(), n_backups


def point_backup(model: TabularModel | SparseModel, beliefs, alphas):
    """Point-based backups (module docstring) of the set ``alphas`` (n, S) at each row of
    ``beliefs`` (k, S): ``(vectors (k, S), actions (k,), successors (k, n_obs))``."""
    sm = model if isinstance(model, SparseModel) else sparse_model(model)
    B = _check_beliefs(beliefs, sm.S)
    al = _check_alphas(alphas, sm.S)
    return _backup_many(B, al, *_kernel_args_no_ao(sm))
