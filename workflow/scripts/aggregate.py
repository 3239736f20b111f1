"""Snakemake script: concatenate runs, write learning curves and the final-value tables."""

import sys

import pandas as pd

from saem_repro.analysis.aggregate import final_markdown, final_values, learning_curves, load_runs
from saem_repro.analysis.references import best_reference
from saem_repro.io import atomic_path, provenance, write_text_atomic
from saem_repro.provenance import input_models, record

sm = snakemake  # noqa: F821 (injected by Snakemake)
sys.stderr = open(sm.log[0], "w")

runs = load_runs(sm.input.runs)
references = pd.read_csv(sm.input.references)
best = {}
for env in runs["env"].unique():
    value, name = best_reference(references, env)
    method = references[(references["env"] == env) & (references["reference"] == name)]["method"].iloc[0]
    best[env] = (value, f"{name}: {method}")

rec = record(sm.config, seeds=sm.config["seeds"], models=input_models(sm.input.runs), rule=sm.rule)
with provenance(rec):  # a .provenance.json sidecar next to each output
    with atomic_path(sm.output.runs) as tmp:
        runs.to_parquet(tmp, index=False)
    with atomic_path(sm.output.curves) as tmp:
        learning_curves(runs).to_csv(tmp, index=False, float_format="%.17g")
    final = final_values(runs, best)
    with atomic_path(sm.output.final) as tmp:
        final.to_csv(tmp, index=False, float_format="%.10g")
    write_text_atomic(sm.output.final_md, final_markdown(final, references))
