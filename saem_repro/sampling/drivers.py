"""Drivers of the statistic (eq. 38, and its finite-state-controller form) for every
policy kind.

A call splits ``m`` trajectories into the fixed blocks of
:mod:`saem_repro.sampling.kernels`, runs each block with the kernel of the policy's kind
(by the bundle's type, when the driver is compiled: a
:class:`~saem_repro.sampling.kernels.PolicyTables` runs the memoryless blocks, a
:class:`~saem_repro.sampling.kernels.FscTables` those of
:mod:`saem_repro.sampling.fsc_kernels`) into its own accumulator row, and sums the rows
in block order. :func:`statistic_serial` runs the blocks on the calling thread,
:func:`statistic_parallel` spreads them over Numba's threads; the two are bit-identical.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange, types
from numba.extending import overload

from saem_repro.sampling import fsc_kernels
from saem_repro.sampling.bundles import ML_ACTIONS, FscTables
from saem_repro.sampling.kernels import _acc_size, _n_blocks, _reduce, _statistic_block


def _is_controller(pol) -> bool:
    """Typing-time test: is ``pol`` (a Numba type) a controller's bundle?"""
    return isinstance(pol, types.BaseNamedTuple) and pol.instance_class is FscTables


def _acc_size_of(pol):
    """Length of a block's accumulator row for ``pol`` (implemented per kind below)."""
    raise NotImplementedError  # only compiled, through the overload


def _block(model, pol, var, key, m, b, n_blocks, acc, steps):
    """Block ``b`` of ``n_blocks`` into ``acc[b]``, ``steps[b]``, by the policy's kind."""
    raise NotImplementedError


def _sum_blocks(model, pol, acc, steps, m):
    """``(S_flat, env_steps)``: the accumulators summed in block order, divided by ``m``."""
    raise NotImplementedError


# The kind is chosen when a driver is compiled (by the bundle's type), so a memoryless
# run compiles no controller code (that doubled the first call's compile time).
@overload(_acc_size_of, jit_options={"cache": True})
def _ol_acc_size_of(pol):
    if _is_controller(pol):
        return lambda pol: fsc_kernels._fsc_acc_size(pol)
    return lambda pol: _acc_size(pol)


@overload(_block, jit_options={"cache": True})
def _ol_block(model, pol, var, key, m, b, n_blocks, acc, steps):
    if _is_controller(pol):
        return lambda model, pol, var, key, m, b, n_blocks, acc, steps: fsc_kernels._fsc_block(
            model, pol, var, key, m, b, n_blocks, acc, steps
        )
    return lambda model, pol, var, key, m, b, n_blocks, acc, steps: _statistic_block(
        model, pol, var, key, m, b, n_blocks, acc, steps
    )


@overload(_sum_blocks, jit_options={"cache": True})
def _ol_sum_blocks(model, pol, acc, steps, m):
    if _is_controller(pol):
        return lambda model, pol, acc, steps, m: fsc_kernels._fsc_reduce(
            pol, model.layout[ML_ACTIONS], acc, steps, m
        )
    return lambda model, pol, acc, steps, m: _reduce(pol, model.layout[ML_ACTIONS], acc, steps, m)


@njit(cache=True)
def _buffers(pol, m):
    """``(n_blocks, acc, steps)``: the block count for ``m`` trajectories, one zeroed
    accumulator row per block (its length set by the policy kind) and one step count per
    block."""
    n_blocks = _n_blocks(m)
    return n_blocks, np.zeros((n_blocks, _acc_size_of(pol))), np.zeros(n_blocks, dtype=np.int64)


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
