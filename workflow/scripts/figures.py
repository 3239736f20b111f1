"""Fig. 1, Fig. 2 and the sample-size figures.

Fig. 1 and Fig. 2 show the paper's five runs (the seeds in ``figures.curve_seeds``, said
in their legends); the sample-size figures use every seed. Reference lines (dashed) come
from reference_values.csv: V*(1) on the chain, the best stochastic memoryless value on
POMDPs. Called by the workflow's ``figures`` rule::

    python workflow/scripts/figures.py --runs results/runs_all.parquet --curves results/curves.csv \\
        --references results/reference_values.csv --figures-json J --envs chain hallway --out figures
"""

import argparse
import json

import pandas as pd

from saem_repro.analysis.aggregate import learning_curves
from saem_repro.analysis.plotting import plot_fig1_chain, plot_fig2_hallway, plot_sample_size, save_figure
from saem_repro.analysis.references import best_reference

LABELS = {"optimal": "optimal value $V^*(1)$", "best_stochastic_memoryless": "best memoryless policy"}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name in ("runs", "curves", "references"):
        p.add_argument(f"--{name}", required=True)
    p.add_argument("--figures-json", required=True, help="the config's figures section")
    p.add_argument("--envs", nargs="+", required=True)
    p.add_argument("--out", required=True, help="figures folder")
    args = p.parse_args(argv)
    figs = json.loads(args.figures_json)

    runs = pd.read_parquet(args.runs)
    curves = pd.read_csv(args.curves)
    references = pd.read_csv(args.references)
    ran = set(int(s) for s in runs["seed"].unique())
    seeds = sorted(s for s in (figs.get("curve_seeds") or ran) if s in ran)
    shown = runs[runs["seed"].isin(seeds)]
    few = learning_curves(shown)
    consecutive = seeds == list(range(seeds[0], seeds[-1] + 1))
    note = f", seeds {seeds[0]}–{seeds[-1]}" if consecutive else f", seeds {seeds}"

    for env in args.envs:
        value, name = best_reference(references, env)
        label = f"{LABELS.get(name, name)} = {value:.4g}"
        if env == "chain":
            save_figure(plot_fig1_chain(few, value, m=figs["fig1_m"], note=note), f"{args.out}/fig1_chain")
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
            save_figure(fig, f"{args.out}/fig2_hallway")
        curve = plot_sample_size(curves, env, reference=value, reference_label=label)
        save_figure(curve, f"{args.out}/sample_size_{env}")


if __name__ == "__main__":
    main()
