"""Snakemake script: Fig. 1, Fig. 2 and the sample-size figures."""

import sys

import pandas as pd

from saem_repro.analysis.plotting import plot_fig1_chain, plot_fig2_hallway, plot_sample_size, save_figure
from saem_repro.models import chain
from saem_repro.planners.mdp import optimal_mdp

sm = snakemake  # noqa: F821 (injected by Snakemake)
sys.stderr = open(sm.log[0], "w")

runs = pd.read_parquet(sm.input.runs)
curves = pd.read_csv(sm.input.curves)
figs = sm.params.figures
if "chain" in sm.params.envs:
    v_star = float(optimal_mdp(chain())[0][0])
    save_figure(plot_fig1_chain(curves, v_star, m=figs["fig1_m"]), "figures/fig1_chain")
    save_figure(plot_sample_size(curves, "chain", reference=v_star), "figures/sample_size_chain")
if "hallway" in sm.params.envs:
    save_figure(
        plot_fig2_hallway(curves, runs, m_thick=figs["fig2_m_thick"], m_runs=figs["fig2_m_runs"]),
        "figures/fig2_hallway",
    )
    save_figure(plot_sample_size(curves, "hallway"), "figures/sample_size_hallway")
