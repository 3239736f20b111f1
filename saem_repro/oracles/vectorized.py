"""NumPy-vectorised SAEM statistic (eq. 38): the benchmark's third implementation.

The same statistic as :mod:`saem_repro.oracles.reference` and :mod:`saem_repro.sampling.kernels`,

    S[x, u] = (1/m) sum_i 1/(T_i + 1) sum_{t=0}^{T_i} w_it c_it^{xu}           (eq. 38)

with ``w_it = (gamma/delta)^t r_it`` (eq. 30; ``"infinite"``), ``w_it = r_it`` and
``T_i = H`` (eqs. 33-34; ``"finite"``), or ``(1/m) sum_i r_{i,T_i} c^{xu}(xi_i)``
(eqs. 15-16; ``"terminal"``), computed with NumPy arrays over the ``m`` trajectories and
a Python loop over the time step ``t``.

Streaming form. With ``W_<t = sum_{k<t} w_k`` and ``W = W_<(T+1)``,
``sum_t w_t c_t^{xu} = sum_s 1[(x_s, u_s) = (x, u)] (W - W_<s)`` (the same
reverse-cumulative identity as the kernels, read forwards). Each step therefore adds 1
to the visit count ``C[i, xu]`` and ``W_<t`` to ``D[i, xu]``; trajectory ``i`` then
contributes ``(W_i C[i] - D[i]) / (T_i + 1)``. Nothing of the trajectory itself is stored:
memory is ``2 m n_inputs n_actions`` doubles.

Lengths are drawn first, so trajectories are sorted by ``T`` (longest first): the ones
still running at step ``t`` are then a prefix of the arrays, and step ``t`` costs
O(#{i: T_i >= t}) -- the total work is proportional to ``env_steps``.

Sampling is exact inversion of cumulative sums (:class:`InverseCdf`) driven by a
:class:`numpy.random.Generator`; the uniforms are consumed in the order ``T``, ``x_0``,
``o_0``; per step ``u_t``, ``x_{t+1}``, ``o_{t+1}`` for ``t < T`` (the kernels' order before
they drew ``(o_{t+1}, u_{t+1})`` jointly), vectorised over trajectories, so a call uses
exactly :meth:`VectorizedSampler.uniforms_used` uniforms (as many as the kernels' words for
an MDP, one more per step but one less per trajectory for a POMDP) -- from another
generator, so results agree with the kernels in distribution only.
"""

from __future__ import annotations

import numpy as np

from saem_repro.errors import check_int
from saem_repro.models.tabular import TabularModel
from saem_repro.policies.tabular import check_memoryless_policy
from saem_repro.sampling.sampler import SaemSampler, StatisticResult

__all__ = ["InverseCdf", "VectorizedSampler"]


class InverseCdf:
    """Inverse-CDF sampler for the rows of ``probs[..., K]``, vectorised over draws.

    Each row keeps only its positive entries, as a cumulative sum normalised to end at
    exactly 1. A draw for row ``r`` with uniform ``u`` is the first entry whose cumulative
    value exceeds ``u`` -- ``np.searchsorted(cum_r, u, side="right")`` -- found through a
    guide table (Chen & Asau's indexed search): ``guide[r, c]`` is the answer for
    ``u = c / K``, and a draw steps forward from there past the few entries that lie in
    its cell. With ``K`` at least twice the widest row most draws take no step, so a draw
    costs a handful of array operations, instead of a binary search (NumPy's
    ``searchsorted`` mispredicts a branch per level on random queries, ~120 ns a draw) or
    a comparison with every entry of a padded row (Hallway's transition rows out of the
    goal have 56 successors, most rows 1-4).
    """

    def __init__(self, probs, cells: int | None = None):
        probs = np.asarray(probs, dtype=np.float64)
        flat = probs.reshape(-1, probs.shape[-1])
        mask = flat > 0.0
        counts = mask.sum(axis=1)
        if np.any(counts == 0):
            raise ValueError(f"InverseCdf: row {int(np.flatnonzero(counts == 0)[0])} has no positive entry")
        n_rows = flat.shape[0]
        self.outcome = np.nonzero(mask)[1]
        lo = np.zeros(n_rows, dtype=np.int64)
        np.cumsum(counts[:-1], out=lo[1:])
        self.last = lo + counts - 1
        # Cells per row: a power of two (so u * K and c / K are exact in floating point),
        # at least twice the widest row, so that few draws need a forward step.
        if cells is None:
            cells = min(1024, 2 ** int(np.ceil(np.log2(2 * counts.max()))))
        K = int(cells)
        if K < 1 or K & (K - 1):
            raise ValueError(f"cells: expected a power of two, got {cells!r}")
        grid = np.arange(K) / K
        cum = np.empty(int(counts.sum()))
        guide = np.empty((n_rows, K), dtype=np.int64)
        for r in range(n_rows):
            # Cumulative sum of the row's positive entries over the row total, the last
            # set to 1 exactly so that every u in [0, 1) falls inside the row's support.
            c_r = np.cumsum(flat[r, mask[r]])
            c_r /= c_r[-1]
            c_r[-1] = 1.0
            cum[lo[r] : lo[r] + counts[r]] = c_r
            # guide = lo + #(cum <= c/K): the answer for every u in cell c, i.e. in
            # [c/K, (c+1)/K), is at or after it.
            guide[r] = lo[r] + np.searchsorted(c_r, grid, side="right")
        self.K = K
        self.guide = guide.reshape(-1)
        self.cum = cum
        self.batch_shape = probs.shape[:-1]

    def positions(self, rows: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Flat positions (into :attr:`outcome`) of the entries chosen by ``u`` in ``rows``."""
        k = self.guide[rows * self.K + (u * self.K).astype(np.int64)]
        # Linear search forward from the guide, only for the draws that still pass an
        # entry. It stops inside the row: the row's last entry is 1 > u.
        idx = np.flatnonzero(self.cum[k] <= u)
        while idx.size:
            k[idx] += 1
            idx = idx[self.cum[k[idx]] <= u[idx]]
        return k

    def sample(self, rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One outcome (column index) per entry of ``rows`` (flat row indices)."""
        rows = np.asarray(rows, dtype=np.int64)
        return self.outcome[self.positions(rows, rng.random(rows.shape))]


class VectorizedSampler:
    """The SAEM statistic of eq. 38 in NumPy (module docstring).

    Parameters and their validation are those of :class:`saem_repro.sampling.sampler.SaemSampler`
    (``variant``, ``delta``, ``horizon``); the random source is a NumPy ``Generator``.
    """

    def __init__(self, model: TabularModel, **params) -> None:
        # One set of rules (and defaults) for the parameters: the kernel sampler's constructor.
        spec = SaemSampler(model, **params)
        self.model = model
        self.variant = spec.variant
        self.gamma = spec.gamma
        self.delta = spec.delta
        self.horizon = spec.horizon
        self._ratio = self.gamma / self.delta if self.variant == "infinite" else 1.0
        self._log_length = np.log(self.delta)
        S, A = model.n_states, model.n_actions
        self.n_inputs = model.n_policy_inputs
        self.n_actions = A
        self._start = InverseCdf(model.start[None, :])
        self._P = InverseCdf(model.P.reshape(A * S, S))  # row a*S + s
        self._R = model.scaled_rewards().reshape(-1)  # (a*S + s)*S + s'
        if model.is_pomdp:
            self._O = InverseCdf(model.O.reshape(A * S, -1))  # row a*S + s'
            self._Z0 = InverseCdf(model.initial_observation)  # row s

    def _lengths(self, m: int, rng: np.random.Generator) -> np.ndarray:
        """``T_i``: ``H``, or ``floor(log(1 - u) / log p)`` with ``P(T >= k) = p^k``."""
        if self.variant == "finite":
            return np.full(m, self.horizon, dtype=np.int64)
        return np.floor(np.log1p(-rng.random(m)) / self._log_length).astype(np.int64)

    def contributions(self, policy, m: int, rng) -> tuple[np.ndarray, np.ndarray]:
        """``(terms, T)``: per-trajectory terms (shape ``(m, n_inputs, n_actions)``) whose
        mean over trajectories is ``S`` of eq. 38, and the lengths ``T_i``.

        Trajectories come out sorted by decreasing length (they are i.i.d., so the order
        carries no information).
        """
        pi = check_memoryless_policy(self.model, policy)
        m = check_int("m", m, low=1)
        rng = np.random.default_rng(rng)
        pol = InverseCdf(pi)
        S, A = self.model.n_states, self.n_actions
        n_xu = self.n_inputs * A
        pomdp = self.model.is_pomdp
        terminal = self.variant == "terminal"

        T = np.sort(self._lengths(m, rng))[::-1].copy()
        # n_active[t] = #{i: T_i >= t}; active trajectories are the prefix [:n_active[t]].
        n_active = m - np.searchsorted(T[::-1], np.arange(T[0] + 2), side="left")
        s = self._start.sample(np.zeros(m, dtype=np.int64), rng)
        x = self._Z0.sample(s, rng) if pomdp else s.copy()
        C = np.zeros(m * n_xu)
        D = None if terminal else np.zeros(m * n_xu)
        W = np.zeros(m)  # W_<t (infinite, finite) or the last reward (terminal)
        row_base = np.arange(m, dtype=np.int64) * n_xu
        bpow = 1.0
        for t in range(T[0] + 1):
            n = n_active[t]
            xs, ss = x[:n], s[:n]
            a = pol.sample(xs, rng)
            s2 = self._P.sample(a * S + ss, rng)
            r = self._R[(a * S + ss) * S + s2]
            flat = row_base[:n] + xs * A + a  # distinct per trajectory: no add.at needed
            C[flat] += 1.0
            if terminal:
                W[:n] = r
            else:
                D[flat] += W[:n]
                W[:n] += bpow * r
                bpow *= self._ratio
            s[:n] = s2
            if pomdp:
                # o_{t+1} only for trajectories that go on (t < T_i), as in the kernels.
                k = n_active[t + 1]
                x[:k] = self._O.sample(a[:k] * S + s2[:k], rng)
            else:
                x[:n] = s2
        C = C.reshape(m, n_xu)
        if terminal:
            terms = W[:, None] * C
        else:
            terms = (W[:, None] * C - D.reshape(m, n_xu)) / (T + 1)[:, None]
        return terms.reshape(m, self.n_inputs, A), T

    def uniforms_used(self, env_steps: int, n_trajectories: int) -> int:
        """Uniforms a call with these totals consumed (module docstring's order)."""
        per_traj = (0 if self.variant == "finite" else 1) + 1
        if self.model.is_pomdp:
            # o_0 per trajectory, o_{t+1} per step except the last one.
            return n_trajectories * (per_traj + 1) + env_steps * 3 - n_trajectories
        return n_trajectories * per_traj + env_steps * 2

    def statistic(self, policy, m: int, rng) -> StatisticResult:
        """``S`` of eq. 38 from ``m`` trajectories drawn with ``rng`` (a seed or Generator)."""
        terms, T = self.contributions(policy, m, rng)
        return StatisticResult(S=terms.mean(axis=0), env_steps=int((T + 1).sum()), n_trajectories=len(T))

    def __repr__(self) -> str:
        extra = f", horizon={self.horizon}" if self.variant == "finite" else f", delta={self.delta}"
        return f"VectorizedSampler({self.model.name!r}, variant={self.variant!r}{extra})"
