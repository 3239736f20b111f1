"""The belief set: start beliefs of both conventions and reachable beliefs by simulation."""

from __future__ import annotations

import hashlib

import numpy as np
import scipy.sparse
from numba import njit

from saem_repro.errors import check_int
from saem_repro.models.sparse import entry_keys
from saem_repro.models.tabular import TabularModel
from saem_repro.planners.perseus.backup import _clear, _propagate, _support
from saem_repro.planners.perseus.bounds import fast_informed_bound
from saem_repro.planners.perseus.simulate import _observation_columns
from saem_repro.planners.perseus.sparse import sparse_model


def start_beliefs(model: TabularModel) -> tuple[np.ndarray, np.ndarray]:
    """``(beliefs (k, S), weights (k,))``: ``b_0^{o}`` and ``P(o_0 = o)`` over possible ``o``.

    ``b_0^{o}(s) = start(s) Z0(s, o) / P(o_0 = o)``. An MDP observes its state
    (``Z0 = I``), so its start beliefs are the corners ``e_s`` of the possible start
    states, built without the ``(S, S)`` identity.
    """
    start = np.asarray(model.start)
    if not model.is_pomdp:
        keep = np.flatnonzero(start > 0)
        out = np.zeros((keep.size, start.size))
        out[np.arange(keep.size), keep] = 1.0  # start(s) * 1 / start(s), exactly
        return out, start[keep].copy()
    joint = start[:, None] * np.asarray(model.initial_observation)  # (S, n_obs)
    p_o = joint.sum(axis=0)
    keep = np.flatnonzero(p_o > 0)
    return np.ascontiguousarray((joint[:, keep] / p_o[keep]).T), p_o[keep]


def _draw(rng: np.random.Generator, p: np.ndarray) -> int:
    """One index drawn from the row ``p`` (n,) normalised by its own total (the rule of
    the sampling kernels' alias tables), by one uniform ``u = rng.random()``:
    ``min {k : u < c_k}`` with ``c = cumsum(p) / sum(p)``.

    This is ``Generator.choice(n, p=p)``'s algorithm (same uniform, same normalised
    cumulative sums, same index), without its check that ``p`` sums to 1 within 1.5e-8,
    which rejects rows a ``.pomdp`` file prints to six decimals. Only indices with
    ``p_k > 0`` can come out: ``c`` is flat across a zero entry and the last positive
    entry's ``c`` is exactly 1 > u. (So drawing from a row's positive entries alone picks
    the same entry as drawing from the dense row.)
    """
    cdf = np.cumsum(p)
    cdf /= cdf[-1]
    return int(cdf.searchsorted(rng.random(), side="right"))


def _belief_key(b: np.ndarray) -> bytes:
    """A 128-bit digest of ``b`` rounded to 9 decimals: beliefs that round alike are one
    point of the set (a digest, not the bytes, so the set of keys costs 16 bytes a belief
    rather than ``8 S``)."""
    return hashlib.blake2b(np.round(b, 9).tobytes(), digest_size=16).digest()


class _DenseSteps:
    """Belief-set simulation on the dense views ``P``, ``O``, ``Z0`` (small models: the
    arithmetic of earlier releases, so their belief sets stay the same bit for bit)."""

    def __init__(self, model: TabularModel):
        S, A = model.n_states, model.n_actions
        self.P = np.asarray(model.P)
        self.O = np.asarray(model.O) if model.is_pomdp else np.broadcast_to(np.eye(S), (A, S, S))
        self.Z0 = np.asarray(model.initial_observation)

    def first_observation(self, rng, s: int) -> int:
        return _draw(rng, self.Z0[s])

    def observed_start(self, b0: np.ndarray, o: int) -> np.ndarray:
        b = b0 * self.Z0[:, o]
        return b / b.sum()

    def greedy(self, b: np.ndarray, Q: np.ndarray) -> int:
        return int(np.argmax(b @ Q))

    def step(self, rng, b: np.ndarray, s: int, a: int) -> tuple[np.ndarray, int]:
        """Draw ``s' ~ P[a, s, :]``, ``o ~ O[a, s', :]``; return ``(tau(b, a, o), s')``."""
        s = _draw(rng, self.P[a, s])
        o = _draw(rng, self.O[a, s])
        b = (b @ self.P[a]) * self.O[a, :, o]
        return b / b.sum(), s


class _SparseSteps:
    """Belief-set simulation on the CSR matrices (the belief update in a Numba kernel):
    each step costs the transitions out of the belief's support and ``O(S)`` passes over
    the dense belief row."""

    def __init__(self, model: TabularModel):
        self.S = S = model.n_states
        self.P = model.transitions
        self.obs = model.observations
        self.sm = sparse_model(model)
        self.columns = _observation_columns(self.sm)
        self.supp = np.empty(S, dtype=np.int64)
        self.ws = (np.zeros(S), np.zeros(S, dtype=np.bool_), np.empty(S, dtype=np.int64), np.zeros(S))
        if self.obs is not None:
            Z0 = scipy.sparse.csr_array(np.asarray(model.initial_observation))
            Z0.sort_indices()
            self.Z0, self.z_keys = Z0, entry_keys(Z0)

    @staticmethod
    def _lookup(matrix, keys: np.ndarray, rows: np.ndarray, col: int) -> np.ndarray:
        """``matrix[rows, col]`` of a canonical CSR matrix by binary search in its entry
        keys (:func:`~saem_repro.models.sparse.entry_keys`), shape ``rows.shape``."""
        want = rows.astype(np.int64) * np.int64(matrix.shape[1]) + np.int64(col)
        pos = np.minimum(np.searchsorted(keys, want), max(keys.size - 1, 0))
        return np.where(keys[pos] == want, matrix.data[pos], 0.0)

    def _row_draw(self, rng, matrix, row: int) -> int:
        lo, hi = matrix.indptr[row], matrix.indptr[row + 1]
        return int(matrix.indices[lo + _draw(rng, matrix.data[lo:hi])])

    def first_observation(self, rng, s: int) -> int:
        return s if self.obs is None else self._row_draw(rng, self.Z0, s)

    def observed_start(self, b0: np.ndarray, o: int) -> np.ndarray:
        supp = np.flatnonzero(b0 > 0)
        b = np.zeros(self.S)
        b[supp] = b0[supp] * (
            (supp == o).astype(float) if self.obs is None else self._lookup(self.Z0, self.z_keys, supp, o)
        )
        return b / b.sum()

    def greedy(self, b: np.ndarray, Q: np.ndarray) -> int:
        supp = np.flatnonzero(b)
        return int(np.argmax(b[supp] @ Q[supp]))

    def step(self, rng, b: np.ndarray, s: int, a: int) -> tuple[np.ndarray, int]:
        """As :meth:`_DenseSteps.step` (the same draws), the update ``b`` in place from the
        rows ``a*S + supp(b)`` of ``P`` and the column ``o`` of ``O[a]`` (:func:`_sparse_tau`)."""
        S = self.S
        s = self._row_draw(rng, self.P, a * S + s)
        o = s if self.obs is None else self._row_draw(rng, self.obs, a * S + s)
        ns = _support(b, self.supp)
        sm = self.sm
        _sparse_tau(
            b, self.supp, ns, a, a * sm.n_obs + o, S, *self.columns, sm.p_ptr, sm.p_idx, sm.p_val, self.ws
        )
        return b, s


@njit(cache=True)
def _pairwise_leaf(a, lo, n):
    """NumPy's pairwise-sum leaf of ``a[lo:lo + n]`` (``n <= 128``): eight accumulators."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        k = lo + i
        r0, r1, r2, r3 = r0 + a[k], r1 + a[k + 1], r2 + a[k + 2], r3 + a[k + 3]
        r4, r5, r6, r7 = r4 + a[k + 4], r5 + a[k + 5], r6 + a[k + 6], r7 + a[k + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise_sum(a, n):
    """``a[:n].sum()`` as NumPy sums a contiguous float64 array (halves cut to multiples of
    8 down to leaves of at most 128, :func:`_pairwise_leaf`), so the normaliser matches
    ``np.sum`` bit for bit; the recursion unrolled on an explicit stack."""
    if n <= 128:
        return _pairwise_leaf(a, 0, n)
    st_lo = np.zeros(64, dtype=np.int64)
    st_n = np.zeros(64, dtype=np.int64)
    st_state = np.zeros(64, dtype=np.int64)
    st_left = np.zeros(64)
    st_n[0] = n
    sp = 1
    ret = 0.0
    while sp > 0:
        t = sp - 1
        m = st_n[t]
        if m <= 128:
            ret = _pairwise_leaf(a, st_lo[t], m)
            sp -= 1
            continue
        half = m // 2
        half -= half % 8
        if st_state[t] == 0:  # the left half first
            st_state[t] = 1
            st_lo[sp], st_n[sp], st_state[sp] = st_lo[t], half, 0
            sp += 1
        elif st_state[t] == 1:  # then the right half
            st_left[t] = ret
            st_state[t] = 2
            st_lo[sp], st_n[sp], st_state[sp] = st_lo[t] + half, m - half, 0
            sp += 1
        else:
            ret = st_left[t] + ret
            sp -= 1
    return ret


@njit(cache=True)
def _sparse_tau(b, supp, ns, a, col, S, oc_ptr, oc_idx, oc_val, p_ptr, p_idx, p_val, ws):
    """``b <- tau(b, a, o)`` in place (``col = a * n_obs + o``), the numbers of the dense
    formulation ``(b @ P[a]) * O[a, :, o]`` normalised by its ``np.sum``: ``pa`` summed
    over the support ``supp[:ns]`` (ascending) in the order of SciPy's product, the
    normaliser by :func:`_pairwise_sum` over the dense row. ``ws`` is
    ``(pa, mark, touched, ocol)``."""
    pa, mark, touched, ocol = ws
    n_t = _propagate(b, supp, ns, a, S, p_ptr, p_idx, p_val, pa, mark, touched)
    for j in range(oc_ptr[col], oc_ptr[col + 1]):
        ocol[oc_idx[j]] = oc_val[j]
    for k in range(ns):
        b[supp[k]] = 0.0
    for t in range(n_t):
        s2 = touched[t]
        b[s2] = pa[s2] * ocol[s2]
    for j in range(oc_ptr[col], oc_ptr[col + 1]):
        ocol[oc_idx[j]] = 0.0
    _clear(pa, mark, touched, n_t)
    total = _pairwise_sum(b, S)
    for t in range(n_t):
        b[touched[t]] /= total


def collect_beliefs(
    model: TabularModel,
    n_beliefs: int,
    seed: int = 0,
    episode_length: int = 50,
    explore: float = 0.5,
    Q=None,
    dense: bool | None = None,
) -> np.ndarray:
    """A set of ``n_beliefs`` distinct reachable beliefs (n, S) by simulation.

    Starts with ``start`` and every ``b_0^{o}``; then runs episodes of ``episode_length``
    steps from a start drawn with either convention, taking a uniformly random action with
    probability ``explore`` and otherwise the action greedy for ``Q`` (default: the fast
    informed bound), so that both the neighbourhood of good behaviour and the rest of the
    reachable space are covered. NumPy ``Generator(seed)``: a pure function of the arguments.
    Draws go through :func:`_draw`, so any row the model reader accepts can be sampled.

    ``dense`` chooses the arithmetic: the dense views ``P``, ``O`` (True) or the CSR
    matrices (False; the same draws, belief updates equal up to rounding); by default the
    dense views where the model has them (:attr:`~saem_repro.models.tabular.TabularModel.has_dense_view`).
    The result takes ``8 n S`` bytes.
    """
    n_beliefs = check_int("n_beliefs", n_beliefs, low=1)
    rng = np.random.default_rng(seed)
    A = model.n_actions
    dense = model.has_dense_view if dense is None else bool(dense)
    steps = _DenseSteps(model) if dense else _SparseSteps(model)
    Q = fast_informed_bound(model) if Q is None else Q
    b0 = np.asarray(model.start, dtype=np.float64)
    starts, _ = start_beliefs(model)
    # Every start belief is kept even when there are more than n_beliefs of them.
    capacity = max(n_beliefs, 1 + starts.shape[0])
    out = np.empty((capacity, model.n_states))
    n_out = 0
    seen: set[bytes] = set()

    def add(b) -> bool:
        nonlocal n_out
        k = _belief_key(b)
        if k in seen:
            return False
        seen.add(k)
        out[n_out] = b
        n_out += 1
        return True

    add(b0)
    for b in starts:
        add(b)
    stall = 0
    while n_out < n_beliefs and stall < 20 * episode_length:
        s = _draw(rng, b0)
        b = steps.observed_start(b0, steps.first_observation(rng, s)) if rng.random() < 0.5 else b0.copy()
        for _ in range(episode_length):
            a = int(rng.integers(A)) if rng.random() < explore else steps.greedy(b, Q)
            b, s = steps.step(rng, b, s, a)
            stall = 0 if add(b) else stall + 1
            if n_out >= n_beliefs:
                break
    return out if n_out == capacity else out[:n_out].copy()
