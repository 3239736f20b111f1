"""Reader and writer for Tony Cassandra's ``.pomdp`` text format.

The format (as ``pomdp-solve``'s parser, ``src/mdp/parser.y`` and ``scanner.l``, reads
it) is a sequence of whitespace-separated tokens; ``#`` starts a comment that runs to the
end of the line and line breaks carry no meaning, so numbers of a row or matrix may
continue on later lines. ``+`` and ``-`` may stand apart from their number (``- 2``).

Preamble (any order, all before ``start``/``T``/``O``/``R`` entries)::

    discount: 0.95                      # required, in [0, 1] (1: undiscounted)
    values: reward | cost               # optional, default reward; cost negates rewards
    states: 60 | <name> <name> ...      # required: a count or a list of names
    actions: ...                        # required, same forms
    observations: ...                   # same forms; absent: a fully observable MDP

The reader accepts any discount in [0, 1]; whether a method applies is checked where it
starts (infinite-horizon SAEM and the discounted evaluators need ``gamma < 1``, see
:func:`saem_repro.models.tabular.require_discounted`).

Starting distribution (optional; uniform over all states when absent)::

    start: <S probabilities> | uniform | <state>
    start include: <state> <state> ...  # uniform over the listed states
    start exclude: <state> <state> ...  # uniform over the other states

Parameters, where every ``<...>`` position accepts a name, a 0-based index or ``*``::

    T: <a> : <s> : <s'> <p>             T: <a> : <s>  <S numbers> | uniform | reset
    T: <a>  <S x S numbers> | identity | uniform
    O: <a> : <s'> : <o> <p>             O: <a> : <s'> <N numbers> | uniform
    O: <a>  <S x N numbers> | uniform | identity (only when N == S)
    R: <a> : <s> : <s'> : <o> <value>   R: <a> : <s> : <s'>  <N numbers>
    R: <a> : <s>  <S x N numbers>

``reset`` makes a T row the start distribution (so ``start`` must come before it). In an
MDP file (no ``observations:``) there are no O entries and rewards are
``R: <a> : <s> : <s'> [: *] <v>``, ``R: <a> : <s> <S numbers>`` or ``R: <a> <S x S>``.

Later entries overwrite earlier ones, as in Cassandra's parser. Names must start with a
letter and continue with letters, digits, ``_`` or ``-`` (Cassandra's lexical rule); the
format's keywords are reserved. Numbers are kept exactly as written (rows are *not*
renormalised); T and O rows and ``start`` must sum to 1 within
:data:`saem_repro.models.tabular.ROW_SUM_ATOL`.

Rewards. The file may give ``Rfull[a, s, s', o]``; the model keeps the reward per
transition, the expectation over the observation received on arrival in ``s'``::

    R[a, s, s'] = sum_o O[a, s', o] * Rfull[a, s, s', o]

Where ``Rfull[a, s, s', :]`` is constant (the common case, ``R: ... : *``) we store that
constant itself rather than the sum, so the value is exact even though canonical O rows
sum to 1 only within rounding. With ``values: cost`` every reward is negated.

Writer. :func:`format_pomdp` emits a file that :func:`parse_pomdp` reads back to the same
P, O, R, start, discount and names (numbers in ``repr`` precision, i.e. exact). Only
nonzero T/O entries are written (single entries for sparse rows, full rows otherwise,
``*`` for rows shared by all actions, ``uniform`` for such matrices and ``identity`` for
T matrices -- pomdp-solve has no ``identity`` for O), and rewards as
``R: a : s : s' : * value`` lines for nonzero values, with ``*`` wherever a reward is
constant along an axis. A fully observable MDP (``model.O is None``) is written as an MDP
file (no ``observations:``, rewards ``R: a : s : s' value``) and read back as that MDP.
Names that are not valid ``.pomdp`` identifiers (e.g. the chain's ``"1"`` to
``"5"``) cannot be declared, so the count is written instead, the original names go into a
comment, and the reader returns index names ``"0"``, ``"1"``, ...
"""

from __future__ import annotations

from saem_repro.errors import PomdpFormatError
from saem_repro.models.pomdp_format.reader import parse_pomdp, read_pomdp
from saem_repro.models.pomdp_format.writer import format_pomdp, write_pomdp

__all__ = ["PomdpFormatError", "parse_pomdp", "read_pomdp", "format_pomdp", "write_pomdp"]
