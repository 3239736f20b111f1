"""Monte Carlo value of the greedy policy of a vector set, with exact belief tracking.

Episodes draw from the project's xoshiro256** streams (:mod:`saem_repro.sampling.rng`)
in a parallel kernel whose result does not depend on the thread count.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit, prange

from saem_repro.errors import ArgumentError, check_int
from saem_repro.models.tabular import TabularModel, require_discounted
from saem_repro.planners.perseus.backup import O_entry, _argmax_dot, _clear, _propagate, _support
from saem_repro.planners.perseus.sparse import CONVENTIONS, _check_alphas, _csr, sparse_model
from saem_repro.sampling.rng import next_word, stream_state, to_unit


@njit(cache=True)
def _draw_at(ptr, val, row, u):
    """Inverse-CDF draw from CSR row ``row`` normalised by its own total (the rule of the
    sampling kernels' alias tables, so rows that sum to 1 only within a file's printed
    precision are drawn without bias): the position ``j`` of the first entry with
    ``u * total < sum_{k<=j} val``; rounding falls on the last entry. CSR rows hold
    positive entries only, so every entry drawn has positive mass."""
    lo = ptr[row]
    hi = ptr[row + 1]
    total = 0.0
    for j in range(lo, hi):
        total += val[j]
    x = u * total
    acc = 0.0
    for j in range(lo, hi - 1):
        acc += val[j]
        if x < acc:
            return j
    return hi - 1


@njit(cache=True)
def _draw(ptr, idx, val, row, u):
    """The column of :func:`_draw_at`'s entry: an index drawn from CSR row ``row``."""
    return idx[_draw_at(ptr, val, row, u)]


@njit(cache=True)
def _start_belief(sim, with_o0, b, s0, s1, s2_, s3):
    """Draw ``x_0`` (and ``o_0`` if ``with_o0``) from the stream ``(s0..s3)`` and set ``b``
    (S,) to the start belief ``start`` (times ``Z0[:, o_0]``, normalised): returns
    ``(x_0, s0, s1, s2, s3)``. ``sim`` is the tuple of :func:`_simulate_block`; the work
    beyond resetting ``b`` is over the support of ``start`` only (zeros add nothing to
    the normalising sum)."""
    start_ptr, start_idx, start_val, start_dense = sim[0], sim[1], sim[2], sim[3]
    z_ptr, z_idx, z_val = sim[4], sim[5], sim[6]
    w, s0, s1, s2_, s3 = next_word(s0, s1, s2_, s3)
    u = to_unit(w)
    s = _draw(start_ptr, start_idx, start_val, 0, u)
    b[:] = start_dense
    lo = start_ptr[0]
    hi = start_ptr[1]
    if with_o0:
        w, s0, s1, s2_, s3 = next_word(s0, s1, s2_, s3)
        u = to_unit(w)
        o = _draw(z_ptr, z_idx, z_val, s, u)
        for j in range(lo, hi):
            k = start_idx[j]
            b[k] *= O_entry(z_ptr, z_idx, z_val, k, o)
    total = 0.0
    for j in range(lo, hi):
        total += b[start_idx[j]]
    for j in range(lo, hi):
        b[start_idx[j]] /= total
    return s, s0, s1, s2_, s3


@njit(cache=True)
def _belief_update(b, supp, ns, a, o, S, n_obs, oc_ptr, oc_idx, oc_val, p_ptr, p_idx, p_val, ws, ordered):
    """``b <- tau(b, a, o)``, ``b'(s') ∝ O[a, s', o] sum_s b(s) P[a, s, s']``, in place on
    the support ``supp[:ns]``; returns the new support size (``supp`` rewritten).

    ``O[a, :, o]`` is column ``a * n_obs + o`` of the observation CSC
    (:func:`_observation_columns`), scattered into the zeroed ``(S,)`` workspace ``ocol``
    for the step: ``|column| + |touched|`` work with no search per state. ``ws`` is
    ``(pa, mark, touched, ocol)``. With ``ordered`` the new support is ascending (the
    next step then reads the model's rows in memory order: twice as fast on a wide
    belief of 10^5 states); otherwise it is in the order states were first reached,
    the arithmetic of small models' regression data; a wide ordered belief (more than
    ``S / 8`` states) takes :func:`_wide_update`."""
    pa, mark, touched, ocol = ws
    col = a * n_obs + o
    if ordered and 8 * ns > S:
        return _wide_update(
            b, supp, ns, a, S, oc_ptr[col], oc_ptr[col + 1], oc_idx, oc_val, p_ptr, p_idx, p_val, pa
        )
    n_t = _propagate(b, supp, ns, a, S, p_ptr, p_idx, p_val, pa, mark, touched)
    for j in range(oc_ptr[col], oc_ptr[col + 1]):
        ocol[oc_idx[j]] = oc_val[j]
    for k in range(ns):
        b[supp[k]] = 0.0
    total = 0.0
    for t in range(n_t):
        s2 = touched[t]
        v = pa[s2] * ocol[s2]
        b[s2] = v
        total += v
    for j in range(oc_ptr[col], oc_ptr[col + 1]):
        ocol[oc_idx[j]] = 0.0
    _clear(pa, mark, touched, n_t)
    ns = 0
    if ordered:
        touched[:n_t].sort()
    for t in range(n_t):
        s2 = touched[t]
        if b[s2] > 0.0:
            b[s2] /= total
            supp[ns] = s2
            ns += 1
    return ns


@njit(cache=True)
def _wide_update(b, supp, ns, a, S, c_lo, c_hi, oc_idx, oc_val, p_ptr, p_idx, p_val, pa):
    """:func:`_belief_update` of a wide belief without first-touch bookkeeping:
    ``pa = b P[a]`` into the zeroed ``pa`` (S,), then ``b'(s') = pa(s') O[a, s', o]``
    over the column ``oc_idx[c_lo:c_hi]`` (ascending, so the new support is too, and
    the normaliser is summed in that order); ``pa`` is zeroed again by one pass."""
    for k in range(ns):
        s = supp[k]
        bs = b[s]
        b[s] = 0.0
        row = a * S + s
        for j in range(p_ptr[row], p_ptr[row + 1]):
            pa[p_idx[j]] += bs * p_val[j]
    total = 0.0
    ns = 0
    for j in range(c_lo, c_hi):
        s2 = oc_idx[j]
        v = pa[s2] * oc_val[j]
        if v > 0.0:
            b[s2] = v
            total += v
            supp[ns] = s2
            ns += 1
    pa[:] = 0.0
    for k in range(ns):
        b[supp[k]] /= total
    return ns


def _observation_columns(sm) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The observation CSR by columns: ``(ptr (A*n_obs + 1,), idx, val)``, column
    ``a * n_obs + o`` listing the ``s'`` with ``O[a, s', o] > 0`` in ascending order and
    those entries (the same numbers as the rows)."""
    rows = np.repeat(np.arange(sm.o_ptr.size - 1, dtype=np.int64), np.diff(sm.o_ptr))
    key = (rows // sm.S) * sm.n_obs + sm.o_idx
    order = np.argsort(key, kind="stable")  # rows ascend, so s' ascends within a column
    ptr = np.zeros(sm.A * sm.n_obs + 1, dtype=np.int64)
    np.cumsum(np.bincount(key, minlength=sm.A * sm.n_obs), out=ptr[1:])
    return ptr, np.ascontiguousarray((rows % sm.S)[order]), np.ascontiguousarray(sm.o_val[order])


@njit(cache=True)
def _simulate_block(lo, hi, key, horizon, with_o0, alphas, alpha_actions, sim, out):
    """Episodes ``lo .. hi - 1`` of :func:`_simulate_kernel` into ``out[lo:hi]``; ``sim``
    is the tuple :func:`simulate_greedy` builds (start CSR row and dense start,
    first-observation CSR, transition rewards on the support, ``S``, ``gamma``,
    transition and observation CSR, ``n_obs``, the observation CSC of
    :func:`_observation_columns`, and whether supports are kept ascending: models too
    large for dense views)."""
    rewards, S, gamma, p_ptr, p_idx, p_val, o_ptr, o_idx, o_val = sim[7:16]
    n_obs, oc_ptr, oc_idx, oc_val, ordered = sim[16:]
    n_alpha = alphas.shape[0]
    alphaT = np.ascontiguousarray(alphas.T)
    tmp = np.empty(n_alpha)
    b = np.zeros(S)
    supp = np.empty(S, dtype=np.int64)
    ws = (np.zeros(S), np.zeros(S, dtype=np.bool_), np.empty(S, dtype=np.int64), np.zeros(S))
    for i in range(lo, hi):
        s0, s1, s2_, s3 = stream_state(key, i)
        s, s0, s1, s2_, s3 = _start_belief(sim, with_o0, b, s0, s1, s2_, s3)
        ns = _support(b, supp)
        ret = 0.0
        disc = 1.0
        for _t in range(horizon):
            _, j = _argmax_dot(alphaT, n_alpha, b, supp, ns, tmp)
            a = alpha_actions[j]
            w, s0, s1, s2_, s3 = next_word(s0, s1, s2_, s3)
            u = to_unit(w)
            jp = _draw_at(p_ptr, p_val, a * S + s, u)
            s_next = p_idx[jp]
            ret += disc * rewards[jp]
            disc *= gamma
            w, s0, s1, s2_, s3 = next_word(s0, s1, s2_, s3)
            u = to_unit(w)
            o = _draw(o_ptr, o_idx, o_val, a * S + s_next, u)
            s = s_next
            ns = _belief_update(
                b, supp, ns, a, o, S, n_obs, oc_ptr, oc_idx, oc_val, p_ptr, p_idx, p_val, ws, ordered
            )
        out[i] = ret


@njit(cache=True)
def start_val_dense(ptr, idx, val, k):
    """Entry ``k`` of CSR row 0 (the start distribution; tiny rows, linear scan)."""
    for j in range(ptr[0], ptr[1]):
        if idx[j] == k:
            return val[j]
    return 0.0


#: Fixed number of simulation blocks: the per-episode returns do not depend on it, and
#: they are summed in episode order, so the mean is bit-identical for any thread count.
SIM_BLOCKS = 64


@njit(parallel=True, cache=True)
def _simulate_kernel(key, n_episodes, horizon, with_o0, alphas, alpha_actions, sim):
    out = np.empty(n_episodes)
    n_blocks = min(SIM_BLOCKS, n_episodes)
    for blk in prange(n_blocks):
        lo = (blk * n_episodes) // n_blocks
        hi = ((blk + 1) * n_episodes) // n_blocks
        _simulate_block(lo, hi, key, horizon, with_o0, alphas, alpha_actions, sim, out)
    return out


def default_horizon(model: TabularModel, rel_tol: float = 1e-4) -> int:
    """Smallest ``H`` with ``gamma^H / (1 - gamma) <= rel_tol``: the truncation bias of a
    discounted return over ``H`` steps is at most ``rel_tol * max|R|``."""
    g = model.discount
    return int(math.ceil(math.log(rel_tol * (1.0 - g)) / math.log(g)))


def simulate_greedy(
    model: TabularModel,
    alphas,
    actions,
    n_episodes: int = 10_000,
    seed: int = 0,
    convention: str = "o0",
    horizon: int | None = None,
) -> tuple[float, float, float]:
    """Simulate the greedy policy ``u_t = actions[argmax_i b_t . alphas[i]]`` with exact
    belief tracking: ``(mean, 95 % half-width, truncation bound)`` of the discounted return
    ``sum_{t<H} gamma^t R[u_t, x_t, x_{t+1}]``.

    Episode ``i`` draws from the project's xoshiro256** stream ``i`` under a key derived
    from ``seed`` (:mod:`saem_repro.sampling.rng`' ``stream_state``/``next_word``, a word ``w``
    read as the uniform ``(w >> 11) 2^-53``): one uniform for
    ``x_0``, one for ``o_0`` (convention ``"o0"`` only), then per step one for ``x_{t+1}``
    and one for ``o_{t+1}``. The half-width is ``1.96 s / sqrt(n)``; the truncation bound
    ``gamma^H max|R| / (1 - gamma)`` (``max|R|`` over possible transitions) is returned
    separately.
    """
    ret, H = _simulate_returns(model, alphas, actions, n_episodes, seed, convention, horizon, None)
    return _summary(model, ret, H)


def _summary(model: TabularModel, ret: np.ndarray, H: int) -> tuple[float, float, float]:
    """``(mean, 95 % half-width, truncation bound)`` of the returns ``ret`` over ``H`` steps."""
    mean = float(np.mean(ret))
    ci = 1.96 * float(np.std(ret, ddof=1)) / math.sqrt(ret.size)
    # max|R| over possible transitions (the rewards on the support of P)
    trunc = model.discount**H * float(np.abs(model.transition_rewards).max()) / (1.0 - model.discount)
    return mean, ci, trunc


#: Episodes of the first piece of a simulation under a deadline; pieces double while they
#: take less than :data:`SIM_PIECE_SECONDS`.
SIM_PIECE = 2
SIM_PIECE_SECONDS = 0.5
#: Episodes a deadline never cuts (fewer only when fewer are asked for): the 95 % normal
#: interval of the mean needs enough episodes for its standard deviation to mean anything.
SIM_MIN_EPISODES = 30


def _simulation_arrays(sm, ordered: bool) -> tuple:
    """The ``sim`` tuple of :func:`_simulate_block` for the CSR model ``sm``: the start as
    a CSR row and densely (zeros where it is not positive, as the row has them), the
    first-observation CSR, transition rewards, ``S``, ``gamma``, the model's CSR
    matrices, ``n_obs``, the observation CSC and ``ordered`` (:func:`_belief_update`)."""
    start_dense = np.where(sm.start > 0.0, sm.start, 0.0)
    sim = (*_csr(sm.start[None, :]), start_dense, sm.z_ptr, sm.z_idx, sm.z_val, sm.rewards, sm.S, sm.gamma)
    model = (sm.p_ptr, sm.p_idx, sm.p_val, sm.o_ptr, sm.o_idx, sm.o_val, sm.n_obs)
    return sim + model + (*_observation_columns(sm), bool(ordered))


def _simulate_returns(model, alphas, actions, n_episodes, seed, convention, horizon, deadline):
    """The discounted returns of :func:`simulate_greedy`'s episodes and the horizon.

    With ``deadline`` (``time.perf_counter``) the episodes run in pieces, in order, until
    all ``n_episodes`` are done or the next piece would start after the deadline (at
    least :data:`SIM_MIN_EPISODES`); episode ``i`` is the same number either way.

    Returns
    -------
    returns : numpy.ndarray, shape (n,)
        ``n <= n_episodes`` (``n = n_episodes`` without a deadline).
    horizon : int
    """
    from saem_repro.sampling.sampler import iteration_key

    if convention not in CONVENTIONS:
        raise ArgumentError(f"convention: expected one of {CONVENTIONS}, got {convention!r}")
    n_episodes = check_int("n_episodes", n_episodes, low=2)
    require_discounted(model, "the greedy-policy simulation (its horizon is set by gamma)")
    sm = sparse_model(model)
    al = _check_alphas(alphas, sm.S)
    acts = np.ascontiguousarray(actions, dtype=np.int64)
    if acts.shape != (al.shape[0],) or acts.min() < 0 or acts.max() >= sm.A:
        raise ArgumentError("actions: expected one action index in range per alpha vector")
    H = default_horizon(model) if horizon is None else check_int("horizon", horizon, low=1)
    key = np.uint64(iteration_key(seed, 0) ^ 0x5045525345555331)  # "PERSEUS1": a stream family of its own
    sim = _simulation_arrays(sm, not sm.has_dense_view)
    if deadline is None:
        return _simulate_kernel(key, int(n_episodes), H, convention == "o0", al, acts, sim), H
    out = np.empty(int(n_episodes))
    lo, size = 0, SIM_PIECE
    least = min(out.size, SIM_MIN_EPISODES)
    while lo < out.size and (lo < least or time.perf_counter() < deadline):
        hi = min(out.size, lo + size)
        ts = time.perf_counter()
        _simulate_block(lo, hi, key, H, convention == "o0", al, acts, sim, out)
        if time.perf_counter() - ts < SIM_PIECE_SECONDS / 2:
            size *= 2
        lo = hi
    return out[:lo], H
