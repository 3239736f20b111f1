"""Model-free baselines (MC control, Q-learning, Sarsa(lambda), REINFORCE) on SAEM's axes."""

from saem_repro.learners.baselines.runner import (
    METHODS,
    BaselineResult,
    behaviour_policy,
    greedy_policy,
    log_checkpoints,
    run_baseline,
)

__all__ = [
    "METHODS",
    "BaselineResult",
    "behaviour_policy",
    "greedy_policy",
    "log_checkpoints",
    "run_baseline",
]
