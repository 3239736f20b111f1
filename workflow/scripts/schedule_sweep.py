"""Step-size sweep behind the default ``alpha_k`` schedule (paper_notes.md, "Open choices").

Runs SAEM for every (env, m, schedule, seed) of the grid below and writes the value of
pi_k at a few checkpoints to ``results/schedule_sweep.csv`` plus a Markdown table of
mean ± std over seeds to ``results/schedule_sweep.md``. Not part of the default DAG
(it is an analysis of a design choice, not a paper result); run it with

    python workflow/scripts/schedule_sweep.py [--seeds 5] [--out results/schedule_sweep]
"""

from __future__ import annotations

import argparse
import itertools
import time

import pandas as pd

from saem_repro.io import write_csv, write_text_atomic
from saem_repro.learners.saem import run_saem
from saem_repro.models import chain
from saem_repro.models.registry import EXPERIMENTS
from saem_repro.planners.mdp import optimal_mdp

SCHEDULES = ["constant:1", "constant:0.5", "power:0.6", "power:1", "burnin:50,power:0.6"]
GRID = {
    # env: (ms, iterations, checkpoints); the model and its delta come from the registry
    "chain": ([10, 50], 1000, [100, 200, 500, 1000]),
    "hallway": ([100, 1000], 500, [100, 200, 500]),
}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--envs", nargs="+", default=list(GRID), choices=list(GRID))
    parser.add_argument("--out", default="results/schedule_sweep")
    args = parser.parse_args(argv)

    rows = []
    for env in args.envs:
        ms, iterations, checkpoints = GRID[env]
        model, delta = EXPERIMENTS[env].build(), EXPERIMENTS[env].resolved_delta()
        for m, schedule, seed in itertools.product(ms, SCHEDULES, range(args.seeds)):
            t0 = time.perf_counter()
            table = run_saem(model, m, iterations, seed, schedule=schedule, delta=delta).table
            values = table.set_index("iteration")["value"]
            for it in checkpoints:
                rows.append(
                    {
                        "env": env,
                        "m": m,
                        "schedule": schedule,
                        "seed": seed,
                        "iteration": it,
                        "value": float(values.loc[it]),
                    }
                )
            print(
                f"{env} m={m} {schedule} seed={seed}: {values.iloc[-1]:.4f} "
                f"({time.perf_counter() - t0:.1f} s)",
                flush=True,
            )
    df = pd.DataFrame(rows)
    write_csv(df, f"{args.out}.csv")

    v_star = optimal_mdp(chain())[0][0]
    lines = []
    for env, sub in df.groupby("env", sort=False):
        stats = (
            sub.groupby(["m", "schedule", "iteration"], sort=False)["value"]
            .agg(["mean", "std", "min", "max"])
            .reset_index()
        )
        if env == "chain":
            near = (
                sub.assign(ok=sub["value"] >= 0.99 * v_star)
                .groupby(["m", "schedule", "iteration"], sort=False)["ok"]
                .sum()
                .values
            )
            stats["within_1pct_of_Vstar"] = near
        stats["cell"] = stats.apply(lambda r: f"{r['mean']:.4g} ± {r['std']:.2g}", axis=1)
        wide = stats.pivot_table(
            index=["m", "schedule"], columns="iteration", values="cell", aggfunc="first", sort=False
        )
        wide.columns = [f"k={c}" for c in wide.columns]
        if env == "chain":
            last = stats[stats["iteration"] == stats["iteration"].max()]
            wide[f"runs within 1% of V* (k={stats['iteration'].max()})"] = last.set_index(["m", "schedule"])[
                "within_1pct_of_Vstar"
            ].astype(int)
        lines += [f"### {env}", "", wide.reset_index().to_markdown(index=False), ""]
    write_text_atomic(f"{args.out}.md", "\n".join(lines))


if __name__ == "__main__":
    main()
