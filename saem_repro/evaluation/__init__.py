"""Evaluation: exact values of policies (linear systems) and Monte Carlo simulation."""
