"""Snakemake script: concatenate the per-env Theorem 1 rows into csv, markdown and LaTeX."""

import sys

import pandas as pd

from saem_repro.analysis.theorem1 import write_theorem1

sm = snakemake  # noqa: F821 (injected by Snakemake)
sys.stderr = open(sm.log[0], "w")

table = pd.concat([pd.read_csv(p) for p in sm.input], ignore_index=True)
write_theorem1(table, sm.output.csv, sm.output.md, sm.output.tex)
