"""Test oracles: plain-Python reference sampler, NumPy-vectorised sampler, plain-Python baselines."""
