"""Learners: model-free algorithms that improve a policy from sampled trajectories (SAEM today)."""
