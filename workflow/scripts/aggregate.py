"""Snakemake script: concatenate runs, write learning curves and the final-value table."""

import sys

from saem_repro.analysis.aggregate import best_found, final_values, learning_curves, load_runs
from saem_repro.io import atomic_path
from saem_repro.models import chain
from saem_repro.planners.mdp import optimal_mdp

sm = snakemake  # noqa: F821 (injected by Snakemake)
sys.stderr = open(sm.log[0], "w")

runs = load_runs(sm.input.runs)
best = {}
for env in runs["env"].unique():
    if env == "chain":
        v_star, _ = optimal_mdp(chain())
        best[env] = (float(v_star[0]), "V*(1), exact policy iteration")
    else:
        best[env] = (best_found(runs, env), "best final value over this workflow's runs")

with atomic_path(sm.output.runs) as tmp:
    runs.to_parquet(tmp, index=False)
with atomic_path(sm.output.curves) as tmp:
    learning_curves(runs).to_csv(tmp, index=False, float_format="%.17g")
with atomic_path(sm.output.final) as tmp:
    final_values(runs, best).to_csv(tmp, index=False, float_format="%.10g")
