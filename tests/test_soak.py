"""Hard-kill soak: the quick workflow killed with SIGKILL (the whole process group: Snakemake
and every job, as in a power cut) at 5 random points, each time resumed with
``snakemake --unlock`` and a re-run, ends with exactly the tables of an uninterrupted run
and no partial file anywhere.

The kill points are drawn from a seeded generator (reproducible) as progress levels: each
attempt is killed once the workflow has written a drawn number of its outputs, after a
further random delay, so that kills land in different phases (model and JIT warm-up, the
runs, aggregation, figures, Theorem 1, summary) however fast the machine is. Bounded: each
attempt stops at its kill point or after 300 s.
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import time

import pytest
import yaml
from workflow_helpers import (
    QUICK,
    REPO,
    assert_same_tables,
    copy_workflow,
    partial_files,
    result_tables,
    snakemake,
    start_quick_workflow,
)

from saem_repro.workflow_config import output_dirs, run_targets

pytestmark = pytest.mark.slow

KILLS = 5


def _outputs(workdir, config) -> list:
    results = output_dirs(config["profile"])[0]
    files = ["data/hallway.pomdp", "results/jit/compile.tsv"] + run_targets(config)
    files += [f"{results}/{name}" for name in ("curves.csv", "theorem1.csv", "summary.md")]
    return [workdir / f for f in files]


def _kill_at(workdir, outputs, level: int, delay: float) -> bool:
    """Start the workflow, SIGKILL its process group once ``level`` outputs exist (plus
    ``delay`` s). Returns whether it was killed (False: it finished first)."""
    proc = start_quick_workflow(workdir)
    deadline = time.monotonic() + 300
    try:
        while sum(p.exists() for p in outputs) < level and proc.poll() is None:
            assert time.monotonic() < deadline, "the workflow made no progress in 300 s"
            time.sleep(0.02)
        time.sleep(delay)
        killed = proc.poll() is None
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    return killed


def test_five_sigkills_then_resume_give_the_uninterrupted_tables(tmp_path, quick_workflow_run):
    config = yaml.safe_load((REPO / QUICK).read_text())
    reference, _ = quick_workflow_run  # uninterrupted, --cores 2

    workdir = copy_workflow(tmp_path / "soak")
    outputs = _outputs(workdir, config)
    rng = random.Random(20260514)
    levels = sorted(rng.sample(range(0, len(outputs) - 1), KILLS))
    killed = 0
    for level in levels:
        killed += _kill_at(workdir, outputs, level, delay=rng.uniform(0.0, 1.5))
        unlock = snakemake(workdir, "--unlock", "--configfile", QUICK, timeout=120)
        assert unlock.returncode == 0, unlock.stderr[-2000:]
    # Most kill points are reached before the workflow can finish; a kill that comes too
    # late (the run completed) still leaves a valid state, but then proves nothing.
    assert killed >= KILLS - 1, (killed, levels)
    final = snakemake(workdir, "--cores", "2", "--configfile", QUICK)
    assert final.returncode == 0, final.stderr[-4000:]

    assert_same_tables(result_tables(workdir), result_tables(reference))
    assert not partial_files(workdir), partial_files(workdir)
    again = snakemake(workdir, "--cores", "2", "--configfile", QUICK, "-n")
    assert again.returncode == 0 and "Nothing to be done" in again.stdout + again.stderr
