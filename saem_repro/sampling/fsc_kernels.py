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

This is the kernels' policy plug-in for :data:`~saem_repro.sampling.kernels.POLICY_FSC`:
the same bundles (the controller's rows in a :class:`~saem_repro.sampling.kernels.FscTables`
built by :func:`fsc_policy_tables`), streams, blocks, lanes and block-order reduction,
with the step's "next (input, action)" part replaced by the controller's. Words of one
trajectory, in order: ``T`` (not finite), ``x_0``, ``o_0`` (POMDP), ``n_0`` (only if
``N > 1``), ``u_0``; per step ``x_{t+1}`` and, when ``t < T``: ``o_{t+1}`` (POMDP), ``n_{t+1}``
(only if ``N > 1``), ``u_{t+1}`` -- except that with ``N = 1`` on a POMDP whose
observations do not depend on the action, ``(o_{t+1}, u_{t+1})`` is one joint word as in
the memoryless kernel. With ``N = 1`` the tables, words, accumulation order and hence
``S_pi`` are therefore bit-identical to :func:`saem_repro.sampling.drivers.statistic_serial`.

The flat result holds ``S_pi`` (``N*O*A``), then ``S_eta`` (``N*O*N``), then ``S_iota``
(``O*N``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from saem_repro.sampling.bundles import (
    LANES,
    OBS_JOINT,
    OBS_NONE,
    PL_ETA,
    PL_ETA_W,
    PL_INPUTS,
    PL_IOTA,
    PL_IOTA_W,
    PL_J,
    PL_J_W,
    PL_NODES,
    PL_OBS,
    PL_PI,
    PL_PI_W,
    PL_SHIFT,
    PL_SIZE,
    POLICY_FSC,
    FscTables,
)
from saem_repro.sampling.kernels import _n_blocks, block_range
from saem_repro.sampling.lanes import block_plan, draw_transition, finish_events, lane_geometry, make_lanes
from saem_repro.sampling.rng import next_word
from saem_repro.sampling.tables import (
    _joint_csr,
    dense_rows_csr,
    draw_packed,
    draw_packed_entry,
    narrow_width,
    pack_table,
)

_U1 = np.uint64(1)


@njit(cache=True)
def fsc_policy_tables(action, node, initial, obs_kind, obs, shift):
    """The :class:`~saem_repro.sampling.kernels.FscTables` of a controller: ``action`` ``(N, O, A)`` rows ``n*O + o``
    first (then, for ``N = 1`` on an :data:`OBS_JOINT` model, the memoryless kernel's joint
    rows), then ``node`` ``(N, O, N)`` rows ``n*O + o'`` and ``initial`` ``(O, N)`` rows ``o``
    (``N > 1`` only). Laws validated by the caller."""
    n_nodes, n_obs, n_actions = action.shape
    ip, pp, po = dense_rows_csr(action.reshape(n_nodes * n_obs, n_actions))
    w_pi, n_pi = narrow_width(ip)
    joint = n_nodes == 1 and obs_kind == OBS_JOINT
    total = n_pi
    if joint:
        jp, jpp, jpo = _joint_csr(obs, action[0], shift)
        w_j, n_j = narrow_width(jp)
        total += n_j
    else:
        jp, jpp, jpo = ip, pp, po
        w_j, n_j = 1, 0
    if n_nodes > 1:
        ep, epp, epo = dense_rows_csr(node.reshape(n_nodes * n_obs, n_nodes))
        w_e, n_e = narrow_width(ep)
        qp, qpp, qpo = dense_rows_csr(initial)
        w_q, n_q = narrow_width(qp)
        total += n_e + n_q
    else:
        ep, epp, epo, qp, qpp, qpo = ip, pp, po, ip, pp, po
        w_e, n_e, w_q, n_q = 1, 0, 1, 0
    entries = np.empty(total, dtype=np.uint64)
    end = pack_table(ip, pp, po, w_pi, entries, 0)
    j_off = end
    if joint:
        end = pack_table(jp, jpp, jpo, w_j, entries, end)
    e_off = end
    if n_nodes > 1:
        end = pack_table(ep, epp, epo, w_e, entries, end)
    q_off = end
    if n_nodes > 1:
        end = pack_table(qp, qpp, qpo, w_q, entries, end)
    layout = np.zeros(PL_SIZE, dtype=np.uint64)
    layout[0] = POLICY_FSC
    layout[PL_INPUTS] = n_nodes * n_obs
    layout[PL_SHIFT] = shift
    layout[PL_PI] = 0
    layout[PL_PI_W] = w_pi
    layout[PL_J] = j_off
    layout[PL_J_W] = w_j
    layout[PL_ETA] = e_off
    layout[PL_ETA_W] = w_e
    layout[PL_IOTA] = q_off
    layout[PL_IOTA_W] = w_q
    layout[PL_NODES] = n_nodes
    layout[PL_OBS] = n_obs
    return FscTables(entries, layout)


@njit(cache=True, _nrt=False)
def _fsc_geometry(model, pol):
    """The memoryless kernel's scalars (:func:`saem_repro.sampling.lanes.lane_geometry`,
    fields 0-14) followed by the controller's: node-transition rows and width (15, 16),
    initial-node rows and width (17, 18), ``N`` (19) and the number of observations (20)."""
    pl = pol.layout
    return lane_geometry(model, pol) + (
        pl[PL_ETA],
        pl[PL_ETA_W],
        pl[PL_IOTA],
        pl[PL_IOTA_W],
        pl[PL_NODES],
        pl[PL_OBS],
    )


@njit(cache=True, _nrt=False, inline="always")
def _fsc_step(me, tr, pe, geo, ratio, lane, bufs, checked):
    """One env step of a lane ``(j, t, T, s, x, a, n, first, bpow, base, rng)``; step
    ``t`` records ``((n_t O + o_t) << shift) | u_t``, ``b(t) r_t`` and, for ``t + 1``, the
    node event ``(n_t O + o_{t+1}) N + n_{t+1}``. ``tr`` and ``checked`` as in
    :func:`saem_repro.sampling.lanes.step_lane`."""
    j, t, T, s, x, a, n, first, bpow, base, r0, r1, r2, r3 = lane
    if checked and t > T:
        return lane
    pi_buf, eta_buf, w_buf = bufs
    succ, rw = tr
    n_states = geo[0]
    k, s2, r0, r1, r2, r3 = draw_transition(me, succ, geo, s, a, r0, r1, r2, r3)
    pos = base + np.uint64(t)
    n_obs = geo[20]
    pi_buf[pos] = np.int32(((n * n_obs + x) << geo[10]) | a)
    w_buf[pos] = bpow * rw[k]
    if not checked or t < T:
        obs_kind = geo[1]
        n_nodes = geo[19]
        w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
        if n_nodes == 1 and obs_kind == OBS_JOINT:
            xa = draw_packed(pe, geo[13] + s2 * geo[14], geo[14], w)
            x = xa >> geo[10]
            a = xa & ((_U1 << geo[10]) - _U1)
            eta_buf[pos + _U1] = np.int32(x)
        else:
            if obs_kind == OBS_NONE:
                x = s2
            else:
                orow = s2 if obs_kind == OBS_JOINT else a * n_states + s2
                x = draw_packed(me, geo[6] + orow * geo[7], geo[7], w)
                w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
            prev = n
            if n_nodes > 1:
                n = draw_packed(pe, geo[15] + (prev * n_obs + x) * geo[16], geo[16], w)
                w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
            eta_buf[pos + _U1] = np.int32((prev * n_obs + x) * n_nodes + n)
            a = draw_packed(pe, geo[11] + (n * n_obs + x) * geo[12], geo[12], w)
    return (j, t + 1, T, s2, x, a, n, first, bpow * ratio, base, r0, r1, r2, r3)


@njit(cache=True, _nrt=False)
def _fsc_start(me, tr, pe, geo, j, base, T, r0, r1, r2, r3):
    """A lane at step 0: ``x_0``, ``o_0`` (POMDP), ``n_0`` (``N > 1``), ``u_0``."""
    w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
    s = np.uint64(tr[0][draw_packed_entry(me, geo[2], geo[3], w)])
    x = s
    if geo[1] != OBS_NONE:
        w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
        x = draw_packed(me, geo[8] + s * geo[9], geo[9], w)
    n = np.uint64(0)
    if geo[19] > 1:
        w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
        n = draw_packed(pe, geo[17] + x * geo[18], geo[18], w)
    w, r0, r1, r2, r3 = next_word(r0, r1, r2, r3)
    a = draw_packed(pe, geo[11] + (n * geo[20] + x) * geo[12], geo[12], w)
    first = x * geo[19] + n
    return (j, np.int64(0), T, s, x, a, n, first, 1.0, base, r0, r1, r2, r3)


@njit(cache=True, _nrt=False)
def _fsc_idle():
    z = np.uint64(0)
    return (np.int64(-1), np.int64(1), np.int64(0), z, z, z, z, z, 1.0, z, z, z, z, z)


@njit(cache=True, _nrt=False)
def _fsc_finish(code, lane, pi_buf, eta_buf, w_buf, acc, eta_base, iota_base):
    """Add a finished trajectory's three kinds of events into ``acc``: the ``S_pi`` visits
    exactly as the memoryless kernel adds them, the node events of steps ``t >= 1``, and
    the initial ``(o_0, n_0)`` with the weight of step 0 (disjoint ranges of ``acc``, so
    each entry sees its additions in the same order as in one interleaved pass)."""
    T = lane[2]
    base = lane[9]
    w0 = finish_events(code, T, base, pi_buf, w_buf, acc, np.uint64(0), 0)
    finish_events(code, T, base, eta_buf, w_buf, acc, eta_base, 1)
    acc[iota_base + lane[7]] += w0


@njit(cache=True, _nrt=False, inline="always")
def _fsc_service(
    me,
    tr,
    pe,
    geo,
    code,
    lane,
    lane_id,
    nxt,
    lens,
    states,
    lo,
    cap,
    offsets,
    accumulate,
    bufs,
    acc,
    first_out,
):
    """A finished or idle lane: add its trajectory, start the block's next one."""
    if lane[1] <= lane[2]:
        return lane, nxt
    pi_buf, eta_buf, w_buf = bufs
    if accumulate and lane[0] >= 0:
        eta_base = np.uint64(geo[19] * geo[20]) << geo[10]
        iota_base = eta_base + geo[19] * geo[20] * geo[19]
        _fsc_finish(code, lane, pi_buf, eta_buf, w_buf, acc, eta_base, iota_base)
    if nxt >= lens.size:
        return _fsc_idle(), nxt
    j = nxt
    base = np.uint64(lane_id * cap) if accumulate else np.uint64(offsets[lo + j])
    lane = _fsc_start(
        me, tr, pe, geo, j, base, lens[j], states[j, 0], states[j, 1], states[j, 2], states[j, 3]
    )
    if not accumulate:
        first_out[lo + j] = np.int64(lane[7])
    return lane, nxt + 1


#: The shared lock-step loop (:func:`saem_repro.sampling.lanes.make_lanes`).
_fsc_lanes = make_lanes(_fsc_step, _fsc_service, _fsc_idle)


@njit(cache=True)
def _fsc_run_block(model, pol, var, key, lo, hi, offsets, accumulate, out_bufs, acc, first_out):
    """Trajectories ``lo..hi-1`` of the controller; returns their number of steps."""
    lens, states, n_steps, cap = block_plan(key, lo, hi, var)
    if accumulate:
        bufs = (
            np.empty(LANES * cap, dtype=np.int32),
            np.empty(LANES * cap, dtype=np.int32),
            np.empty(LANES * cap),
        )
    else:
        bufs = out_bufs
    tr = (model.successors, model.rewards)
    tables = (model.entries, tr, pol.entries, _fsc_geometry(model, pol), var.code, var.ratio)
    _fsc_lanes(*tables, lens, states, lo, cap, offsets, accumulate, bufs, acc, first_out)
    return n_steps


@njit(cache=True)
def _fsc_acc_size(pol):
    pl = pol.layout
    n, o = pl[PL_NODES], pl[PL_OBS]
    return np.int64(((n * o) << pl[PL_SHIFT]) + n * o * n + o * n)


@njit(cache=True)
def _fsc_block(model, pol, var, key, m, b, n_blocks, acc, steps):
    lo, hi = block_range(m, b, n_blocks)
    dummy = (np.empty(0, dtype=np.int32), np.empty(0, dtype=np.int32), np.empty(0))
    steps[b] = _fsc_run_block(
        model,
        pol,
        var,
        key,
        lo,
        hi,
        np.empty(0, dtype=np.int64),
        True,
        dummy,
        acc[b],
        np.empty(0, dtype=np.int64),
    )


@njit(cache=True)
def _fsc_reduce(pol, n_actions, acc, steps, m):
    """``(S_flat, env_steps)``: blocks summed in block order, over ``m``; the ``S_pi``
    part mapped from ``(row << shift) | u`` as in the memoryless reduction."""
    pl = pol.layout
    n_rows = np.int64(pl[PL_INPUTS])
    shift = pl[PL_SHIFT]
    n_eta = np.int64(pl[PL_NODES] * pl[PL_OBS] * pl[PL_NODES])
    n_iota = np.int64(pl[PL_OBS] * pl[PL_NODES])
    eta_base = np.int64(np.uint64(n_rows) << shift)
    n_pi = n_rows * n_actions
    out = np.zeros(n_pi + n_eta + n_iota)
    total_steps = 0
    for b in range(acc.shape[0]):
        total_steps += steps[b]
        for x in range(n_rows):
            for a in range(n_actions):
                out[x * n_actions + a] += acc[b, (x << shift) | a]
        for k in range(n_eta + n_iota):
            out[n_pi + k] += acc[b, eta_base + k]
    inv_m = 1.0 / m
    for k in range(out.size):
        out[k] *= inv_m
    return out, total_steps


@njit(parallel=True, cache=True)
def fsc_trajectories(model, pol, var, key, m, offsets):
    """Flat ``(pi_idx, eta_idx, r, first)`` of all trajectories (trajectory ``i`` at
    ``offsets[i]:offsets[i+1]``): ``pi_idx = ((n O + o) << shift) | u``, ``eta_idx`` the
    node event of each step ``t >= 1`` (entry 0 unused), ``first[i] = o_0 N + n_0``."""
    total = offsets[m]
    bufs = (np.empty(total, dtype=np.int32), np.zeros(total, dtype=np.int32), np.empty(total))
    first = np.empty(m, dtype=np.int64)
    n_blocks = _n_blocks(m)
    for b in prange(n_blocks):
        lo, hi = block_range(m, b, n_blocks)
        _fsc_run_block(model, pol, var, key, lo, hi, offsets, False, bufs, np.empty(0), first)
    return bufs[0], bufs[1], bufs[2], first
