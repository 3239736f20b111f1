"""Numba kernels: the SAEM statistic of a stochastic finite-state controller (footnote 2).

The controller (:mod:`saem_repro.policies.fsc`) adds a node sequence ``n_0..n_T`` to each
trajectory: ``n_0 ~ iota(. | o_0)``, ``u_t ~ pi(. | n_t, o_t)`` and, after ``o_{t+1}``,
``n_{t+1} ~ eta(. | n_t, o_{t+1})``. The complete-data log-likelihood of a prefix
``xi_it`` (eq. 36) then has one count term per law,

    log p(xi_it) = const + sum c^{pi}_it log pi + sum c^{eta}_it log eta + sum c^{iota}_it log iota,

so eq. 38 becomes three tables with the same weights (eq. 30):

    S_pi[n, o, u]    = (1/m) sum_i 1/(T_i+1) sum_t w_it #{s <= t: (n_s, o_s, u_s) = (n, o, u)},
    S_eta[n, o', n'] = (1/m) sum_i 1/(T_i+1) sum_t w_it #{1 <= s <= t: (n_{s-1}, o_s, n_s) = (n, o', n')},
    S_iota[o, n]     = (1/m) sum_i 1/(T_i+1) sum_t w_it 1[(o_0, n_0) = (o, n)].

Each event at step ``s`` receives ``G_s = sum_{t >= s} w_t`` (one backward pass), exactly as
in :mod:`saem_repro.sampling.kernels`; the terminal variant weights every event by ``r_T``.

Randomness and blocks are those of :mod:`saem_repro.sampling.kernels` (same seeds, same
:data:`~saem_repro.sampling.kernels.N_BLOCKS` blocks, same block-order reduction), so the
result is bit-identical for any thread count. Uniforms of one trajectory, in order: ``T``
(not for the finite variant), ``x_0``, ``o_0`` (POMDP), ``n_0`` (only if ``N > 1``), then
per step ``u_t``, ``x_{t+1}`` and, when ``t < T``, ``o_{t+1}`` (POMDP) and ``n_{t+1}`` (only
if ``N > 1``). With ``N = 1`` no node uniform is drawn and the action table is the
memoryless policy, so trajectories, accumulation order and hence ``S_pi`` are
bit-identical to :func:`saem_repro.sampling.kernels.statistic_kernel`.

The flat accumulator holds ``S_pi`` (``N*O*A``), then ``S_eta`` (``N*O*N``), then
``S_iota`` (``O*N``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from saem_repro.sampling.kernels import (
    N_BLOCKS,
    VARIANT_TERMINAL,
    alias_draw,
    next_uniform,
    reduce_blocks,
    trajectory_length,
    trajectory_seed,
)


@njit(cache=True)
def fill_fsc_trajectory(
    T,
    ratio,
    n_states,
    n_obs,
    n_actions,
    n_nodes,
    is_pomdp,
    layout,
    tab_thr,
    tab_out,
    tab_alt,
    pol_thr,
    pol_out,
    pol_alt,
    pol_width,
    node_layout,
    nod_thr,
    nod_out,
    nod_alt,
    r01,
    pi_out,
    eta_out,
    w_out,
    offset,
    s0,
    s1,
    s2,
    s3,
):
    """Sample steps ``0..T`` of the POMDP with the controller; returns ``(n_0 event, state)``.

    Writes ``pi_out[offset + t] = (n_t*O + o_t)*A + u_t``, ``eta_out[offset + t] =
    (n_{t-1}*O + o_t)*N + n_t`` for ``t >= 1`` (entry ``t = 0`` is unused) and
    ``w_out[offset + t] = ratio^t r_t``. ``layout`` is the model layout of
    :func:`saem_repro.sampling.kernels.fill_trajectory`; ``pol_*`` the alias rows of
    ``pi`` (row ``n*O + o``, width ``pol_width``); ``node_layout = (eta offset, eta width,
    iota offset, iota width)`` into ``nod_*`` (rows ``n*O + o'`` of ``eta``, then rows ``o``
    of ``iota``). The returned event is ``o_0*N + n_0``.
    """
    start_off = layout[0]
    start_w = layout[1]
    p_off = layout[2]
    p_w = layout[3]
    o_off = layout[4]
    o_w = layout[5]
    z_off = layout[6]
    z_w = layout[7]
    eta_off = node_layout[0]
    eta_w = node_layout[1]
    iota_off = node_layout[2]
    iota_w = node_layout[3]
    u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
    s = alias_draw(tab_thr, tab_out, tab_alt, start_off, start_w, u)
    if is_pomdp:
        u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
        x = alias_draw(tab_thr, tab_out, tab_alt, z_off + s * z_w, z_w, u)
    else:
        x = s
    node = np.int64(0)
    if n_nodes > 1:
        u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
        node = alias_draw(nod_thr, nod_out, nod_alt, iota_off + x * iota_w, iota_w, u)
    first = x * n_nodes + node
    bpow = 1.0
    for t in range(T + 1):
        u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
        row_pi = node * n_obs + x
        a = alias_draw(pol_thr, pol_out, pol_alt, row_pi * pol_width, pol_width, u)
        u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
        row = a * n_states + s
        s_next = alias_draw(tab_thr, tab_out, tab_alt, p_off + row * p_w, p_w, u)
        pi_out[np.uint64(offset + t)] = row_pi * n_actions + a
        w_out[np.uint64(offset + t)] = bpow * r01[np.uint64(row * n_states + s_next)]
        bpow *= ratio
        s = s_next
        if t < T:
            if is_pomdp:
                u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
                x = alias_draw(tab_thr, tab_out, tab_alt, o_off + (a * n_states + s) * o_w, o_w, u)
            else:
                x = s
            prev = node
            if n_nodes > 1:
                u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
                node = alias_draw(nod_thr, nod_out, nod_alt, eta_off + (prev * n_obs + x) * eta_w, eta_w, u)
            eta_out[np.uint64(offset + t + 1)] = (prev * n_obs + x) * n_nodes + node
    return first, s0, s1, s2, s3


@njit(cache=True)
def fsc_statistic_block(
    b,
    n_blocks,
    key,
    m,
    variant,
    log_length_param,
    ratio,
    horizon,
    n_states,
    n_obs,
    n_actions,
    n_nodes,
    is_pomdp,
    layout,
    tab_thr,
    tab_out,
    tab_alt,
    pol_thr,
    pol_out,
    pol_alt,
    pol_width,
    node_layout,
    nod_thr,
    nod_out,
    nod_alt,
    r01,
    block_acc,
):
    """Trajectories of block ``b`` (index order) into ``block_acc``; returns their steps."""
    lo = (b * m) // n_blocks
    hi = ((b + 1) * m) // n_blocks
    eta_base = n_nodes * n_obs * n_actions
    iota_base = eta_base + n_nodes * n_obs * n_nodes
    cap = 256
    pi_idx = np.empty(cap, dtype=np.int32)
    eta_idx = np.empty(cap, dtype=np.int32)
    w = np.empty(cap, dtype=np.float64)
    n_steps = 0
    for i in range(lo, hi):
        s0, s1, s2, s3 = trajectory_seed(key, i)
        T, s0, s1, s2, s3 = trajectory_length(variant, log_length_param, horizon, s0, s1, s2, s3)
        if T + 1 > cap:
            cap = max(2 * cap, T + 1)
            pi_idx = np.empty(cap, dtype=np.int32)
            eta_idx = np.empty(cap, dtype=np.int32)
            w = np.empty(cap, dtype=np.float64)
        first, s0, s1, s2, s3 = fill_fsc_trajectory(
            T,
            ratio,
            n_states,
            n_obs,
            n_actions,
            n_nodes,
            is_pomdp,
            layout,
            tab_thr,
            tab_out,
            tab_alt,
            pol_thr,
            pol_out,
            pol_alt,
            pol_width,
            node_layout,
            nod_thr,
            nod_out,
            nod_alt,
            r01,
            pi_idx,
            eta_idx,
            w,
            0,
            s0,
            s1,
            s2,
            s3,
        )
        n_steps += T + 1
        if variant == VARIANT_TERMINAL:
            r_last = w[T]
            for t in range(T + 1):
                block_acc[np.uint64(pi_idx[t])] += r_last
                if t > 0:
                    block_acc[np.uint64(eta_base + eta_idx[t])] += r_last
            block_acc[np.uint64(iota_base + first)] += r_last
        else:
            # The same operations, in the same order, as the memoryless kernel for S_pi.
            inv_len = 1.0 / (T + 1)
            g = 0.0
            for t in range(T, -1, -1):
                g += w[np.uint64(t)]
                block_acc[np.uint64(pi_idx[np.uint64(t)])] += g * inv_len
                if t > 0:
                    block_acc[np.uint64(eta_base + eta_idx[np.uint64(t)])] += g * inv_len
            block_acc[np.uint64(iota_base + first)] += g * inv_len
    return n_steps


@njit(parallel=True, cache=True)
def fsc_statistic_kernel(
    key,
    m,
    variant,
    log_length_param,
    ratio,
    horizon,
    n_states,
    n_obs,
    n_actions,
    n_nodes,
    is_pomdp,
    layout,
    tab_thr,
    tab_out,
    tab_alt,
    pol_thr,
    pol_out,
    pol_alt,
    pol_width,
    node_layout,
    nod_thr,
    nod_out,
    nod_alt,
    r01,
):
    """``(S_flat, env_steps)``: the three FSC statistics (module docstring), divided by ``m``.

    Blocks run in parallel and are reduced in block order (bit-identical for any thread
    count); :func:`fsc_statistic_kernel_serial` runs the same blocks on the calling thread.
    """
    n_blocks = min(N_BLOCKS, m)
    size = n_nodes * n_obs * (n_actions + n_nodes) + n_obs * n_nodes
    acc = np.zeros((n_blocks, size))
    steps = np.zeros(n_blocks, dtype=np.int64)
    for b in prange(n_blocks):
        steps[b] = fsc_statistic_block(
            b,
            n_blocks,
            key,
            m,
            variant,
            log_length_param,
            ratio,
            horizon,
            n_states,
            n_obs,
            n_actions,
            n_nodes,
            is_pomdp,
            layout,
            tab_thr,
            tab_out,
            tab_alt,
            pol_thr,
            pol_out,
            pol_alt,
            pol_width,
            node_layout,
            nod_thr,
            nod_out,
            nod_alt,
            r01,
            acc[b],
        )
    return reduce_blocks(acc, steps, m)


@njit(cache=True)
def fsc_statistic_kernel_serial(
    key,
    m,
    variant,
    log_length_param,
    ratio,
    horizon,
    n_states,
    n_obs,
    n_actions,
    n_nodes,
    is_pomdp,
    layout,
    tab_thr,
    tab_out,
    tab_alt,
    pol_thr,
    pol_out,
    pol_alt,
    pol_width,
    node_layout,
    nod_thr,
    nod_out,
    nod_alt,
    r01,
):
    """:func:`fsc_statistic_kernel` on the calling thread (same blocks, same result)."""
    n_blocks = min(N_BLOCKS, m)
    size = n_nodes * n_obs * (n_actions + n_nodes) + n_obs * n_nodes
    acc = np.zeros((n_blocks, size))
    steps = np.zeros(n_blocks, dtype=np.int64)
    for b in range(n_blocks):
        steps[b] = fsc_statistic_block(
            b,
            n_blocks,
            key,
            m,
            variant,
            log_length_param,
            ratio,
            horizon,
            n_states,
            n_obs,
            n_actions,
            n_nodes,
            is_pomdp,
            layout,
            tab_thr,
            tab_out,
            tab_alt,
            pol_thr,
            pol_out,
            pol_alt,
            pol_width,
            node_layout,
            nod_thr,
            nod_out,
            nod_alt,
            r01,
            acc[b],
        )
    return reduce_blocks(acc, steps, m)


@njit(parallel=True, cache=True)
def fsc_trajectories_kernel(
    key,
    m,
    variant,
    log_length_param,
    horizon,
    offsets,
    n_states,
    n_obs,
    n_actions,
    n_nodes,
    is_pomdp,
    layout,
    tab_thr,
    tab_out,
    tab_alt,
    pol_thr,
    pol_out,
    pol_alt,
    pol_width,
    node_layout,
    nod_thr,
    nod_out,
    nod_alt,
    r01,
):
    """Flat ``(pi_idx, eta_idx, r, first)`` of all trajectories (the streams of
    :func:`fsc_statistic_kernel`; raw rewards), trajectory ``i`` at ``offsets[i]:offsets[i+1]``;
    ``first[i] = o_0*N + n_0``."""
    total = offsets[m]
    pi_idx = np.empty(total, dtype=np.int32)
    eta_idx = np.zeros(total, dtype=np.int32)
    r = np.empty(total, dtype=np.float64)
    first = np.empty(m, dtype=np.int64)
    for i in prange(m):
        s0, s1, s2, s3 = trajectory_seed(key, i)
        T, s0, s1, s2, s3 = trajectory_length(variant, log_length_param, horizon, s0, s1, s2, s3)
        f, s0, s1, s2, s3 = fill_fsc_trajectory(
            T,
            1.0,
            n_states,
            n_obs,
            n_actions,
            n_nodes,
            is_pomdp,
            layout,
            tab_thr,
            tab_out,
            tab_alt,
            pol_thr,
            pol_out,
            pol_alt,
            pol_width,
            node_layout,
            nod_thr,
            nod_out,
            nod_alt,
            r01,
            pi_idx,
            eta_idx,
            r,
            offsets[i],
            s0,
            s1,
            s2,
            s3,
        )
        first[i] = f
    return pi_idx, eta_idx, r, first
