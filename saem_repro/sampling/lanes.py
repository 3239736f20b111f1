"""The rollout of the memoryless kernel: one lane's step, start and service, and the one
lock-step loop (:func:`make_lanes`) that every policy kind's blocks run on
(:mod:`saem_repro.sampling.kernels`, "How a policy representation plugs in").

:func:`lane_geometry`, :func:`start_lane`, :func:`step_lane` and :func:`draw_transition` are public: the
finite-state-controller kernel builds on them and the benchmarks' step floor
(``benchmarks/naive_kernel.py``) runs :func:`step_lane` without the loop's bookkeeping.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from saem_repro.sampling.bundles import (
    LANES,
    ML_O,
    ML_O_W,
    ML_OBS,
    ML_P,
    ML_P_W,
    ML_START,
    ML_START_W,
    ML_STATES,
    ML_Z0,
    ML_Z0_W,
    OBS_JOINT,
    OBS_NONE,
    PL_J,
    PL_J_W,
    PL_PI,
    PL_PI_W,
    PL_SHIFT,
    VARIANT_TERMINAL,
)
from saem_repro.sampling.rng import next_word
from saem_repro.sampling.streams import block_lengths
from saem_repro.sampling.tables import draw_packed, draw_packed_entry

_U0 = np.uint64(0)
_U1 = np.uint64(1)


# --------------------------------------------------------------------------------------
# The rollout: one lane of a block
# --------------------------------------------------------------------------------------
@njit(cache=True, _nrt=False)
def lane_geometry(model, pol):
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
        x = draw_packed(me, geo[8] + s * geo[9], geo[9], w)
    w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
    a = draw_packed(pe, geo[11] + x * geo[12], geo[12], w)
    return x, a, r0, r1, r2, r3


@njit(cache=True, _nrt=False, inline="always")
def draw_transition(me, succ, geo, s, a, r0, r1, r2, r3):
    """``(k, s_{t+1}, rng)``: the position ``k`` of the transition drawn from row
    ``(u_t, s_t)`` of the packed table (its successor ``succ[k]``; its reward is at ``k``
    of the aligned rewards), one word of the lane's stream. Shared by every policy kind's
    step."""
    w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
    row = a * geo[0] + s
    k = draw_packed_entry(me, geo[4] + row * geo[5], geo[5], w)
    return k, np.uint64(succ[k]), r0, r1, r2, r3


@njit(cache=True, _nrt=False, inline="always")
def step_lane(me, tr, pe, geo, ratio, lane, bufs, checked):
    """Advance one lane by one env step.

    ``me`` holds the model's packed words, ``tr = (successors, rewards)`` the arrays
    aligned with its position tables (:class:`~saem_repro.sampling.bundles.ModelTables`):
    the transition drawn at position ``k`` leads to ``successors[k]`` with reward
    ``rewards[k]``.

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
    succ, rw = tr
    n_states = geo[0]
    k, s2, r0, r1, r2, r3 = draw_transition(me, succ, geo, s, a, r0, r1, r2, r3)
    pos = base + np.uint64(t)
    xu_buf[pos] = np.int32((x << geo[10]) | a)
    w_buf[pos] = bpow * rw[k]
    if not checked or t < T:
        # The next (input, action) given s_{t+1} = s2: the policy kind's step (see "How a
        # policy representation plugs in"). Written out here, not called: a call per step
        # costs more than the step's own arithmetic.
        w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
        obs_kind = geo[1]
        if obs_kind == OBS_JOINT:
            xa = draw_packed(pe, geo[13] + s2 * geo[14], geo[14], w)
            x = xa >> geo[10]
            a = xa & ((_U1 << geo[10]) - _U1)
        else:
            if obs_kind == OBS_NONE:
                x = s2
            else:
                x = draw_packed(me, geo[6] + (a * n_states + s2) * geo[7], geo[7], w)
                w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
            a = draw_packed(pe, geo[11] + x * geo[12], geo[12], w)
    return (j, t + 1, T, s2, x, a, bpow * ratio, base, r0, r1, r2, r3)


@njit(cache=True, _nrt=False)
def start_lane(me, tr, pe, geo, j, base, T, r0, r1, r2, r3):
    """A lane at step 0 of block-local trajectory ``j`` (its length ``T`` already drawn);
    ``tr`` as in :func:`step_lane`."""
    w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
    s = np.uint64(tr[0][draw_packed_entry(me, geo[2], geo[3], w)])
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
    me, tr, pe, geo, code, lane, lane_id, nxt, lens, states, lo, cap, offsets, accumulate, bufs, acc, extra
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
    lane = start_lane(
        me, tr, pe, geo, j, base, lens[j], states[j, 0], states[j, 1], states[j, 2], states[j, 3]
    )
    return lane, nxt + 1


@njit(cache=True)
def block_plan(key, lo, hi, var):
    """``(lens, states, n_steps, cap)`` of trajectories ``lo..hi-1``: their lengths and
    RNG states after the length draw (:func:`saem_repro.sampling.streams.block_lengths`), their total number of steps
    and the longest one's (a lane buffer's capacity)."""
    lens, states = block_lengths(key, lo, hi, var)
    n_steps = 0
    cap = 1
    for j in range(lens.size):
        n_steps += lens[j] + 1
        cap = max(cap, lens[j] + 1)
    return lens, states, n_steps, cap


def make_lanes(step, service, idle):
    """The hand-unrolled lock-step loop of :data:`LANES` lanes over one block; long (and
    above the complexity limit) on purpose.

    Why long: the loop is unrolled by hand over the four lanes (four tuples ``l0..l3``,
    four calls per step) because lanes held in an array, or advanced by an inner ``for``,
    would put the lane state in memory and serialise the four independent dependency
    chains that are the point of the lock-step; the lanes' order is also part of the
    summation order, hence of the bits. Its branches (service, the unchecked stretch, the
    checked stretch) belong to the one loop: split into functions they would cost a call
    per step.

    A policy kind gives its ``step(me, tr, pe, geo, ratio, lane, bufs, checked)``,
    ``service(...)`` (finish a lane's trajectory, start the next) and ``idle()`` lane: the
    memoryless kernel (:func:`step_lane`, :func:`_service`, :func:`_idle`) and the
    finite-state-controller kernel (:mod:`saem_repro.sampling.fsc_kernels`) share this one
    body. The three are closure constants, so Numba inlines them as if written here
    (passed as arguments they would be called through pointers, ~10x slower and
    uncacheable); the loop is compiled, and cached, inside its callers.
    """

    @njit(cache=True, _nrt=False)
    def lanes(me, tr, pe, geo, code, ratio, lens, states, lo, cap, offsets, accumulate, bufs, acc, extra):
        # No allocation here, hence no reference counting: with it, every array use in
        # the loop cost an atomic update.
        nxt = 0
        l0 = idle()
        l1 = idle()
        l2 = idle()
        l3 = idle()
        while True:
            l0, nxt = service(
                me,
                tr,
                pe,
                geo,
                code,
                l0,
                0,
                nxt,
                lens,
                states,
                lo,
                cap,
                offsets,
                accumulate,
                bufs,
                acc,
                extra,
            )
            l1, nxt = service(
                me,
                tr,
                pe,
                geo,
                code,
                l1,
                1,
                nxt,
                lens,
                states,
                lo,
                cap,
                offsets,
                accumulate,
                bufs,
                acc,
                extra,
            )
            l2, nxt = service(
                me,
                tr,
                pe,
                geo,
                code,
                l2,
                2,
                nxt,
                lens,
                states,
                lo,
                cap,
                offsets,
                accumulate,
                bufs,
                acc,
                extra,
            )
            l3, nxt = service(
                me,
                tr,
                pe,
                geo,
                code,
                l3,
                3,
                nxt,
                lens,
                states,
                lo,
                cap,
                offsets,
                accumulate,
                bufs,
                acc,
                extra,
            )
            if l0[0] < 0 and l1[0] < 0 and l2[0] < 0 and l3[0] < 0:
                break
            # Lock-step until some lane finishes: four independent dependency chains. With
            # all four lanes busy, the first k = min(T - t) steps need neither the finished
            # test nor the last-step test (same draws, same order: ~8 % per step).
            if l0[0] >= 0 and l1[0] >= 0 and l2[0] >= 0 and l3[0] >= 0:
                k = min(min(l0[2] - l0[1], l1[2] - l1[1]), min(l2[2] - l2[1], l3[2] - l3[1]))
                for _ in range(k):
                    l0 = step(me, tr, pe, geo, ratio, l0, bufs, False)
                    l1 = step(me, tr, pe, geo, ratio, l1, bufs, False)
                    l2 = step(me, tr, pe, geo, ratio, l2, bufs, False)
                    l3 = step(me, tr, pe, geo, ratio, l3, bufs, False)
            while True:
                l0 = step(me, tr, pe, geo, ratio, l0, bufs, True)
                l1 = step(me, tr, pe, geo, ratio, l1, bufs, True)
                l2 = step(me, tr, pe, geo, ratio, l2, bufs, True)
                l3 = step(me, tr, pe, geo, ratio, l3, bufs, True)
                if l0[1] > l0[2] or l1[1] > l1[2] or l2[1] > l2[2] or l3[1] > l3[2]:
                    break

    return lanes


_lanes = make_lanes(step_lane, _service, _idle)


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
    tr = (model.successors, model.rewards)
    tables = (model.entries, tr, pol.entries, lane_geometry(model, pol), var.code, var.ratio)
    _lanes(*tables, lens, states, lo, cap, offsets, accumulate, (xu, wb), acc, offsets)
    return n_steps
