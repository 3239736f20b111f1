"""Command line: ``saem-repro`` / ``python -m saem_repro``.

Sub-commands: ``run`` (one learning run written as a tidy table), ``evaluate`` (the exact
value of a stored policy), ``hallway-model`` (the generated Hallway POMDP as a ``.pomdp``
file), ``solve`` (Perseus: bounds on the optimal POMDP value, alpha-vectors, the greedy
policy simulated), ``warm-jit`` (compile Numba kernel families into the on-disk cache) and
``info`` (the provenance record of this install: versions, git commit, dirty flag).

Every bad input -- an argument, a file, a number out of range, a run too large to finish --
is reported in :func:`main` as one line ``saem-repro <command>: error: <message>`` on
stderr with exit status 2, before any output file is written.

One module per sub-command or group, each with its parser function and its command
function: :mod:`~saem_repro.cli.run`, :mod:`~saem_repro.cli.model_files` (``evaluate``,
``hallway-model``), :mod:`~saem_repro.cli.solve`, :mod:`~saem_repro.cli.install`
(``warm-jit``, ``info``); :mod:`~saem_repro.cli.common` holds what their parsers share.
:mod:`~saem_repro.cli.fsc` is the separate command line of the finite-state-controller
experiments (``python -m saem_repro.cli.fsc``), which the workflow's fsc rules call;
:mod:`~saem_repro.cli.deep` that of the deep-RL anchors (``python -m saem_repro.cli.deep``,
the deep rules; the optional extra ``deep``).
"""

from __future__ import annotations

import sys

from saem_repro import __version__
from saem_repro.cli import install, model_files, run, solve
from saem_repro.cli.common import Formatter, Parser, check_output_path
from saem_repro.cli.run import (
    DEFAULT_MAX_STEPS,
    MAX_HORIZON,
    MAX_ITERATIONS,
    MAX_M,
    MAX_NODES,
    NOMINAL_STEPS_PER_S,
    run_size,
)
from saem_repro.errors import SaemReproError

__all__ = [
    "main",
    "build_parser",
    "COMMANDS",
    "DESCRIPTION",
    "check_output_path",
    "run_size",
    "MAX_M",
    "MAX_ITERATIONS",
    "MAX_HORIZON",
    "MAX_NODES",
    "DEFAULT_MAX_STEPS",
    "NOMINAL_STEPS_PER_S",
]

DESCRIPTION = """\
Policy search as mixture learning (Vlassis & Toussaint, ICML 2009): SAEM and other
learners on the chain MDP, the Hallway and Tiger POMDPs or any Cassandra .pomdp file.
`run` writes one learning curve (the exact value of every iterate, environment steps,
wall time) as a .parquet or .csv table; `evaluate` prints the exact value of a stored
policy. Bad input gives one line on stderr and exit status 2.

example:
  saem-repro run --env chain --m 50 --seed 0 --out run.parquet --policy-out policy.csv
  saem-repro evaluate --env chain --policy policy.csv
"""

#: ``name: (add its parser to the subparsers, run it on the parsed arguments)``, in the
#: order ``--help`` lists them.
COMMANDS = {
    "run": (run.add_parser, run.command),
    "evaluate": (model_files.add_evaluate_parser, model_files.evaluate),
    "solve": (solve.add_parser, solve.command),
    "hallway-model": (model_files.add_hallway_model_parser, model_files.hallway_model),
    "warm-jit": (install.add_warm_jit_parser, install.warm_jit),
    "info": (install.add_info_parser, install.info),
}


def build_parser() -> Parser:
    """The ``saem-repro`` parser: ``--version`` and one sub-parser per :data:`COMMANDS` entry."""
    parser = Parser(prog="saem-repro", description=DESCRIPTION, formatter_class=Formatter)
    parser.add_argument("--version", action="version", version=f"saem-repro {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser, metavar="COMMAND")
    for add_parser, _ in COMMANDS.values():
        add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (0, or 2 for any bad input)."""
    parser = build_parser()
    command = None
    try:
        args = parser.parse_args(argv)
        command = args.command
        COMMANDS[command][1](args)
    except (SaemReproError, OSError) as exc:
        # The one place a user error becomes its one-line message and exit status 2.
        prog = getattr(exc, "prog", None) or " ".join(filter(None, ("saem-repro", command)))
        lines = str(exc).splitlines() or [type(exc).__name__]
        print(f"{prog}: error: {lines[0]}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help and --version
        return int(exc.code or 0)
    return 0
