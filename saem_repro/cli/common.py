"""What every sub-command's parser shares: the help formatter, the one-line-error parser,
checked integer/real option types, and the checks of an output path and of ``--env``."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from saem_repro.errors import ArgumentError, SaemReproError, check_int, check_real

__all__ = [
    "Formatter",
    "Parser",
    "add_command",
    "int_option",
    "flag",
    "int_type",
    "real_type",
    "check_output_path",
    "load_env_option",
    "StandaloneParser",
    "fail",
    "seeds_type",
    "positive_int",
    "run_commands",
]


class Formatter(argparse.RawDescriptionHelpFormatter):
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


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one :class:`ArgumentError` (reported by
    :func:`saem_repro.cli.main`) instead of usage + message + exit."""

    def error(self, message: str):  # one line instead of usage + message
        exc = ArgumentError(message)
        exc.prog = self.prog
        raise exc


def add_command(sub, name: str, summary: str, description: str, *, env: bool = False) -> Parser:
    """A sub-command's parser in ``sub`` (the subparsers action); with ``env``, its
    ``--env`` option (evaluate and solve take the same one first; run's lists the
    built-ins' descriptions and adds its own)."""
    from saem_repro.models.registry import ENV_SPECS

    cmd = sub.add_parser(name, help=summary, description=description, formatter_class=Formatter)
    if env:
        cmd.add_argument(
            "--env", required=True, help=f"a built-in env ({', '.join(ENV_SPECS)}) or a .pomdp file"
        )
        memory_option(cmd)
    return cmd


def memory_option(parser) -> None:
    """``--max-memory SIZE``: the memory a model may need (default: the memory available)."""
    parser.add_argument(
        "--max-memory",
        type=_size_type,
        default=None,
        metavar="SIZE",
        help="largest memory the model may need, e.g. 2GB or 512MiB (default: the memory available now); "
        "a larger model is refused before it is read",
    )


def _size_type(text: str) -> int:
    """argparse type of ``--max-memory``: a byte count (``parse_size``)."""
    from saem_repro.models.memory import parse_size

    try:
        return parse_size(text)
    except ArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--max-memory: ")) from None


_size_type.__name__ = "size"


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


def int_option(parser, flag: str, low: int, high: int | None = None, **kwargs) -> None:
    """``parser.add_argument(flag, ...)`` for an integer in ``[low, high]``."""
    parser.add_argument(flag, type=int_type(flag, low, high), **kwargs)


def flag(parser, flag: str, help: str) -> None:
    """``parser.add_argument(flag, ...)`` for an on/off switch, off by default."""
    parser.add_argument(flag, action="store_true", help=help)


def int_type(name: str, low: int, high: int | None = None):
    """An integer option in ``[low, high]``."""
    return _checked_type(name, int, "an integer", check_int, low=low, high=high)


def real_type(name: str, **bounds):
    """A finite real option (``bounds`` as for :func:`check_real`)."""
    return _checked_type(name, float, "a number", check_real, **bounds)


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


def load_env_option(env: str, max_memory: int | None = None):
    """The model of ``--env`` (a built-in name or a ``.pomdp`` file); any failure to load it
    is an :class:`ArgumentError` naming the option. ``max_memory`` (bytes, ``--max-memory``)
    bounds the memory the model may need."""
    from saem_repro.models.registry import load_env

    try:
        return load_env(env, max_memory=max_memory)
    except (SaemReproError, OSError) as exc:
        raise ArgumentError(f"--env {env!r}: {exc}") from None


# --------------------------------------------------------------------------------------
# The stand-alone experiment programs (``python -m saem_repro.cli.fsc`` / ``.deep``)
# --------------------------------------------------------------------------------------
def fail(message: str) -> int:
    """Print the first line of ``message`` to stderr; returns the exit status 2."""
    print(message.splitlines()[0], file=sys.stderr)
    return 2


class StandaloneParser(argparse.ArgumentParser):
    """The parser of a stand-alone program: an error is one line on stderr and exit 2."""

    def error(self, message: str):
        raise SystemExit(fail(f"{self.prog}: error: {message}"))


def seeds_type(text: str) -> list[int]:
    """``'a-b'`` (inclusive) or ``'a,b,c'``: a non-empty list of non-negative seeds."""
    try:
        if "-" in text:
            lo, hi = (int(x) for x in text.split("-"))
            out = list(range(lo, hi + 1))
        else:
            out = [int(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected 'a-b' or 'a,b,c'") from None
    if not out or min(out) < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected non-negative seeds")
    return out


def positive_int(text: str) -> int:
    """An integer > 0 (an argparse type)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {v}")
    return v


def run_commands(argv, parser: argparse.ArgumentParser, commands: dict, prog: str, errors: tuple) -> int:
    """Parse ``argv`` and run ``commands[args.cmd](args)``; an exception of ``errors`` (bad
    input found after parsing) becomes one line naming ``prog`` and the command, exit 2."""
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        return commands[args.cmd](args)
    except errors as exc:
        return fail(f"{prog} {args.cmd}: error: {exc}")
