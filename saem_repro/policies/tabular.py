"""Tabular policies and their one validity check.

A tabular policy is a table ``pi[x, u]`` of shape ``(n_inputs, n_actions)`` whose row
``x`` is the distribution ``pi(. | x)``. For a POMDP the inputs are observations (a
memoryless policy, Section 6 of the paper); for an MDP they are states.

:func:`check_policy` is the only place a policy table is validated: the sampler, the
exact evaluators, the simulator, the Theorem 1 checks and the oracles all call it, so
every caller accepts the same tables (one tolerance, :data:`POLICY_ROW_ATOL`) and
reports a bad one with the same message.
"""

from __future__ import annotations

import numpy as np

from saem_repro.errors import PolicyError
from saem_repro.models.tabular import TabularModel

__all__ = ["POLICY_ROW_ATOL", "PolicyError", "check_policy", "check_memoryless_policy", "check_state_policy"]

#: Policy rows must sum to one within this absolute tolerance. Learned policies are
#: normalised in floating point (row errors ~1e-15) and stored policies are written with
#: 17 significant digits; 1e-8 still rejects any real mistake.
POLICY_ROW_ATOL = 1e-8


def check_policy(
    policy, n_inputs: int, n_actions: int, name: str = "policy", input_kind: str = "input"
) -> np.ndarray:
    """Return ``policy`` as a float64 array after checking its shape and rows.

    Parameters
    ----------
    policy : array_like, shape (n_inputs, n_actions)
        ``policy[x, u] = pi(u | x)``.
    n_inputs, n_actions : int
        The expected shape.
    name : str
        How messages refer to the table.
    input_kind : str
        ``"state"``, ``"observation"`` or ``"input"``; only words the messages.

    Returns
    -------
    numpy.ndarray, shape (n_inputs, n_actions)
        The table as float64 (a copy only when the input was not float64 already).

    Raises
    ------
    PolicyError
        One line naming the first offending entry or row, e.g.
        ``policy[1, 1] = -0.5 is negative`` or
        ``policy row state=2 sums to 1.4, not 1 (tolerance 1e-08)``.
    """
    arr = np.asarray(policy, dtype=np.float64)
    if arr.shape != (n_inputs, n_actions):
        raise PolicyError(
            f"{name}: expected shape ({n_inputs}, {n_actions}) = ({input_kind}s, actions), got {arr.shape}"
        )
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        i, j = (int(k) for k in bad[0])
        raise PolicyError(f"{name}[{i}, {j}] = {float(arr[i, j])!r} is not finite")
    bad = np.argwhere(arr < 0.0)
    if bad.size:
        i, j = (int(k) for k in bad[0])
        raise PolicyError(f"{name}[{i}, {j}] = {float(arr[i, j])!r} is negative")
    sums = arr.sum(axis=1)
    off = np.flatnonzero(np.abs(sums - 1.0) > POLICY_ROW_ATOL)
    if off.size:
        row = int(off[0])
        raise PolicyError(
            f"{name} row {input_kind}={row} sums to {sums[row]:.12g}, not 1 (tolerance {POLICY_ROW_ATOL:g})"
        )
    return arr


def check_memoryless_policy(model: TabularModel, policy) -> np.ndarray:
    """:func:`check_policy` for a policy on ``model``'s inputs.

    Parameters
    ----------
    model : TabularModel
    policy : array_like, shape (model.n_policy_inputs, model.n_actions)
        Rows are observations for a POMDP, states for an MDP.

    Returns
    -------
    numpy.ndarray, shape (model.n_policy_inputs, model.n_actions)
    """
    kind = "observation" if model.is_pomdp else "state"
    return check_policy(policy, model.n_policy_inputs, model.n_actions, input_kind=kind)


def check_state_policy(model: TabularModel, policy) -> np.ndarray:
    """:func:`check_policy` for a state-conditioned policy (the underlying MDP of a POMDP).

    Parameters
    ----------
    model : TabularModel
    policy : array_like, shape (model.n_states, model.n_actions)

    Returns
    -------
    numpy.ndarray, shape (model.n_states, model.n_actions)
    """
    return check_policy(policy, model.n_states, model.n_actions, input_kind="state")
