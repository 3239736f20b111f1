"""Stream utilities of the kernels: the length draw that opens every trajectory's stream,
the raw words and uniforms of a stream (tests, benchmarks, plain-Python replays) and the
compiled :class:`numpy.random.SeedSequence` key of a SAEM iteration. The xoshiro256**
primitives themselves are :mod:`saem_repro.sampling.rng`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from saem_repro.sampling.bundles import VARIANT_FINITE
from saem_repro.sampling.rng import next_word, stream_state, to_unit


@njit(cache=True)
def block_lengths(key, lo, hi, var):
    """``(T_j, RNG state after the length draw)`` of trajectories ``lo..hi-1``."""
    n = hi - lo
    lens = np.empty(n, dtype=np.int64)
    states = np.empty((n, 4), dtype=np.uint64)
    for j in range(n):
        r0, r1, r2, r3 = stream_state(key, lo + j)
        if var.code == VARIANT_FINITE:
            T = np.int64(var.horizon)
        else:
            w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
            # Inversion T = floor(log(1 - u) / log p); 1 - u >= 2^-53 bounds T (3655 for
            # p = 0.99), a truncation of probability below 1.2e-16.
            T = np.int64(math.floor(math.log1p(-to_unit(w)) / var.log_length))
        lens[j] = T
        states[j, 0] = r0
        states[j, 1] = r1
        states[j, 2] = r2
        states[j, 3] = r3
    return lens, states


@njit(cache=True)
def lengths(key, m, var):
    """``T_i`` for trajectories ``0..m-1``: the first draw of each stream (see above)."""
    lens, _ = block_lengths(key, 0, m, var)
    return lens


@njit(cache=True)
def words(key, i, n):
    """The first ``n`` words of trajectory stream ``i`` under ``key`` (tests, benchmarks)."""
    out = np.empty(n, dtype=np.uint64)
    r0, r1, r2, r3 = stream_state(key, i)
    for j in range(n):
        out[j], r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
    return out


@njit(cache=True)
def uniforms(key, i, n):
    """The first ``n`` words of stream ``i`` as doubles ``(w >> 11) 2^-53`` in [0, 1)."""
    out = np.empty(n)
    r0, r1, r2, r3 = stream_state(key, i)
    for j in range(n):
        w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
        out[j] = to_unit(w)
    return out


# --------------------------------------------------------------------------------------
# Iteration keys: numpy.random.SeedSequence(entropy=seed, spawn_key=(k,)), compiled
# --------------------------------------------------------------------------------------
# Numba widens 32-bit integer arithmetic to 64 bits, so every step is masked explicitly.
# numpy's constants (INIT_A, MULT_A, INIT_B, MULT_B, MIX_MULT_L, MIX_MULT_R, XSHIFT):
_M32 = np.uint64(0xFFFFFFFF)
_SS_INIT_A, _SS_MULT_A, _SS_INIT_B, _SS_MULT_B = (
    np.uint64(c) for c in (0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED)
)
_SS_MIX_L, _SS_MIX_R, _SS_SHIFT = np.uint64(0xCA01F9DD), np.uint64(0x4973F715), np.uint64(16)


@njit(cache=True)
def _ss_hashmix(value, hash_const):
    value ^= hash_const
    hash_const = (hash_const * _SS_MULT_A) & _M32
    value = (value * hash_const) & _M32
    value ^= value >> _SS_SHIFT
    return value, hash_const


@njit(cache=True)
def _ss_mix(x, y):
    result = (_SS_MIX_L * x - _SS_MIX_R * y) & _M32
    return result ^ (result >> _SS_SHIFT)


@njit(cache=True)
def _uint32_words(n, out, k):
    """Little-endian 32-bit words of the non-negative integer ``n`` (``[0]`` for 0) into
    ``out[k:]``; returns the new end (numpy's ``_int_to_uint32_array``)."""
    out[k] = n & _M32
    k += 1
    n >>= np.uint64(32)
    while n > np.uint64(0):
        out[k] = n & _M32
        k += 1
        n >>= np.uint64(32)
    return k


@njit(cache=True)
def seed_sequence_key(seed, iteration):
    """``SeedSequence(entropy=seed, spawn_key=(iteration,)).generate_state(1, uint64)[0]``
    for ``0 <= seed, iteration < 2**64``: numpy's algorithm (pool of four 32-bit words,
    hashmix/mix, entropy padded to the pool size when a spawn key is present), so the
    compiled SAEM loop derives the same keys as
    :func:`saem_repro.sampling.sampler.iteration_key` without a Python call per iteration."""
    entropy = np.zeros(8, dtype=np.uint64)
    n = _uint32_words(np.uint64(seed), entropy, 0)
    n = max(n, 4)
    n = _uint32_words(np.uint64(iteration), entropy, n)
    pool = np.zeros(4, dtype=np.uint64)
    h = _SS_INIT_A
    for i in range(4):
        pool[i], h = _ss_hashmix(entropy[i], h)
    for i_src in range(4):
        for i_dst in range(4):
            if i_src != i_dst:
                v, h = _ss_hashmix(pool[i_src], h)
                pool[i_dst] = _ss_mix(pool[i_dst], v)
    for i_src in range(4, n):
        for i_dst in range(4):
            v, h = _ss_hashmix(entropy[i_src], h)
            pool[i_dst] = _ss_mix(pool[i_dst], v)
    hb = _SS_INIT_B
    words = np.zeros(2, dtype=np.uint64)
    for i in range(2):
        d = pool[i] ^ hb
        hb = (hb * _SS_MULT_B) & _M32
        d = (d * hb) & _M32
        words[i] = d ^ (d >> _SS_SHIFT)
    return words[0] | (words[1] << np.uint64(32))
