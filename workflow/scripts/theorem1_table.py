"""Snakemake script: concatenate the per-env Theorem 1 rows into csv, markdown and LaTeX."""

import sys

import pandas as pd

from saem_repro.analysis.theorem1 import write_theorem1
from saem_repro.io import provenance
from saem_repro.provenance import input_models, record

sm = snakemake  # noqa: F821 (injected by Snakemake)
sys.stderr = open(sm.log[0], "w")

table = pd.concat([pd.read_csv(p) for p in sm.input], ignore_index=True)
rec = record(sm.config, models=input_models(sm.input), rule=sm.rule)
with provenance(rec):  # a .provenance.json sidecar next to each output
    write_theorem1(table, sm.output.csv, sm.output.md, sm.output.tex)
