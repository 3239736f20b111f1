"""Python API over :mod:`saem_repro.sampling.fsc_kernels`: the FSC version of eq. 38.

:class:`FscSampler` is a :class:`~saem_repro.sampling.sampler.SaemSampler` (same model
tables, variants, validation and random streams) whose policy is a
:class:`~saem_repro.policies.fsc.FiniteStateController`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from saem_repro.policies.fsc import ControllerError, FiniteStateController
from saem_repro.sampling import fsc_kernels, kernels
from saem_repro.sampling.sampler import PARALLEL_MIN_STEPS, SaemSampler, _alias_table, _positive_int


@dataclass(frozen=True)
class FscStatistic:
    """The three statistics (shapes of the controller's tables), ``env_steps`` and ``m``."""

    action: np.ndarray  # (N, O, A)
    node: np.ndarray  # (N, O, N)
    initial: np.ndarray  # (O, N)
    env_steps: int
    n_trajectories: int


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
        pol = _alias_table("action", fsc.action.reshape(N * O, A))
        eta = _alias_table("node", fsc.node.reshape(N * O, N))
        iota = _alias_table("initial", fsc.initial)
        node_layout = np.array([0, eta.width, eta.threshold.size, iota.width], dtype=np.int64)
        nod = tuple(
            np.concatenate([getattr(eta, f), getattr(iota, f)])
            for f in ("threshold", "outcome", "alternative")
        )
        return N, (pol.threshold, pol.outcome, pol.alternative, pol.width), node_layout, nod

    def _common(self, fsc, m, key):
        N, pol, node_layout, nod = self._controller_tables(fsc)
        m = _positive_int("m", m)
        k = self._key(key)
        return (
            N,
            m,
            k,
            (
                self.model.n_states,
                self.n_inputs,
                self.n_actions,
                N,
                self.model.is_pomdp,
                self._layout,
                *self._tables,
                *pol,
                node_layout,
                *nod,
                self._r01,
            ),
        )

    def fsc_statistic(self, fsc, m: int, key: int, *, parallel: bool | None = None) -> FscStatistic:
        """Sample ``m`` trajectories with the controller; the three tables of eq. 38.

        A pure function of ``(fsc, m, key)``, bit-identical for serial and threaded runs.
        """
        N, m, k, tables = self._common(fsc, m, key)
        expected_steps = m * (self.horizon + 1 if self.variant == "finite" else 1.0 / (1.0 - self.delta))
        if parallel is None:
            parallel = expected_steps >= PARALLEL_MIN_STEPS and numba.get_num_threads() > 1
        kernel = fsc_kernels.fsc_statistic_kernel if parallel else fsc_kernels.fsc_statistic_kernel_serial
        S, steps = kernel(k, m, self._code, self._log_length, self._ratio, self._horizon, *tables)
        O, A = self.n_inputs, self.n_actions
        a, b = N * O * A, N * O * A + N * O * N
        return FscStatistic(
            S[:a].reshape(N, O, A), S[a:b].reshape(N, O, N), S[b:].reshape(O, N), int(steps), m
        )

    def sample_fsc_trajectories(self, fsc, m: int, key: int) -> list[FscTrajectory]:
        """The ``m`` trajectories that :meth:`fsc_statistic` uses for the same arguments."""
        N, m, k, tables = self._common(fsc, m, key)
        lengths = kernels.lengths_kernel(k, m, self._code, self._log_length, self._horizon)
        offsets = np.zeros(m + 1, dtype=np.int64)
        np.cumsum(lengths + 1, out=offsets[1:])
        pi_idx, _eta_idx, r, _first = fsc_kernels.fsc_trajectories_kernel(
            k, m, self._code, self._log_length, self._horizon, offsets, *tables
        )
        pi_idx = pi_idx.astype(np.int64)
        rest, actions = np.divmod(pi_idx, self.n_actions)
        nodes, inputs = np.divmod(rest, self.n_inputs)
        return [
            FscTrajectory(nodes[a:b], inputs[a:b], actions[a:b], r[a:b])
            for a, b in zip(offsets[:-1], offsets[1:])
        ]
