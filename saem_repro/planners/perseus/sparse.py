"""The model in the CSR form the Perseus kernels read, and the argument checks.

:class:`SparseModel` holds ``P`` and ``O`` row-compressed (only positive entries), so a
backup costs the support sizes rather than ``S^2``; the helpers unpack it into the
positional argument tuples of the Numba kernels. It is taken from the model's sparse
matrices (:attr:`~saem_repro.models.tabular.TabularModel.transitions` and
``observations``) without any dense ``(A, S, S)`` or ``(S, S)`` array: its memory is
about ``24 nnz_P + 16 (nnz_O + nnz_Z0) + 16 A S + 8 (A + 1) S`` bytes (index,
probability and reward per transition; index and probability per observation entry;
two row pointers per row; ``r`` and ``start``) -- 6 MB for RockSample(7, 8).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from saem_repro.errors import ArgumentError
from saem_repro.models.sparse import DENSE_VIEW_MAX_BYTES, dense_bytes
from saem_repro.models.tabular import TabularModel

#: Start conventions (module docstring): project ("o0") and literature ("b0").
CONVENTIONS = ("o0", "b0")


NEG_INF = -np.inf


@dataclass(frozen=True)
class SparseModel:
    """The model's arrays in the CSR form the kernels read.

    ``p_ptr`` (A*S + 1,), ``p_idx``, ``p_val``: row ``a*S + s`` lists the ``s'`` with
    ``P[a, s, s'] > 0``; ``rewards`` (nnz_P,) holds ``R[a, s, s']`` on those entries
    (aligned with ``p_val``; for simulation). ``o_ptr`` (A*S + 1,), ``o_idx``, ``o_val``:
    row ``a*S + s'`` lists the ``o`` with ``O[a, s', o] > 0`` (an MDP observes its state:
    ``O[a, s', :] = e_{s'}``). ``z_ptr`` (S + 1,), ``z_idx``, ``z_val``: row ``s`` of the
    first-observation distribution ``Z0[s, :]``. ``r`` (S, A) expected rewards,
    ``start`` (S,).
    """

    S: int
    A: int
    n_obs: int
    gamma: float
    p_ptr: np.ndarray
    p_idx: np.ndarray
    p_val: np.ndarray
    rewards: np.ndarray
    o_ptr: np.ndarray
    o_idx: np.ndarray
    o_val: np.ndarray
    r: np.ndarray
    start: np.ndarray
    z_ptr: np.ndarray
    z_idx: np.ndarray
    z_val: np.ndarray

    @property
    def has_dense_view(self) -> bool:
        """Whether the model's dense ``(A, S, S)`` views fit
        :data:`~saem_repro.models.sparse.DENSE_VIEW_MAX_BYTES` (then the solver keeps the
        dense formulation's arithmetic where it differs in rounding)."""
        return dense_bytes(self.A, self.S, self.S) <= DENSE_VIEW_MAX_BYTES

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


def _csr_arrays(matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(ptr, idx, val)`` (int64, int64, float64) of a canonical CSR matrix (sorted
    indices, positive entries only: what :func:`_csr` gives for its dense form)."""
    return (
        np.ascontiguousarray(matrix.indptr, dtype=np.int64),
        np.ascontiguousarray(matrix.indices, dtype=np.int64),
        np.ascontiguousarray(matrix.data, dtype=np.float64),
    )


def _identity_csr(n_rows: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR of ``n_rows // n`` stacked ``(n, n)`` identities: row ``a*n + s`` is ``e_s``."""
    return (
        np.arange(n_rows + 1, dtype=np.int64),
        np.tile(np.arange(n, dtype=np.int64), n_rows // n),
        np.ones(n_rows),
    )


def sparse_model(model: TabularModel) -> SparseModel:
    """CSR arrays of ``model`` (a POMDP; an MDP is treated as observing its state).

    The model's canonical CSR matrices hold exactly the positive entries of ``P`` and
    ``O`` in row-major order, so the arrays equal those of the dense views entry for entry.
    """
    S, A = model.n_states, model.n_actions
    p_ptr, p_idx, p_val = _csr_arrays(model.transitions)
    if model.is_pomdp:
        o_ptr, o_idx, o_val = _csr_arrays(model.observations)
        z_ptr, z_idx, z_val = _csr(np.asarray(model.initial_observation))
        n_obs = model.n_observations
    else:
        o_ptr, o_idx, o_val = _identity_csr(A * S, S)
        z_ptr, z_idx, z_val = _identity_csr(S, S)
        n_obs = S
    return SparseModel(
        S=S,
        A=A,
        n_obs=n_obs,
        gamma=float(model.discount),
        p_ptr=p_ptr,
        p_idx=p_idx,
        p_val=p_val,
        rewards=np.ascontiguousarray(model.transition_rewards, dtype=np.float64),
        o_ptr=o_ptr,
        o_idx=o_idx,
        o_val=o_val,
        r=np.ascontiguousarray(model.r),
        start=np.array(model.start),
        z_ptr=z_ptr,
        z_idx=z_idx,
        z_val=z_val,
    )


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


def _kernel_args_no_ao(sm: SparseModel) -> tuple:
    return (sm.S, sm.A, sm.n_obs, sm.gamma, sm.r, sm.p_ptr, sm.p_idx, sm.p_val, sm.o_ptr, sm.o_idx, sm.o_val)


def _graph_args(sm: SparseModel) -> tuple:
    return (sm.S, sm.gamma, sm.r, sm.p_ptr, sm.p_idx, sm.p_val, sm.o_ptr, sm.o_idx, sm.o_val)


@njit(cache=True)
def _support_counts(B):
    """Number of positive entries of each row of ``B`` (n, S)."""
    counts = np.zeros(B.shape[0], dtype=np.int64)
    for k in range(B.shape[0]):
        c = 0
        for s in range(B.shape[1]):
            if B[k, s] > 0.0:
                c += 1
        counts[k] = c
    return counts


@njit(cache=True)
def _fill_support(B, ptr, idx):
    """``idx[ptr[k]:ptr[k + 1]]`` = the positive entries' columns of row ``k``, ascending."""
    for k in range(B.shape[0]):
        j = ptr[k]
        for s in range(B.shape[1]):
            if B[k, s] > 0.0:
                idx[j] = s
                j += 1


def _csr_support(B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(ptr (n + 1,), idx (nnz,))``: the CSR supports of the rows of ``B`` (n, S), the
    columns of positive entries ascending (:func:`_csr`'s), in ``8 (n + 1 + nnz)`` bytes
    and no temporary of ``B``'s size."""
    B = np.ascontiguousarray(B, dtype=np.float64)
    ptr = np.zeros(B.shape[0] + 1, dtype=np.int64)
    np.cumsum(_support_counts(B), out=ptr[1:])
    idx = np.empty(int(ptr[-1]), dtype=np.int64)
    _fill_support(B, ptr, idx)
    return ptr, idx


#: Share of the belief set's entries above which :func:`_belief_supports` stores no
#: supports: their indices (8 bytes each) would cost more memory than a scan of the
#: dense rows costs time (beliefs of a 10^5-state grid hold about half the states).
SUPPORT_DENSITY = 0.25


def _belief_supports(B: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(lo (n,), hi (n,), idx)``: row ``k`` of ``B`` (n, S) is read over the states
    ``idx[lo[k]:hi[k]]``. Sparse rows (at most :data:`SUPPORT_DENSITY` of the entries
    positive) get their CSR supports; otherwise every row reads all ``S`` states
    (``idx = arange(S)``), which gives the same sums: the zero entries add ``+-0.0``
    to a sum that starts at ``+0.0``."""
    counts = _support_counts(B)
    n, S = B.shape
    if counts.sum() > SUPPORT_DENSITY * n * S:
        return np.zeros(n, dtype=np.int64), np.full(n, S, dtype=np.int64), np.arange(S, dtype=np.int64)
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr[1:])
    idx = np.empty(int(ptr[-1]), dtype=np.int64)
    _fill_support(B, ptr, idx)
    return ptr[:-1].copy(), ptr[1:].copy(), idx
