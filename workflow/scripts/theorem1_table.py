"""Concatenate the per-env Theorem 1 rows into csv, markdown and LaTeX.

Called by the workflow's ``theorem1`` rule::

    python workflow/scripts/theorem1_table.py --config-json J --rows results/theorem1/chain.csv ... \\
        --out-csv results/theorem1.csv --out-md results/theorem1.md --out-tex results/theorem1.tex
"""

import argparse
import json

import pandas as pd

from saem_repro.analysis.theorem1 import write_theorem1
from saem_repro.io import provenance
from saem_repro.provenance import input_models, record


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config-json", required=True, help="the resolved workflow configuration")
    p.add_argument("--rows", nargs="+", required=True, help="per-env Theorem 1 tables")
    for name in ("out-csv", "out-md", "out-tex"):
        p.add_argument(f"--{name}", required=True)
    args = p.parse_args(argv)
    config = json.loads(args.config_json)

    table = pd.concat([pd.read_csv(path) for path in args.rows], ignore_index=True)
    rec = record(config, models=input_models(args.rows), rule="theorem1")
    with provenance(rec):  # a .provenance.json sidecar next to each output
        write_theorem1(table, args.out_csv, args.out_md, args.out_tex)


if __name__ == "__main__":
    main()
