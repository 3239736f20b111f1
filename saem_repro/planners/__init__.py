"""Planners: model-based solvers that use the model's arrays (MDP solution, point-based POMDP solvers)."""
