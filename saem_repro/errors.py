"""The package's errors and its argument checks.

Every error the package raises on bad input derives from :class:`SaemReproError`, so a
caller (the command line, the workflow) can turn any of them into its one-line message
in one place. Each also derives from :class:`ValueError`, the built-in exception a
caller would otherwise expect for a bad value.

=======================  ===================================================
class                    raised for
=======================  ===================================================
:class:`ModelError`      model arrays: shape, probabilities, absurd numbers
:class:`DiscountError`   (a ModelError) a method needing ``gamma < 1`` on an
                         undiscounted model
:class:`PomdpFormatError`  a malformed ``.pomdp`` text (``file:line: reason``)
:class:`PolicyError`     a policy table: shape, negative or non-finite entry,
                         a row that is not a distribution
:class:`ConfigError`     the workflow configuration (the message names the key)
:class:`ArgumentError`   a function or command-line argument (name and value)
=======================  ===================================================

:func:`check_int` and :func:`check_real` are the one integer/real argument check used by
the Python API and by the command line; :func:`abbreviate_int` writes an integer into a
message.
"""

from __future__ import annotations

import math
import numbers

__all__ = [
    "SaemReproError",
    "ModelError",
    "DiscountError",
    "PomdpFormatError",
    "PolicyError",
    "ConfigError",
    "ArgumentError",
    "check_int",
    "check_real",
    "abbreviate_int",
]


class SaemReproError(ValueError):
    """Base class of every error this package raises on bad input (message: one line)."""


class ModelError(SaemReproError):
    """A model array has the wrong shape, is not a probability distribution, or holds a
    non-finite or absurdly large number."""


class DiscountError(ModelError):
    """A method that needs ``gamma < 1`` was given an undiscounted model."""


class PomdpFormatError(SaemReproError):
    """A ``.pomdp`` text is malformed; the message is ``"<file>:<line>: <reason>"`` (one line).

    Parameters
    ----------
    filename : str
        The file (or ``"<string>"``) the text came from.
    line : int
        1-based line of the offending token.
    reason : str
        What is wrong; whitespace (including newlines) is collapsed to single spaces.
    """

    def __init__(self, filename: str, line: int, reason: str) -> None:
        self.filename = str(filename)
        self.line = int(line)
        self.reason = " ".join(str(reason).split())
        super().__init__(" ".join(f"{self.filename}:{self.line}: {self.reason}".splitlines()))

    def __reduce__(self):  # picklable across worker processes despite the 3-argument __init__
        return type(self), (self.filename, self.line, self.reason)


class PolicyError(SaemReproError):
    """A policy table has the wrong shape or a row is not a distribution."""


class ConfigError(SaemReproError):
    """The workflow configuration is inconsistent; the message names the key."""


class ArgumentError(SaemReproError):
    """A function or command-line argument is out of range; the message names it."""


def check_int(name: str, value, *, low: int | None = None, high: int | None = None) -> int:
    """``value`` as a Python ``int`` after checking ``low <= value <= high``.

    Parameters
    ----------
    name : str
        The argument's name, the first word of the message (``"m: ..."``).
    value : int-like
        An integral number (``bool`` is refused: ``True`` is not a sample size).
    low, high : int, optional
        Inclusive bounds; ``None`` means unbounded.

    Returns
    -------
    int

    Raises
    ------
    ArgumentError
        ``"<name>: expected an integer ..., got <value>"``.
    """
    if low is not None and high is not None:
        want = f"an integer in [{low}, {high}]"
    elif low == 1:
        want = "a positive integer"
    elif low == 0:
        want = "a non-negative integer"
    elif low is not None:
        want = f"an integer >= {low}"
    elif high is not None:
        want = f"an integer <= {high}"
    else:
        want = "an integer"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ArgumentError(f"{name}: expected {want}, got {value!r}")
    value = int(value)
    if (low is not None and value < low) or (high is not None and value > high):
        raise ArgumentError(f"{name}: expected {want}, got {abbreviate_int(value)}")
    return value


def check_real(
    name: str,
    value,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """``value`` as a finite Python ``float`` after checking it lies in the given interval.

    Parameters
    ----------
    name : str
        The argument's name, the first word of the message.
    value : real
        A real number; NaN and infinities are refused.
    low, high : float, optional
        Bounds; ``None`` means unbounded on that side.
    low_open, high_open : bool
        Exclude the bound itself (``(low, ...`` / ``..., high)``).

    Returns
    -------
    float

    Raises
    ------
    ArgumentError
        ``"<name>: expected a finite number in <interval>, got <value>"``.
    """
    interval = ""
    if low is not None or high is not None:
        left = "(" if low_open or low is None else "["
        right = ")" if high_open or high is None else "]"
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        interval = f" in {left}{lo}, {hi}{right}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ArgumentError(f"{name}: expected a finite number{interval}, got {value!r}")
    value = float(value)
    below = low is not None and (value <= low if low_open else value < low)
    above = high is not None and (value >= high if high_open else value > high)
    if below or above:
        raise ArgumentError(f"{name}: expected a finite number{interval}, got {value!r}")
    return value


def abbreviate_int(value: int) -> str:
    """An integer for a one-line message: its digits, or for more than 20 digits the first
    three and the digit count (``"123... (400 digits)"``), so a huge argument cannot flood
    the message."""
    text = str(value)
    return text if len(text) <= 20 else f"{text[:3]}... ({len(text)} digits)"
