"""Tables (results/beyond/*.csv, results/beyond.md) and figures (figures/beyond/) of the beyond target.

    python workflow/scripts/beyond_report.py --config-json J --learners R1.parquet ... \
        --tuning T1.csv ... --terminal A.parquet ... --delta D.parquet --horizon H.parquet \
        --exact E.parquet ... --footnote F.csv ... --results results/beyond --md results/beyond.md \
        --figures figures/beyond [--reference-values results/reference_values.csv] [--solver S.csv]

Optional reference files (the memoryless optimum, the point-based solver's value) are used
when they exist and named as missing in the report otherwise
(saem_repro.analysis.beyond_report.write_beyond_report).
"""

from __future__ import annotations

import argparse
import json
import sys

from saem_repro.analysis.beyond_report import write_beyond_report


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config-json", required=True)
    for name in ("learners", "tuning", "terminal", "exact", "footnote"):
        p.add_argument(f"--{name}", nargs="+", required=True)
    p.add_argument("--delta", required=True)
    p.add_argument("--horizon", required=True)
    p.add_argument("--results", required=True)
    p.add_argument("--md", required=True)
    p.add_argument("--figures", required=True)
    p.add_argument("--reference-values")
    p.add_argument("--solver")
    p.add_argument(
        "--deep", help="results/deep.csv (snakemake deep): PPO / RecurrentPPO in the learners figure"
    )
    args = p.parse_args(argv)
    write_beyond_report(
        json.loads(args.config_json),
        learners=args.learners,
        tuning=args.tuning,
        terminal=args.terminal,
        delta=args.delta,
        horizon=args.horizon,
        exact=args.exact,
        footnote=args.footnote,
        results=args.results,
        md=args.md,
        figures=args.figures,
        reference_values=args.reference_values,
        solver=args.solver,
        deep=args.deep,
    )
    print(f"wrote {args.md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
