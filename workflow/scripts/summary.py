"""results/claims.csv and results/summary.md (the same table of Section 6's claims).

Called by the workflow's ``summary`` rule::

    python workflow/scripts/summary.py --config-json J --runs results/runs_all.parquet \\
        --final results/final.csv --theorem1 results/theorem1.csv \\
        --references results/reference_values.csv --profile default \\
        --out-csv results/claims.csv --out-md results/summary.md
"""

import argparse
import json

import pandas as pd

from saem_repro.analysis.claims import claims_table, section6_claims, summary_markdown
from saem_repro.io import provenance, write_csv, write_text_atomic
from saem_repro.provenance import input_models, record


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config-json", required=True, help="the resolved workflow configuration")
    for name in ("runs", "final", "theorem1", "references", "profile", "out-csv", "out-md"):
        p.add_argument(f"--{name}", required=True)
    args = p.parse_args(argv)
    config = json.loads(args.config_json)

    runs = pd.read_parquet(args.runs)
    references = pd.read_csv(args.references)
    theorem1 = pd.read_csv(args.theorem1)
    claims = section6_claims(runs, references, theorem1, config["figures"])
    rec = record(config, seeds=config["seeds"], models=input_models([args.runs]), rule="summary")
    with provenance(rec):  # a .provenance.json sidecar; the report states the record at its top
        write_csv(claims_table(claims), args.out_csv)
        write_text_atomic(args.out_md, summary_markdown(claims, args.profile, provenance=rec))


if __name__ == "__main__":
    main()
