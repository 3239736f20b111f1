"""Snakemake script: the Theorem 1 verification table (csv, markdown, LaTeX)."""

import sys

import pandas as pd

from saem_repro.analysis.theorem1 import theorem1_policies, theorem1_table, write_theorem1
from saem_repro.io import read_policy_csv
from saem_repro.models import chain
from saem_repro.models.pomdp_format import read_pomdp

sm = snakemake  # noqa: F821 (injected by Snakemake)
sys.stderr = open(sm.log[0], "w")

tables = []
for env, policy_path in zip(sm.params.deltas, sm.input.policies):
    model = chain() if env == "chain" else read_pomdp(sm.input.model[0])
    learned = read_policy_csv(model, policy_path)
    policies = theorem1_policies(model, learned=learned, n_random=sm.params.n_random, seed=sm.params.seed)
    tables.append(
        theorem1_table(model, policies, sm.params.deltas[env], n_mc=sm.params.n_mc, seed=sm.params.seed)
    )
write_theorem1(pd.concat(tables, ignore_index=True), sm.output.csv, sm.output.md, sm.output.tex)
