"""Test oracles: plain-Python reference sampler, NumPy-vectorised sampler, exact expected statistic."""
