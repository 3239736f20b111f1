"""``saem-repro solve``: Perseus, bounds on the optimal POMDP value, the alpha-vectors and
the greedy policy simulated."""

from __future__ import annotations

import argparse
from pathlib import Path

from saem_repro.cli.common import add_command, int_option, load_env_option, real_type
from saem_repro.errors import ArgumentError

__all__ = ["add_parser", "command"]


def add_parser(sub) -> None:
    """Add ``solve`` and its options to ``sub``."""
    solve = add_command(
        sub,
        "solve",
        "Perseus point-based POMDP solver -> DIR/solve.csv, alpha.csv, trace.csv",
        "Perseus with point-based policy iteration: bounds on the optimal value at the start\n"
        "(row o0: the project's convention, a first observation before the first action;\n"
        "row b0: the literature's, acting at the start distribution), the greedy policy\n"
        "simulated, and the alpha-vectors. Values are in the model's reward units.",
        env=True,
    )
    solve.add_argument(
        "--seconds",
        type=real_type("--seconds", low=0.0, low_open=True, high=1e6),
        default=None,
        help="time budget: no stage starts after it, the upper bound's sweeps stop at it, and the "
        "simulation gets a quarter of it more (default: none; the stage count then depends on the machine)",
    )
    int_option(
        solve,
        "--stages",
        1,
        10**6,
        default=None,
        help="number of stages (default: as many as --seconds allows; deterministic)",
    )
    int_option(solve, "--beliefs", 1, 10**6, default=1500, help="size of the belief set")
    int_option(solve, "--episodes", 2, 10**9, default=10_000, help="simulated episodes per row")
    int_option(solve, "--seed", 0, 2**63 - 1, default=0, help="seeds beliefs, stage orders, simulation")
    solve.add_argument("--out", required=True, help="output directory")


#: The greedy simulation's budget with ``--seconds``, as a fraction of it (shared by the
#: two start conventions); rows then report the episodes that fit and their interval.
SIMULATION_SHARE = 0.25


def command(args: argparse.Namespace) -> None:
    """``saem-repro solve``: run Perseus, write ``solve.csv``, ``alpha.csv`` and
    ``trace.csv`` into ``--out``, print one line per convention."""
    from saem_repro.planners import perseus as ps

    if args.seconds is None and args.stages is None:
        raise ArgumentError("give --seconds, --stages or both")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ArgumentError(f"--out {args.out!r}: exists and is not a directory")
    model = load_env_option(str(args.env), args.max_memory)
    result = ps.perseus(
        model, seconds=args.seconds, stages=args.stages, n_beliefs=args.beliefs, seed=args.seed
    )
    # the simulation gets its own share of the budget (not binding on the paper's models)
    sim_seconds = None if args.seconds is None else SIMULATION_SHARE * args.seconds
    table = ps.solve_table(model, result, n_episodes=args.episodes, seed=args.seed, seconds=sim_seconds)
    ps.write_solution(
        out, {"solve.csv": table, "alpha.csv": ps.alpha_table(model, result), "trace.csv": result.trace}
    )
    for row in table.itertuples():
        print(
            f"{model.name} [{row.convention}]: lower {row.lower_bound:.6g} upper {row.upper_bound:.6g} "
            f"simulated {row.simulated_mean:.6g} +- {row.simulated_ci95:.2g} "
            f"({row.seconds:.1f} s, {row.stages} stages, {row.n_alpha} vectors, {row.n_beliefs} beliefs)"
        )
    print(f"-> {out}")
