"""Snakemake script: results/reference_values.csv (saem_repro.analysis.references)."""

import sys

import pandas as pd

from saem_repro.analysis.references import reference_values
from saem_repro.io import write_csv
from saem_repro.models import load_env

sm = snakemake  # noqa: F821 (injected by Snakemake)
sys.stderr = open(sm.log[0], "w")

ref = sm.params.reference
tables = [
    reference_values(
        load_env(source), env, restarts=ref["restarts"], det_starts=ref["det_starts"], seed=ref["seed"]
    )
    for env, source in sm.params.envs.items()
]
write_csv(pd.concat(tables, ignore_index=True), sm.output[0])
