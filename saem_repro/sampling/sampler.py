"""Thin Python API over :mod:`saem_repro.sampling.kernels`: the SAEM E-step statistic (eqs. 30-38).

:class:`SaemSampler` validates a model and the variant parameters once and builds the
sparse sampling tables once; :meth:`SaemSampler.statistic` then validates the policy and
calls one compiled kernel. Variants (see the paper):

* ``"infinite"`` (eqs. 17-31, 38): ``T ~ a(T) = (1 - delta) delta^T`` and
  ``w_t = b(t) r_t`` with ``b(t) = (gamma/delta)^t``. The constant ``1 - gamma/delta`` of
  eq. 20 is dropped because the M-step ``pi ∝ Q`` (eq. 40) is invariant to scaling ``Q``;
  without it ``delta = gamma`` is the well-defined limit ``b == 1`` (the paper's chain
  experiment, Section 6).
* ``"finite"`` (Section 5.1, eqs. 33-34): ``T = H`` and ``b(t) = 1/(H + 1)``.
* ``"terminal"`` (Section 3, eqs. 15-16): the original model, ``T ~ (1 - gamma) gamma^T``,
  every visit weighted by the final reward ``r_T`` only.

Rewards are ``model.scaled_rewards()`` (in [0, 1], the likelihood of eq. 5) of the sampled
transition ``(s_t, u_t, s_{t+1})``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from saem_repro.errors import check_int, check_real
from saem_repro.models.tabular import TabularModel, require_discounted
from saem_repro.policies.tabular import check_memoryless_policy
from saem_repro.sampling import kernels

VARIANTS = {
    "infinite": kernels.VARIANT_INFINITE,
    "finite": kernels.VARIANT_FINITE,
    "terminal": kernels.VARIANT_TERMINAL,
}

_UINT64_MAX = 2**64 - 1

#: Below this expected number of sampled steps per call the statistic runs on the calling
#: thread: waking the thread pool costs more than it saves. Serial and parallel kernels
#: process the same blocks in the same order, so the choice never changes the result.
PARALLEL_MIN_STEPS = 20_000


@dataclass(frozen=True)
class StatisticResult:
    """``S`` of eq. 38 (shape ``(n_inputs, n_actions)``), the number of sampled
    transitions ``env_steps = sum_i (T_i + 1)`` and the number of trajectories ``m``."""

    S: np.ndarray
    env_steps: int
    n_trajectories: int


class Trajectory(NamedTuple):
    """One sampled trajectory: policy inputs ``x_t``, actions ``u_t``, rewards ``r_t``
    (all of length ``T + 1``; ``r_t`` in [0, 1], unweighted)."""

    inputs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray


def iteration_key(seed: int, iteration: int) -> int:
    """The uint64 key of SAEM iteration ``iteration`` of a run with seed ``seed``.

    Derived with :class:`numpy.random.SeedSequence` (entropy ``seed``, spawn key
    ``(iteration,)``), so keys of different iterations and seeds are independent hashes.
    """
    seed, iteration = check_int("seed", seed, low=0), check_int("iteration", iteration, low=0)
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(int(iteration),))
    return int(ss.generate_state(1, dtype=np.uint64)[0])


class AliasTable(NamedTuple):
    """Fixed-width alias rows (:func:`saem_repro.sampling.kernels.alias_draw`), flattened row-major:
    entry ``row * width + j`` keeps ``outcome`` with probability ``threshold`` (given
    column ``j``), else ``alternative``."""

    threshold: np.ndarray
    outcome: np.ndarray
    alternative: np.ndarray
    width: int


def _alias_table(name: str, rows) -> AliasTable:
    """Alias rows of the positive entries of each row of ``rows`` (shape ``(n, C)``).

    Each row's positive entries are packed to the left and the row is padded to the
    widest support with zero-probability columns that point at the row's first positive
    outcome, so a padded column can only ever yield a possible outcome (it is never kept:
    its threshold is 0, up to the rounding of :func:`saem_repro.sampling.kernels.build_alias`).
    Zero-probability outcomes are never drawn. Rows are normalised by their own totals.
    Memory is ``n * width`` entries (Hallway's widest transition row, the reset to the
    start distribution, has 56).
    """
    rows = np.asarray(rows, dtype=np.float64)
    mask = rows > 0.0
    counts = mask.sum(axis=1)
    if np.any(counts == 0):
        raise ValueError(f"{name} row {int(np.flatnonzero(counts == 0)[0])} has no positive entry")
    width = int(counts.max())
    n = rows.shape[0]
    # Stable sort by "is zero" packs each row's positive columns, in column order, to the left.
    order = np.argsort(~mask, axis=1, kind="stable")[:, :width]
    probs = np.take_along_axis(rows, order, axis=1)
    outcome = order.astype(np.int32)
    pad = np.arange(width)[None, :] >= counts[:, None]
    probs[pad] = 0.0
    outcome[pad] = np.broadcast_to(outcome[:, :1], outcome.shape)[pad]
    indptr = np.arange(0, n * width + 1, width, dtype=np.int64)
    threshold, alias = kernels.build_alias(indptr, np.ascontiguousarray(probs.ravel()))
    flat = np.ascontiguousarray(outcome.ravel())
    return AliasTable(threshold, flat, np.ascontiguousarray(flat[alias]), width)


def _positive_int(name: str, value) -> int:
    return check_int(name, value, low=1)


class SaemSampler:
    """Sampler of the SAEM statistic for one model and variant (see module docstring).

    ``delta`` (``"infinite"`` only) defaults to ``model.discount`` and must satisfy
    ``gamma <= delta < 1``; ``delta == gamma`` is the limit ``b(t) == 1``. For the
    ``"terminal"`` variant the length parameter is ``gamma`` (eq. 8's prior ``p(T)``); for
    ``"finite"`` it is unused. Either way :attr:`delta` reports the geometric parameter
    (``gamma`` for ``"finite"``/``"terminal"``); passing another ``delta`` to them is an
    error. ``horizon`` ``H > 0`` is required for ``"finite"`` and rejected otherwise.
    """

    def __init__(
        self,
        model: TabularModel,
        *,
        variant: str = "infinite",
        delta: float | None = None,
        horizon: int | None = None,
    ) -> None:
        if not isinstance(model, TabularModel):
            raise TypeError(f"model: expected a TabularModel, got {type(model).__name__}")
        if variant not in VARIANTS:
            raise ValueError(f"variant: {variant!r} is not one of {', '.join(VARIANTS)}")
        gamma = float(model.discount)
        if variant != "finite":
            require_discounted(model, f"SAEM variant {variant!r}")
        if delta is not None:
            delta = check_real("delta", delta)
        if variant == "infinite":
            if delta is None:
                delta = gamma
            if not gamma <= delta < 1.0:
                raise ValueError(
                    f"delta: {delta!r} must satisfy gamma <= delta < 1 (gamma = {gamma!r}); "
                    "delta == gamma is the limit b(t) == 1"
                )
        else:
            if delta is not None and delta != gamma:
                raise ValueError(
                    f"delta: variant {variant!r} does not use delta (its length prior is fixed), "
                    f"got {delta!r}; leave it None"
                )
            delta = gamma
        if variant == "finite":
            if horizon is None:
                raise ValueError("horizon: variant 'finite' requires a horizon H > 0")
            horizon = _positive_int("horizon", horizon)
        elif horizon is not None:
            raise ValueError(
                f"horizon: only variant 'finite' uses a horizon, got {horizon!r} for variant {variant!r}"
            )

        self.model = model
        self.variant = variant
        self.gamma = gamma
        self.delta = delta
        self.horizon = horizon
        self._code = VARIANTS[variant]
        # Geometric lengths: P(T >= k) = delta^k; the finite variant ignores it.
        self._log_length = math.log(delta)
        self._ratio = gamma / delta if variant == "infinite" else 1.0
        self._horizon = horizon if horizon is not None else 0

        S, A = model.n_states, model.n_actions
        self.n_inputs = model.n_policy_inputs
        self.n_actions = A
        tables = [_alias_table("start", model.start[None, :]), _alias_table("P", model.P.reshape(A * S, S))]
        if model.is_pomdp:
            tables += [
                _alias_table("O", model.O.reshape(A * S, model.n_observations)),
                _alias_table("initial_observation", model.initial_observation),
            ]
        offsets = np.cumsum([0] + [t.threshold.size for t in tables])[:-1]
        layout = [v for t, off in zip(tables, offsets) for v in (off, t.width)]
        if not model.is_pomdp:
            layout += [0, 1, 0, 1]  # an MDP draws no observations
        #: (start offset, width, P offset, width, O offset, width, Z0 offset, width)
        self._layout = np.array(layout, dtype=np.int64)
        self._tables = tuple(
            np.concatenate([getattr(t, f) for t in tables]) for f in ("threshold", "outcome", "alternative")
        )
        self._r01 = np.ascontiguousarray(model.scaled_rewards().reshape(-1))

    # ----------------------------------------------------------------------------------
    def _policy_tables(self, policy):
        """Validated alias tables of the policy rows (positive actions only)."""
        pi = check_memoryless_policy(self.model, policy)
        table = _alias_table("policy", pi)
        return table.threshold, table.outcome, table.alternative, table.width

    @staticmethod
    def _key(key) -> np.uint64:
        return np.uint64(check_int("key", key, low=0, high=_UINT64_MAX))

    # ----------------------------------------------------------------------------------
    def statistic(self, policy, m: int, key: int, *, parallel: bool | None = None) -> StatisticResult:
        """Sample ``m`` trajectories with ``policy`` and return ``S`` of eq. 38.

        ``S[x, u] = (1/m) sum_i 1/(T_i+1) sum_t w_it c_it^{xu}`` for ``"infinite"`` and
        ``"finite"`` (eqs. 31/33 with eq. 36), ``(1/m) sum_i r_{i,T_i} c^{xu}(xi_i)`` for
        ``"terminal"`` (eq. 16). A pure function of ``(policy, m, key)``.

        ``parallel`` picks the multi-threaded kernel (True), the calling thread (False) or,
        by default, threads when the call is large enough (:data:`PARALLEL_MIN_STEPS`) and
        Numba has more than one thread. The result is bit-identical either way.
        """
        pol = self._policy_tables(policy)
        m = _positive_int("m", m)
        # Threads only pay off once a call carries enough work (see PARALLEL_MIN_STEPS).
        expected_steps = m * (self.horizon + 1 if self.variant == "finite" else 1.0 / (1.0 - self.delta))
        if parallel is None:
            parallel = expected_steps >= PARALLEL_MIN_STEPS and numba.get_num_threads() > 1
        kernel = kernels.statistic_kernel if parallel else kernels.statistic_kernel_serial
        S, steps = kernel(
            self._key(key),
            m,
            self._code,
            self._log_length,
            self._ratio,
            self._horizon,
            self.model.n_states,
            self.n_inputs,
            self.n_actions,
            self.model.is_pomdp,
            self._layout,
            *self._tables,
            *pol,
            self._r01,
        )
        return StatisticResult(
            S=S.reshape(self.n_inputs, self.n_actions), env_steps=int(steps), n_trajectories=m
        )

    def sample_trajectories(self, policy, m: int, key: int) -> list[Trajectory]:
        """The ``m`` trajectories that :meth:`statistic` uses for the same arguments."""
        pol = self._policy_tables(policy)
        m = _positive_int("m", m)
        k = self._key(key)
        lengths = kernels.lengths_kernel(k, m, self._code, self._log_length, self._horizon)
        offsets = np.zeros(m + 1, dtype=np.int64)
        np.cumsum(lengths + 1, out=offsets[1:])
        xu, r = kernels.trajectories_kernel(
            k,
            m,
            self._code,
            self._log_length,
            self._horizon,
            offsets,
            self.model.n_states,
            self.n_actions,
            self.model.is_pomdp,
            self._layout,
            *self._tables,
            *pol,
            self._r01,
        )
        xu = xu.astype(np.int64)
        inputs, actions = np.divmod(xu, self.n_actions)
        return [Trajectory(inputs[a:b], actions[a:b], r[a:b]) for a, b in zip(offsets[:-1], offsets[1:])]

    def uniforms_used(self, env_steps: int, n_trajectories: int) -> int:
        """Number of uniform draws a call with these totals consumed (kernels docstring)."""
        per_traj = (0 if self._code == kernels.VARIANT_FINITE else 1) + 1
        per_step = 2
        if self.model.is_pomdp:
            # o_0 per trajectory, o_{t+1} per step except the last one.
            return n_trajectories * (per_traj + 1) + env_steps * (per_step + 1) - n_trajectories
        return n_trajectories * per_traj + env_steps * per_step

    def __repr__(self) -> str:
        extra = f", horizon={self.horizon}" if self.variant == "finite" else f", delta={self.delta}"
        return f"SaemSampler({self.model.name!r}, variant={self.variant!r}{extra})"
