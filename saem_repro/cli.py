"""Command line: ``saem-repro`` / ``python -m saem_repro``.

Sub-commands:

* ``run`` -- one SAEM run, written as a tidy table (parquet or csv by suffix).
* ``hallway-model`` -- write the generated Hallway POMDP as a ``.pomdp`` file.
* ``warm-jit`` -- compile (or load from the on-disk cache) every Numba kernel; report times.

Bad arguments give one line on stderr, exit code 2 and no output file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from saem_repro.errors import ArgumentError, SaemReproError, check_int
from saem_repro.io import atomic_path, write_csv, write_policy_csv


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line instead of usage + message
        exc = ArgumentError(message)
        exc.prog = self.prog
        raise exc


def _int_type(low: int):
    """An argparse ``type`` that parses an integer and checks it with :func:`check_int`."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        try:
            return check_int("value", value, low=low)
        except ArgumentError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix("value: ")) from None

    return parse


_positive_int = _int_type(1)
_nonnegative_int = _int_type(0)


def _build_parser() -> _Parser:
    parser = _Parser(prog="saem-repro", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="one SAEM run -> tidy table of exact values per iteration")
    run.add_argument("--env", required=True, help="'chain', 'hallway' or a path to a .pomdp file")
    run.add_argument("--m", type=_positive_int, required=True, help="trajectories per iteration")
    run.add_argument("--seed", type=_nonnegative_int, default=0)
    run.add_argument(
        "--iterations",
        type=_nonnegative_int,
        default=None,
        help="SAEM iterations (default: 1000 for chain, 200 otherwise)",
    )
    run.add_argument(
        "--delta",
        type=float,
        default=None,
        help="length prior parameter, gamma <= delta < 1 (default: gamma for chain, 0.99 otherwise)",
    )
    run.add_argument("--schedule", default=None, help="step sizes: constant:c | power:p | burnin:K,power:p")
    run.add_argument("--variant", choices=("infinite", "finite", "terminal"), default="infinite")
    run.add_argument("--horizon", type=_positive_int, default=None, help="H for --variant finite")
    run.add_argument("--q0", type=float, default=0.0, help="initial constant Q_0 (>= 0)")
    run.add_argument(
        "--nodes",
        type=_positive_int,
        default=None,
        help="learn an N-node finite-state controller (footnote 2)",
    )
    run.add_argument(
        "--init", default=None, help="FSC start: uniform | dirichlet:c | dirichlet-all:c (with --nodes)"
    )
    run.add_argument("--out", required=True, help="output table (.parquet or .csv)")
    run.add_argument("--policy-out", default=None, help="also write the final policy as a tidy .csv")
    run.add_argument(
        "--label", default=None, help="env name recorded in the table (default: the model's name)"
    )
    run.add_argument("--no-progress", action="store_true", help="never show a progress bar")

    hw = sub.add_parser("hallway-model", help="write the generated Hallway POMDP as a .pomdp file")
    hw.add_argument("--out", required=True)

    jit = sub.add_parser("warm-jit", help="compile every Numba kernel into the on-disk cache; report times")
    jit.add_argument("--out", default=None, help="also write the report as a .tsv")
    return parser


#: Defaults per built-in environment: the paper's Section 6 settings.
ENV_DEFAULTS = {"chain": {"delta": None, "iterations": 1000}, "hallway": {"delta": 0.99, "iterations": 200}}
FILE_DEFAULTS = {"delta": 0.99, "iterations": 200}


def _cmd_run(args: argparse.Namespace) -> None:
    import numpy as np
    from tqdm.auto import tqdm

    from saem_repro.learners.saem import DEFAULT_SCHEDULE, parse_schedule, run_saem
    from saem_repro.models import load_env

    out = Path(args.out)
    if out.suffix not in (".parquet", ".csv"):
        raise ArgumentError(f"--out {args.out!r}: expected a .parquet or .csv file")
    if args.policy_out is not None and Path(args.policy_out).suffix != ".csv":
        raise ArgumentError(f"--policy-out {args.policy_out!r}: expected a .csv file")
    try:
        model = load_env(args.env)
    except (SaemReproError, OSError) as exc:
        raise ArgumentError(f"--env {args.env!r}: {exc}") from None
    defaults = ENV_DEFAULTS.get(str(args.env), FILE_DEFAULTS)
    iterations = args.iterations if args.iterations is not None else defaults["iterations"]
    delta = args.delta if args.delta is not None else defaults["delta"]
    if delta is None:
        delta = model.discount
    gamma = model.discount
    if args.variant != "finite" and gamma >= 1.0:
        raise ArgumentError(
            f"--env {args.env!r}: discount {gamma!r}: variant {args.variant!r} "
            "needs gamma < 1; use --variant finite --horizon H for an undiscounted model"
        )
    if args.variant != "infinite":
        if args.delta is not None:
            raise ArgumentError(f"--delta: variant {args.variant!r} does not use delta")
        delta = None  # only the infinite-horizon variant has a length parameter delta
    elif not (gamma < delta < 1.0 or np.isclose(delta, gamma, rtol=0, atol=1e-12)):
        raise ArgumentError(
            f"--delta {delta!r}: must satisfy gamma < delta < 1 (gamma = {gamma}), "
            f"or equal gamma (the constant-b limit)"
        )
    schedule = args.schedule or DEFAULT_SCHEDULE
    try:
        parse_schedule(schedule)
    except SaemReproError as exc:
        raise ArgumentError(f"--schedule: {exc}") from None
    if args.variant == "finite" and args.horizon is None:
        raise ArgumentError("--variant finite needs --horizon")
    if args.q0 < 0:
        raise ArgumentError(f"--q0 {args.q0!r}: must be >= 0")

    bar = tqdm(
        total=iterations,
        desc=f"saem {model.name} m={args.m}",
        unit="it",
        delay=2.0,
        disable=True if args.no_progress else None,
        file=sys.stderr,
    )
    if args.init is not None and args.nodes is None:
        raise ArgumentError("--init needs --nodes")
    if args.nodes is not None:
        from saem_repro.learners.saem_fsc import parse_init

        try:
            parse_init(args.init or "uniform")
        except ValueError as exc:
            raise ArgumentError(f"--init: {exc}") from None
    try:
        run = run_saem if args.nodes is None else _fsc_runner(args.nodes, args.init or "uniform")
        result = run(
            model,
            args.m,
            iterations,
            args.seed,
            schedule=schedule,
            delta=delta,
            variant=args.variant,
            horizon=args.horizon,
            q0=args.q0,
            env_name=args.label or (str(args.env) if str(args.env) in ENV_DEFAULTS else model.name),
            progress=lambda k: bar.update(1),
        )
    finally:
        bar.close()
    with atomic_path(out) as tmp:
        if out.suffix == ".parquet":
            result.table.to_parquet(tmp, index=False)
        else:
            result.table.to_csv(tmp, index=False)
    if args.policy_out is not None and args.nodes is not None:
        write_csv(result.controller.to_frame(), args.policy_out)
    elif args.policy_out is not None:
        write_policy_csv(model, result.policy, args.policy_out)
    last = result.table.iloc[-1]
    print(
        f"{model.name}: m={args.m} seed={args.seed} iterations={iterations} "
        f"final value {last['value']:.6g} ({int(last['env_steps'])} env steps) -> {out}"
    )


def _fsc_runner(n_nodes: int, init: str):
    """``run_saem``'s signature for an ``n_nodes``-node controller (``--nodes``)."""
    from saem_repro.learners.saem_fsc import run_saem_fsc

    def run(model, m, iterations, seed, **kw):
        return run_saem_fsc(model, n_nodes, m, iterations, seed, init=init, **kw)

    return run


def _cmd_warm_jit(args: argparse.Namespace) -> None:
    from saem_repro.warm_jit import warm_jit

    report = warm_jit()
    text = report.to_csv(sep="\t", index=False)
    print(text, end="")
    if args.out:
        with atomic_path(args.out) as tmp:
            tmp.write_text(text)


def _cmd_hallway_model(args: argparse.Namespace) -> None:
    from saem_repro.models.hallway import hallway
    from saem_repro.models.pomdp_format import write_pomdp

    write_pomdp(hallway(), args.out)


def main(argv: list[str] | None = None) -> int:
    parser = _build_parser()
    command = None
    try:
        args = parser.parse_args(argv)
        command = args.command
        {"run": _cmd_run, "hallway-model": _cmd_hallway_model, "warm-jit": _cmd_warm_jit}[command](args)
    except (SaemReproError, OSError) as exc:
        # The one place a user error becomes its one-line message and exit status 2.
        prog = getattr(exc, "prog", None) or " ".join(filter(None, ("saem-repro", command)))
        lines = str(exc).splitlines() or [type(exc).__name__]
        print(f"{prog}: error: {lines[0]}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
