"""Sampling layer: random streams, alias tables and the Numba rollout kernels (imports models only)."""
