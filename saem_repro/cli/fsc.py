"""Command line of the finite-state-controller experiments
(:mod:`saem_repro.analysis.fsc_experiment`), used by ``workflow/rules/fsc.smk``::

    python -m saem_repro.cli.fsc runs --env hallway --label hallway --nodes 4 --m 1000 \\
        --seeds 0-19 --iterations 200 --schedule constant:0.7 --delta 0.99 --init dirichlet:1 --out X.parquet
    python -m saem_repro.cli.fsc gradient --env hallway --label hallway --nodes 4 --restarts 4 \\
        --steps 2000 --lr 0.1 --polish-steps 200 --out Y.csv
    python -m saem_repro.cli.fsc report --runs A.parquet ... --gradient B.csv ... \\
        --csv results/fsc.csv --md results/fsc.md --figure figures/fsc

Every output is written atomically; bad arguments print one line and exit 2.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from saem_repro.analysis.fsc_experiment import gradient_cell, markdown, plot_fsc, run_cell, summarise
from saem_repro.cli.common import StandaloneParser, fail, positive_int, run_commands, seeds_type
from saem_repro.io import atomic_path, write_csv, write_text_atomic

__all__ = ["main"]


def _fraction_or_none(text: str) -> float | None:
    if text == "-":
        return None
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a fraction or -") from None
    if not 0 < v <= 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a fraction in (0, 1]")
    return v


def _required(parser: argparse.ArgumentParser, *options) -> None:
    """Add required options, each a flag (a string) or a ``(flag, type)`` pair."""
    for option in options:
        flag, kind = (option, None) if isinstance(option, str) else option
        parser.add_argument(flag, type=kind, required=True)


def _parser() -> StandaloneParser:
    """The command line: the ``runs``, ``gradient`` and ``report`` subcommands."""
    p = StandaloneParser(prog="saem_repro.cli.fsc")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=StandaloneParser)
    r = sub.add_parser("runs")
    _required(
        r, "--env", "--label", ("--nodes", positive_int), ("--m", positive_int), ("--seeds", seeds_type)
    )
    _required(r, ("--iterations", positive_int), "--schedule", ("--delta", float), "--init")
    r.add_argument("--checkpoints", type=positive_int, default=25)
    r.add_argument("--prior", type=float, default=0.0)
    r.add_argument(
        "--prior-until", type=_fraction_or_none, default=None, help="fraction of --iterations, or -"
    )
    r.add_argument("--restarts", type=positive_int, default=1)
    r.add_argument("--select-at", type=float, default=0.25, help="fraction of --iterations")
    _required(r, "--out")
    g = sub.add_parser("gradient")
    _required(
        g,
        "--env",
        "--label",
        ("--nodes", positive_int),
        ("--restarts", positive_int),
        ("--steps", positive_int),
    )
    _required(g, ("--lr", float), "--out")
    g.add_argument("--polish-steps", type=int, default=0, help="L-BFGS-B iterations after Adam (0: none)")
    rep = sub.add_parser("report")
    rep.add_argument("--runs", nargs="+", required=True)
    rep.add_argument("--gradient", nargs="+", required=True)
    rep.add_argument("--csv", required=True)
    rep.add_argument("--md", required=True)
    rep.add_argument("--figure", required=True, help="figure stem (writes .png and .pdf per env)")
    rep.add_argument(
        "--figure-runs", nargs="+", default=None, help="runs drawn in the figure (default: --runs)"
    )
    rep.add_argument("--deep", default=None, help="results/deep.csv: PPO / RecurrentPPO drawn in the figure")
    return p


def _cmd_runs(args: argparse.Namespace) -> int:
    from saem_repro.learners.saem import parse_schedule
    from saem_repro.learners.saem_fsc import parse_init

    parse_schedule(args.schedule)
    parse_init(args.init)
    table = run_cell(
        args.env,
        args.label,
        args.nodes,
        args.m,
        args.seeds,
        args.iterations,
        args.schedule,
        args.delta,
        args.init,
        args.checkpoints,
        prior=args.prior,
        prior_until=args.prior_until,
        restarts=args.restarts,
        select_at=args.select_at,
    )
    with atomic_path(args.out) as tmp:
        table.to_parquet(tmp, index=False)
    return 0


def _cmd_gradient(args: argparse.Namespace) -> int:
    if not args.lr > 0:
        return fail(f"saem_repro.cli.fsc gradient: error: --lr {args.lr!r}: must be > 0")
    table = gradient_cell(
        args.env, args.label, args.nodes, args.restarts, args.steps, args.lr, polish_steps=args.polish_steps
    )
    write_csv(table, args.out)
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from saem_repro.analysis.plotting import save_figure

    runs = pd.concat([pd.read_parquet(f) for f in args.runs], ignore_index=True)
    drawn = (
        runs
        if args.figure_runs is None
        else pd.concat([pd.read_parquet(f) for f in args.figure_runs], ignore_index=True)
    )
    grad = pd.concat([pd.read_csv(f) for f in args.gradient], ignore_index=True)
    deep = None if args.deep is None else pd.read_csv(args.deep)
    table = summarise(runs, grad)
    write_csv(table, args.csv)
    write_text_atomic(args.md, markdown(table, grad))
    for env in sorted(drawn["env"].unique()):
        stem = Path(f"{args.figure}_{env}")
        # The drawn runs (the main grid): the most common iteration count of each m.
        main = drawn[drawn["env"] == env]
        its = main.groupby("m")["iterations"].agg(lambda v: v.value_counts().idxmax()).to_dict()
        save_figure(plot_fsc(main, grad, env, None, its, deep=deep), stem)
    return 0


_COMMANDS = {"runs": _cmd_runs, "gradient": _cmd_gradient, "report": _cmd_report}


def main(argv: list[str] | None = None) -> int:
    """Run the command line (module docstring); returns the exit status (0, or 2 for bad input)."""
    return run_commands(argv, _parser(), _COMMANDS, "saem_repro.cli.fsc", (ValueError, OSError))


if __name__ == "__main__":
    raise SystemExit(main())
