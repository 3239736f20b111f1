"""Command line of the deep-RL anchors (:mod:`saem_repro.deep_rl`), used by
``workflow/rules/deep.smk``::

    python -m saem_repro.cli.deep runs --env hallway --label hallway --algo ppo \\
        --setting default --params '{}' --seeds 0-4 --checkpoints 10000,30000 --out X.csv
    python -m saem_repro.cli.deep report --runs A.csv ... --csv results/deep.csv --md results/deep.md

``runs`` needs the optional extra ``deep`` (``pip install -e ".[deep]"``); without it, and
for every bad argument, it prints one line and exits 2 before writing anything. Outputs
are written atomically.
"""

from __future__ import annotations

import argparse
import json
import sys

import pandas as pd

from saem_repro.cli.common import StandaloneParser, fail, positive_int, run_commands, seeds_type
from saem_repro.io import write_csv, write_text_atomic

__all__ = ["main"]


def _checkpoints(text: str) -> list[int]:
    try:
        out = sorted({int(float(x)) for x in text.split(",")})
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated step counts") from None
    if not out or out[0] < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected positive step counts")
    return out


def _params(text: str) -> dict:
    try:
        out = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: not JSON ({exc.msg})") from None
    if not isinstance(out, dict):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a JSON object")
    return out


def _parser() -> StandaloneParser:
    p = StandaloneParser(prog="saem_repro.cli.deep")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=StandaloneParser)
    r = sub.add_parser("runs")
    for flag, kind in (("--env", str), ("--label", str), ("--algo", str), ("--setting", str)):
        r.add_argument(flag, type=kind, required=True)
    r.add_argument("--params", type=_params, default={}, help="JSON object of hyper-parameters")
    r.add_argument("--seeds", type=seeds_type, required=True)
    r.add_argument("--checkpoints", type=_checkpoints, required=True)
    r.add_argument("--train-horizon", type=positive_int, default=200)
    r.add_argument("--eval-episodes", type=positive_int, default=1000)
    r.add_argument("--eval-horizon", type=positive_int, default=300)
    r.add_argument("--out", required=True)
    rep = sub.add_parser("report")
    rep.add_argument("--runs", nargs="+", required=True)
    rep.add_argument("--csv", required=True)
    rep.add_argument("--md", required=True)
    return p


def _cmd_runs(args: argparse.Namespace) -> int:
    from saem_repro.deep_rl import ALGOS, require_sb3, train_curve
    from saem_repro.models import load_env

    if args.algo not in ALGOS:
        return fail(f"saem_repro.cli.deep runs: error: --algo {args.algo!r}: expected one of {sorted(ALGOS)}")
    require_sb3()
    model = load_env(args.env)
    tables = []
    for seed in args.seeds:
        t = train_curve(
            model,
            args.algo,
            args.params,
            seed,
            args.checkpoints,
            train_horizon=args.train_horizon,
            eval_episodes=args.eval_episodes,
            eval_horizon=args.eval_horizon,
        )
        t.insert(0, "seed", seed)
        t.insert(0, "setting", args.setting)
        t.insert(0, "algo", args.algo)
        t.insert(0, "env", args.label)
        tables.append(t)
        print(f"{args.label} {args.algo} {args.setting} seed {seed}: {t.iloc[-1].to_dict()}", flush=True)
    frame = pd.concat(tables, ignore_index=True)
    frame["params"] = json.dumps(args.params, sort_keys=True)
    write_csv(frame, args.out)
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from saem_repro.analysis.deep_report import deep_markdown, summarise_deep

    runs = pd.concat([pd.read_csv(f) for f in args.runs], ignore_index=True)
    table = summarise_deep(runs)
    write_csv(table, args.csv)
    write_text_atomic(args.md, deep_markdown(table))
    return 0


_COMMANDS = {"runs": _cmd_runs, "report": _cmd_report}


def main(argv: list[str] | None = None) -> int:
    """Run the command line (module docstring); returns the exit status (0, or 2 for bad input)."""
    return run_commands(argv, _parser(), _COMMANDS, "saem_repro.cli.deep", (ValueError, OSError, ImportError))


if __name__ == "__main__":
    sys.exit(main())
