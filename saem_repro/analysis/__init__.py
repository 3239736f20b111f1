"""Analysis: Theorem 1 table, Section 6 claims, aggregation of runs and the figures."""
