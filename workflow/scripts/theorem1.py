"""The Theorem 1 rows of one env (:mod:`saem_repro.analysis.theorem1`).

Called by the workflow's ``theorem1_env`` rule::

    python workflow/scripts/theorem1.py --config-json J --env hallway --source data/hallway.pomdp \\
        --policy results/runs/hallway/m1000/seed0.policy.csv --out results/theorem1/hallway.csv
"""

import argparse
import json
import sys

from saem_repro.analysis.theorem1 import theorem1_policies, theorem1_table
from saem_repro.io import provenance, read_policy_csv, write_csv
from saem_repro.models import load_env
from saem_repro.provenance import record


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config-json", required=True, help="the resolved workflow configuration")
    p.add_argument("--env", required=True, help="env label")
    p.add_argument("--source", required=True, help="built-in name or .pomdp file")
    p.add_argument("--policy", required=True, help="the learned policy (csv)")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    config = json.loads(args.config_json)
    t1 = config["theorem1"]

    model = load_env(args.source)
    learned = read_policy_csv(model, args.policy)
    policies = theorem1_policies(model, learned=learned, n_random=t1["n_random"], seed=t1["seed"])
    table = theorem1_table(
        model,
        policies,
        t1["deltas"][args.env],
        n_mc=t1["n_mc"],
        seed=t1["seed"],
        rel_halfwidth=t1.get("rel_halfwidth"),
    ).assign(env=args.env)
    print(table[["policy", "delta", "n_mc", "mc_rel_halfwidth", "mc_covers"]], file=sys.stderr, flush=True)
    with provenance(record(config, seed=t1["seed"], models={model.name: model}, rule="theorem1_env")):
        write_csv(table, args.out)  # with a .provenance.json sidecar


if __name__ == "__main__":
    main()
