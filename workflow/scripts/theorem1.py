"""Snakemake script: the Theorem 1 rows of one env (saem_repro.analysis.theorem1)."""

import sys

from saem_repro.analysis.theorem1 import theorem1_policies, theorem1_table
from saem_repro.io import provenance, read_policy_csv, write_csv
from saem_repro.models import load_env
from saem_repro.provenance import record

sm = snakemake  # noqa: F821 (injected by Snakemake)
sys.stderr = open(sm.log[0], "w")

env = sm.wildcards.env
model = load_env(sm.params.source)
learned = read_policy_csv(model, sm.input.policy)
policies = theorem1_policies(model, learned=learned, n_random=sm.params.n_random, seed=sm.params.seed)
table = theorem1_table(
    model,
    policies,
    sm.params.deltas,
    n_mc=sm.params.n_mc,
    seed=sm.params.seed,
    rel_halfwidth=sm.params.rel_halfwidth,
).assign(env=env)
print(table[["policy", "delta", "n_mc", "mc_rel_halfwidth", "mc_covers"]], file=sys.stderr, flush=True)
with provenance(record(sm.config, seed=sm.params.seed, models={model.name: model}, rule=sm.rule)):
    write_csv(table, sm.output[0])  # with a .provenance.json sidecar
