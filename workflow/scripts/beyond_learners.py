"""Tune one algorithm on one problem (tuning seeds), then run it on the reported seeds.

    python workflow/scripts/beyond_learners.py --env chain --algo qlearning \
        --config-json '<the beyond: section as JSON>' --tune-out T.csv --runs-out R.parquet

Writes the tuning table (one row per grid point, the chosen one flagged) and the learning
curves of the reported seeds with the chosen hyper-parameters (saem_repro.analysis.beyond).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from saem_repro.analysis import beyond
from saem_repro.io import atomic_path, write_csv


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", required=True)
    parser.add_argument("--algo", required=True, choices=beyond.known_algos())
    parser.add_argument("--config-json", required=True)
    parser.add_argument("--tune-out", required=True)
    parser.add_argument("--runs-out", required=True)
    args = parser.parse_args(argv)
    try:
        cfg = json.loads(args.config_json)
        model, delta = beyond.problem(args.env, cfg)
        seeds = beyond.reported_seeds(cfg)
        grid = cfg["grids"][args.algo]
    except (ValueError, KeyError) as exc:
        print(f"beyond_learners: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    tuned = beyond.tune(
        model,
        args.algo,
        grid,
        seeds=cfg["tune_seeds"],
        budget=int(cfg["tune_budget"]),
        score_steps=[int(s) for s in cfg["score_steps"]],
        delta=delta,
    )
    hp = beyond.choose(tuned)
    tuned["chosen"] = tuned["hp"] == json.dumps(hp, sort_keys=True)
    tuned.insert(0, "env", args.env)
    t1 = time.perf_counter()
    curves = [
        beyond.run_algo(
            model,
            args.algo,
            seed=s,
            budget=int(cfg["budget"]),
            delta=delta,
            hp=hp,
            extra_steps=[int(x) for x in cfg["report_steps"]],
        )
        for s in seeds
    ]
    import pandas as pd

    runs = pd.concat(curves, ignore_index=True)
    runs.insert(0, "algo", args.algo)
    runs.insert(0, "env", args.env)
    runs["hp"] = json.dumps(hp, sort_keys=True)
    write_csv(tuned, args.tune_out)
    with atomic_path(args.runs_out) as tmp:
        runs.to_parquet(tmp, index=False)
    print(
        f"{args.env} {args.algo}: chose {hp}; tuning {t1 - t0:.1f} s, runs {time.perf_counter() - t1:.1f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
