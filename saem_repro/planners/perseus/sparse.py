"""The model in the CSR form the Perseus kernels read, and the argument checks.

:class:`SparseModel` holds ``P`` and ``O`` row-compressed (only positive entries), so a
backup costs the support sizes rather than ``S^2``; the helpers unpack it into the
positional argument tuples of the Numba kernels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from saem_repro.errors import ArgumentError
from saem_repro.models.tabular import TabularModel

#: Start conventions (module docstring): project ("o0") and literature ("b0").
CONVENTIONS = ("o0", "b0")


NEG_INF = -np.inf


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


def _csr_support(B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ptr, idx, _ = _csr(B)
    return ptr, idx
