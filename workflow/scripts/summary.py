"""Snakemake script: results/summary.md, the Section 6 claims with measured figures."""

import sys

import pandas as pd

from saem_repro.analysis.claims import section6_claims, summary_markdown
from saem_repro.io import write_text_atomic
from saem_repro.models.pomdp_format import read_pomdp
from saem_repro.planners.mdp import optimal_mdp

sm = snakemake  # noqa: F821 (injected by Snakemake)
sys.stderr = open(sm.log[0], "w")

final = pd.read_csv(sm.input.final)
runs = pd.read_parquet(sm.input.runs)
theorem1 = pd.read_csv(sm.input.theorem1)
mdp_value = None
if sm.input.model:
    hallway = read_pomdp(sm.input.model[0])
    v_star, _ = optimal_mdp(hallway)
    mdp_value = float(hallway.start @ v_star)
claims = section6_claims(final, runs, theorem1, sm.params.figures, hallway_mdp_value=mdp_value)
write_text_atomic(sm.output[0], summary_markdown(claims, sm.params.profile))
