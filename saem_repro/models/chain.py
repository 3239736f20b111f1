"""The 5-state *chain* MDP (Dearden, Friedman & Russell 1998), as used in Section 6.

States are numbered 1..5 in the paper and 0..4 here (``state_names`` keep the paper's
labels). Two actions:

* ``a`` (index 0) moves ``i -> i+1`` with reward 0; in the last state it stays there with
  reward 10.
* ``b`` (index 1) returns to state 1 with reward 2.

Every chosen action is *flipped* with probability ``slip`` (0.2): the executed action
decides both the next state and the reward. The process starts in state 1 and
``gamma = 0.99``. The optimal policy is to always choose ``a``.
"""

from __future__ import annotations

import numpy as np

from saem_repro.models.tabular import TabularModel

N_STATES = 5
ACTION_A, ACTION_B = 0, 1


def chain(
    n_states: int = N_STATES,
    slip: float = 0.2,
    discount: float = 0.99,
    reward_forward_end: float = 10.0,
    reward_back: float = 2.0,
) -> TabularModel:
    """Build the chain MDP; defaults are the paper's settings."""
    if n_states < 2:
        raise ValueError(f"n_states: need at least 2 states, got {n_states}")
    if not 0.0 <= slip <= 1.0:
        raise ValueError(f"slip: {slip!r} is not a probability")
    S = n_states
    # Outcome of each *executed* action: next state and reward.
    exec_P = np.zeros((2, S, S))
    exec_R = np.zeros((2, S, S))
    for s in range(S):
        fwd = min(s + 1, S - 1)
        exec_P[ACTION_A, s, fwd] = 1.0
        exec_R[ACTION_A, s, fwd] = reward_forward_end if s == S - 1 else 0.0
        exec_P[ACTION_B, s, 0] = 1.0
        exec_R[ACTION_B, s, 0] = reward_back
    P = np.zeros((2, S, S))
    R = np.zeros((2, S, S))
    for chosen in (ACTION_A, ACTION_B):
        other = 1 - chosen
        P[chosen] = (1 - slip) * exec_P[chosen] + slip * exec_P[other]
        # Where both executed actions reach the same s2 (state 1 via b, and a from state 1
        # never reaches state 1 unless S == 1), the reward is the probability-weighted mix.
        num = (1 - slip) * exec_P[chosen] * exec_R[chosen] + slip * exec_P[other] * exec_R[other]
        with np.errstate(invalid="ignore", divide="ignore"):
            R[chosen] = np.where(P[chosen] > 0, num / np.where(P[chosen] > 0, P[chosen], 1.0), 0.0)
    start = np.zeros(S)
    start[0] = 1.0
    return TabularModel(
        P=P,
        R=R,
        start=start,
        discount=discount,
        name="chain",
        state_names=tuple(str(i + 1) for i in range(S)),
        action_names=("a", "b"),
    )
