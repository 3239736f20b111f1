"""Step-size sweep behind the default ``alpha_k`` schedule (paper_notes.md, "Step sizes").

Runs SAEM for every (env, m, schedule, seed) of the grid below and writes

* ``<out>.csv``: the exact value of ``pi_k`` at a few checkpoints per run, with the number
  of policy entries that are exactly 0 at that iteration (``zeros``), and per run the
  number of entries that were exactly 0 at some iteration and positive later
  (``returned``, the same number on every row of the run);
* ``<out>_zeros.csv``: the number of exactly-zero policy entries at *every* iteration,
  mean / min / max over seeds, per (env, m, schedule);
* ``<out>.md``: mean ± std over seeds at each checkpoint, runs within 1 % of the reference
  (``V*(1)`` for the chain; the best memoryless value for Hallway) and the zero counts.

``constant:1`` is the named ablation "Monte Carlo EM, alpha = 1" (``Q_k = S_k``), which
Section 3 of the paper sets apart from SAEM (SAEM needs ``0 < alpha_k < 1``). Not part of
the default DAG (an analysis of a design choice); run it with

    python workflow/scripts/schedule_sweep.py [--seeds 20] [--out results/schedule_sweep]

Every run is a pure function of (env, m, schedule, seed), so the table does not depend on
the thread count.
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np
import pandas as pd

from saem_repro.io import write_csv, write_text_atomic
from saem_repro.learners.saem import run_saem
from saem_repro.models import chain
from saem_repro.models.registry import EXPERIMENTS
from saem_repro.planners.mdp import optimal_mdp

ABLATION = "constant:1"
SCHEDULES = [
    ABLATION,
    "constant:0.9",
    "constant:0.7",
    "constant:0.5",
    "constant:0.3",
    "power:0.6",
    "offset:20,power:0.6",
    "offset:100,power:0.6",
    "offset:100,power:1",
]
#: env: (ms, iterations, checkpoints); the model and its delta come from the registry.
#: Hallway's curves change by
#: less than 0.01 after k = 200 at m = 1000 (paper_notes.md), so 300 iterations suffice to
#: rank the schedules and keep the sweep to a few CPU minutes.
GRID = {
    "chain": ([10, 50], 1000, [10, 100, 200, 500, 1000]),
    "hallway": ([100, 1000], 300, [10, 100, 200, 300]),
}


def zero_counts(policies: np.ndarray) -> tuple[np.ndarray, int]:
    """Exactly-zero entries of each iterate and how many zero entries ever come back.

    ``policies`` has shape ``(iterations + 1, inputs, actions)``. Returns the count per
    iteration (shape ``(iterations + 1,)``) and the number of entries ``(x, u)`` with
    ``pi_j(u|x) = 0`` and ``pi_k(u|x) > 0`` for some ``j < k``.
    """
    zero = policies == 0.0
    seen_zero = np.logical_or.accumulate(zero, axis=0)
    returned = (seen_zero[:-1] & ~zero[1:]).any(axis=0)
    return zero.reshape(zero.shape[0], -1).sum(axis=1), int(returned.sum())


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--envs", nargs="+", default=list(GRID), choices=list(GRID))
    parser.add_argument("--schedules", nargs="+", default=SCHEDULES)
    parser.add_argument("--hallway-reference", type=float, default=None)
    parser.add_argument(
        "--references", default=None, help="reference_values.csv: Hallway's best stochastic memoryless value"
    )
    parser.add_argument(
        "--render-only", action="store_true", help="re-render <out>.md from an existing <out>.csv"
    )
    parser.add_argument("--out", default="results/schedule_sweep")
    args = parser.parse_args(argv)
    if args.references:
        refs = pd.read_csv(args.references)
        sel = refs[(refs["env"] == "hallway") & (refs["reference"] == "best_stochastic_memoryless")]
        if not sel.empty:
            args.hallway_reference = float(sel["value"].iloc[0])
    if args.render_only:
        write_text_atomic(
            f"{args.out}.md", sweep_markdown(pd.read_csv(f"{args.out}.csv"), args.hallway_reference)
        )
        return

    rows, zero_rows = [], []
    for env in args.envs:
        ms, iterations, checkpoints = GRID[env]
        model, delta = EXPERIMENTS[env].build(), EXPERIMENTS[env].resolved_delta()
        for m, schedule in itertools.product(ms, args.schedules):
            per_seed = []
            t0 = time.perf_counter()
            for seed in range(args.seeds):
                res = run_saem(model, m, iterations, seed, schedule=schedule, delta=delta, keep_policies=True)
                values = res.table.set_index("iteration")["value"]
                zeros, returned = zero_counts(res.policies)
                per_seed.append(zeros)
                for it in checkpoints:
                    rows.append(
                        {
                            "env": env,
                            "m": m,
                            "schedule": schedule,
                            "seed": seed,
                            "iteration": it,
                            "value": float(values.loc[it]),
                            "zeros": int(zeros[it]),
                            "returned": returned,
                        }
                    )
            z = np.stack(per_seed)
            zero_rows.append(
                pd.DataFrame(
                    {
                        "env": env,
                        "m": m,
                        "schedule": schedule,
                        "iteration": np.arange(z.shape[1]),
                        "entries": res.policies[0].size,
                        "zeros_mean": z.mean(axis=0),
                        "zeros_min": z.min(axis=0),
                        "zeros_max": z.max(axis=0),
                    }
                )
            )
            last = [
                r["value"] for r in rows[-len(checkpoints) * args.seeds :] if r["iteration"] == iterations
            ]
            print(
                f"{env} m={m} {schedule}: final mean {np.mean(last):.4f} min {np.min(last):.4f} "
                f"({time.perf_counter() - t0:.1f} s for {args.seeds} seeds)",
                flush=True,
            )
    df = pd.DataFrame(rows)
    write_csv(df, f"{args.out}.csv")
    write_csv(pd.concat(zero_rows, ignore_index=True), f"{args.out}_zeros.csv")
    write_text_atomic(f"{args.out}.md", sweep_markdown(df, args.hallway_reference))


def sweep_markdown(df: pd.DataFrame, hallway_reference: float | None) -> str:
    """Mean ± std per checkpoint, runs within 1 % of the reference, zero counts."""
    references = {"chain": float(optimal_mdp(chain())[0][0]), "hallway": hallway_reference}
    lines = []
    for env, sub in df.groupby("env", sort=False):
        ref = references.get(env)
        stats = (
            sub.groupby(["m", "schedule", "iteration"], sort=False)["value"]
            .agg(["mean", "std", "min", "max"])
            .reset_index()
        )
        stats["cell"] = stats.apply(lambda r: f"{r['mean']:.4g} ± {r['std']:.2g}", axis=1)
        wide = stats.pivot_table(
            index=["m", "schedule"], columns="iteration", values="cell", aggfunc="first", sort=False
        )
        wide.columns = [f"k={c}" for c in wide.columns]
        k_last = int(sub["iteration"].max())
        last = sub[sub["iteration"] == k_last].groupby(["m", "schedule"], sort=False)
        n = last["value"].size()
        if ref is not None:
            wide[f"within 1 % (k={k_last})"] = (
                last["value"].apply(lambda v: int((v >= ref - 0.01 * abs(ref)).sum())).astype(str)
                + "/"
                + n.astype(str)
            )
        wide[f"zeros (k={k_last}, mean)"] = last["zeros"].mean().round(1)
        wide["runs with a returning 0"] = last["returned"].apply(lambda r: int((r > 0).sum()))
        title = f"### {env}" + (f" (reference {ref:.4f})" if ref is not None else "")
        lines += [title, "", wide.reset_index().to_markdown(index=False), ""]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
