"""Several SAEM runs of one (env, m) in one process: one table and one policy per seed.

The workflow's ``run`` rule calls this instead of one ``saem-repro run`` per seed: the
runs themselves take well under a second, so a process per run would spend most of the
workflow's time importing and loading the JIT cache. Each seed's outputs are exactly
what ``saem-repro run --seed S --out ... --policy-out ...`` writes (the same
:func:`saem_repro.learners.saem.run_saem` call, the same :func:`saem_repro.io.write_table`),
each written atomically::

    python workflow/scripts/run_seeds.py --env chain --label chain --m 50 --seeds 0 1 2 \\
        --iterations 1000 --schedule constant:0.7 --out-dir results/runs/chain/m50
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from saem_repro.io import provenance, write_policy_csv, write_table
from saem_repro.learners.saem import run_saem
from saem_repro.models import load_env
from saem_repro.provenance import record


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", required=True, help="built-in name or .pomdp file")
    parser.add_argument("--label", required=True, help="env name recorded in the tables")
    parser.add_argument("--m", type=int, required=True)
    parser.add_argument("--seeds", type=int, nargs="+", required=True)
    parser.add_argument("--iterations", type=int, required=True)
    parser.add_argument("--delta", type=float, default=None)
    parser.add_argument("--schedule", required=True)
    parser.add_argument("--variant", default="infinite")
    parser.add_argument("--horizon", type=int, default=None)
    parser.add_argument("--q0", type=float, default=0.0)
    parser.add_argument("--out-dir", required=True)
    args = parser.parse_args(argv)

    model = load_env(args.env)
    out = Path(args.out_dir)
    for seed in args.seeds:
        t0 = time.perf_counter()
        result = run_saem(
            model,
            args.m,
            args.iterations,
            seed,
            schedule=args.schedule,
            delta=args.delta if args.variant == "infinite" else None,
            variant=args.variant,
            horizon=args.horizon,
            q0=args.q0,
            env_name=args.label,
        )
        parameters = {**vars(args), "seeds": None, "seed": seed, "out_dir": None}
        rec = record(parameters, seed=seed, models={args.label: model}, parameters=parameters)
        with provenance(rec):  # <file>.provenance.json next to each output
            write_table(result.table, out / f"seed{seed}.parquet")
            write_policy_csv(model, result.policy, out / f"seed{seed}.policy.csv")
        print(
            f"{args.label} m={args.m} seed={seed}: final value {result.table['value'].iloc[-1]:.6g} "
            f"({time.perf_counter() - t0:.2f} s)",
            flush=True,
        )


if __name__ == "__main__":
    main()
