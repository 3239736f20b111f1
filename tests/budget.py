"""Sizes of the property tests in the two Hypothesis profiles.

``HYPOTHESIS_PROFILE=ci`` (set by ``.ci/run``) runs every property test with its full
example count; the default ``dev`` profile runs a fifth of it (at least 10), so the fast
tier stays fast on a laptop while CI keeps the full search.
"""

from __future__ import annotations

import os

HYPOTHESIS_PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "dev")


def examples(full: int) -> int:
    """Hypothesis ``max_examples`` for a test whose full (CI) count is ``full``."""
    return full if HYPOTHESIS_PROFILE == "ci" else max(10, full // 5)
