"""Drivers of the statistic (eq. 38, and its finite-state-controller form) for every
policy kind.

A call splits ``m`` trajectories into the fixed blocks of
:mod:`saem_repro.sampling.kernels`, runs each block with the kernel of the policy's kind
(``pol.layout[PL_KIND]``: :data:`~saem_repro.sampling.kernels.POLICY_MEMORYLESS` or
:data:`~saem_repro.sampling.kernels.POLICY_FSC`, whose blocks live in
:mod:`saem_repro.sampling.fsc_kernels`) into its own accumulator row, and sums the rows
in block order. :func:`statistic_serial` runs the blocks on the calling thread,
:func:`statistic_parallel` spreads them over Numba's threads; the two are bit-identical.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from saem_repro.sampling import fsc_kernels
from saem_repro.sampling.kernels import (
    ML_ACTIONS,
    PL_KIND,
    POLICY_FSC,
    _acc_size,
    _n_blocks,
    _reduce,
    _statistic_block,
)


@njit(cache=True)
def _buffers(pol, m):
    """``(n_blocks, acc, steps)``: the block count for ``m`` trajectories, one zeroed
    accumulator row per block (its length set by the policy kind) and one step count per
    block."""
    n_blocks = _n_blocks(m)
    size = fsc_kernels._fsc_acc_size(pol) if pol.layout[PL_KIND] == POLICY_FSC else _acc_size(pol)
    return n_blocks, np.zeros((n_blocks, size)), np.zeros(n_blocks, dtype=np.int64)


@njit(cache=True)
def _block(model, pol, var, key, m, b, n_blocks, acc, steps):
    """Block ``b`` of ``n_blocks`` into ``acc[b]``, ``steps[b]``, by the policy's kind."""
    if pol.layout[PL_KIND] == POLICY_FSC:
        fsc_kernels._fsc_block(model, pol, var, key, m, b, n_blocks, acc, steps)
    else:
        _statistic_block(model, pol, var, key, m, b, n_blocks, acc, steps)


@njit(cache=True)
def _sum_blocks(model, pol, acc, steps, m):
    """``(S_flat, env_steps)``: the accumulators summed in block order, divided by ``m``."""
    if pol.layout[PL_KIND] == POLICY_FSC:
        return fsc_kernels._fsc_reduce(pol, model.layout[ML_ACTIONS], acc, steps, m)
    return _reduce(pol, model.layout[ML_ACTIONS], acc, steps, m)


@njit(cache=True)
def statistic_serial(model, pol, var, key, m):
    """``(S, env_steps)`` of ``m`` trajectories under ``key`` on the calling thread.

    Parameters
    ----------
    model : ModelTables
        The model bundle (:func:`saem_repro.sampling.kernels.model_tables`).
    pol : PolicyTables
        A memoryless policy's tables (:func:`saem_repro.sampling.kernels.policy_tables`)
        or a controller's (:func:`saem_repro.sampling.fsc_kernels.fsc_policy_tables`).
    var : VariantParams
        The mixture variant.
    key : numpy.uint64
        The call's key: trajectory ``i`` draws from the stream ``(key, i)``.
    m : int
        Number of trajectories (> 0).

    Returns
    -------
    S : numpy.ndarray, shape (n_inputs * A,) or, for a controller, (N O A + N O N + O N,)
        Eq. (38)'s statistic divided by ``m``, flat (memoryless: ``S[x * A + u]``; a
        controller's layout is given in :mod:`saem_repro.sampling.fsc_kernels`).
    env_steps : int
        Environment steps sampled.

    The same blocks in the same order as :func:`statistic_parallel`, hence bit-identical
    output, without the thread pool's start-up cost (which dominates for small ``m``).
    """
    n_blocks, acc, steps = _buffers(pol, m)
    for b in range(n_blocks):
        _block(model, pol, var, key, m, b, n_blocks, acc, steps)
    return _sum_blocks(model, pol, acc, steps, m)


@njit(parallel=True, cache=True)
def statistic_parallel(model, pol, var, key, m):
    """:func:`statistic_serial` with the blocks spread over Numba's threads."""
    n_blocks, acc, steps = _buffers(pol, m)
    for b in prange(n_blocks):
        _block(model, pol, var, key, m, b, n_blocks, acc, steps)
    return _sum_blocks(model, pol, acc, steps, m)
