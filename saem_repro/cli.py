"""Command line: ``saem-repro`` / ``python -m saem_repro``.

Sub-commands: ``run`` (one learning run written as a tidy table), ``evaluate`` (the exact
value of a stored policy), ``hallway-model`` (the generated Hallway POMDP as a ``.pomdp``
file), ``solve`` (Perseus: bounds on the optimal POMDP value, alpha-vectors, the greedy
policy simulated), ``warm-jit`` (compile every Numba kernel into the on-disk cache) and
``info`` (the provenance record of this install: versions, git commit, dirty flag).

Every bad input -- an argument, a file, a number out of range, a run too large to finish --
is reported in :func:`main` as one line ``saem-repro <command>: error: <message>`` on
stderr with exit status 2, before any output file is written.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

from saem_repro import __version__
from saem_repro.errors import ArgumentError, SaemReproError, abbreviate_int, check_int, check_real
from saem_repro.io import atomic_path, provenance, write_csv, write_policy_csv, write_table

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

#: Hard bounds on the run size (beyond them a run cannot finish on any machine we know).
MAX_M = 10**9
MAX_ITERATIONS = 10**7
MAX_HORIZON = 10**7
MAX_NODES = 10**4
#: Default refusal threshold on the estimated number of sampled environment steps of a
#: run: about half an hour at the kernel's measured ~50 M steps/s (benchmarks/README.md).
DEFAULT_MAX_STEPS = 10**11
#: Sampling throughput used only to word the size estimate (steps/s, one thread).
NOMINAL_STEPS_PER_S = 5e7


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the description's line breaks; appends each option's default (options without
    a fixed default state theirs in the help text; required ones have none)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        unset = default is None or default is False or default == [] or default == argparse.SUPPRESS
        fixed = not unset and not action.required
        if fixed and "%(default)" not in text and action.option_strings:
            text += " (default: %(default)s)"
        return text


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line instead of usage + message
        exc = ArgumentError(message)
        exc.prog = self.prog
        raise exc


def _checked_type(name: str, convert, kind: str, check, **bounds):
    """An argparse ``type``: ``convert`` the text, then ``check`` it (:func:`check_int` or
    :func:`check_real`) with ``bounds``; the message names the option ``name``."""

    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {kind}") from None
        try:
            return check(name, value, **bounds)
        except ArgumentError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix(f"{name}: ")) from None

    parse.__name__ = kind
    return parse


def _int_option(parser, flag: str, low: int, high: int | None = None, **kwargs) -> None:
    """``parser.add_argument(flag, ...)`` for an integer in ``[low, high]``."""
    parser.add_argument(flag, type=_int_type(flag, low, high), **kwargs)


def _flag(parser, flag: str, help: str) -> None:
    """``parser.add_argument(flag, ...)`` for an on/off switch, off by default."""
    parser.add_argument(flag, action="store_true", help=help)


def _int_type(name: str, low: int, high: int | None = None):
    """An integer option in ``[low, high]``."""
    return _checked_type(name, int, "an integer", check_int, low=low, high=high)


def _real_type(name: str, **bounds):
    """A finite real option (``bounds`` as for :func:`check_real`)."""
    return _checked_type(name, float, "a number", check_real, **bounds)


def _build_parser() -> _Parser:
    from saem_repro.learners.base import DEFAULT_LEARNER, available_learners
    from saem_repro.learners.saem import DEFAULT_SCHEDULE
    from saem_repro.models.registry import EXPERIMENTS, FILE_ITERATIONS

    parser = _Parser(prog="saem-repro", description=DESCRIPTION, formatter_class=_Formatter)
    parser.add_argument("--version", action="version", version=f"saem-repro {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    def command(name: str, summary: str, description: str, *, env: bool = False) -> _Parser:
        # evaluate and solve take the same --env first; run's --env lists the envs' descriptions
        cmd = sub.add_parser(name, help=summary, description=description, formatter_class=_Formatter)
        if env:
            cmd.add_argument(
                "--env", required=True, help=f"a built-in env ({', '.join(EXPERIMENTS)}) or a .pomdp file"
            )
        return cmd

    builtins = "; ".join(f"{e.name}: {e.description}" for e in EXPERIMENTS.values())
    iters = ", ".join(f"{e.iterations} for {e.name}" for e in EXPERIMENTS.values())

    run = command(
        "run",
        "one learning run -> tidy table of exact values per iteration",
        "One learning run from the uniform policy; writes one row per iteration.",
    )
    run.add_argument("--env", required=True, help=f"a built-in env ({builtins}) or a path to a .pomdp file")
    run.add_argument("--algo", default=DEFAULT_LEARNER, help=f"learner: {', '.join(available_learners())}")
    _int_option(run, "--m", 1, required=True, help=f"trajectories per iteration (1 to {MAX_M:.0e})")
    _int_option(run, "--seed", 0, 2**63 - 1, default=0, help="random seed (>= 0)")
    _int_option(
        run,
        "--iterations",
        0,
        MAX_ITERATIONS,
        default=None,
        help=f"iterations after the initial policy (default: {iters}; {FILE_ITERATIONS} for a file)",
    )
    run.add_argument(
        "--delta",
        type=_real_type("--delta", low=0.0, high=1.0, high_open=True),
        default=None,
        help="length-prior parameter of --variant infinite, gamma <= delta < 1 (default: gamma for "
        "chain, 0.99 for hallway and tiger; for a file 0.99 if gamma <= 0.99, else (1 + gamma)/2, valid for "
        "every gamma < 1)",
    )
    run.add_argument(
        "--schedule", default=DEFAULT_SCHEDULE, help="step sizes: constant:c | power:p | burnin:K,power:p"
    )
    run.add_argument(
        "--variant",
        choices=("infinite", "finite", "terminal"),
        default="infinite",
        help="mixture model: infinite (eqs. 17-31), finite horizon (Section 5.1), terminal reward (eq. 16)",
    )
    _int_option(
        run,
        "--horizon",
        1,
        MAX_HORIZON,
        default=None,
        help=f"H (1 to {MAX_HORIZON:.0e}) for --variant finite, required there (default: none)",
    )
    run.add_argument(
        "--q0", type=_real_type("--q0", low=0.0), default=0.0, help="initial constant table Q_0 (>= 0)"
    )
    _int_option(
        run,
        "--eval-every",
        1,
        default=1,
        metavar="K",
        help="exactly evaluate every K-th iterate only (the last one always) (default: 1)",
    )
    _int_option(
        run,
        "--nodes",
        1,
        MAX_NODES,
        default=None,
        help="learn an N-node finite-state controller (footnote 2; selects --algo saem-fsc) "
        "(default: memoryless)",
    )
    run.add_argument(
        "--init",
        default=None,
        help="FSC start: uniform | dirichlet:c | dirichlet-all:c, with --nodes (default: uniform)",
    )
    run.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a learner-specific option (repeatable), e.g. --param eps=0.1 for a baseline (default: none)",
    )
    _int_option(
        run,
        "--max-steps",
        1,
        default=DEFAULT_MAX_STEPS,
        help="refuse runs whose estimated number of sampled environment steps is larger",
    )
    run.add_argument("--out", required=True, help="output table (.parquet or .csv)")
    run.add_argument(
        "--policy-out", default=None, help="also write the final policy as a tidy .csv (default: not written)"
    )
    run.add_argument(
        "--label",
        default=None,
        help="env name recorded in the table (default: the built-in name or the model's name)",
    )
    _flag(run, "--no-progress", "never show a progress bar (default: shown on a terminal)")

    ev = command(
        "evaluate",
        "print the exact value of a stored policy",
        "The exact value of a policy stored by `run --policy-out`, in the model's reward units.",
        env=True,
    )
    ev.add_argument("--policy", required=True, help="tidy policy table (.csv: input, action, probability)")

    solve = command(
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
        type=_real_type("--seconds", low=0.0, low_open=True, high=1e6),
        default=None,
        help="time budget: no stage starts after it (default: none; the stage count then depends on the machine)",
    )
    _int_option(
        solve,
        "--stages",
        1,
        10**6,
        default=None,
        help="number of stages (default: as many as --seconds allows; deterministic)",
    )
    _int_option(solve, "--beliefs", 1, 10**6, default=1500, help="size of the belief set")
    _int_option(solve, "--episodes", 2, 10**9, default=10_000, help="simulated episodes per row")
    _int_option(solve, "--seed", 0, 2**63 - 1, default=0, help="seeds beliefs, stage orders, simulation")
    solve.add_argument("--out", required=True, help="output directory")

    hw = command(
        "hallway-model",
        "write the generated Hallway POMDP as a .pomdp file",
        "Write the Hallway POMDP generated from its map as a Cassandra .pomdp file.",
    )
    hw.add_argument("--out", required=True, help="output .pomdp file")

    jit = command(
        "warm-jit",
        "compile every Numba kernel into the on-disk cache; report times",
        "Compile (or load from the on-disk cache) every Numba kernel; print a report.",
    )
    jit.add_argument("--out", default=None, help="also write the report as a .tsv (default: stdout only)")

    info = command(
        "info",
        "package, git and library versions: the provenance record of results",
        "Print the provenance record that every results file carries in its .provenance.json\n"
        "sidecar: package version, git commit and dirty flag, Python/NumPy/Numba/Snakemake.",
    )
    info.add_argument(
        "--configfile",
        default=None,
        help="also print the hash of this workflow configuration (default: none)",
    )
    _flag(info, "--json", "print the record as JSON (default: aligned key-value lines)")
    return parser


# --------------------------------------------------------------------------------------
# Checks made before any work
# --------------------------------------------------------------------------------------
def check_output_path(option: str, path: str, suffixes: tuple[str, ...]) -> Path:
    """``path`` if it has one of ``suffixes`` and could be written (atomically) now.

    The nearest existing ancestor must be a writable directory (missing folders are
    created by :func:`saem_repro.io.atomic_path`); ``path`` itself must not be a directory.
    """
    out = Path(path)
    if out.suffix not in suffixes:
        raise ArgumentError(f"{option} {path!r}: expected a {' or '.join(suffixes)} file")
    if out.is_dir():
        raise ArgumentError(f"{option} {path!r}: is a directory")
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ArgumentError(f"{option} {path!r}: {str(parent)!r} is not a directory")
    try:  # the real test (permission bits say nothing for root or on read-only mounts)
        fd, probe = tempfile.mkstemp(prefix=".saem-repro-probe.", dir=parent)
    except OSError as exc:
        raise ArgumentError(f"{option} {path!r}: cannot write in {str(parent)!r} ({exc.strerror})") from None
    os.close(fd)
    os.unlink(probe)
    return out


def _load(env: str):
    from saem_repro.models.registry import load_env

    try:
        return load_env(env)
    except (SaemReproError, OSError) as exc:
        raise ArgumentError(f"--env {env!r}: {exc}") from None


def _resolve_delta(env: str, model, delta: float | None) -> float:
    """The ``delta`` of the run: ``--delta``, else the registry's default
    (:func:`saem_repro.models.registry.resolve_delta`), checked against the discount."""
    from saem_repro.models.registry import EXPERIMENTS, resolve_delta

    gamma = model.discount
    if delta is None:
        if gamma >= 1.0:
            return gamma  # undiscounted: only --variant finite applies (checked by the caller)
        delta = resolve_delta(env if env in EXPERIMENTS else None, gamma=gamma)
    if not (gamma < delta < 1.0 or math.isclose(delta, gamma, rel_tol=0.0, abs_tol=1e-12)):
        raise ArgumentError(
            f"--delta {delta!r}: must satisfy gamma < delta < 1 (gamma = {gamma}), "
            f"or equal gamma (the constant-b limit)"
        )
    return delta


def _human_bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError


def run_size(model, m: int, iterations: int, mean_length: float, max_length: float) -> tuple[float, float]:
    """``(steps, bytes)``: expected sampled environment steps of a run and its peak memory.

    ``steps = m * iterations * mean_length``. Memory counts the model's arrays (``P``,
    ``R``, ``O``: 8 bytes per entry), the dense exact evaluator (an ``(A S)^2`` system when
    observations depend on the action, else ``S^2``), the sampler's per-block trajectory
    buffers (12 bytes per step of the longest trajectory, 64 blocks) and the result table
    (about 100 bytes per row).
    """
    S, A = model.n_states, model.n_actions
    n_obs = model.n_observations if model.is_pomdp else 0
    arrays = 8.0 * (2 * A * S * S + A * S * n_obs)
    solve = 8.0 * (A * S) ** 2 if model.is_pomdp else 8.0 * S * S
    buffers = 64 * 12.0 * max_length
    return float(m) * iterations * mean_length, arrays + 2 * solve + buffers + 100.0 * (iterations + 1)


def _check_run_size(args, model, iterations: int, delta: float) -> float:
    if args.variant == "finite":
        mean_length = max_length = args.horizon + 1.0
    else:
        p = delta if args.variant == "infinite" else model.discount
        mean_length = 1.0 / (1.0 - p)
        max_length = 50.0 * mean_length  # geometric tail: exceeded with probability e^-50 per draw
    steps, memory = run_size(model, args.m, iterations, mean_length, max_length)
    if args.m > MAX_M or steps > args.max_steps:
        raise ArgumentError(
            f"--m {abbreviate_int(args.m)} --iterations {iterations}: about {steps:.3g} environment steps "
            f"(m x iterations x mean length {mean_length:.4g}), ~{steps / NOMINAL_STEPS_PER_S:.3g} s at "
            f"{NOMINAL_STEPS_PER_S:.0e} steps/s, memory ~{_human_bytes(memory)}; the limit is "
            f"{args.max_steps:.3g} steps (--max-steps) and m <= {MAX_M:.0e}"
        )
    return steps


def _learner_options(args, learner, delta: float) -> dict:
    """Keyword options for ``learner.run``: those the user set, plus the resolved ``delta``."""
    from saem_repro.learners.saem import DEFAULT_SCHEDULE

    options = {}
    if args.variant == "infinite" and "delta" in learner.options:
        options["delta"] = delta
    # SAEM's options go to every learner that accepts them; a learner that does not is
    # refused only when the user changed them from their defaults.
    common = {
        "schedule": (args.schedule, DEFAULT_SCHEDULE),
        "variant": (args.variant, "infinite"),
        "horizon": (args.horizon, None),
        "q0": (args.q0, 0.0),
        "nodes": (args.nodes, None),
        "init": (args.init, None),
        "eval_every": (args.eval_every, 1),
    }
    for key, (value, default) in common.items():
        if key in learner.options:
            if value is not None:
                options[key] = value
        elif value != default:
            raise ArgumentError(f"--{key}: not an option of --algo {learner.name}")
    for item in args.param:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ArgumentError(f"--param {item!r}: expected KEY=VALUE")
        if key not in learner.options:
            accepted = ", ".join(learner.options) or "none"
            raise ArgumentError(
                f"--param {key}: not an option of --algo {learner.name} (accepted: {accepted})"
            )
        options[key] = _parse_value(key, text)
    return options


def _parse_value(key: str, text: str):
    for convert in (int, float):
        try:
            value = convert(text)
        except ValueError:
            continue
        if isinstance(value, float) and not math.isfinite(value):
            raise ArgumentError(f"--param {key}={text}: not a finite number")
        return value
    return text


# --------------------------------------------------------------------------------------
# Sub-commands
# --------------------------------------------------------------------------------------
def _cmd_run(args: argparse.Namespace) -> None:
    import numpy as np
    from tqdm.auto import tqdm

    from saem_repro.learners.base import DEFAULT_LEARNER, final_value, get_learner
    from saem_repro.learners.saem import parse_schedule
    from saem_repro.models.registry import EXPERIMENTS, FILE_ITERATIONS

    out = check_output_path("--out", args.out, (".parquet", ".csv"))
    if args.policy_out is not None:
        check_output_path("--policy-out", args.policy_out, (".csv",))
    if args.init is not None and args.nodes is None:
        raise ArgumentError("--init needs --nodes")
    algo = args.algo
    if args.nodes is not None and algo == DEFAULT_LEARNER:
        algo = "saem-fsc"
    learner = get_learner(algo)
    if args.nodes is not None:
        from saem_repro.learners.saem_fsc import parse_init

        try:
            parse_init(args.init or "uniform")
        except ValueError as exc:
            raise ArgumentError(f"--init: {exc}") from None
    env = str(args.env)
    model = _load(env)
    if args.variant != "finite" and model.discount >= 1.0:
        raise ArgumentError(
            f"--env {env!r}: discount {model.discount!r}: variant {args.variant!r} "
            "needs gamma < 1; use --variant finite --horizon H for an undiscounted model"
        )
    if args.variant != "infinite" and args.delta is not None:
        raise ArgumentError(f"--delta: variant {args.variant!r} does not use delta")
    iterations = args.iterations
    if iterations is None:
        iterations = EXPERIMENTS[env].iterations if env in EXPERIMENTS else FILE_ITERATIONS
    delta = _resolve_delta(env, model, args.delta)
    try:
        parse_schedule(args.schedule)
    except SaemReproError as exc:
        raise ArgumentError(f"--schedule: {exc}") from None
    if args.variant == "finite" and args.horizon is None:
        raise ArgumentError("--variant finite needs --horizon")
    if args.variant != "finite" and args.horizon is not None:
        raise ArgumentError(f"--horizon: only --variant finite uses a horizon (got --variant {args.variant})")
    options = _learner_options(args, learner, delta)
    if "env_name" in learner.options:
        options["env_name"] = args.label or (env if env in EXPERIMENTS else model.name)
    steps = _check_run_size(args, model, iterations, delta)
    if not args.no_progress and steps >= 1e9:
        print(
            f"saem-repro run: about {steps:.3g} environment steps (~{steps / NOMINAL_STEPS_PER_S:.3g} s)",
            file=sys.stderr,
        )

    bar = tqdm(
        total=iterations,
        desc=f"{learner.name} {model.name} m={args.m}",
        unit="it",
        delay=2.0,
        disable=True if args.no_progress else None,
        file=sys.stderr,
    )
    try:
        result = learner.run(
            model,
            m=args.m,
            iterations=iterations,
            seed=args.seed,
            progress=lambda k: bar.update(1),
            **options,
        )
    finally:
        bar.close()
    value = final_value(result.check())
    if not math.isfinite(value):
        raise SaemReproError(
            f"final value {value} is not finite (rewards too large for the discount?); nothing written"
        )
    from saem_repro.provenance import record as provenance_record

    parameters = {
        "env": env,
        "algo": learner.name,
        "m": args.m,
        "seed": args.seed,
        "iterations": iterations,
        "delta": delta,
        **options,
    }
    rec = provenance_record(parameters, seed=args.seed, models={model.name: model}, parameters=parameters)
    with provenance(rec):  # <file>.provenance.json next to each output
        write_table(result.table, out)
        if args.policy_out is not None:
            if isinstance(result.policy, np.ndarray):
                write_policy_csv(model, result.policy, args.policy_out)
            else:  # a controller writes its own tidy table (e.g. an FSC's three laws)
                write_csv(result.policy.to_frame(), args.policy_out)
    print(
        f"{model.name}: {learner.name} m={args.m} seed={args.seed} iterations={iterations} "
        f"final value {value:.6g} ({int(result.table['env_steps'].iloc[-1])} env steps) -> {out}"
    )


def _cmd_evaluate(args: argparse.Namespace) -> None:
    from saem_repro.evaluation.exact import policy_value
    from saem_repro.io import read_policy_csv

    model = _load(str(args.env))
    try:
        policy = read_policy_csv(model, args.policy)
    except (SaemReproError, OSError) as exc:
        raise ArgumentError(f"--policy {args.policy!r}: {exc}") from None
    value = policy_value(model, policy)
    if not math.isfinite(value):
        raise SaemReproError(f"the value of {args.policy!r} is {value}, not finite")
    print(f"{model.name}: value {value!r} of {args.policy}")


def _cmd_warm_jit(args: argparse.Namespace) -> None:
    from saem_repro.warm_jit import warm_jit

    if args.out:
        check_output_path("--out", args.out, (".tsv",))
    report = warm_jit()
    text = report.to_csv(sep="\t", index=False)
    print(text, end="")
    if args.out:
        with atomic_path(args.out) as tmp:
            tmp.write_text(text)


def _cmd_solve(args: argparse.Namespace) -> None:
    from saem_repro.planners import perseus as ps

    if args.seconds is None and args.stages is None:
        raise ArgumentError("give --seconds, --stages or both")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ArgumentError(f"--out {args.out!r}: exists and is not a directory")
    model = _load(str(args.env))
    result = ps.perseus(
        model, seconds=args.seconds, stages=args.stages, n_beliefs=args.beliefs, seed=args.seed
    )
    table = ps.solve_table(model, result, n_episodes=args.episodes, seed=args.seed)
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


def _cmd_info(args: argparse.Namespace) -> None:
    import json

    from saem_repro.provenance import config_hash, environment, format_record

    rec = dict(environment())
    if args.configfile is not None:
        import yaml

        try:
            with open(args.configfile, encoding="utf-8") as fh:
                config = yaml.safe_load(fh)
        except (OSError, yaml.YAMLError) as exc:
            raise ArgumentError(f"--configfile {args.configfile!r}: {exc}") from None
        if not isinstance(config, dict):
            raise ArgumentError(f"--configfile {args.configfile!r}: not a mapping")
        rec["config_hash"] = config_hash(config)
    print(json.dumps(rec, indent=2) if args.json else format_record(rec))


def _cmd_hallway_model(args: argparse.Namespace) -> None:
    from saem_repro.models.hallway import hallway
    from saem_repro.models.pomdp_format import write_pomdp

    check_output_path("--out", args.out, (".pomdp",))
    write_pomdp(hallway(), args.out)


COMMANDS = {
    "run": _cmd_run,
    "evaluate": _cmd_evaluate,
    "hallway-model": _cmd_hallway_model,
    "solve": _cmd_solve,
    "warm-jit": _cmd_warm_jit,
    "info": _cmd_info,
}


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (0, or 2 for any bad input)."""
    parser = _build_parser()
    command = None
    try:
        args = parser.parse_args(argv)
        command = args.command
        COMMANDS[command](args)
    except (SaemReproError, OSError) as exc:
        # The one place a user error becomes its one-line message and exit status 2.
        prog = getattr(exc, "prog", None) or " ".join(filter(None, ("saem-repro", command)))
        lines = str(exc).splitlines() or [type(exc).__name__]
        print(f"{prog}: error: {lines[0]}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help and --version
        return int(exc.code or 0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
