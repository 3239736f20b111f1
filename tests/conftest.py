"""Shared test configuration: where the canonical reference models live.

The reference ``.pomdp`` files are not part of the repository; they sit in
``../shared/data`` next to the checkout (and always in CI). Point ``SAEM_REPRO_SHARED_DATA``
at another folder holding them to run the comparisons elsewhere; tests that need a file
skip with the path they looked for when it is absent.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("SAEM_REPRO_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))


def shared_file(name: str) -> Path:
    """``SHARED_DATA / name``, or skip the calling test with the reason."""
    path = SHARED_DATA / name
    if not path.is_file():
        pytest.skip(f"reference file {path} is absent (it lives in ../shared/data next to the "
                    "checkout, or where SAEM_REPRO_SHARED_DATA points)")
    return path
