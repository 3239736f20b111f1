"""Random streams of every compiled sampler: SplitMix64-seeded xoshiro256** words.

Trajectory (or episode) ``i`` of a call with 64-bit key ``key`` draws its words from its
own xoshiro256** stream whose state is :func:`stream_state` ``(key, i)``; a word becomes a
double in [0, 1) by :func:`to_unit`. The SAEM kernels, the finite-state-controller
kernels, the baselines' episodes and Perseus' simulation all draw through these four
functions, so one ``(key, i)`` means one stream everywhere. The plain-Python replay of
the same streams is :class:`saem_repro.oracles.reference.Stream`.

Every function is ``@njit`` and allocation-free; :func:`next_word` is inlined into the
callers' loops (its state travels in four registers, not in an array).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["mix", "next_word", "stream_state", "to_unit"]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
# Separates the trajectory-index input of the seed hash from the key input.
_INDEX_SALT = np.uint64(0xD1B54A32D192ED03)
_TWO_POW_M53 = 1.0 / 9007199254740992.0
_U11 = np.uint64(11)


@njit(cache=True, _nrt=False)
def mix(z):
    """SplitMix64 finaliser: a bijective 64-bit mixing function of a ``uint64``."""
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@njit(cache=True, _nrt=False)
def stream_state(key, i):
    """xoshiro256** state ``(s0, s1, s2, s3)`` of stream ``i`` under ``key``.

    The stream seed ``h = mix(key ^ mix(i + salt))`` is expanded into four words by
    the SplitMix64 sequence ``mix(h + k * golden)``, ``k = 1..4``, the seeding recommended
    for xoshiro.

    Parameters
    ----------
    key : uint64
        The call's key.
    i : int
        Index of the trajectory (or episode) within the call.

    Returns
    -------
    tuple of four uint64
    """
    h = mix(key ^ mix(np.uint64(i) + _INDEX_SALT))
    return (
        mix(h + _GOLDEN),
        mix(h + _GOLDEN * np.uint64(2)),
        mix(h + _GOLDEN * np.uint64(3)),
        mix(h + _GOLDEN * np.uint64(4)),
    )


@njit(cache=True, _nrt=False, inline="always")
def next_word(s0, s1, s2, s3):
    """One xoshiro256** step: ``(word, s0, s1, s2, s3)`` (the word and the new state)."""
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
    return result, s0, s1, s2, s3


@njit(cache=True, _nrt=False)
def to_unit(w):
    """The top 53 bits of a word as a double in [0, 1) (int64 -> double is one instruction)."""
    return float(np.int64(w >> _U11)) * _TWO_POW_M53
