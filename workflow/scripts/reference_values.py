"""results/reference_values.csv: the model-based reference values of every env
(:func:`saem_repro.analysis.references.reference_values`).

Called by the workflow's ``reference_values`` rule::

    python workflow/scripts/reference_values.py --env chain=chain --env hallway=data/hallway.pomdp \\
        --reference-json '{"restarts": 20, "det_starts": 50, "seed": 0}' --out results/reference_values.csv
"""

import argparse
import json

import pandas as pd

from saem_repro.analysis.references import reference_values
from saem_repro.io import write_csv
from saem_repro.models import load_env


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--env",
        action="append",
        required=True,
        metavar="NAME=SOURCE",
        help="env label and its built-in name or .pomdp file (repeatable)",
    )
    p.add_argument("--reference-json", required=True, help="the config's reference section")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    ref = json.loads(args.reference_json)
    envs = dict(item.split("=", 1) for item in args.env)
    tables = [
        reference_values(
            load_env(source), env, restarts=ref["restarts"], det_starts=ref["det_starts"], seed=ref["seed"]
        )
        for env, source in envs.items()
    ]
    write_csv(pd.concat(tables, ignore_index=True), args.out)


if __name__ == "__main__":
    main()
