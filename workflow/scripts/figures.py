"""Snakemake script: Fig. 1, Fig. 2 and the sample-size figures.

Fig. 1 and Fig. 2 show the paper's five runs (the seeds in ``figures.curve_seeds``, said
in their legends); the sample-size figures use every seed. Reference lines (dashed) come
from reference_values.csv: V*(1) on the chain, the best stochastic memoryless value on
POMDPs.
"""

import os
import sys

import pandas as pd

from saem_repro.analysis.aggregate import learning_curves
from saem_repro.analysis.plotting import plot_fig1_chain, plot_fig2_hallway, plot_sample_size, save_figure
from saem_repro.analysis.references import best_reference

sm = snakemake  # noqa: F821 (injected by Snakemake)
sys.stderr = open(sm.log[0], "w")

runs = pd.read_parquet(sm.input.runs)
curves = pd.read_csv(sm.input.curves)
references = pd.read_csv(sm.input.references)
figs = sm.params.figures
out = os.path.dirname(sm.output[0])
ran = set(int(s) for s in runs["seed"].unique())
seeds = sorted(s for s in (figs.get("curve_seeds") or ran) if s in ran)
shown = runs[runs["seed"].isin(seeds)]
few = learning_curves(shown)
note = (
    f", seeds {seeds[0]}–{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else f", seeds {seeds}"
)
labels = {"optimal": "optimal value $V^*(1)$", "best_stochastic_memoryless": "best memoryless policy"}

for env in sm.params.envs:
    value, name = best_reference(references, env)
    label = f"{labels.get(name, name)} = {value:.4g}"
    if env == "chain":
        save_figure(plot_fig1_chain(few, value, m=figs["fig1_m"], note=note), f"{out}/fig1_chain")
    if env == "hallway":
        fig = plot_fig2_hallway(
            few,
            shown,
            m_thick=figs["fig2_m_thick"],
            m_runs=figs["fig2_m_runs"],
            reference=value,
            reference_label=label,
            note=note,
        )
        save_figure(fig, f"{out}/fig2_hallway")
    save_figure(
        plot_sample_size(curves, env, reference=value, reference_label=label), f"{out}/sample_size_{env}"
    )
