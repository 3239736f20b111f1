"""Every seed's table and policy of one (env, m), copied byte for byte from its batch
folder (:func:`saem_repro.workflow_config.gather_seed_files`), so every later table and
figure is the same whatever ``seeds_per_job`` is.

Called by the workflow's ``gather_runs`` rule::

    python workflow/scripts/gather_runs.py --batches results/runs/chain/m50/batch0 ... \\
        --outputs results/runs/chain/m50/seed0.parquet ... --log logs/runs/chain/m50/gather.log
"""

import argparse

from saem_repro.workflow_config import gather_seed_files


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batches", nargs="+", required=True, help="the run jobs' batch folders")
    p.add_argument("--outputs", nargs="+", required=True, help="per-seed files to put in place")
    p.add_argument("--log", required=True, help="where the source -> destination lines go")
    args = p.parse_args(argv)
    gather_seed_files(args.batches, args.outputs, log=args.log)


if __name__ == "__main__":
    main()
