"""Numba kernels: trajectory sampling and the SAEM count statistic (eqs. 30-31, 36-38).

Everything here is an ``@njit`` function on plain arrays and scalars; validation and
table construction live in :mod:`saem_repro.sampling.sampler`. The kernels compute, for ``m``
trajectories ``xi_i`` of length ``T_i + 1``,

    S[x, u] = (1/m) sum_i 1/(T_i + 1) sum_{t=0}^{T_i} w_it c_it^{xu}            (eq. 38)

with ``w_it = b(t) r_it`` (eq. 30) and ``c_it^{xu}`` the number of visits of the
input-action pair ``(x, u)`` in the prefix ``0..t`` (eq. 36). Because
``sum_t w_t c_t^{xu} = sum_s 1[(x_s, u_s) = (x, u)] G_s`` with ``G_s = sum_{t >= s} w_t``,
one backward pass over the trajectory buffer costs O(T) instead of O(T^2).

Randomness. Trajectory ``i`` of a call with key ``key`` draws all of its uniforms from
its own xoshiro256** stream, seeded by SplitMix64 from ``(key, i)``. Trajectories are
grouped into at most :data:`N_BLOCKS` contiguous blocks (a number that does not depend
on the thread count); each block is processed sequentially into its own accumulator and
the accumulators are summed in block order. The result is therefore a pure function of
``(key, inputs)``, bit-identical for any number of Numba threads.

Uniforms consumed by one trajectory, in this order: one for ``T`` (not for the finite
variant), one for ``x_0``, one for ``o_0`` (POMDP only), then per step ``t``: one for
``u_t``, one for ``x_{t+1}``, and for a POMDP one for ``o_{t+1}`` when ``t < T`` (the last
step needs no further observation); :meth:`saem_repro.sampling.sampler.SaemSampler.uniforms_used`
counts them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

#: Variant codes shared with :mod:`saem_repro.sampling.sampler`.
VARIANT_INFINITE = 0  # eqs. 30-31, 38: T ~ (1-delta) delta^T, w_t = (gamma/delta)^t r_t
VARIANT_FINITE = 1  # Section 5.1, eqs. 33-34: T = H, w_t = r_t / (H+1) folded into 1/(T+1)
VARIANT_TERMINAL = 2  # Section 3, eqs. 15-16: T ~ (1-gamma) gamma^T, weight r_T on all counts

#: Fixed number of trajectory blocks (upper bound; fewer when m is smaller). Changing it
#: changes the floating-point summation order, hence the low bits of the statistic.
N_BLOCKS = 64

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
# Separates the trajectory-index input of the seed hash from the key input.
_INDEX_SALT = np.uint64(0xD1B54A32D192ED03)
_TWO_POW_M53 = 1.0 / 9007199254740992.0


@njit(cache=True)
def splitmix64_mix(z):
    """SplitMix64 finaliser: a bijective 64-bit mixing function."""
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def trajectory_seed(key, i):
    """xoshiro256** state ``(s0, s1, s2, s3)`` of trajectory ``i`` under ``key``.

    The trajectory seed ``h = mix(key ^ mix(i + salt))`` is expanded into four words by
    the SplitMix64 sequence ``mix(h + k * golden)``, the seeding recommended for xoshiro.
    """
    h = splitmix64_mix(key ^ splitmix64_mix(np.uint64(i) + _INDEX_SALT))
    s0 = splitmix64_mix(h + _GOLDEN)
    s1 = splitmix64_mix(h + _GOLDEN * np.uint64(2))
    s2 = splitmix64_mix(h + _GOLDEN * np.uint64(3))
    s3 = splitmix64_mix(h + _GOLDEN * np.uint64(4))
    return s0, s1, s2, s3


@njit(cache=True)
def next_uniform(s0, s1, s2, s3):
    """One xoshiro256** step: ``(u, s0, s1, s2, s3)`` with ``u`` in [0, 1), 53 bits."""
    x = s1 * np.uint64(5)
    x = (x << np.uint64(7)) | (x >> np.uint64(57))
    result = x * np.uint64(9)
    t = s1 << np.uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = (s3 << np.uint64(45)) | (s3 >> np.uint64(19))
    # The 53-bit value fits an int64, whose conversion to double is one instruction.
    return float(np.int64(result >> np.uint64(11))) * _TWO_POW_M53, s0, s1, s2, s3


@njit(cache=True)
def build_alias(indptr, probs):
    """Walker/Vose alias tables ``(threshold, alias)`` for every CSR row of ``probs``.

    ``probs`` holds the positive entries of each row (any positive scale: each row is
    normalised by its own total, so rows of file-based models that sum to 1 only within
    rounding are fine). Entry ``k`` of a row of length ``n`` is chosen with probability
    ``(threshold[k] + sum_{j: alias[j] = k, j != k} (1 - threshold[j])) / n``. ``alias``
    holds global positions, so an outcome's index and its reward are looked up at the
    same position. Leftover entries (rounding) get threshold 1: they are positive
    entries, so rounding can never select an entry outside the row's support.
    """
    n_rows = indptr.size - 1
    n = probs.size
    threshold = np.empty(n)
    alias = np.empty(n, dtype=np.int64)
    scaled = np.empty(n)
    width = 0
    for row in range(n_rows):
        width = max(width, indptr[row + 1] - indptr[row])
    small = np.empty(width, dtype=np.int64)
    large = np.empty(width, dtype=np.int64)
    for row in range(n_rows):
        lo = indptr[row]
        hi = indptr[row + 1]
        total = 0.0
        for k in range(lo, hi):
            total += probs[k]
        n_small = 0
        n_large = 0
        for k in range(lo, hi):
            scaled[k] = probs[k] * (hi - lo) / total
            if scaled[k] < 1.0:
                small[n_small] = k
                n_small += 1
            else:
                large[n_large] = k
                n_large += 1
        while n_small > 0 and n_large > 0:
            n_small -= 1
            k_small = small[n_small]
            k_large = large[n_large - 1]
            threshold[k_small] = scaled[k_small]
            alias[k_small] = k_large
            scaled[k_large] = (scaled[k_large] + scaled[k_small]) - 1.0
            if scaled[k_large] < 1.0:
                n_large -= 1
                small[n_small] = k_large
                n_small += 1
        for j in range(n_large):
            threshold[large[j]] = 1.0
            alias[large[j]] = large[j]
        for j in range(n_small):
            threshold[small[j]] = 1.0
            alias[small[j]] = small[j]
    return threshold, alias


@njit(cache=True)
def alias_draw(threshold, outcome, alternative, offset, width, u):
    """The outcome of the fixed-width alias row starting at ``offset``, for one uniform ``u``.

    ``v = u * width`` gives the column ``j = floor(v)`` and an independent fraction
    ``v - j`` (53 - log2(width) bits) that decides between the column's own outcome and its
    alias. Rows have a fixed width per table (padded with zero-probability columns whose
    threshold is 0), so no row-length lookup stands between the state and the draw, and
    the choice is made arithmetically: no branch to mispredict on random outcomes. The
    state-to-state dependency chain of a step is then one round of (independent) loads.
    """
    v = u * width
    j = min(np.int64(v), width - 1)
    # Unsigned indices: Numba adds a negative-index wrap-around to every signed access,
    # which here costs more than the draw itself (measured: Hallway 33 -> 21 ns/step).
    k = np.uint64(offset + j)
    keep = np.int64(v - j < threshold[k])
    alt = np.int64(alternative[k])
    return alt + keep * (np.int64(outcome[k]) - alt)


@njit(cache=True)
def trajectory_length(variant, log_length_param, horizon, s0, s1, s2, s3):
    """``(T, state)``: ``T = H`` (finite) or a geometric draw with ``P(T >= k) = p^k``.

    Inversion ``T = floor(log(1 - u) / log p)``; since ``1 - u >= 2^-53`` the largest
    possible draw is ``floor(-36.74 / log p)`` (3655 for p = 0.99), a truncation of
    probability below 1.2e-16.
    """
    if variant == VARIANT_FINITE:
        return horizon, s0, s1, s2, s3
    u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
    T = np.int64(math.floor(math.log1p(-u) / log_length_param))
    return T, s0, s1, s2, s3


@njit(cache=True)
def fill_trajectory(
    T,
    ratio,
    n_states,
    n_actions,
    is_pomdp,
    layout,
    tab_thr,
    tab_out,
    tab_alt,
    pol_thr,
    pol_out,
    pol_alt,
    pol_width,
    r01,
    xu_out,
    w_out,
    offset,
    s0,
    s1,
    s2,
    s3,
):
    """Sample steps ``0..T`` into ``xu_out[offset + t] = x_t * A + u_t`` and
    ``w_out[offset + t] = ratio^t r_t``; returns the RNG state.

    ``tab_*`` hold the model's fixed-width alias rows (see :func:`alias_draw`), one table
    after another; ``layout = (start offset, start width, P offset, P width, O offset,
    O width, Z0 offset, Z0 width)``: row ``a*S + s`` of ``P`` is ``P[a, s, :]``, row
    ``a*S + s'`` of ``O`` is ``O[a, s', :]``, row ``s`` of ``Z0`` the first-observation law.
    ``pol_*`` is the policy's table, one row of width ``pol_width`` per input. ``x_t`` is
    the policy input (state for an MDP, current observation for a POMDP) and
    ``r_t = r01[(u_t*S + s_t)*S + s_{t+1}]`` the reward of the sampled transition
    (``s_{T+1}`` is sampled too, to observe ``r_T``).
    """
    start_off = layout[0]
    start_w = layout[1]
    p_off = layout[2]
    p_w = layout[3]
    o_off = layout[4]
    o_w = layout[5]
    z_off = layout[6]
    z_w = layout[7]
    u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
    s = alias_draw(tab_thr, tab_out, tab_alt, start_off, start_w, u)
    if is_pomdp:
        u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
        x = alias_draw(tab_thr, tab_out, tab_alt, z_off + s * z_w, z_w, u)
    else:
        x = s
    bpow = 1.0
    for t in range(T + 1):
        u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
        a = alias_draw(pol_thr, pol_out, pol_alt, x * pol_width, pol_width, u)
        u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
        row = a * n_states + s
        s_next = alias_draw(tab_thr, tab_out, tab_alt, p_off + row * p_w, p_w, u)
        xu_out[np.uint64(offset + t)] = x * n_actions + a
        w_out[np.uint64(offset + t)] = bpow * r01[np.uint64(row * n_states + s_next)]
        bpow *= ratio
        s = s_next
        if is_pomdp:
            if t < T:
                # o_{t+1} ~ O[u_t, s_{t+1}, :]
                u, s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
                x = alias_draw(tab_thr, tab_out, tab_alt, o_off + (a * n_states + s) * o_w, o_w, u)
        else:
            x = s
    return s0, s1, s2, s3


@njit(cache=True)
def statistic_block(
    b,
    n_blocks,
    key,
    m,
    variant,
    log_length_param,
    ratio,
    horizon,
    n_states,
    n_actions,
    is_pomdp,
    layout,
    tab_thr,
    tab_out,
    tab_alt,
    pol_thr,
    pol_out,
    pol_alt,
    pol_width,
    r01,
    block_acc,
):
    """Trajectories of block ``b`` (in index order) into ``block_acc``; returns their steps.

    One buffer per block, grown by doubling: no allocation per trajectory.
    """
    lo = (b * m) // n_blocks
    hi = ((b + 1) * m) // n_blocks
    cap = 256
    xu = np.empty(cap, dtype=np.int32)
    w = np.empty(cap, dtype=np.float64)
    n_steps = 0
    for i in range(lo, hi):
        s0, s1, s2, s3 = trajectory_seed(key, i)
        T, s0, s1, s2, s3 = trajectory_length(variant, log_length_param, horizon, s0, s1, s2, s3)
        if T + 1 > cap:
            # Geometric lengths have a long tail; growing by doubling keeps this rare.
            cap = max(2 * cap, T + 1)
            xu = np.empty(cap, dtype=np.int32)
            w = np.empty(cap, dtype=np.float64)
        s0, s1, s2, s3 = fill_trajectory(
            T,
            ratio,
            n_states,
            n_actions,
            is_pomdp,
            layout,
            tab_thr,
            tab_out,
            tab_alt,
            pol_thr,
            pol_out,
            pol_alt,
            pol_width,
            r01,
            xu,
            w,
            0,
            s0,
            s1,
            s2,
            s3,
        )
        n_steps += T + 1
        if variant == VARIANT_TERMINAL:
            # Eqs. 15-16: the terminal reward weights every visit of the trajectory.
            r_last = w[T]
            for t in range(T + 1):
                block_acc[np.uint64(xu[t])] += r_last
        else:
            # Reverse-cumulative form of sum_t w_t c_t^{xu}: visit s gets G_s.
            inv_len = 1.0 / (T + 1)
            g = 0.0
            for t in range(T, -1, -1):
                g += w[np.uint64(t)]
                block_acc[np.uint64(xu[np.uint64(t)])] += g * inv_len
    return n_steps


@njit(cache=True)
def reduce_blocks(acc, steps, m):
    """Sum the block accumulators in block order and divide by ``m`` (fixed rounding)."""
    n_blocks, n_xu = acc.shape
    out = np.zeros(n_xu)
    total_steps = 0
    for b in range(n_blocks):
        total_steps += steps[b]
        for j in range(n_xu):
            out[j] += acc[b, j]
    inv_m = 1.0 / m
    for j in range(n_xu):
        out[j] *= inv_m
    return out, total_steps


@njit(parallel=True, cache=True)
def statistic_kernel(
    key,
    m,
    variant,
    log_length_param,
    ratio,
    horizon,
    n_states,
    n_inputs,
    n_actions,
    is_pomdp,
    layout,
    tab_thr,
    tab_out,
    tab_alt,
    pol_thr,
    pol_out,
    pol_alt,
    pol_width,
    r01,
):
    """``(S, env_steps)``: the statistic of eq. 38 (variant-specific weights, see module doc).

    ``S`` is flat (n_inputs * n_actions) and already divided by ``m``; ``env_steps`` is
    ``sum_i (T_i + 1)``. Blocks run in parallel; within a block, trajectories run in index
    order into the block's accumulator, and accumulators are summed in block order.
    """
    n_blocks = min(N_BLOCKS, m)
    acc = np.zeros((n_blocks, n_inputs * n_actions))
    steps = np.zeros(n_blocks, dtype=np.int64)
    for b in prange(n_blocks):
        steps[b] = statistic_block(
            b,
            n_blocks,
            key,
            m,
            variant,
            log_length_param,
            ratio,
            horizon,
            n_states,
            n_actions,
            is_pomdp,
            layout,
            tab_thr,
            tab_out,
            tab_alt,
            pol_thr,
            pol_out,
            pol_alt,
            pol_width,
            r01,
            acc[b],
        )
    return reduce_blocks(acc, steps, m)


@njit(cache=True)
def statistic_kernel_serial(
    key,
    m,
    variant,
    log_length_param,
    ratio,
    horizon,
    n_states,
    n_inputs,
    n_actions,
    is_pomdp,
    layout,
    tab_thr,
    tab_out,
    tab_alt,
    pol_thr,
    pol_out,
    pol_alt,
    pol_width,
    r01,
):
    """:func:`statistic_kernel` on the calling thread: the same blocks in the same order,
    hence bit-identical output, without the thread pool's start-up cost (which dominates
    for small ``m``: a few hundred microseconds, tens of milliseconds on a loaded machine)."""
    n_blocks = min(N_BLOCKS, m)
    acc = np.zeros((n_blocks, n_inputs * n_actions))
    steps = np.zeros(n_blocks, dtype=np.int64)
    for b in range(n_blocks):
        steps[b] = statistic_block(
            b,
            n_blocks,
            key,
            m,
            variant,
            log_length_param,
            ratio,
            horizon,
            n_states,
            n_actions,
            is_pomdp,
            layout,
            tab_thr,
            tab_out,
            tab_alt,
            pol_thr,
            pol_out,
            pol_alt,
            pol_width,
            r01,
            acc[b],
        )
    return reduce_blocks(acc, steps, m)


@njit(cache=True)
def lengths_kernel(key, m, variant, log_length_param, horizon):
    """``T_i`` for trajectories ``0..m-1``: the first draw of each stream (see above)."""
    lengths = np.empty(m, dtype=np.int64)
    for i in range(m):
        s0, s1, s2, s3 = trajectory_seed(key, i)
        T, s0, s1, s2, s3 = trajectory_length(variant, log_length_param, horizon, s0, s1, s2, s3)
        lengths[i] = T
    return lengths


@njit(parallel=True, cache=True)
def trajectories_kernel(
    key,
    m,
    variant,
    log_length_param,
    horizon,
    offsets,
    n_states,
    n_actions,
    is_pomdp,
    layout,
    tab_thr,
    tab_out,
    tab_alt,
    pol_thr,
    pol_out,
    pol_alt,
    pol_width,
    r01,
):
    """Flat ``(xu, r)`` of all trajectories, trajectory ``i`` at ``offsets[i]:offsets[i+1]``.

    Uses exactly the streams of :func:`statistic_kernel`; rewards are raw (``ratio = 1``).
    """
    total = offsets[m]
    xu = np.empty(total, dtype=np.int32)
    r = np.empty(total, dtype=np.float64)
    for i in prange(m):
        s0, s1, s2, s3 = trajectory_seed(key, i)
        T, s0, s1, s2, s3 = trajectory_length(variant, log_length_param, horizon, s0, s1, s2, s3)
        fill_trajectory(
            T,
            1.0,
            n_states,
            n_actions,
            is_pomdp,
            layout,
            tab_thr,
            tab_out,
            tab_alt,
            pol_thr,
            pol_out,
            pol_alt,
            pol_width,
            r01,
            xu,
            r,
            offsets[i],
            s0,
            s1,
            s2,
            s3,
        )
    return xu, r


@njit(cache=True)
def uniforms_kernel(key, i, n):
    """The first ``n`` uniforms of trajectory stream ``i`` under ``key`` (for tests)."""
    out = np.empty(n)
    s0, s1, s2, s3 = trajectory_seed(key, i)
    for j in range(n):
        out[j], s0, s1, s2, s3 = next_uniform(s0, s1, s2, s3)
    return out
