"""Concatenate the runs; write the learning curves and the final-value tables.

Called by the workflow's ``aggregate`` rule::

    python workflow/scripts/aggregate.py --config-json J --runs R1.parquet ... \\
        --references results/reference_values.csv --out-runs results/runs_all.parquet \\
        --out-curves results/curves.csv --out-final results/final.csv --out-final-md results/final.md
"""

import argparse
import json

import pandas as pd

from saem_repro.analysis.aggregate import final_markdown, final_values, learning_curves, load_runs
from saem_repro.analysis.references import best_reference
from saem_repro.io import atomic_path, provenance, write_text_atomic
from saem_repro.provenance import input_models, record


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config-json", required=True, help="the resolved workflow configuration")
    p.add_argument("--runs", nargs="+", required=True, help="per-seed run tables")
    p.add_argument("--references", required=True)
    for out in ("runs", "curves", "final", "final-md"):
        p.add_argument(f"--out-{out}", required=True)
    args = p.parse_args(argv)
    config = json.loads(args.config_json)

    runs = load_runs(args.runs)
    references = pd.read_csv(args.references)
    best = {}
    for env in runs["env"].unique():
        value, name = best_reference(references, env)
        rows = references[(references["env"] == env) & (references["reference"] == name)]
        best[env] = (value, f"{name}: {rows['method'].iloc[0]}")

    rec = record(config, seeds=config["seeds"], models=input_models(args.runs), rule="aggregate")
    with provenance(rec):  # a .provenance.json sidecar next to each output
        with atomic_path(args.out_runs) as tmp:
            runs.to_parquet(tmp, index=False)
        with atomic_path(args.out_curves) as tmp:
            learning_curves(runs).to_csv(tmp, index=False, float_format="%.17g")
        final = final_values(runs, best)
        with atomic_path(args.out_final) as tmp:
            final.to_csv(tmp, index=False, float_format="%.10g")
        write_text_atomic(args.out_final_md, final_markdown(final, references))


if __name__ == "__main__":
    main()
