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

import os
import re
from pathlib import Path

import numpy as np

from saem_repro.errors import ModelError, PomdpFormatError
from saem_repro.io import atomic_path
from saem_repro.models.tabular import ROW_SUM_ATOL, TabularModel

__all__ = ["PomdpFormatError", "parse_pomdp", "read_pomdp", "format_pomdp", "write_pomdp"]

_PREAMBLE = ("discount", "values", "states", "actions", "observations")
_BODY = ("start", "T", "O", "R")
_KEYWORDS = frozenset(_PREAMBLE + _BODY)
_RESERVED = _KEYWORDS | {"uniform", "identity", "reset", "include", "exclude", "reward", "cost"}
_NUM_RE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")
_UNSIGNED_RE = re.compile(r"(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")
_INT_RE = re.compile(r"\d+\Z")
_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_\-]*\Z")
_KINDS = ("state", "action", "observation")
_MAX_LISTED = 8


def _tokenize(text: str) -> tuple[list[str], list[int]]:
    """Tokens (``:`` is always a token of its own) and the 1-based line of each."""
    toks: list[str] = []
    lines: list[int] = []
    # Only "\n" ends a line (as for editors and the byte count in read_pomdp); a "\r" of
    # CRLF files is whitespace to split().
    for lineno, raw in enumerate(text.split("\n"), start=1):
        words = raw.split("#", 1)[0].replace(":", " : ").split()
        toks.extend(words)
        lines.extend([lineno] * len(words))
    # pomdp-solve's lexer makes "+" and "-" tokens of their own and its grammar puts an
    # optional sign before a number, so "- 0.5" (even across a line break) is -0.5.
    if "-" in toks or "+" in toks:
        merged_t: list[str] = []
        merged_l: list[int] = []
        i = 0
        while i < len(toks):
            tok = toks[i]
            if tok in ("-", "+") and i + 1 < len(toks) and _UNSIGNED_RE.match(toks[i + 1]):
                merged_t.append(tok + toks[i + 1])
                merged_l.append(lines[i])
                i += 2
                continue
            merged_t.append(tok)
            merged_l.append(lines[i])
            i += 1
        toks, lines = merged_t, merged_l
    return toks, lines


def _describe(tok: str | None) -> str:
    return "end of file" if tok is None else repr(tok)


class _Parser:
    """Recursive-descent parser over the token list; keeps the line of every token."""

    def __init__(self, text: str, filename: str) -> None:
        self.filename = filename
        self.toks, self.lines = _tokenize(text)
        self.pos = 0
        self.eof_line = max(1, text.count("\n") + (0 if text.endswith("\n") else 1))
        self.seen: dict[str, int] = {}  # preamble keyword -> line
        self.discount: float | None = None
        self.cost = False
        self.names: dict[str, list[str] | None] = {}
        self.sizes: dict[str, int] = {}
        self.lookup: dict[str, dict[str, int]] = {}
        self.body = False
        self.start: np.ndarray | None = None
        self.start_line = -1  # token position just after a one-state 'start:' entry
        self.reset_line = 0  # line of the first 'reset' row (it copies the start distribution)

    # -- token helpers -------------------------------------------------------------------
    def error(self, line: int, reason: str) -> PomdpFormatError:
        return PomdpFormatError(self.filename, line, reason)

    def peek(self) -> str | None:
        return self.toks[self.pos] if self.pos < len(self.toks) else None

    def line(self) -> int:
        return self.lines[self.pos] if self.pos < len(self.toks) else self.eof_line

    def expect_colon(self, after: str) -> None:
        tok = self.peek()
        if tok != ":":
            raise self.error(self.line(), f"expected ':' after {after}, got {_describe(tok)}")
        self.pos += 1

    def numbers(self, what: str) -> tuple[list[float], list[int]]:
        """Consume consecutive numbers; the entry must end there (next token a keyword)."""
        start = self.pos
        toks = self.toks
        n = len(toks)
        match = _NUM_RE.match
        while self.pos < n and match(toks[self.pos]):
            self.pos += 1
        words = toks[start : self.pos]
        tok = self.peek()
        if tok is not None and tok not in _KEYWORDS:
            raise self.error(self.line(), f"expected a number ({what}), got {tok!r}")
        values = [float(w) for w in words]
        for v, w, ln in zip(values, words, self.lines[start : self.pos]):
            if not np.isfinite(v):
                raise self.error(ln, f"number {w!r} is out of range ({what})")
        return values, self.lines[start : self.pos]

    def check_probabilities(self, values: list[float], lines: list[int], what: str) -> None:
        for v, ln in zip(values, lines):
            if not 0.0 <= v <= 1.0:
                raise self.error(ln, f"probability {v!r} is outside [0, 1] ({what})")

    def spec(self, kind: str, wildcard: bool = True):
        """One name, index or ``*`` of the given kind: an ``int`` or ``slice(None)``."""
        tok = self.peek()
        line = self.line()
        if tok == "*":
            if not wildcard:
                raise self.error(line, f"'*' is not allowed here (expected a {kind} name or index)")
            self.pos += 1
            return slice(None)
        if tok is None or tok in _KEYWORDS or tok == ":":
            star = ", '*'" if wildcard else ""
            raise self.error(line, f"expected {kind} name, index{star}, got {_describe(tok)}")
        self.pos += 1
        n = self.sizes[kind]
        if _INT_RE.match(tok):
            idx = int(tok)
            if idx >= n:
                raise self.error(
                    line, f"{kind} index {idx} is out of range (there are {n} {kind}s, 0..{n - 1})"
                )
            return idx
        idx = self.lookup[kind].get(tok)
        if idx is None:
            known = self.names[kind]
            if known is None:
                hint = f"{kind}s were declared by count; use an index 0..{n - 1}"
            else:
                listed = ", ".join(known[:_MAX_LISTED]) + (", ..." if n > _MAX_LISTED else "")
                hint = f"known {kind}s: {listed}"
            raise self.error(line, f"unknown {kind} {tok!r} ({hint})")
        return idx

    # -- driver --------------------------------------------------------------------------
    def parse(self) -> dict:
        if self.toks and self.toks[0].startswith("<"):
            raise self.error(
                self.lines[0],
                f"starts with {self.toks[0]!r}: this looks like an XML (POMDPX) file, "
                "not Cassandra's .pomdp text format",
            )
        while self.pos < len(self.toks):
            tok = self.toks[self.pos]
            line = self.lines[self.pos]
            if tok in _PREAMBLE:
                if self.body:
                    raise self.error(
                        line, f"'{tok}:' belongs to the preamble, which must precede all start/T/O/R entries"
                    )
                if tok in self.seen:
                    raise self.error(line, f"duplicate '{tok}:' (first given on line {self.seen[tok]})")
                self.seen[tok] = line
                self.pos += 1
                self.expect_colon(f"'{tok}'")
                getattr(self, f"_p_{tok}")(line)
            elif tok in _BODY:
                if not self.body:
                    self._begin_body(line, f"'{tok}'")
                self.pos += 1
                {"start": self._start, "T": self._T, "O": self._O, "R": self._R}[tok](line)
            elif _NUM_RE.match(tok):
                raise self.error(
                    line,
                    f"unexpected number {tok!r}: expected a keyword "
                    "(too many numbers in the previous entry?)",
                )
            elif self.start_line == self.pos and tok in self.lookup.get("state", {}):
                raise self.error(
                    line,
                    f"'start:' takes one state, got a second one {tok!r} "
                    "(use 'start include: <state> <state> ...' for a uniform start over several)",
                )
            else:
                raise self.error(
                    line,
                    f"unknown keyword {tok!r} (expected one of "
                    f"{', '.join(k + ':' for k in _PREAMBLE + _BODY)})",
                )
        if not self.body:
            self._begin_body(self.eof_line, "the end of the file")
        return self._finish()

    # -- preamble ------------------------------------------------------------------------
    def _p_discount(self, line: int) -> None:
        values, _ = self.numbers("the discount factor")
        if len(values) != 1:
            raise self.error(line, f"'discount:' expects one number, got {len(values)}")
        if not 0.0 <= values[0] <= 1.0:
            raise self.error(line, f"discount {values[0]!r} is not in [0, 1]")
        self.discount = values[0]

    def _p_values(self, line: int) -> None:
        tok = self.peek()
        if tok not in ("reward", "cost"):
            raise self.error(self.line(), f"'values:' expects 'reward' or 'cost', got {_describe(tok)}")
        self.cost = tok == "cost"
        self.pos += 1

    def _declare(self, kind: str, line: int) -> None:
        tok = self.peek()
        if tok is not None and _INT_RE.match(tok):
            self.pos += 1
            n = int(tok)
            if n < 1:
                raise self.error(line, f"'{kind}s:' count must be at least 1, got {n}")
            if self.peek() is not None and self.peek() not in _KEYWORDS:
                raise self.error(
                    self.line(),
                    f"'{kind}s:' expects a count or a list of names, got {self.peek()!r} after the count {n}",
                )
            self.names[kind], self.sizes[kind], self.lookup[kind] = None, n, {}
            return
        names: list[str] = []
        first_line: dict[str, int] = {}
        while self.peek() is not None and self.peek() not in _KEYWORDS:
            tok, ln = self.toks[self.pos], self.lines[self.pos]
            if tok in _RESERVED:
                raise self.error(ln, f"{kind} name {tok!r} is a reserved word")
            if not _NAME_RE.match(tok):
                raise self.error(
                    ln,
                    f"invalid {kind} name {tok!r} (a count, or names starting with a "
                    "letter followed by letters, digits, '_' or '-', expected)",
                )
            if tok in first_line:
                raise self.error(ln, f"duplicate {kind} name {tok!r} (also on line {first_line[tok]})")
            first_line[tok] = ln
            names.append(tok)
            self.pos += 1
        if not names:
            raise self.error(
                line, f"'{kind}s:' expects a count or a list of names, got {_describe(self.peek())}"
            )
        self.names[kind], self.sizes[kind] = names, len(names)
        self.lookup[kind] = {nm: i for i, nm in enumerate(names)}

    def _p_states(self, line: int) -> None:
        self._declare("state", line)

    def _p_actions(self, line: int) -> None:
        self._declare("action", line)

    def _p_observations(self, line: int) -> None:
        self._declare("observation", line)

    def _begin_body(self, line: int, where: str) -> None:
        missing = [k for k in ("discount", "states", "actions") if k not in self.seen]
        if missing:
            raise self.error(
                line, f"preamble incomplete at {where}: missing {', '.join(repr(k + ':') for k in missing)}"
            )
        self.body = True
        # As in pomdp-solve, a file without 'observations:' is a fully observable MDP.
        self.mdp = "observations" not in self.seen
        if self.mdp:
            self.sizes["observation"], self.names["observation"] = 1, None
            self.lookup["observation"] = {}
        A, S, N = self.sizes["action"], self.sizes["state"], self.sizes["observation"]
        self.P = np.zeros((A, S, S))
        self.O = np.zeros((A, S, N))
        self.P_line = np.zeros((A, S), dtype=np.int64)  # 0: row never specified
        self.O_line = np.zeros((A, S), dtype=np.int64)
        self.R3: np.ndarray | None = np.zeros((A, S, S))
        self.R4: np.ndarray | None = None  # allocated only when a reward depends on o

    # -- start ---------------------------------------------------------------------------
    def _start(self, line: int) -> None:
        if self.reset_line:
            raise self.error(
                line,
                f"'start:' after a 'reset' row (line {self.reset_line}), which copied the "
                "start distribution; give 'start:' first",
            )
        S = self.sizes["state"]
        tok = self.peek()
        if tok in ("include", "exclude"):
            self.pos += 1
            self.expect_colon(f"'start {tok}'")
            chosen: set[int] = set()
            while self.peek() is not None and self.peek() not in _KEYWORDS:
                chosen.add(self.spec("state", wildcard=False))
            if not chosen:
                raise self.error(line, f"'start {tok}:' expects a list of states")
            idx = sorted(chosen) if tok == "include" else [s for s in range(S) if s not in chosen]
            if not idx:
                raise self.error(line, "'start exclude:' excludes every state")
            start = np.zeros(S)
            start[idx] = 1.0 / len(idx)
            self.start = start
            return
        self.expect_colon("'start'")
        tok = self.peek()
        if tok == "uniform":
            self.pos += 1
            self.start = np.full(S, 1.0 / S)
            return
        if tok is not None and not _NUM_RE.match(tok) and tok not in _KEYWORDS:
            s = self.spec("state", wildcard=False)
            self.start = np.zeros(S)
            self.start[s] = 1.0
            self.start_line = self.pos
            return
        if (
            S > 1
            and tok is not None
            and _INT_RE.match(tok)
            and (self.pos + 1 >= len(self.toks) or not _NUM_RE.match(self.toks[self.pos + 1]))
        ):
            s = self.spec("state", wildcard=False)
            self.start = np.zeros(S)
            self.start[s] = 1.0
            return
        values, lines = self.numbers("start probability")
        if len(values) != S:
            raise self.error(
                line,
                f"'start:' expects {S} probabilities (one per state), a state or "
                f"'uniform', got {len(values)} numbers",
            )
        self.check_probabilities(values, lines, "start")
        total = float(np.sum(values))
        if abs(total - 1.0) > ROW_SUM_ATOL:
            raise self.error(
                line, f"start probabilities sum to {total:.10g}, not 1 (tolerance {ROW_SUM_ATOL:g})"
            )
        self.start = np.array(values)

    # -- T and O -------------------------------------------------------------------------
    def _matrix(
        self,
        line: int,
        rows: int,
        cols: int,
        what: str,
        allow_identity: bool,
        probabilities: bool,
        allow_reset: bool = False,
    ) -> np.ndarray:
        """A row (``rows == 1``) or matrix of numbers, or ``uniform`` / ``identity`` /
        ``reset`` (a T row equal to the start distribution, as in pomdp-solve)."""
        tok = self.peek()
        if tok == "uniform":
            self.pos += 1
            return np.full((rows, cols), 1.0 / cols)
        if tok == "reset":
            if not allow_reset:
                raise self.error(
                    self.line(), f"'reset' is only allowed for a T row (T: <a> : <s> reset), not in {what}"
                )
            self.pos += 1
            self.reset_line = self.reset_line or line
            S = self.sizes["state"]
            return np.array(self.start if self.start is not None else np.full(S, 1.0 / S))[None, :]
        if tok == "identity":
            if not allow_identity:
                raise self.error(self.line(), f"'identity' is not allowed here ({what} is {rows} x {cols})")
            self.pos += 1
            return np.eye(rows)
        values, lines = self.numbers(what)
        if len(values) != rows * cols:
            shape = f"{rows} x {cols} matrix" if rows > 1 else f"row of {cols}"
            raise self.error(line, f"{what}: expected {rows * cols} numbers ({shape}), got {len(values)}")
        if probabilities:
            self.check_probabilities(values, lines, what)
        return np.array(values).reshape(rows, cols)

    def _stochastic(self, line: int, tag: str, arr: np.ndarray, row_line: np.ndarray, kind2: str) -> None:
        """``T``/``O`` entry: ``arr[a, s, k]`` with ``k`` of kind ``kind2``."""
        S, K = arr.shape[1], arr.shape[2]
        a = self.spec("action")
        if self.peek() != ":":
            arr[a] = self._matrix(line, S, K, f"{tag}: matrix", allow_identity=K == S, probabilities=True)
            row_line[a] = line
            return
        self.pos += 1
        s = self.spec("state")
        if self.peek() != ":":
            arr[a, s] = self._matrix(
                line, 1, K, f"{tag}: row", allow_identity=False, probabilities=True, allow_reset=tag == "T"
            )[0]
            row_line[a, s] = line
            return
        self.pos += 1
        k = self.spec(kind2)
        values, lines = self.numbers(f"{tag}: probability")
        if len(values) != 1:
            raise self.error(line, f"{tag}: single entry expects one probability, got {len(values)} numbers")
        self.check_probabilities(values, lines, f"{tag}: entry")
        arr[a, s, k] = values[0]
        row_line[a, s] = line

    def _T(self, line: int) -> None:
        self.expect_colon("'T'")
        self._stochastic(line, "T", self.P, self.P_line, "state")

    def _O(self, line: int) -> None:
        if self.mdp:
            raise self.error(
                line,
                "'O:' entry in a file without 'observations:' (a fully observable MDP); declare observations",
            )
        self.expect_colon("'O'")
        self._stochastic(line, "O", self.O, self.O_line, "observation")

    # -- R -------------------------------------------------------------------------------
    def _full_rewards(self) -> np.ndarray:
        if self.R4 is None:
            self.R4 = np.repeat(self.R3[..., None], self.sizes["observation"], axis=-1)
            self.R3 = None
        return self.R4

    def _R(self, line: int) -> None:
        S, N = self.sizes["state"], self.sizes["observation"]
        self.expect_colon("'R'")
        a = self.spec("action")
        if self.mdp:
            self._R_mdp(line, a)
            return
        self.expect_colon("the action of an R entry")
        s = self.spec("state")
        if self.peek() != ":":
            self._full_rewards()[a, s] = self._matrix(
                line,
                S,
                N,
                "R: matrix over (end state, observation)",
                allow_identity=False,
                probabilities=False,
            )
            return
        self.pos += 1
        s2 = self.spec("state")
        if self.peek() != ":":
            self._full_rewards()[a, s, s2] = self._matrix(
                line, 1, N, "R: row over observations", allow_identity=False, probabilities=False
            )[0]
            return
        self.pos += 1
        o = self.spec("observation")
        values, _ = self.numbers("R: value")
        if len(values) != 1:
            raise self.error(line, f"R: single entry expects one value, got {len(values)} numbers")
        if self.R4 is None and isinstance(o, slice):
            self.R3[a, s, s2] = values[0]
        else:
            self._full_rewards()[a, s, s2, o] = values[0]

    def _R_mdp(self, line: int, a) -> None:
        """MDP rewards, pomdp-solve's forms: ``R: a <S x S>``, ``R: a : s <S>``,
        ``R: a : s : s' v`` and ``R: a : s : s' : * v``."""
        S = self.sizes["state"]
        what = "R: matrix over (state, end state) of an MDP"
        if self.peek() != ":":
            self.R3[a] = self._matrix(line, S, S, what, allow_identity=False, probabilities=False)
            return
        self.pos += 1
        s = self.spec("state")
        if self.peek() != ":":
            self.R3[a, s] = self._matrix(
                line, 1, S, "R: row over end states of an MDP", allow_identity=False, probabilities=False
            )[0]
            return
        self.pos += 1
        s2 = self.spec("state")
        if self.peek() == ":":
            self.pos += 1
            if self.peek() != "*":
                raise self.error(
                    self.line(),
                    f"R: an MDP has no observations, so the observation must be '*', got {_describe(self.peek())}",
                )
            self.pos += 1
        values, _ = self.numbers("R: value")
        if len(values) != 1:
            raise self.error(line, f"R: single entry expects one value, got {len(values)} numbers")
        self.R3[a, s, s2] = values[0]

    # -- result --------------------------------------------------------------------------
    def _check_rows(self, tag: str, arr: np.ndarray, row_line: np.ndarray, kind: str) -> None:
        sums = arr.sum(axis=-1)
        bad = np.argwhere(np.abs(sums - 1.0) > ROW_SUM_ATOL)
        if not bad.size:
            return
        a, s = (int(i) for i in bad[0])
        act = self.names["action"][a] if self.names["action"] else str(a)
        st = self.names["state"][s] if self.names["state"] else str(s)
        where = f"{tag} row for action {act!r}, {kind} {st!r}"
        if row_line[a, s] == 0:
            raise self.error(
                self.eof_line, f"{where} was never specified (it sums to {sums[a, s]:.10g}, not 1)"
            )
        raise self.error(
            int(row_line[a, s]),
            f"{where} sums to {sums[a, s]:.10g}, not 1 "
            f"(tolerance {ROW_SUM_ATOL:g}); this is the last entry touching it",
        )

    def _finish(self) -> dict:
        self._check_rows("T", self.P, self.P_line, "state")
        if not self.mdp:
            self._check_rows("O", self.O, self.O_line, "end state")
        if self.R4 is None:
            R = self.R3
        else:
            expected = np.einsum("ato,asto->ast", self.O, self.R4)
            constant = np.all(self.R4 == self.R4[..., :1], axis=-1)
            R = np.where(constant, self.R4[..., 0], expected)
        if self.cost:
            R = -R + 0.0  # "+ 0.0" turns the -0.0 of unrewarded transitions into 0.0
        S = self.sizes["state"]
        return dict(
            P=self.P,
            R=R,
            O=None if self.mdp else self.O,
            discount=self.discount,
            start=self.start if self.start is not None else np.full(S, 1.0 / S),
            state_names=self.names["state"],
            action_names=self.names["action"],
            observation_names=None if self.mdp else self.names["observation"],
        )


def parse_pomdp(text: str, filename: str = "<string>") -> TabularModel:
    """Parse ``.pomdp`` text into a :class:`TabularModel` (see the module docstring).

    ``filename`` is used in error messages and, unless it looks like ``<string>``, its stem
    becomes ``model.name``. Every problem raises :class:`PomdpFormatError`.
    """
    parser = _Parser(text, str(filename))
    try:
        fields = parser.parse()
    except PomdpFormatError:
        raise
    except (IndexError, KeyError, ValueError, TypeError) as exc:  # defensive: never leak these
        raise parser.error(parser.line(), f"cannot parse here ({type(exc).__name__}: {exc})") from exc
    name = "model" if str(filename).startswith("<") else Path(str(filename)).stem
    try:
        return TabularModel(name=name, **fields)
    except ModelError as exc:
        raise parser.error(parser.eof_line, str(exc)) from exc


def read_pomdp(path: str | os.PathLike) -> TabularModel:
    """Read a ``.pomdp`` file; ``model.name`` is the file stem."""
    path = Path(path)
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise PomdpFormatError(str(path), line, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from exc
    return parse_pomdp(text, str(path))


# -- writer --------------------------------------------------------------------------------
def _num(x: float) -> str:
    """Shortest text that reads back as exactly ``x``, with the digit-dot-digit mantissa
    Cassandra's lexer wants (``1e-05`` -> ``1.0e-05``)."""
    x = float(x)
    if x == 0.0:
        return "0"
    s = repr(x)
    mant, e, exp = s.partition("e")
    if e and "." not in mant:
        s = f"{mant}.0e{exp}"
    return s


def _declaration(names: tuple[str, ...]) -> tuple[str, list[str], bool]:
    """(text after ``kind:``, how entries refer to each item, whether names were lost)."""
    n = len(names)
    indices = [str(i) for i in range(n)]
    if list(names) == indices:
        return str(n), indices, False
    if all(_NAME_RE.match(nm) and nm not in _RESERVED for nm in names):
        return " ".join(names), list(names), False
    return str(n), indices, True


def _row_lines(head: str, row: np.ndarray, refs: list[str]) -> list[str]:
    """Sparse rows as single entries (one line each), dense rows as a full row."""
    nz = np.flatnonzero(row)
    if len(nz) <= max(4, len(row) // 4):
        return [f"{head} : {refs[k]} {_num(row[k])}" for k in nz]
    return [head, " ".join(_num(v) for v in row)]


def _stochastic_lines(
    tag: str, M: np.ndarray, a_ref: list[str], s_ref: list[str], k_ref: list[str]
) -> list[str]:
    A, S, K = M.shape
    special: list[str | None] = []
    for a in range(A):
        # pomdp-solve's grammar has 'identity' for T matrices only (O takes uniform or numbers).
        if tag == "T" and np.array_equal(M[a], np.eye(S)):
            special.append("identity")
        elif np.all(M[a] == 1.0 / K):
            special.append("uniform")
        else:
            special.append(None)
    if special[0] is not None and all(sp == special[0] for sp in special):
        return [f"{tag}: *", special[0]]
    out: list[str] = []
    for a in range(A):
        if special[a] is not None:
            out += [f"{tag}: {a_ref[a]}", special[a]]
    rest = [a for a in range(A) if special[a] is None]
    for s in range(S):
        if len(rest) == A and A > 1 and np.all(M[:, s, :] == M[0, s, :]):
            out += _row_lines(f"{tag}: * : {s_ref[s]}", M[0, s], k_ref)
        else:
            for a in rest:
                out += _row_lines(f"{tag}: {a_ref[a]} : {s_ref[s]}", M[a, s], k_ref)
    return out


#: Wildcard patterns over (a, s, s') for reward lines, most general first.
_REWARD_PATTERNS = (
    (True, True, True),
    (False, True, True),
    (True, False, True),
    (True, True, False),
    (False, False, True),
    (False, True, False),
    (True, False, False),
    (False, False, False),
)


def _reward_lines(
    R: np.ndarray, refs: tuple[list[str], list[str], list[str]], mdp: bool = False
) -> list[str]:
    """Non-overlapping ``R: a : s : s' : * v`` lines covering every nonzero reward; an
    axis becomes ``*`` when the reward is constant along it (greedy, general first).
    For an MDP the observation field is left out (``R: a : s : s' v``), the form
    pomdp-solve reads for MDPs."""
    obs = "" if mdp else " : *"
    covered = np.zeros(R.shape, dtype=bool)
    out: list[str] = []
    for wild in _REWARD_PATTERNS:
        axes = tuple(i for i, w in enumerate(wild) if w)
        hi = R.max(axis=axes, keepdims=True) if axes else R
        lo = R.min(axis=axes, keepdims=True) if axes else R
        cov = covered.any(axis=axes, keepdims=True) if axes else covered
        for idx in np.argwhere((hi == lo) & ~cov & (hi != 0)):
            fields = ["*" if wild[i] else refs[i][idx[i]] for i in range(3)]
            out.append(f"R: {fields[0]} : {fields[1]} : {fields[2]}{obs} {_num(hi[tuple(idx)])}")
            covered[tuple(slice(None) if wild[i] else idx[i] for i in range(3))] = True
    return out


def _start_line(start: np.ndarray, s_ref: list[str]) -> str:
    S = len(start)
    if np.all(start == 1.0 / S):
        return "start: uniform"
    nz = np.flatnonzero(start)
    if len(nz) == 1 and start[nz[0]] == 1.0:
        return f"start: {s_ref[nz[0]]}"
    if np.all(start[nz] == 1.0 / len(nz)):
        zero = np.flatnonzero(start == 0)
        if len(zero) < len(nz):
            return "start exclude: " + " ".join(s_ref[s] for s in zero)
        return "start include: " + " ".join(s_ref[s] for s in nz)
    return "start: " + " ".join(_num(v) for v in start)


def format_pomdp(model: TabularModel) -> str:
    """The ``.pomdp`` text of ``model`` (see the module docstring for the layout)."""
    A, S = model.n_actions, model.n_states
    mdp = model.O is None
    kinds = [("states", model.state_names), ("actions", model.action_names)]
    if mdp:
        what = "a fully observable MDP (no observations)"
    else:
        what = f"{model.n_observations} observations"
        kinds.append(("observations", model.observation_names))
    header = [
        f"# {model.name}: {S} states, {A} actions, {what}",
        "# written by saem_repro.models.pomdp_format (saem-repro)",
    ]
    decls = {}
    for kind, names in kinds:
        decls[kind] = _declaration(names)
        if decls[kind][2]:
            header.append(f"# {kind} (names are not .pomdp identifiers, indices used): {' '.join(names)}")
    s_ref, a_ref = decls["states"][1], decls["actions"][1]
    lines = header + [
        "",
        f"discount: {_num(model.discount)}",
        "values: reward",
        f"states: {decls['states'][0]}",
        f"actions: {decls['actions'][0]}",
    ]
    if not mdp:
        lines.append(f"observations: {decls['observations'][0]}")
    lines += [
        "",
        _start_line(model.start, s_ref),
        "",
        "# T: action : state : next-state probability",
        *_stochastic_lines("T", model.P, a_ref, s_ref, s_ref),
    ]
    if not mdp:
        lines += [
            "",
            "# O: action : next-state : observation probability",
            *_stochastic_lines("O", model.O, a_ref, s_ref, decls["observations"][1]),
        ]
    lines += [
        "",
        "# R: action : state : next-state"
        + ("" if mdp else " : observation")
        + " reward (zero unless listed)",
        *_reward_lines(model.R, (a_ref, s_ref, s_ref), mdp=mdp),
    ]
    return "\n".join(lines) + "\n"


def write_pomdp(model: TabularModel, path: str | os.PathLike) -> None:
    """Write ``model`` to ``path`` in ``.pomdp`` format, atomically."""
    text = format_pomdp(model)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
