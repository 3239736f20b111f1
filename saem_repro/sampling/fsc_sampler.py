"""Python API over :mod:`saem_repro.sampling.fsc_kernels`: the FSC version of eq. 38.

:class:`FscSampler` is a :class:`~saem_repro.sampling.sampler.SaemSampler` (same model
tables, variants, validation and random streams) whose policy is a
:class:`~saem_repro.policies.fsc.FiniteStateController`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from saem_repro.policies.fsc import ControllerError, FiniteStateController
from saem_repro.sampling import drivers, fsc_kernels, kernels
from saem_repro.sampling.sampler import SaemSampler, _positive_int


@dataclass(frozen=True)
class FscStatistic:
    """The three statistics (shapes of the controller's tables), ``env_steps`` and ``m``."""

    action: np.ndarray  # (N, O, A)
    node: np.ndarray  # (N, O, N)
    initial: np.ndarray  # (O, N)
    env_steps: int
    n_trajectories: int


class SampledReturn(NamedTuple):
    """A Monte-Carlo value estimate: ``mean`` and standard error ``se`` of the per-trajectory
    returns, and the ``env_steps`` spent on it."""

    mean: float
    se: float
    env_steps: int


class FscTrajectory(NamedTuple):
    """One sampled trajectory: nodes ``n_t``, inputs ``o_t``, actions ``u_t``, rewards ``r_t``."""

    nodes: np.ndarray
    inputs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray


class FscSampler(SaemSampler):
    """Sampler of the FSC statistics (see :mod:`saem_repro.sampling.fsc_kernels`)."""

    def _controller_tables(self, fsc):
        if not isinstance(fsc, FiniteStateController):
            raise ControllerError(f"controller: expected a FiniteStateController, got {type(fsc).__name__}")
        N, O, A = fsc.action.shape
        if (O, A) != (self.n_inputs, self.n_actions):
            raise ControllerError(
                f"controller: expected {self.n_inputs} inputs and {self.n_actions} actions, got {O} and {A}"
            )
        for name, law in (("action", fsc.action), ("node", fsc.node), ("initial", fsc.initial)):
            counts = (np.asarray(law) > 0.0).reshape(-1, law.shape[-1]).sum(axis=1)
            if np.any(counts == 0):
                raise ControllerError(
                    f"{name} row {int(np.flatnonzero(counts == 0)[0])} has no positive entry"
                )
        # Fresh writable copies (the controller's laws are read-only): one Numba
        # specialisation only (see SaemSampler._obs).
        tables = fsc_kernels.fsc_policy_tables(
            np.array(fsc.action, dtype=np.float64, order="C"),
            np.array(fsc.node, dtype=np.float64, order="C"),
            np.array(fsc.initial, dtype=np.float64, order="C"),
            self.obs_kind,
            self._obs,
            self.action_shift,
        )
        return N, tables

    def fsc_statistic(self, fsc, m: int, key: int, *, parallel: bool | None = None) -> FscStatistic:
        """Sample ``m`` trajectories with the controller; the three tables of eq. 38.

        A pure function of ``(fsc, m, key)``, bit-identical for serial and threaded runs.
        """
        N, pol = self._controller_tables(fsc)
        m = _positive_int("m", m)
        k = self._key(key)
        if parallel is None:
            parallel = self.threads_pay(m)
        kernel = drivers.statistic_parallel if parallel else drivers.statistic_serial
        S, steps = kernel(self.model_tables, pol, self.variant_params, k, m)
        O, A = self.n_inputs, self.n_actions
        a, b = N * O * A, N * O * A + N * O * N
        return FscStatistic(
            S[:a].reshape(N, O, A), S[a:b].reshape(N, O, N), S[b:].reshape(O, N), int(steps), m
        )

    def _raw_trajectories(self, fsc, m: int, key: int):
        """``(lengths, offsets, pi_idx, r)`` of the ``m`` trajectories of :meth:`fsc_statistic`
        for the same arguments, with raw rewards: trajectory ``i`` at
        ``offsets[i]:offsets[i+1]``."""
        _N, pol = self._controller_tables(fsc)
        m = _positive_int("m", m)
        k = self._key(key)
        lengths = kernels.lengths(k, m, self.variant_params)
        offsets = np.zeros(m + 1, dtype=np.int64)
        np.cumsum(lengths + 1, out=offsets[1:])
        pi_idx, _eta_idx, r, _first = fsc_kernels.fsc_trajectories(
            self.model_tables, pol, self._raw_params, k, m, offsets
        )
        return lengths, offsets, pi_idx, r

    def sample_fsc_trajectories(self, fsc, m: int, key: int) -> list[FscTrajectory]:
        """The ``m`` trajectories that :meth:`fsc_statistic` uses for the same arguments."""
        lengths, offsets, pi_idx, r = self._raw_trajectories(fsc, m, key)
        pi_idx = pi_idx.astype(np.int64)
        actions = pi_idx & ((1 << self.action_shift) - 1)
        nodes, inputs = np.divmod(pi_idx >> self.action_shift, self.n_inputs)
        return [
            FscTrajectory(nodes[a:b], inputs[a:b], actions[a:b], r[a:b])
            for a, b in zip(offsets[:-1], offsets[1:])
        ]

    def sampled_return(self, fsc, m: int, key: int) -> SampledReturn:
        """Model-free estimate of the controller's discounted value from ``m`` fresh trajectories.

        Uses only sampled rewards (no model tables beyond the simulator): with
        ``T ~ Geom(delta)``, ``P(T >= t) = delta^t``, so the return
        ``R = sum_{t <= T} (gamma / delta)^t r_t`` has ``E[R] = V`` (the infinite variant only;
        tested against the exact evaluator). The trajectories are those of
        :meth:`sample_fsc_trajectories` for the same arguments.
        """
        if self.variant != "infinite":
            raise ValueError(f"sampled_return: the infinite variant only, not {self.variant!r}")
        lengths, offsets, _pi, r = self._raw_trajectories(fsc, m, key)
        m = lengths.size
        t = np.arange(r.size) - np.repeat(offsets[:-1], lengths + 1)
        returns = np.add.reduceat(self._ratio**t * r, offsets[:-1])
        se = float(returns.std(ddof=1) / np.sqrt(m)) if m > 1 else float("nan")
        return SampledReturn(float(returns.mean()), se, int(r.size))
