"""``saem-repro warm-jit`` (compile Numba kernel families into the on-disk cache) and
``saem-repro info`` (the provenance record of this install)."""

from __future__ import annotations

import argparse

from saem_repro.cli.common import add_command, check_output_path, flag
from saem_repro.errors import ArgumentError
from saem_repro.io import atomic_path

__all__ = ["add_warm_jit_parser", "warm_jit", "add_info_parser", "info"]


def add_warm_jit_parser(sub) -> None:
    """Add ``warm-jit`` and its options to ``sub``."""
    jit = add_command(
        sub,
        "warm-jit",
        "compile the chosen Numba kernel families into the on-disk cache; report times",
        "Compile (or load from the on-disk cache) the Numba kernels of --kinds; print a report.",
    )
    jit.add_argument("--out", default=None, help="also write the report as a .tsv (default: stdout only)")
    jit.add_argument(
        "--kinds",
        default="saem",
        help="kernel families, comma-separated: saem, fsc, perseus, baselines, or all (default: saem)",
    )


def warm_jit(args: argparse.Namespace) -> None:
    """``saem-repro warm-jit``: compile or load the kernels of ``--kinds``; print (and write)
    the report."""
    from saem_repro.warm_jit import parse_kinds
    from saem_repro.warm_jit import warm_jit as warm

    kinds = parse_kinds(args.kinds)
    if args.out:
        check_output_path("--out", args.out, (".tsv",))
    report = warm(kinds)
    text = report.to_csv(sep="\t", index=False)
    print(text, end="")
    if args.out:
        with atomic_path(args.out) as tmp:
            tmp.write_text(text)


def add_info_parser(sub) -> None:
    """Add ``info`` and its options to ``sub``."""
    info = add_command(
        sub,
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
    flag(info, "--json", "print the record as JSON (default: aligned key-value lines)")


def info(args: argparse.Namespace) -> None:
    """``saem-repro info``: print the provenance record (with ``--configfile``, its hash)."""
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
