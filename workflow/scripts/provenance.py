"""results/provenance.json, the provenance record of the replication.

The record (:func:`saem_repro.provenance.record`: package and git state, software versions,
configuration hash, seeds, model hashes) has only stable fields, so the file is the same on
every run of the same code and configuration; the resolved configuration (without what no
result depends on) is stored with it. Called by the workflow's ``provenance`` rule::

    python workflow/scripts/provenance.py --config-json J --runs results/runs_all.parquet \\
        --out results/provenance.json
"""

import argparse
import json

from saem_repro.io import write_text_atomic
from saem_repro.provenance import NON_RESULT_KEYS, input_models, record


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config-json", required=True, help="the resolved workflow configuration")
    p.add_argument("--runs", required=True, help="the concatenated runs (their sidecar's models)")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    # Without the keys no result depends on (resources, seeds_per_job): the same record on a
    # workstation and on a cluster.
    config = {k: v for k, v in json.loads(args.config_json).items() if k not in NON_RESULT_KEYS}
    rec = record(config, seeds=config["seeds"], models=input_models([args.runs]))
    rec["config"] = config
    write_text_atomic(args.out, json.dumps(rec, indent=2, sort_keys=True, default=str) + "\n")


if __name__ == "__main__":
    main()
