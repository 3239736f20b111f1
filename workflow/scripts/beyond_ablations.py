"""The paper's statements as ablations of SAEM; one subcommand each.

    python workflow/scripts/beyond_ablations.py terminal --env chain --config-json J --out R.parquet
    python workflow/scripts/beyond_ablations.py delta    --env hallway --config-json J --out R.parquet
    python workflow/scripts/beyond_ablations.py horizon  --env chain --config-json J --out R.parquet
    python workflow/scripts/beyond_ablations.py exact_em --env chain --config-json J --out R.parquet

* ``terminal``: single-reward SAEM (Section 3, ``variant="terminal"``) and all-rewards SAEM
  on the same seeds and step budget;
* ``delta``: all-rewards SAEM for every ``delta`` of ``ablations.deltas``;
* ``horizon``: the finite-horizon variant (Section 5.1) for every ``H`` of ``ablations.horizons``;
* ``exact_em``: exact EM (expected statistic, m -> infinity) and SAEM for ``ablations.exact_em_ms``,
  by iteration, plus the footnote check on the exact-EM iterates (``--footnote-out``, MDPs only).

Curves (one row per evaluated iterate) go to ``--out``; summaries are made by beyond_report.py.
"""

from __future__ import annotations

import argparse
import json
import sys

import pandas as pd

from saem_repro.analysis import beyond
from saem_repro.io import atomic_path, write_csv
from saem_repro.learners import saem as saem_mod


def _saem_runs(model, seeds, budget, m, delta, report, variant="infinite", horizon=None, **labels):
    """SAEM on every seed, evaluated where the summaries read it (report steps exactly)."""
    frames = []
    for s in seeds:
        c = beyond.run_algo(
            model,
            "saem",
            seed=s,
            budget=budget,
            delta=delta,
            hp={"m": m},
            variant=variant,
            horizon=horizon,
            extra_steps=report,
            objective_steps=report,
        )
        for k, v in labels.items():
            c.insert(0, k, v)
        frames.append(c)
    return pd.concat(frames, ignore_index=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=["terminal", "delta", "horizon", "exact_em"])
    parser.add_argument("--env", required=True)
    parser.add_argument("--config-json", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--footnote-out")
    args = parser.parse_args(argv)
    try:
        cfg = json.loads(args.config_json)
        model, delta = beyond.problem(args.env, cfg)
        seeds = beyond.reported_seeds(cfg)
        abl = cfg["ablations"]
        m = int(abl["m"][args.env])
    except (ValueError, KeyError) as exc:
        print(f"beyond_ablations: {exc}", file=sys.stderr)
        return 2
    budget = int(abl["budget"])
    report = [int(x) for x in cfg["report_steps"]]
    footnote = None
    if args.what == "terminal":
        runs = pd.concat(
            [
                _saem_runs(model, seeds, budget, m, delta, report, variant=v, variant_name=v)
                for v in ("infinite", "terminal")
            ],
            ignore_index=True,
        )
    elif args.what == "delta":
        runs = pd.concat(
            [
                _saem_runs(model, seeds, budget, m, float(d), report, delta_value=float(d))
                for d in abl["deltas"]
            ],
            ignore_index=True,
        )
    elif args.what == "horizon":
        runs = pd.concat(
            [
                _saem_runs(
                    model,
                    seeds,
                    budget,
                    m,
                    None,
                    report,
                    variant="finite",
                    horizon=int(h),
                    horizon_value=int(h),
                )
                for h in abl["horizons"]
            ],
            ignore_index=True,
        )
    else:
        iterations = int(abl["exact_em_iterations"][args.env])
        em, policies = beyond.exact_em(model, iterations, delta=delta)
        em.insert(0, "m", "exact")
        em.insert(1, "seed", -1)
        frames = [em]
        for mm in abl["exact_em_ms"]:
            for s in seeds:
                t = saem_mod.run_saem(model, int(mm), iterations, s, delta=delta).table
                frames.append(t[["iteration", "value"]].assign(m=str(mm), seed=s))
        runs = pd.concat(frames, ignore_index=True)[["m", "seed", "iteration", "value"]]
        if not model.is_pomdp and args.footnote_out:
            rows = []
            for k in range(0, iterations, max(1, iterations // 20)):
                for variant, d in (("infinite", delta), ("terminal", None)):
                    row = beyond.footnote_check(model, policies[k], variant=variant, delta=d)
                    rows.append({"env": args.env, "iteration": k, **row})
            footnote = pd.DataFrame(rows)
    runs.insert(0, "env", args.env)
    with atomic_path(args.out) as tmp:
        runs.to_parquet(tmp, index=False)
    if args.footnote_out:
        write_csv(footnote if footnote is not None else pd.DataFrame(), args.footnote_out)
    print(f"{args.what} {args.env}: {len(runs)} rows")
    return 0


if __name__ == "__main__":
    sys.exit(main())
