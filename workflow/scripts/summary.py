"""Snakemake script: results/claims.csv and results/summary.md (the same table)."""

import sys

import pandas as pd

from saem_repro.analysis.claims import claims_table, section6_claims, summary_markdown
from saem_repro.io import provenance, write_csv, write_text_atomic
from saem_repro.provenance import input_models, record

sm = snakemake  # noqa: F821 (injected by Snakemake)
sys.stderr = open(sm.log[0], "w")

runs = pd.read_parquet(sm.input.runs)
references = pd.read_csv(sm.input.references)
theorem1 = pd.read_csv(sm.input.theorem1)
claims = section6_claims(runs, references, theorem1, sm.params.figures)
rec = record(sm.config, seeds=sm.config["seeds"], models=input_models([sm.input.runs]), rule=sm.rule)
with provenance(rec):  # a .provenance.json sidecar; the report states the record at its top
    write_csv(claims_table(claims), sm.output.csv)
    write_text_atomic(sm.output.md, summary_markdown(claims, sm.params.profile, provenance=rec))
