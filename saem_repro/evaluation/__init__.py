"""Evaluation: exact values of policies (linear systems), the exact expected SAEM statistic and
Monte Carlo simulation."""
