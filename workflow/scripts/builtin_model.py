"""A built-in POMDP as a ``.pomdp`` file, written by the project's writer (atomically).

Called by the workflow's ``builtin_model`` rule::

    python workflow/scripts/builtin_model.py --model hallway --out data/hallway.pomdp
"""

import argparse

from saem_repro.models import load_env
from saem_repro.models.pomdp_format import write_pomdp


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, help="built-in env name")
    p.add_argument("--out", required=True, help=".pomdp file to write")
    args = p.parse_args(argv)
    write_pomdp(load_env(args.model), args.out)


if __name__ == "__main__":
    main()
