"""Results are a pure function of (configuration, seed): the quick configuration run with
``--cores 1`` and one Numba thread everywhere, and with ``--cores 2`` and two Numba threads
everywhere (``NUMBA_NUM_THREADS=2`` for the in-process scripts, ``--set-threads run=2``
for the runs, whose rule sets ``NUMBA_NUM_THREADS={threads}``), gives byte-identical result
tables (wall-time columns aside, see tests/workflow_helpers.py), the same summary report
and the same stable provenance as the session's ``--cores 2`` run with one thread. The quick Hallway runs at m = 1000 take the threaded kernel path (more than
20 000 expected steps per call), so the two-thread run really splits the work.
"""

from __future__ import annotations

import os

import pytest
from workflow_helpers import (
    QUICK,
    assert_same_tables,
    copy_workflow,
    partial_files,
    result_tables,
    snakemake,
    stable_sidecars,
)

pytestmark = pytest.mark.slow


def _run(workdir, cores: int, threads: int):
    copy_workflow(workdir)
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    proc = snakemake(
        workdir,
        "--cores",
        str(cores),
        "-p",
        "--set-threads",
        f"run={threads}",
        "--configfile",
        QUICK,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    # The run jobs really got the thread count (their shell line sets NUMBA_NUM_THREADS).
    shown = proc.stdout + proc.stderr
    assert shown.count(f"NUMBA_NUM_THREADS={threads} ") >= 8, shown[-3000:]
    return workdir


def test_quick_results_identical_for_1_and_2_cores_and_threads(tmp_path, quick_workflow_run):
    reference, _ = quick_workflow_run  # --cores 2, one Numba thread per run
    want = result_tables(reference)
    assert len(want) >= 36, sorted(want)
    one = _run(tmp_path / "c1t1", cores=1, threads=1)
    assert_same_tables(result_tables(one), want)
    two = _run(tmp_path / "c2t2", cores=2, threads=2)
    assert_same_tables(result_tables(two), want)
    assert not partial_files(one) and not partial_files(two)
    # The same provenance too (thread counts are not part of the configuration).
    side = stable_sidecars(reference)
    assert len(side) == len(want)
    assert stable_sidecars(one) == side
    assert stable_sidecars(two) == side
