"""The previous kernels' primitives (fixed-width float alias rows), kept for the model-free
baselines (:mod:`saem_repro.learners.baselines`), which still sample with them.

Same seeding as :mod:`saem_repro.sampling.kernels` (``trajectory_seed`` equals its
``_seed``; ``uniforms_kernel`` and ``lengths_kernel`` equal its ``uniforms`` and
``lengths``) but the old draw rule: a uniform ``u`` picks column ``floor(u W)`` of a
fixed-width row of ``(threshold, outcome, alternative)`` float/int arrays and the
fraction decides. :func:`legacy_tables` builds those rows for a model. New code should
use the packed tables of :mod:`saem_repro.sampling.kernels`; this module goes when the
baselines move to them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from saem_repro.sampling.kernels import (
    VARIANT_FINITE,
    VARIANT_INFINITE,
    _mix,
    _next,
    _seed,
    _to_unit,
    build_alias,
    uniforms,
)

__all__ = [
    "VARIANT_FINITE",
    "VARIANT_INFINITE",
    "alias_draw",
    "alias_table",
    "legacy_tables",
    "lengths_kernel",
    "next_uniform",
    "trajectory_length",
    "trajectory_seed",
    "uniforms_kernel",
]


@njit(cache=True)
def splitmix64_mix(z):
    """SplitMix64 finaliser: a bijective 64-bit mixing function (the kernels' own)."""
    return _mix(z)


@njit(cache=True)
def trajectory_seed(key, i):
    """xoshiro256** state ``(s0, s1, s2, s3)`` of trajectory ``i`` under ``key``: the
    kernels' seeding (``h = mix(key ^ mix(i + salt))`` expanded by the SplitMix64
    sequence ``mix(h + k * golden)``)."""
    return _seed(key, i)


@njit(cache=True)
def next_uniform(s0, s1, s2, s3):
    """One xoshiro256** step: ``(u, s0, s1, s2, s3)`` with ``u`` in [0, 1), 53 bits."""
    result, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
    return _to_unit(result), s0, s1, s2, s3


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
def lengths_kernel(key, m, variant, log_length_param, horizon):
    """``T_i`` for trajectories ``0..m-1``: the first draw of each stream (see above)."""
    lengths = np.empty(m, dtype=np.int64)
    for i in range(m):
        s0, s1, s2, s3 = trajectory_seed(key, i)
        T, s0, s1, s2, s3 = trajectory_length(variant, log_length_param, horizon, s0, s1, s2, s3)
        lengths[i] = T
    return lengths


#: The first ``n`` uniforms of trajectory stream ``i`` under ``key`` (for tests): the
#: kernels' :func:`saem_repro.sampling.kernels.uniforms`, the same stream and conversion.
uniforms_kernel = uniforms


class AliasTable(NamedTuple):
    """Fixed-width alias rows, flattened row-major: entry ``row * width + j`` keeps
    ``outcome`` with probability ``threshold`` (given column ``j``), else ``alternative``."""

    threshold: np.ndarray
    outcome: np.ndarray
    alternative: np.ndarray
    width: int


def alias_table(name: str, rows) -> AliasTable:
    """Fixed-width alias rows of the positive entries of each row of ``rows`` (``(n, C)``),
    padded to the widest support with zero-probability columns pointing at the row's first
    positive outcome."""
    rows = np.asarray(rows, dtype=np.float64)
    mask = rows > 0.0
    counts = mask.sum(axis=1)
    if np.any(counts == 0):
        raise ValueError(f"{name} row {int(np.flatnonzero(counts == 0)[0])} has no positive entry")
    width = int(counts.max())
    n = rows.shape[0]
    order = np.argsort(~mask, axis=1, kind="stable")[:, :width]
    probs = np.take_along_axis(rows, order, axis=1)
    outcome = order.astype(np.int32)
    pad = np.arange(width)[None, :] >= counts[:, None]
    probs[pad] = 0.0
    outcome[pad] = np.broadcast_to(outcome[:, :1], outcome.shape)[pad]
    indptr = np.arange(0, n * width + 1, width, dtype=np.int64)
    threshold, alias = build_alias(indptr, np.ascontiguousarray(probs.ravel()))
    flat = np.ascontiguousarray(outcome.ravel())
    return AliasTable(threshold, flat, np.ascontiguousarray(flat[alias]), width)


def legacy_tables(model):
    """``(layout, (threshold, outcome, alternative), r01)`` of a model in the old format:
    ``layout = (start offset, width, P offset, width, O offset, width, Z0 offset, width)``."""
    S, A = model.n_states, model.n_actions
    tables = [alias_table("start", model.start[None, :]), alias_table("P", model.P.reshape(A * S, S))]
    if model.is_pomdp:
        tables += [
            alias_table("O", model.O.reshape(A * S, model.n_observations)),
            alias_table("initial_observation", model.initial_observation),
        ]
    offsets = np.cumsum([0] + [t.threshold.size for t in tables])[:-1]
    layout = [v for t, off in zip(tables, offsets) for v in (off, t.width)]
    if not model.is_pomdp:
        layout += [0, 1, 0, 1]
    arrays = tuple(
        np.concatenate([getattr(t, f) for t in tables]) for f in ("threshold", "outcome", "alternative")
    )
    return np.array(layout, dtype=np.int64), arrays, np.ascontiguousarray(model.scaled_rewards().reshape(-1))
