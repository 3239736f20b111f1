"""Upper bounds: the fast informed bound and its sawtooth tightening at belief points.

Every iterate of either is an upper bound on ``V*``; both start from bounds that hold
(``max r / (1 - gamma)``, resp. the fast informed bound) and only move down.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from saem_repro.models.tabular import TabularModel
from saem_repro.planners.perseus.backup import O_entry, _clear, _propagate, _support
from saem_repro.planners.perseus.sparse import (
    NEG_INF,
    SparseModel,
    _check_beliefs,
    _csr_support,
    _kernel_args_no_ao,
    sparse_model,
)


@njit(cache=True)
def _fib(Q, tol, max_sweeps, S, A, n_obs, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val):
    """Fast informed bound sweeps (Jacobi, from an upper bound) on ``Q`` in place:
    ``(sweeps, converged)``.

    Per ``(s, a)`` only the observations reachable from ``s`` under ``a`` are touched (kept
    in ascending order): an unreachable one adds ``max_a' 0 = +0.0`` to the sum, which
    changes nothing, so a sweep costs ``O(A * sum_rows |supp P| |supp O|)``, not
    ``O(S A^2 n_obs)``."""
    Qn = np.empty_like(Q)
    acc = np.zeros((n_obs, A))
    seen = np.zeros(n_obs, dtype=np.bool_)
    obs = np.empty(n_obs, dtype=np.int64)
    sweeps = 0
    while sweeps < max_sweeps:
        delta = 0.0
        for s in range(S):
            for a in range(A):
                n_seen = 0
                row = a * S + s
                for j in range(p_ptr[row], p_ptr[row + 1]):
                    s2 = p_idx[j]
                    p = p_val[j]
                    row2 = a * S + s2
                    for jj in range(o_ptr[row2], o_ptr[row2 + 1]):
                        w = p * o_val[jj]
                        o = o_idx[jj]
                        if not seen[o]:
                            seen[o] = True
                            obs[n_seen] = o
                            n_seen += 1
                        for a2 in range(A):
                            acc[o, a2] += w * Q[s2, a2]
                _insertion_sort(obs, n_seen)
                tot = 0.0
                for k in range(n_seen):
                    o = obs[k]
                    m = acc[o, 0]
                    for a2 in range(1, A):
                        if acc[o, a2] > m:
                            m = acc[o, a2]
                    tot += m
                    acc[o, :] = 0.0
                    seen[o] = False
                v = r[s, a] + gamma * tot
                d = abs(v - Q[s, a])
                if d > delta:
                    delta = d
                Qn[s, a] = v
        Q[:, :] = Qn
        sweeps += 1
        if delta <= tol:
            return sweeps, True
    return sweeps, False


@njit(cache=True)
def _insertion_sort(x, n):
    """Sort ``x[:n]`` ascending in place (``n`` is a row's handful of observations)."""
    for i in range(1, n):
        v = x[i]
        j = i - 1
        while j >= 0 and x[j] > v:
            x[j + 1] = x[j]
            j -= 1
        x[j + 1] = v


@njit(cache=True)
def _sawtooth_value(b, supp, n_supp, corner, gap, n_corner, pts, pt_ptr, pt_idx, n_pts, fib_q, A):
    """Upper bound at ``b``: ``min(FIB(b), c.b + min_k phi_k(b) gap_k)`` with
    ``phi_k(b) = min_{s in supp b_k} b(s) / b_k(s)`` and ``gap_k = v_k - c.b_k <= 0``.

    The points are ``n_corner`` implicit corners ``e_s`` (``gap[:n_corner]``; 0 or ``S``
    of them, stored as nothing: ``phi = b(s)``, so only ``s`` in ``supp b`` can lower the
    minimum) followed by the ``n_pts`` rows of ``pts`` (``gap[n_corner:]``)."""
    cb = 0.0
    for k in range(n_supp):
        s = supp[k]
        cb += corner[s] * b[s]
    best = 0.0
    if n_corner > 0:
        for k in range(n_supp):
            s = supp[k]
            v = b[s] * gap[s]
            if v < best:
                best = v
    for k in range(n_pts):
        g = gap[n_corner + k]
        if g >= best:
            continue
        phi = np.inf
        for j in range(pt_ptr[k], pt_ptr[k + 1]):
            s = pt_idx[j]
            ratio = b[s] / pts[k, s]
            if ratio < phi:
                phi = ratio
                if phi == 0.0:
                    break
        v = phi * g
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
def _sawtooth_backup(b, supp, ns, corner, gap, n_corner, pts, pt_ptr, pt_idx, fib_q, model, ws):
    """``max_a [r(b,a) + gamma sum_o P(o|b,a) UB(tau(b,a,o))]`` at the belief ``b`` with
    support ``supp[:ns]``, ``UB`` the sawtooth bound of :func:`_sawtooth_value`. ``ws`` is
    the workspace ``(pa, mark, touched, nb, nsupp, prob)`` of :func:`_sawtooth_sweeps`."""
    S, A, n_obs, gamma, r, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val = model
    pa, mark, touched, nb, nsupp, prob = ws
    n_pts = pts.shape[0]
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
                nb, nsupp, m, corner, gap, n_corner, pts, pt_ptr, pt_idx, n_pts, fib_q, A
            )
            for q in range(m):
                nb[nsupp[q]] = 0.0
        _clear(pa, mark, touched, n_t)
        val += gamma * fut
        if val > best:
            best = val
    return best


@njit(cache=True)
def _corner_gap(b, supp, ns, corner, value):
    """``min(value - c . b, 0)``: the gap of a point below the corner plane."""
    cb = 0.0
    for q in range(ns):
        s = supp[q]
        cb += corner[s] * b[s]
    return min(value - cb, 0.0)


@njit(cache=True)
def _sawtooth_sweeps(pts, pt_ptr, pt_idx, values, corner, fib_q, max_sweeps, tol, model, k_lo, k_hi):
    """Gauss-Seidel upper-bound backups at the points (HSVI-style sawtooth, Hauskrecht 2000):
    ``v_k <- min(v_k, max_a [r(b_k,a) + gamma sum_o P(o|b_k,a) UB(tau(b_k,a,o))])``. Every
    update keeps ``v_k >= V*(b_k)`` because the backup of an upper bound is one.

    The points are the ``S`` corners ``e_s`` (implicit: ``values[:S]``), then the rows of
    ``pts`` (``values[S:]``), swept in that order; only points ``k_lo .. k_hi - 1`` are
    backed up (consecutive ranges make one sweep in pieces, the same numbers as one call).
    ``model`` is :attr:`SparseModel.kernel_args`."""
    S = model[0]
    n_obs = model[2]
    n_pts = pts.shape[0]
    gap = np.empty(S + n_pts)
    unit = np.zeros(S)
    unit_supp = np.empty(1, dtype=np.int64)
    for s in range(S):
        unit[s] = 1.0
        unit_supp[0] = s
        gap[s] = _corner_gap(unit, unit_supp, 1, corner, values[s])
        unit[s] = 0.0
    for k in range(n_pts):
        lo = pt_ptr[k]
        gap[S + k] = _corner_gap(
            pts[k], pt_idx[lo : pt_ptr[k + 1]], pt_ptr[k + 1] - lo, corner, values[S + k]
        )
    ws = (
        np.zeros(S),
        np.zeros(S, dtype=np.bool_),
        np.empty(S, dtype=np.int64),
        np.zeros(S),
        np.empty(S, dtype=np.int64),
        np.empty(n_obs),
    )
    sweeps = 0
    while sweeps < max_sweeps:
        delta = 0.0
        for k in range(k_lo, k_hi):
            if k < S:
                unit[k] = 1.0
                unit_supp[0] = k
                b, supp, ns = unit, unit_supp, 1
            else:
                b = pts[k - S]
                lo = pt_ptr[k - S]
                ns = pt_ptr[k - S + 1] - lo
                supp = pt_idx[lo : lo + ns]
            best = _sawtooth_backup(b, supp, ns, corner, gap, S, pts, pt_ptr, pt_idx, fib_q, model, ws)
            if best < values[k]:
                d = values[k] - best
                if d > delta:
                    delta = d
                values[k] = best
                gap[k] = _corner_gap(b, supp, ns, corner, best)
            if k < S:
                unit[k] = 0.0
        sweeps += 1
        if delta <= tol:
            break
    return sweeps


def fast_informed_bound(
    model: TabularModel | SparseModel, tol: float = 1e-9, max_sweeps: int = 100_000, deadline=None
) -> np.ndarray:
    """The fast informed bound ``Q`` (S, A) (module docstring); ``max_a b . Q[:, a] >= V*(b)``.

    The sweeps start from ``max r / (1 - gamma)`` and decrease monotonically to the bound, so
    ``Q`` is an upper bound after every sweep: with ``deadline`` (``time.perf_counter``) the
    sweeps run in pieces and stop at it (at least one sweep), the same numbers as
    without it when it is not reached.
    """
    sm = model if isinstance(model, SparseModel) else sparse_model(model)
    r_max = float(sm.r.max())
    Q = np.full((sm.S, sm.A), r_max / (1.0 - sm.gamma))
    ka = _kernel_args_no_ao(sm)
    if deadline is None:
        _fib(Q, tol, max_sweeps, *ka)
        return Q
    run_in_pieces(lambda n: _fib(Q, tol, n, *ka)[1], max_sweeps, deadline)
    return Q


def run_in_pieces(sweep, max_sweeps: int, deadline) -> int:
    """Call ``sweep(n)`` (run up to ``n`` sweeps of a resumable iteration, return whether it
    converged) in pieces of 1, 2, 4, ... sweeps (doubling while a piece takes under half
    a second) until it converges, ``max_sweeps`` are done or ``deadline`` passes (one piece
    at least); returns the sweeps run. Resumable means the pieces give the numbers of one
    call with ``max_sweeps``."""
    done, size = 0, 1
    while done < max_sweeps:
        n = min(size, max_sweeps - done)
        ts = time.perf_counter()
        converged = sweep(n)
        done += n
        if converged or time.perf_counter() >= deadline:
            break
        if time.perf_counter() - ts < 0.25:
            size *= 2
    return done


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
    values, corner = _sawtooth_run(sm, pts, Q, max_sweeps, None, tol)
    return values[sm.S :], corner, Q


def stacked_products(points: np.ndarray, M: np.ndarray, stack: bool) -> np.ndarray:
    """``points @ M`` for the points (k, S); with ``stack``, computed as the last ``k``
    rows of ``[I_S; points] @ M`` -- the product of the dense formulation whose first
    ``S`` rows are the corners. BLAS rounds a row differently with the matrix's height,
    so small models (``stack``) reproduce the earlier bounds bit for bit; large ones
    never build the ``(S, S)`` identity."""
    S = points.shape[1]
    if not stack:
        return points @ M
    return (np.vstack([np.eye(S), points]) @ M)[S:]


def _sawtooth_run(sm: SparseModel, points, Q, max_sweeps: int, deadline=None, tol: float = 1e-9):
    """Sawtooth sweeps over the ``S`` corners ``e_s`` and ``points`` (k, S): returns
    ``(values (S + k,), corner (S,))``, corners first. After each sweep the corner values
    become the backed-up ones (they bound every belief through the interpolation). Stops
    after ``max_sweeps``, at convergence (no value moved by more than ``tol`` relative) or
    at ``deadline`` (``time.perf_counter``): no sweep starts when the last one's duration
    would carry it past the deadline, and a sweep still running at the deadline stops
    between pieces (:func:`_sweep`) -- the values are upper bounds after every backup."""
    corner = Q.max(axis=1)
    values = np.concatenate([corner, np.max(stacked_products(points, Q, sm.has_dense_view), axis=1)])
    ptr, idx = _csr_support(points)
    ka = _kernel_args_no_ao(sm)
    sweep_time = 0.0
    for k in range(max_sweeps):
        if deadline is not None and k > 0 and time.perf_counter() + sweep_time > deadline:
            break
        before = values.copy()
        ts = time.perf_counter()
        complete = _sweep(points, ptr, idx, values, corner, Q, ka, deadline)
        sweep_time = time.perf_counter() - ts
        corner = np.minimum(corner, values[: sm.S])
        if not complete or np.max(before - values) <= tol * max(1.0, float(np.abs(values).max())):
            break
    return values, corner


#: First piece of a sweep under a deadline (corners; the points' first piece is one
#: point); pieces double while they take less than half :data:`SWEEP_PIECE_SECONDS`, so
#: the deadline is checked about that often.
SWEEP_PIECE = 64
SWEEP_PIECE_SECONDS = 0.5


def _sweep(points, ptr, idx, values, corner, Q, ka, deadline) -> bool:
    """One Gauss-Seidel sawtooth sweep over the corners and ``points``; with a
    ``deadline`` in pieces, stopping at it (every value is an upper bound at all times).
    Returns whether the sweep completed."""
    n = values.size
    if deadline is None:
        _sawtooth_sweeps(points, ptr, idx, values, corner, Q, 1, 0.0, ka, 0, n)
        return True
    S = corner.size
    # corners cost one row of P each, a point its support times every point's: the
    # points' pieces start again from one point, so a wide point set cannot overrun
    # the deadline by a piece sized on the corners
    lo, size = 0, SWEEP_PIECE
    while lo < n:
        if time.perf_counter() >= deadline:
            return False
        hi = min(S if lo < S else n, lo + size)
        ts = time.perf_counter()
        _sawtooth_sweeps(points, ptr, idx, values, corner, Q, 1, 0.0, ka, lo, hi)
        if hi == S:
            size = 1
        elif time.perf_counter() - ts < SWEEP_PIECE_SECONDS / 2:
            size *= 2
        lo = hi
    return True


def sawtooth_at(beliefs, points, values, corner, Q) -> np.ndarray:
    """The sawtooth upper bound (see :func:`sawtooth_upper_bound`) at each row of ``beliefs``
    (k, S), from ``points`` (n, S) with their ``values`` (n,)."""
    B = np.atleast_2d(np.asarray(beliefs, dtype=np.float64))
    pts = np.ascontiguousarray(points, dtype=np.float64)
    ptr, idx = _csr_support(pts)
    cb = pts @ corner
    gap = np.minimum(np.asarray(values) - cb, 0.0)
    out = np.empty(B.shape[0])
    supp = np.empty(B.shape[1], dtype=np.int64)
    for k, b in enumerate(B):
        ns = _support(b, supp)
        out[k] = _sawtooth_value(b, supp, ns, corner, gap, 0, pts, ptr, idx, pts.shape[0], Q, Q.shape[1])
    return out
