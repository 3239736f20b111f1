"""The ``start:``, ``start include:`` and ``start exclude:`` entries."""

from __future__ import annotations

import numpy as np

from saem_repro.models.pomdp_format.tokens import _INT_RE, _KEYWORDS, _NUM_RE
from saem_repro.models.tabular import ROW_SUM_ATOL


class _Start:
    """Mixin of :class:`~.parser._Parser`: the starting distribution."""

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
