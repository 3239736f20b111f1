"""Snakemake script: results/claims.csv and results/summary.md (the same table)."""

import sys

import pandas as pd

from saem_repro.analysis.claims import claims_table, section6_claims, summary_markdown
from saem_repro.io import write_csv, write_text_atomic

sm = snakemake  # noqa: F821 (injected by Snakemake)
sys.stderr = open(sm.log[0], "w")

runs = pd.read_parquet(sm.input.runs)
references = pd.read_csv(sm.input.references)
theorem1 = pd.read_csv(sm.input.theorem1)
claims = section6_claims(runs, references, theorem1, sm.params.figures)
write_csv(claims_table(claims), sm.output.csv)
write_text_atomic(sm.output.md, summary_markdown(claims, sm.params.profile))
