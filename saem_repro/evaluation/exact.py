"""Exact, model-based policy evaluation (no sampling): the public facade.

Learning curves in the paper report the value of each policy computed with the model:
"standard MDP policy evaluation" for the chain (Section 6) and "model-based policy
evaluation of finite state controllers (Hansen, 1998)" for the memoryless Hallway
policies, plus the forward propagation of ``E[r_t; pi]`` used by the Theorem 1 checks.
Value (eq. 1): ``V(pi) = E[sum_t gamma^t r_t; pi]``. The evaluators take an optional
``rewards`` array of the shape of ``model.R`` that replaces ``model.R`` (e.g.
``model.scaled_rewards()`` for the likelihood in [0, 1]).

This module re-exports the public names from where they live:

- :mod:`saem_repro.evaluation.mdp_value` -- MDP policy evaluation and the reward table:
  :func:`expected_reward_table`, :func:`mdp_solve`, :func:`mdp_policy_value`,
  :func:`mdp_policy_q`;
- :mod:`saem_repro.evaluation.memoryless_value` -- the exact value of a memoryless POMDP
  policy: :class:`MemorylessEvaluator`, :class:`PairEvaluator`,
  :func:`memoryless_policy_value`, :func:`memoryless_policy_value_pairs`, and the values
  learning curves report, :func:`policy_value` and :func:`make_value_function`;
- :mod:`saem_repro.evaluation.memoryless_sparse` -- the same value on ``scipy.sparse``
  models: :class:`SparseMemorylessEvaluator`;
- :mod:`saem_repro.evaluation.linear_systems` -- the solver choice and its thresholds:
  :func:`choose_solver`, :func:`envelope`, :data:`SOLVERS`, :data:`DENSE_MAX_UNKNOWNS`,
  :data:`DENSE_MIN_DENSITY`, :data:`DIRECT_MAX_FILL`, :data:`ITERATIVE_RTOL`;
- :mod:`saem_repro.evaluation.finite_horizon` -- ``E[r_t; pi]`` and the finite-horizon
  value: :func:`expected_rewards`, :class:`FiniteHorizonEvaluator`,
  :func:`finite_horizon_value`;
- :mod:`saem_repro.policies.tabular` -- :class:`PolicyError`, :func:`check_policy`.
"""

from __future__ import annotations

from saem_repro.evaluation.finite_horizon import (
    FiniteHorizonEvaluator,
    expected_rewards,
    finite_horizon_value,
)
from saem_repro.evaluation.linear_systems import (
    DENSE_MAX_UNKNOWNS,
    DENSE_MIN_DENSITY,
    DIRECT_MAX_FILL,
    ITERATIVE_RTOL,
    SOLVERS,
    choose_solver,
    envelope,
)
from saem_repro.evaluation.mdp_value import (
    expected_reward_table,
    mdp_policy_q,
    mdp_policy_value,
    mdp_solve,
)
from saem_repro.evaluation.memoryless_sparse import SparseMemorylessEvaluator
from saem_repro.evaluation.memoryless_value import (
    MemorylessEvaluator,
    PairEvaluator,
    make_value_function,
    memoryless_policy_value,
    memoryless_policy_value_pairs,
    policy_value,
)
from saem_repro.policies.tabular import PolicyError, check_policy

__all__ = [
    "PolicyError",
    "check_policy",
    "expected_reward_table",
    "mdp_policy_value",
    "mdp_policy_q",
    "mdp_solve",
    "MemorylessEvaluator",
    "PairEvaluator",
    "memoryless_policy_value",
    "memoryless_policy_value_pairs",
    "policy_value",
    "make_value_function",
    "expected_rewards",
    "FiniteHorizonEvaluator",
    "SparseMemorylessEvaluator",
    "choose_solver",
    "envelope",
    "finite_horizon_value",
    "DENSE_MAX_UNKNOWNS",
    "DENSE_MIN_DENSITY",
    "DIRECT_MAX_FILL",
    "ITERATIVE_RTOL",
    "SOLVERS",
]
