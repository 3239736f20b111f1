"""Stochastic finite-state controllers (FSCs) for POMDPs (footnote 2 of the paper).

A controller with ``N`` nodes has three conditional probability tables:

* the action law ``pi(u | n, o)`` -- ``action[n, o, u]``, shape ``(N, O, A)``: the action
  taken in node ``n`` on the *current* observation ``o``;
* the node law ``eta(n' | n, o')`` -- ``node[n, o', n']``, shape ``(N, O, N)``: the node
  entered from ``n`` when the next observation ``o'`` arrives (before acting on it);
* the initial node law ``iota(n | o_0)`` -- ``initial[o_0, n]``, shape ``(O, N)``: the
  first node, drawn on the first observation.

One time step is ``o_t -> n_t ~ eta(. | n_{t-1}, o_t)`` (``iota(. | o_0)`` at ``t = 0``),
then ``u_t ~ pi(. | n_t, o_t)``. The node is thus updated on every observation, the first
included, and the action still sees the current observation directly. Why this form:

* ``N = 1`` is exactly the memoryless policy ``pi(u | o)`` of the paper's Hallway
  experiment (Section 6), so every memoryless result is the ``N = 1`` special case;
* with ``pi(u | n)`` (a Moore controller) an ``N``-node FSC cannot even represent the
  memoryless optimum unless ``N >= O``; with ``pi(u | n, o)`` memory is spent only on what
  the current observation does not already say (the FSC experiments use this form);
* conditioning the first node on ``o_0`` lets the memory hold ``o_0`` too (with a
  fixed or observation-free initial node, ``n_t`` would be a function of ``o_1..o_t``
  only). A fixed start node is the special case of one-hot rows of ``iota``.

For an MDP the "observation" is the state (``O`` = number of states).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from saem_repro.errors import PolicyError
from saem_repro.models.arrays import axis_length, reject_first

__all__ = ["FiniteStateController", "ControllerError", "ROW_ATOL"]

#: Rows must sum to one within this tolerance (learned rows are normalised in floating point).
ROW_ATOL = 1e-8


class ControllerError(PolicyError):
    """A controller table has the wrong shape or a row that is not a distribution."""


def _check_table(name: str, arr, shape: tuple[int, ...]) -> np.ndarray:
    a = np.array(arr, dtype=np.float64, copy=True)
    if a.shape != shape:
        raise ControllerError(f"{name}: expected shape {shape}, got {a.shape}")
    reject_first(~np.isfinite(a), lambda idx: ControllerError(f"{name}{list(idx)} is not finite"))
    reject_first(a < 0.0, lambda idx: ControllerError(f"{name}{list(idx)} = {a[idx]!r} is negative"))
    sums = a.sum(axis=-1)
    reject_first(
        np.abs(sums - 1.0) > ROW_ATOL,
        lambda idx: ControllerError(
            f"{name} row {list(idx)} sums to {sums[idx]:.12g}, not 1 (tolerance {ROW_ATOL:g})"
        ),
    )
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class FiniteStateController:
    """An ``N``-node stochastic FSC (see the module docstring for the three laws).

    Arrays are validated, copied to float64 and made read-only on construction.
    """

    action: np.ndarray  # (N, O, A): pi(u | n, o)
    node: np.ndarray  # (N, O, N): eta(n' | n, o')
    initial: np.ndarray  # (O, N): iota(n | o_0)

    def __post_init__(self) -> None:
        action = np.asarray(self.action)
        if action.ndim != 3:
            raise ControllerError(f"action: expected a 3-d array (N, O, A), got shape {action.shape}")
        n, o, a = action.shape
        if n == 0 or o == 0 or a == 0:
            raise ControllerError(f"action: empty shape {action.shape}")
        set_ = object.__setattr__
        set_(self, "action", _check_table("action", action, (n, o, a)))
        set_(self, "node", _check_table("node", self.node, (n, o, n)))
        set_(self, "initial", _check_table("initial", self.initial, (o, n)))

    n_nodes = axis_length("action", 0, "Number of nodes ``N`` (axis 0 of ``action[n, o, u]``).")
    n_inputs = axis_length("action", 1, "Number of policy inputs ``O`` (axis 1 of ``action``).")
    n_actions = axis_length("action", 2, "Number of actions ``A`` (axis 2 of ``action``).")

    # -- constructors --------------------------------------------------------------------
    @classmethod
    def uniform(cls, n_nodes: int, n_inputs: int, n_actions: int) -> FiniteStateController:
        """All three laws uniform: a fixed point of every node relabelling."""
        n = _positive("n_nodes", n_nodes)
        return cls(
            np.full((n, n_inputs, n_actions), 1.0 / n_actions),
            np.full((n, n_inputs, n), 1.0 / n),
            np.full((n_inputs, n), 1.0 / n),
        )

    @classmethod
    def from_memoryless(cls, policy, n_nodes: int = 1) -> FiniteStateController:
        """``pi(u | n, o) = policy[o, u]`` in every node, uniform node laws."""
        pol = np.asarray(policy, dtype=np.float64)
        if pol.ndim != 2:
            raise ControllerError(f"policy: expected shape (n_inputs, n_actions), got {pol.shape}")
        n = _positive("n_nodes", n_nodes)
        o = pol.shape[0]
        return cls(
            np.broadcast_to(pol, (n,) + pol.shape), np.full((n, o, n), 1.0 / n), np.full((o, n), 1.0 / n)
        )

    @classmethod
    def dirichlet(
        cls, rng: np.random.Generator, n_nodes: int, n_inputs: int, n_actions: int, concentration: float = 1.0
    ) -> FiniteStateController:
        """Every row drawn independently from a symmetric Dirichlet(``concentration``)."""
        n = _positive("n_nodes", n_nodes)
        if not concentration > 0:
            raise ControllerError(f"concentration: must be > 0, got {concentration!r}")
        return cls(
            rng.dirichlet(np.full(n_actions, concentration), size=(n, n_inputs)),
            rng.dirichlet(np.full(n, concentration), size=(n, n_inputs)),
            rng.dirichlet(np.full(n, concentration), size=n_inputs),
        )

    def to_frame(self):
        """Tidy table of all three laws: ``law, node, input, outcome, probability`` (``node``
        is -1 for ``iota``, whose rows are indexed by the first input only)."""
        import pandas as pd

        parts = []
        for law, arr in (("action", self.action), ("node", self.node)):
            n, o, k = np.indices(arr.shape).reshape(3, -1)
            parts.append(
                pd.DataFrame({"law": law, "node": n, "input": o, "outcome": k, "probability": arr.ravel()})
            )
        o, k = np.indices(self.initial.shape).reshape(2, -1)
        parts.append(
            pd.DataFrame(
                {"law": "initial", "node": -1, "input": o, "outcome": k, "probability": self.initial.ravel()}
            )
        )
        return pd.concat(parts, ignore_index=True)

    def as_memoryless(self) -> np.ndarray:
        """The memoryless policy ``pi(u | o)`` of a one-node controller (``(O, A)``)."""
        if self.n_nodes != 1:
            raise ControllerError(f"as_memoryless: controller has {self.n_nodes} nodes, not 1")
        return np.array(self.action[0])


def _positive(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
        raise ControllerError(f"{name}: expected a positive integer, got {value!r}")
    return int(value)
