"""Numba kernels: trajectory sampling and the SAEM count statistic (eqs. 30-31, 36-38).

The kernels compute, for ``m`` trajectories ``xi_i`` of length ``T_i + 1``,

    S[x, u] = (1/m) sum_i 1/(T_i + 1) sum_{t=0}^{T_i} w_it c_it^{xu}            (eq. 38)

with ``w_it = b(t) r_it`` (eq. 30) and ``c_it^{xu}`` the number of visits of the
input-action pair ``(x, u)`` in the prefix ``0..t`` (eq. 36). Because
``sum_t w_t c_t^{xu} = sum_s 1[(x_s, u_s) = (x, u)] G_s`` with ``G_s = sum_{t >= s} w_t``,
one backward pass over the trajectory buffer costs O(T) instead of O(T^2).
Validation lives in :mod:`saem_repro.sampling.sampler`; everything here is ``@njit``.

Kernel API: three bundles
-------------------------
Every kernel (and the drivers of :mod:`saem_repro.sampling.drivers`) takes the same three typed tuples instead of long argument lists:

* :class:`ModelTables` -- the model's packed alias tables (start, transitions ``P``,
  observations ``O``, first observation ``Z0``), its rewards and a ``layout`` vector of
  offsets/widths (``ML_*`` indices). Built once per sampler by :func:`model_tables`.
* :class:`PolicyTables` -- the policy's packed tables and their ``layout`` (``PL_*``).
  Built for every call by :func:`policy_tables` (jitted, so the compiled SAEM loop of
  :mod:`saem_repro.learners.saem` rebuilds it without Python).
* :class:`VariantParams` -- the variant code, ``log`` of the length parameter, the weight
  ratio ``gamma/delta`` and the horizon.

How a policy representation plugs in: a kind brings a bundle type of its own (as
:class:`FscTables`; ``layout[PL_KIND]`` records the kind too) and a builder of its tables
(next to :func:`policy_tables`), a step, a service and an idle lane for
:func:`make_lanes` (the one lock-step loop), a block runner and its accumulator layout;
:mod:`saem_repro.sampling.drivers` chooses the kind's blocks by the bundle's type when a
driver is compiled. The
finite-state controller (:mod:`saem_repro.sampling.fsc_kernels`) is the example: its
lanes carry the node, its blocks reuse :func:`block_plan`, :func:`block_range` and
:func:`finish_events`.

Packed alias tables
-------------------
A table is a set of rows, each a Walker/Vose alias table over the row's positive entries.
Every column is one 8-byte word ``threshold << 32 | alternative << 16 | outcome`` (32-bit
threshold, 16-bit outcomes), all tables of a bundle in one contiguous ``uint64`` array.
Rows have a fixed width ``W`` per table so that no row-length lookup stands between a
state and its draw; rows wider than ``W`` (Hallway's 56-successor goal reset among
transition rows of at most 5) live in an overflow area after the narrow rows: their
narrow columns hold the marker ``0xFFFFFFFF << 32 | position`` of a header word (the
row's width) followed by the row. ``W`` is the cheapest width that leaves at most 1/8 of
the rows in overflow, so memory is at most ``9 nnz + n_rows`` words.

A draw from a 64-bit word ``w``: column ``j = (hi * W) >> 32`` with ``hi = w >> 32`` (for
an overflow row, the same ``hi`` times the row's own width), keep the column's outcome if
``w mod 2^32 < threshold``, else take its alternative; the choice is arithmetic (no
branch to mispredict). Implemented probabilities are the model's up to the 2^-32
resolution of the column split and of the thresholds (relative error at most
``W 2^-32``); zero-probability outcomes are never drawn.

Randomness
----------
Trajectory ``i`` of a call with key ``key`` draws 64-bit words from its own xoshiro256**
stream, seeded by SplitMix64 from ``(key, i)``. Trajectories are grouped into at most
:data:`N_BLOCKS` contiguous blocks (a number that depends on ``m`` only); a block runs
:data:`LANES` trajectories in lock-step (independent dependency chains keep the core
busy between table loads), each lane taking the block's next trajectory when its own
ends, and adds each finished trajectory into the block's accumulator; accumulators are
summed in block order. The completion order is a function of the lengths, so the result
is a pure function of ``(key, inputs)``, bit-identical for any number of threads.

Words consumed by one trajectory, in this order: one for ``T`` (not for the finite
variant; ``u = (w >> 11) 2^-53``), one for ``x_0``, for a POMDP one for ``o_0``, one for
``u_0``; then per step ``t``: one for ``x_{t+1}`` and, when ``t < T`` (the last step
needs no further input), the next (input, action): one word for an MDP (``u_{t+1}``),
one for a POMDP whose observations do not depend on the action (``(o_{t+1}, u_{t+1})``
jointly from the table ``O(s', o) pi(u | o)`` given ``s' = s_{t+1}``), two otherwise
(``o_{t+1}``, then ``u_{t+1}``). :meth:`saem_repro.sampling.sampler.SaemSampler.uniforms_used`
counts them; :mod:`saem_repro.oracles.reference` replays them in plain Python.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from saem_repro.sampling.rng import next_word, stream_state, to_unit

#: Variant codes shared with :mod:`saem_repro.sampling.sampler`.
VARIANT_INFINITE = 0  # eqs. 30-31, 38: T ~ (1-delta) delta^T, w_t = (gamma/delta)^t r_t
VARIANT_FINITE = 1  # Section 5.1, eqs. 33-34: T = H, w_t = r_t / (H+1) folded into 1/(T+1)
VARIANT_TERMINAL = 2  # Section 3, eqs. 15-16: T ~ (1-gamma) gamma^T, weight r_T on all counts

#: Observation kinds of a model (``ModelTables.layout[ML_OBS]``).
OBS_NONE = 0  # MDP: the policy input is the state
OBS_JOINT = 1  # POMDP, O independent of the action: (o', u') drawn jointly given s'
OBS_ACTION = 2  # POMDP, O depends on the action: o' ~ O[u, s'], then u' ~ pi[o']

#: Policy kinds (``PolicyTables.layout[PL_KIND]``).
POLICY_MEMORYLESS = 0  # pi[x, u]: one row per policy input
POLICY_FSC = 1  # finite-state controller (saem_repro.sampling.fsc_kernels)

#: Fixed number of trajectory blocks (upper bound; fewer when m is small). Changing it
#: changes the floating-point summation order, hence the low bits of the statistic.
N_BLOCKS = 64
#: Trajectories advanced in lock-step per block (part of the summation order too).
LANES = 4

# ModelTables.layout
ML_STATES, ML_ACTIONS, ML_OBS = 0, 1, 2
ML_START, ML_START_W, ML_P, ML_P_W, ML_O, ML_O_W, ML_Z0, ML_Z0_W = 3, 4, 5, 6, 7, 8, 9, 10
ML_SIZE = 11
# PolicyTables.layout
PL_KIND, PL_INPUTS, PL_SHIFT, PL_PI, PL_PI_W, PL_J, PL_J_W = 0, 1, 2, 3, 4, 5, 6
# Finite-state controllers (saem_repro.sampling.fsc_kernels): node rows and sizes.
PL_ETA, PL_ETA_W, PL_IOTA, PL_IOTA_W, PL_NODES, PL_OBS = 7, 8, 9, 10, 11, 12
PL_SIZE = 13


class ModelTables(NamedTuple):
    """The model bundle: ``entries`` (uint64, packed alias rows of all tables: ``start``
    one row, ``P`` rows ``a*S + s`` over ``s'``, for POMDPs ``O`` rows over ``o`` (rows
    ``a*S + s'`` for :data:`OBS_ACTION`, rows ``s'`` for :data:`OBS_JOINT`, which the
    memoryless kernel does not read) and ``Z0`` rows ``s`` over ``o_0``), ``rewards``
    (float64, ``r01[(a*S + s)*S + s']``, shape ``(A*S*S,)``) and ``layout`` (uint64,
    ``ML_*``)."""

    entries: np.ndarray
    rewards: np.ndarray
    layout: np.ndarray


class PolicyTables(NamedTuple):
    """The policy bundle: ``entries`` (uint64, packed rows: ``pi`` rows ``x`` over ``u``;
    for :data:`OBS_JOINT` models also rows ``s'`` over ``(o << shift) | u``) and ``layout``
    (uint64, ``PL_*``; ``shift`` = bits of the action in a recorded pair ``(x << shift) | u``)."""

    entries: np.ndarray
    layout: np.ndarray


class FscTables(NamedTuple):
    """A finite-state controller's bundle (:func:`saem_repro.sampling.fsc_kernels.fsc_policy_tables`):
    the fields of :class:`PolicyTables`, as its own type so that the drivers
    (:mod:`saem_repro.sampling.drivers`) choose the controller's kernel when they are
    compiled, and a memoryless run never compiles the controller's code."""

    entries: np.ndarray
    layout: np.ndarray


class VariantParams(NamedTuple):
    """The variant bundle: ``code`` (``VARIANT_*``), ``log_length`` (``log`` of the
    geometric length parameter), ``ratio`` (``b(t+1)/b(t)``) and ``horizon`` (finite)."""

    code: int
    log_length: float
    ratio: float
    horizon: int


_MASK32 = np.uint64(0xFFFFFFFF)
_MASK16 = np.uint64(0xFFFF)
_OVERFLOW = np.uint64(0xFFFFFFFF00000000)
_U0 = np.uint64(0)
_U1 = np.uint64(1)
_U16 = np.uint64(16)
_U32 = np.uint64(32)
#: Largest outcome index a packed column holds.
MAX_OUTCOMES = 1 << 16


# --------------------------------------------------------------------------------------
# Packed alias tables
# --------------------------------------------------------------------------------------
@njit(cache=True)
def build_alias(indptr, probs):
    """Walker/Vose alias tables ``(threshold, alias)`` for every CSR row of ``probs``.

    ``probs`` holds the entries of each row (any non-negative scale with a positive row
    total: each row is normalised by its own total). Entry ``k`` of a row of length ``n``
    is chosen with probability ``(threshold[k] + sum_{j: alias[j] = k, j != k}
    (1 - threshold[j])) / n``. ``alias`` holds global positions. Leftover entries
    (rounding) get threshold 1.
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
def narrow_width(indptr):
    """``(W, words)``: the narrow row width of a packed table and its size in words.

    ``W`` minimises ``n W + sum_{c > W} (c + 1)`` over the row lengths ``c`` among the
    widths that leave at most ``n // 8`` rows in overflow (so the rare branch stays rare).
    """
    n = indptr.size - 1
    counts = np.empty(n, dtype=np.int64)
    for r in range(n):
        counts[r] = indptr[r + 1] - indptr[r]
    c = np.sort(counts)
    suffix = np.zeros(n + 1, dtype=np.int64)  # suffix[k] = sum_{j >= k} (c[j] + 1)
    for k in range(n - 1, -1, -1):
        suffix[k] = suffix[k + 1] + c[k] + 1
    best_w = c[n - 1]
    best = n * best_w
    for k in range(n - 1):
        if c[k] != c[k + 1] and n - (k + 1) <= n // 8:
            cost = n * c[k] + suffix[k + 1]
            if cost < best:
                best, best_w = cost, c[k]
    return best_w, best


@njit(cache=True)
def _encode(threshold, outcome, alternative):
    """One packed column; a threshold that rounds to 2^32 - 1 or more means "always keep"."""
    q = np.uint64(threshold * 4294967296.0 + 0.5) if threshold < 1.0 else _MASK32
    if q >= _MASK32 or outcome == alternative:
        return (np.uint64(outcome) << _U16) | np.uint64(outcome)
    return (q << _U32) | (np.uint64(alternative) << _U16) | np.uint64(outcome)


@njit(cache=True)
def pack_table(indptr, probs, outcomes, width, entries, base):
    """Pack the CSR rows ``(indptr, probs, outcomes)`` into ``entries[base:]``; returns the end.

    Narrow rows (at most ``width`` entries) are padded with zero-probability columns
    whose outcome is the row's first one (rounding in :func:`build_alias` may leave such a
    column with threshold 1: it must then yield a possible outcome). Wider rows go to the
    overflow area after the ``n * width`` narrow columns (module docstring).
    """
    n = indptr.size - 1
    size = 0
    for r in range(n):
        c = indptr[r + 1] - indptr[r]
        size += width if c <= width else c
    pindptr = np.empty(n + 1, dtype=np.int64)
    pprobs = np.zeros(size)
    pout = np.empty(size, dtype=np.int64)
    pindptr[0] = 0
    for r in range(n):
        lo = indptr[r]
        c = indptr[r + 1] - lo
        p0 = pindptr[r]
        w = width if c <= width else c
        for j in range(w):
            if j < c:
                pprobs[p0 + j] = probs[lo + j]
                pout[p0 + j] = outcomes[lo + j]
            else:
                pout[p0 + j] = outcomes[lo]
        pindptr[r + 1] = p0 + w
    threshold, alias = build_alias(pindptr, pprobs)
    over = base + n * width
    for r in range(n):
        p0 = pindptr[r]
        c = pindptr[r + 1] - p0
        if indptr[r + 1] - indptr[r] <= width:
            for j in range(width):
                k = p0 + j
                entries[base + r * width + j] = _encode(threshold[k], pout[k], pout[alias[k]])
        else:
            marker = _OVERFLOW | np.uint64(over)
            for j in range(width):
                entries[base + r * width + j] = marker
            entries[over] = np.uint64(c)
            for j in range(c):
                k = p0 + j
                entries[over + 1 + j] = _encode(threshold[k], pout[k], pout[alias[k]])
            over += c + 1
    return over


@njit(cache=True, _nrt=False, inline="always")
def _draw(entries, row_start, width, w):
    """The outcome of the packed row at ``row_start`` (narrow width ``width``) for word ``w``."""
    hi = w >> _U32
    e = entries[row_start + ((hi * width) >> _U32)]
    if e >= _OVERFLOW:
        p = e & _MASK32
        e = entries[p + _U1 + ((hi * entries[p]) >> _U32)]
    keep = np.uint64((w & _MASK32) < (e >> _U32))
    out = e & _MASK16
    alt = (e >> _U16) & _MASK16
    return alt ^ ((out ^ alt) & (_U0 - keep))


def draw_outcome(entries, row_start, width, word):
    """Python-callable :func:`_draw` (tests): the outcome of one packed row for one word."""
    return int(_draw(entries, np.uint64(row_start), np.uint64(width), np.uint64(word)))


# --------------------------------------------------------------------------------------
# Policy tables (rebuilt for every policy, so compiled)
# --------------------------------------------------------------------------------------
@njit(cache=True)
def _n_positive(row):
    """Number of positive entries of ``row``."""
    n = 0
    for v in row:
        if v > 0.0:
            n += 1
    return n


@njit(cache=True)
def _emit_positive(row, scale, code, probs, outcomes, k):
    """Append ``scale * row[u]`` with outcome ``code | u`` for every positive ``row[u]`` at
    ``probs[k:], outcomes[k:]``; returns the new end."""
    for u in range(row.size):
        if row[u] > 0.0:
            probs[k] = scale * row[u]
            outcomes[k] = code | u
            k += 1
    return k


@njit(cache=True)
def dense_rows_csr(rows):
    """CSR ``(indptr, probs, outcomes)`` of the positive entries of each row of ``rows``."""
    n = rows.shape[0]
    nnz = 0
    for r in range(n):
        nnz += _n_positive(rows[r])
    indptr = np.empty(n + 1, dtype=np.int64)
    probs = np.empty(nnz)
    outcomes = np.empty(nnz, dtype=np.int64)
    indptr[0] = 0
    for r in range(n):
        indptr[r + 1] = _emit_positive(rows[r], 1.0, 0, probs, outcomes, indptr[r])
    return indptr, probs, outcomes


@njit(cache=True)
def _joint_csr(obs, pi, shift):
    """CSR rows ``s'`` over ``(o << shift) | u`` with probability ``obs[s', o] pi[o, u]``."""
    n_states, n_obs = obs.shape
    nnz = 0
    for s in range(n_states):
        for o in range(n_obs):
            if obs[s, o] > 0.0:
                nnz += _n_positive(pi[o])
    indptr = np.empty(n_states + 1, dtype=np.int64)
    probs = np.empty(nnz)
    outcomes = np.empty(nnz, dtype=np.int64)
    k = 0
    indptr[0] = 0
    for s in range(n_states):
        for o in range(n_obs):
            if obs[s, o] > 0.0:
                k = _emit_positive(pi[o], obs[s, o], o << shift, probs, outcomes, k)
        indptr[s + 1] = k
    return indptr, probs, outcomes


@njit(cache=True)
def policy_tables(pi, obs_kind, obs, shift):
    """The :class:`PolicyTables` of a memoryless policy ``pi`` (shape ``(n_inputs, A)``,
    rows on the simplex, validated by the caller).

    For :data:`OBS_JOINT` models ``obs`` is ``O[0]`` (shape ``(S, n_obs)``) and the joint
    rows ``s'`` over ``(o, u)`` with probability ``O(s', o) pi(u | o)`` are added.
    """
    ip, pp, po = dense_rows_csr(pi)
    w_pi, n_pi = narrow_width(ip)
    total = n_pi
    if obs_kind == OBS_JOINT:
        jp, jpp, jpo = _joint_csr(obs, pi, shift)
        w_j, n_j = narrow_width(jp)
        total += n_j
    else:
        jp, jpp, jpo = ip, pp, po
        w_j = 1
    entries = np.empty(total, dtype=np.uint64)
    end = pack_table(ip, pp, po, w_pi, entries, 0)
    j_off = end
    if obs_kind == OBS_JOINT:
        pack_table(jp, jpp, jpo, w_j, entries, end)
    layout = np.zeros(PL_SIZE, dtype=np.uint64)
    layout[PL_KIND] = POLICY_MEMORYLESS
    layout[PL_INPUTS] = pi.shape[0]
    layout[PL_SHIFT] = shift
    layout[PL_PI] = 0
    layout[PL_PI_W] = w_pi
    layout[PL_J] = j_off
    layout[PL_J_W] = w_j
    layout[PL_ETA_W] = 1
    layout[PL_IOTA_W] = 1
    layout[PL_NODES] = 1
    layout[PL_OBS] = pi.shape[0]
    return PolicyTables(entries, layout)


# --------------------------------------------------------------------------------------
# The rollout: one lane of a block
# --------------------------------------------------------------------------------------
@njit(cache=True, _nrt=False)
def _geometry(model, pol):
    """The scalars a step needs, unpacked once per block: reading arrays out of the
    bundles inside the step would cost a reference-count update per access."""
    ml = model.layout
    pl = pol.layout
    return (
        ml[ML_STATES],
        ml[ML_OBS],
        ml[ML_START],
        ml[ML_START_W],
        ml[ML_P],
        ml[ML_P_W],
        ml[ML_O],
        ml[ML_O_W],
        ml[ML_Z0],
        ml[ML_Z0_W],
        pl[PL_SHIFT],
        pl[PL_PI],
        pl[PL_PI_W],
        pl[PL_J],
        pl[PL_J_W],
    )


@njit(cache=True, _nrt=False)
def _first_input(me, pe, geo, s, r0, r1, r2, r3):
    """``(x_0, u_0, rng)`` given ``x_0 = s``: ``o_0 ~ Z0[s]`` for a POMDP, then ``u_0 ~ pi[x_0]``."""
    x = s
    if geo[1] != OBS_NONE:
        w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
        x = _draw(me, geo[8] + s * geo[9], geo[9], w)
    w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
    a = _draw(pe, geo[11] + x * geo[12], geo[12], w)
    return x, a, r0, r1, r2, r3


@njit(cache=True, _nrt=False, inline="always")
def _step(me, rw, pe, geo, ratio, lane, bufs, checked):
    """Advance one lane by one env step.

    ``lane = (j, t, T, s, x, a, bpow, base, r0, r1, r2, r3)``: block-local trajectory
    index ``j`` (``-1`` idle), step ``t`` of ``0..T``, state ``s_t``, input ``x_t``,
    action ``u_t``, weight factor ``b(t)`` (up to the constant), buffer base, RNG state.
    Step ``t`` records ``(x_t << shift) | u_t`` and ``b(t) r_t`` at ``base + t``.
    With ``checked`` a finished or idle lane is left alone and the last step draws no
    next input; without it (a constant ``False`` at the call site, folded away after
    inlining) the caller guarantees ``t < T``.
    """
    j, t, T, s, x, a, bpow, base, r0, r1, r2, r3 = lane
    if checked and t > T:
        return lane
    xu_buf, w_buf = bufs
    n_states = geo[0]
    w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
    row = a * n_states + s
    s2 = _draw(me, geo[4] + row * geo[5], geo[5], w)
    pos = base + np.uint64(t)
    xu_buf[pos] = np.int32((x << geo[10]) | a)
    w_buf[pos] = bpow * rw[row * n_states + s2]
    if not checked or t < T:
        # The next (input, action) given s_{t+1} = s2: the policy kind's step (see "How a
        # policy representation plugs in"). Written out here, not called: a call per step
        # costs more than the step's own arithmetic.
        w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
        obs_kind = geo[1]
        if obs_kind == OBS_JOINT:
            xa = _draw(pe, geo[13] + s2 * geo[14], geo[14], w)
            x = xa >> geo[10]
            a = xa & ((_U1 << geo[10]) - _U1)
        else:
            if obs_kind == OBS_NONE:
                x = s2
            else:
                x = _draw(me, geo[6] + (a * n_states + s2) * geo[7], geo[7], w)
                w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
            a = _draw(pe, geo[11] + x * geo[12], geo[12], w)
    return (j, t + 1, T, s2, x, a, bpow * ratio, base, r0, r1, r2, r3)


@njit(cache=True, _nrt=False)
def _start(me, pe, geo, j, base, T, r0, r1, r2, r3):
    """A lane at step 0 of block-local trajectory ``j`` (its length ``T`` already drawn)."""
    w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
    s = _draw(me, geo[2], geo[3], w)
    x, a, r0, r1, r2, r3 = _first_input(me, pe, geo, s, r0, r1, r2, r3)
    return (j, np.int64(0), T, s, x, a, 1.0, base, r0, r1, r2, r3)


@njit(cache=True, _nrt=False)
def _idle():
    z = np.uint64(0)
    return (np.int64(-1), np.int64(1), np.int64(0), z, z, z, 1.0, z, z, z, z, z)


@njit(cache=True, _nrt=False, inline="always")
def finish_events(code, T, base, buf, w_buf, acc, offset, t_min):
    """Add the events ``buf[base + t]``, ``t_min <= t <= T``, of a finished trajectory at
    ``acc[offset + event]``: eq. 38's ``G_t / (T + 1)`` with ``G_t = sum_{s >= t} w_s``
    (eqs. 33-34 likewise), or the terminal reward ``r_T`` for :data:`VARIANT_TERMINAL`
    (eqs. 15-16: it weights every visit). Returns the weight of step 0."""
    if code == VARIANT_TERMINAL:
        r_last = w_buf[base + np.uint64(T)]
        for t in range(t_min, T + 1):
            acc[offset + np.uint64(buf[base + np.uint64(t)])] += r_last
        return r_last
    # Reverse-cumulative form of sum_t w_t c_t^{xu}: visit s gets G_s.
    inv_len = 1.0 / (T + 1)
    g = 0.0
    for t in range(T, -1, -1):
        p = base + np.uint64(t)
        g += w_buf[p]
        if t >= t_min:
            acc[offset + np.uint64(buf[p])] += g * inv_len
    return g * inv_len


@njit(cache=True, _nrt=False, inline="always")
def _finish(code, lane, xu_buf, w_buf, acc):
    """Add a finished trajectory's visits ``(x_t << shift) | u_t`` into ``acc``."""
    finish_events(code, lane[2], lane[7], xu_buf, w_buf, acc, _U0, 0)


@njit(cache=True, _nrt=False, inline="always")
def _service(
    me, pe, geo, code, lane, lane_id, nxt, lens, states, lo, cap, offsets, accumulate, bufs, acc, extra
):
    """A lane that has finished (or is idle): add its trajectory, then start the block's
    next one if any. Returns ``(lane, nxt)``. (``extra`` is unused: the signature is the
    one :func:`_lanes` calls.)"""
    if lane[1] <= lane[2]:
        return lane, nxt
    if accumulate and lane[0] >= 0:
        _finish(code, lane, bufs[0], bufs[1], acc)
    if nxt >= lens.size:
        return _idle(), nxt
    j = nxt
    base = np.uint64(lane_id * cap) if accumulate else np.uint64(offsets[lo + j])
    lane = _start(me, pe, geo, j, base, lens[j], states[j, 0], states[j, 1], states[j, 2], states[j, 3])
    return lane, nxt + 1


@njit(cache=True)
def _block_lengths(key, lo, hi, var):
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
def block_plan(key, lo, hi, var):
    """``(lens, states, n_steps, cap)`` of trajectories ``lo..hi-1``: their lengths and
    RNG states after the length draw (:func:`_block_lengths`), their total number of steps
    and the longest one's (a lane buffer's capacity)."""
    lens, states = _block_lengths(key, lo, hi, var)
    n_steps = 0
    cap = 1
    for j in range(lens.size):
        n_steps += lens[j] + 1
        cap = max(cap, lens[j] + 1)
    return lens, states, n_steps, cap


def make_lanes(step, service, idle):
    """The lock-step loop of :data:`LANES` lanes over one block for a policy kind given by
    its ``step(me, rw, pe, geo, ratio, lane, bufs, checked)``, ``service(...)`` (finish a
    lane's trajectory, start the next) and ``idle()`` lane: the memoryless kernel
    (:func:`_step`, :func:`_service`, :func:`_idle`) and the finite-state-controller
    kernel (:mod:`saem_repro.sampling.fsc_kernels`) share this one body. The three are
    closure constants, so Numba inlines them as if written here (passed as arguments
    they would be called through pointers, ~10x slower and uncacheable); the loop is
    compiled, and cached, inside its callers.
    """

    @njit(cache=True, _nrt=False)
    def lanes(me, rw, pe, geo, code, ratio, lens, states, lo, cap, offsets, accumulate, bufs, acc, extra):
        # No allocation here, hence no reference counting: with it, every array use in
        # the loop cost an atomic update.
        nxt = 0
        l0 = idle()
        l1 = idle()
        l2 = idle()
        l3 = idle()
        while True:
            l0, nxt = service(
                me, pe, geo, code, l0, 0, nxt, lens, states, lo, cap, offsets, accumulate, bufs, acc, extra
            )
            l1, nxt = service(
                me, pe, geo, code, l1, 1, nxt, lens, states, lo, cap, offsets, accumulate, bufs, acc, extra
            )
            l2, nxt = service(
                me, pe, geo, code, l2, 2, nxt, lens, states, lo, cap, offsets, accumulate, bufs, acc, extra
            )
            l3, nxt = service(
                me, pe, geo, code, l3, 3, nxt, lens, states, lo, cap, offsets, accumulate, bufs, acc, extra
            )
            if l0[0] < 0 and l1[0] < 0 and l2[0] < 0 and l3[0] < 0:
                break
            # Lock-step until some lane finishes: four independent dependency chains. With
            # all four lanes busy, the first k = min(T - t) steps need neither the finished
            # test nor the last-step test (same draws, same order: ~8 % per step).
            if l0[0] >= 0 and l1[0] >= 0 and l2[0] >= 0 and l3[0] >= 0:
                k = min(min(l0[2] - l0[1], l1[2] - l1[1]), min(l2[2] - l2[1], l3[2] - l3[1]))
                for _ in range(k):
                    l0 = step(me, rw, pe, geo, ratio, l0, bufs, False)
                    l1 = step(me, rw, pe, geo, ratio, l1, bufs, False)
                    l2 = step(me, rw, pe, geo, ratio, l2, bufs, False)
                    l3 = step(me, rw, pe, geo, ratio, l3, bufs, False)
            while True:
                l0 = step(me, rw, pe, geo, ratio, l0, bufs, True)
                l1 = step(me, rw, pe, geo, ratio, l1, bufs, True)
                l2 = step(me, rw, pe, geo, ratio, l2, bufs, True)
                l3 = step(me, rw, pe, geo, ratio, l3, bufs, True)
                if l0[1] > l0[2] or l1[1] > l1[2] or l2[1] > l2[2] or l3[1] > l3[2]:
                    break

    return lanes


_lanes = make_lanes(_step, _service, _idle)


@njit(cache=True)
def _run_block(model, pol, var, key, lo, hi, offsets, accumulate, xu_out, w_out, acc):
    """Trajectories ``lo..hi-1`` on :data:`LANES` lanes; returns their number of steps.

    With ``accumulate`` the lanes write to a block buffer and each finished trajectory is
    added into ``acc``; otherwise trajectory ``i`` is written to ``xu_out, w_out`` at
    ``offsets[i]`` (the trajectories kernel).
    """
    lens, states, n_steps, cap = block_plan(key, lo, hi, var)
    if accumulate:
        xu = np.empty(LANES * cap, dtype=np.int32)
        wb = np.empty(LANES * cap)
    else:
        xu = xu_out
        wb = w_out
    tables = (model.entries, model.rewards, pol.entries, _geometry(model, pol), var.code, var.ratio)
    _lanes(*tables, lens, states, lo, cap, offsets, accumulate, (xu, wb), acc, offsets)
    return n_steps


# --------------------------------------------------------------------------------------
# Blocks (the drivers are in saem_repro.sampling.drivers)
# --------------------------------------------------------------------------------------
@njit(cache=True)
def _n_blocks(m):
    return max(1, min(N_BLOCKS, m // LANES))


@njit(cache=True)
def block_range(m, b, n_blocks):
    """``(lo, hi)``: block ``b`` of ``n_blocks`` holds trajectories ``lo..hi-1`` of ``m``."""
    return (b * m) // n_blocks, ((b + 1) * m) // n_blocks


@njit(cache=True)
def _statistic_block(model, pol, var, key, m, b, n_blocks, acc, steps):
    """Block ``b`` of the statistic (the body both drivers share)."""
    lo, hi = block_range(m, b, n_blocks)
    dummy_xu = np.empty(0, dtype=np.int32)
    dummy_w = np.empty(0)
    dummy_off = np.empty(0, dtype=np.int64)
    steps[b] = _run_block(model, pol, var, key, lo, hi, dummy_off, True, dummy_xu, dummy_w, acc[b])


@njit(cache=True)
def _reduce(pol, n_actions, acc, steps, m):
    """``(S, env_steps)``: the block accumulators summed in block order, over ``m``, as a
    flat ``(n_inputs * A)`` array (the accumulators are indexed ``(x << shift) | u``)."""
    n_blocks = acc.shape[0]
    n_inputs = pol.layout[PL_INPUTS]
    shift = pol.layout[PL_SHIFT]
    out = np.zeros(n_inputs * n_actions)
    total_steps = 0
    for b in range(n_blocks):
        total_steps += steps[b]
        for x in range(n_inputs):
            for a in range(n_actions):
                out[x * n_actions + a] += acc[b, (x << shift) | a]
    inv_m = 1.0 / m
    for j in range(out.size):
        out[j] *= inv_m
    return out, total_steps


@njit(cache=True)
def _acc_size(pol):
    return np.int64(pol.layout[PL_INPUTS] << pol.layout[PL_SHIFT])


@njit(cache=True)
def lengths(key, m, var):
    """``T_i`` for trajectories ``0..m-1``: the first draw of each stream (see above)."""
    lens, _ = _block_lengths(key, 0, m, var)
    return lens


@njit(parallel=True, cache=True)
def trajectories(model, pol, var, key, m, offsets):
    """Flat ``(xu, r)`` of all trajectories, trajectory ``i`` at ``offsets[i]:offsets[i+1]``,
    ``xu = (x << shift) | u``. The streams of
    :func:`saem_repro.sampling.drivers.statistic_serial`; pass ``var`` with ``ratio = 1``
    for raw rewards."""
    xu = np.empty(offsets[m], dtype=np.int32)
    r = np.empty(offsets[m])
    n_blocks = _n_blocks(m)
    for b in prange(n_blocks):
        lo, hi = block_range(m, b, n_blocks)
        _run_block(model, pol, var, key, lo, hi, offsets, False, xu, r, np.empty(0))
    return xu, r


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
