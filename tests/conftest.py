"""Shared test configuration: the two tiers, Hypothesis' profiles, where the canonical
reference models live, random models, and the one quick-workflow run.

Tiers: ``python -m pytest`` runs the fast tier (every test not marked ``slow``);
``python -m pytest -m slow`` runs the full tier's tests (workflow runs, kill/resume,
determinism across cores, SLURM, soak, notebooks, benchmarks, the wheel, many-seed
statistics). CI runs both. Notebooks (``notebooks/*.ipynb``, executed by nbmake) are
marked ``slow`` here.

Hypothesis: the ``dev`` profile (the default) runs a fraction of each property test's
examples (:func:`budget.examples`); ``HYPOTHESIS_PROFILE=ci`` runs them all.

The reference ``.pomdp`` files are not part of the repository; they sit in
``../shared/data`` next to the checkout (and always in CI). Point ``SAEM_REPRO_SHARED_DATA``
at another folder holding them to run the comparisons elsewhere; tests that need a file
skip with the path they looked for when it is absent.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from budget import HYPOTHESIS_PROFILE
from hypothesis import HealthCheck, settings

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("SAEM_REPRO_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))


settings.register_profile(
    "ci", deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile(
    "dev", deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(HYPOTHESIS_PROFILE)


def pytest_collection_modifyitems(config, items):
    """Executed notebooks belong to the full tier; the tests that read the one quick-workflow
    run share one xdist worker (``--dist loadgroup``), so it runs once."""
    for item in items:
        if item.path.suffix == ".ipynb":
            item.add_marker(pytest.mark.slow)
        if "quick_workflow_run" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("quick_workflow"))


#: Kernel families compiled side by side before a whole-suite run (``saem-repro warm-jit
#: --kinds``): two processes of about equal compile time on a cold cache.
WARM_UP_GROUPS = ("saem,baselines", "fsc,perseus")


@pytest.hookimpl(tryfirst=True)
def pytest_sessionstart(session):
    """Before a run of the whole suite (no paths given), fill Numba's on-disk cache with
    every kernel family, the families compiled in parallel processes, before the xdist
    workers start: a cold cache costs about 215 CPU-seconds of compilation, and workers
    that each met it on their own would compile the same kernels twice. A warm cache makes
    this a few seconds. ``SAEM_REPRO_WARM_UP=0`` skips it, ``=1`` forces it."""
    import subprocess
    import sys
    import time

    config = session.config
    if hasattr(config, "workerinput") or config.option.collectonly:
        return
    wanted = os.environ.get("SAEM_REPRO_WARM_UP")
    whole_suite = config.args_source == pytest.Config.ArgsSource.TESTPATHS
    if wanted == "0" or (wanted != "1" and not whole_suite):
        return
    t0 = time.perf_counter()
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "saem_repro", "warm-jit", "--kinds", kinds],
            cwd=REPO_ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for kinds in WARM_UP_GROUPS
    ]
    failed = [kinds for kinds, proc in zip(WARM_UP_GROUPS, procs) if proc.wait() != 0]
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        note = f"; failed for {failed} (the tests compile what they need)" if failed else ""
        reporter.write_line(
            f"Numba cache warmed ({', '.join(WARM_UP_GROUPS)}) in {time.perf_counter() - t0:.0f} s{note}"
        )


def shared_file(name: str) -> Path:
    """``SHARED_DATA / name``, or skip the calling test with the reason."""
    path = SHARED_DATA / name
    if not path.is_file():
        pytest.skip(
            f"reference file {path} is absent (it lives in ../shared/data next to the "
            "checkout, or where SAEM_REPRO_SHARED_DATA points)"
        )
    return path


# -- random models for property tests ----------------------------------------------------


def _sparse_rows(rng, shape, n_support):
    """Random distributions over the last axis with ``n_support`` nonzero entries per row."""
    out = np.zeros(shape)
    for row in out.reshape(-1, shape[-1]):
        idx = rng.choice(shape[-1], size=min(n_support, shape[-1]), replace=False)
        row[idx] = rng.dirichlet(np.ones(idx.size))
    return out


def random_model(
    seed, S=4, A=2, n_obs=None, gamma=0.9, action_dependent_O=True, r_range=(-1.0, 3.0), p_support=None
):
    """A random MDP (or POMDP with ``n_obs`` observations) with sparse rows and rewards
    drawn from ``r_range`` (a range outside [0, 1] makes the reward scaling a genuine
    affine map)."""
    from saem_repro.models.tabular import TabularModel

    rng = np.random.default_rng(seed)
    P = _sparse_rows(rng, (A, S, S), n_support=p_support or max(2, S // 2))
    R = rng.uniform(*r_range, size=(A, S, S))
    start = rng.dirichlet(np.ones(S))
    O = None
    if n_obs is not None:
        if action_dependent_O:
            O = _sparse_rows(rng, (A, S, n_obs), n_support=2)
        else:
            O = np.broadcast_to(_sparse_rows(rng, (1, S, n_obs), n_support=2), (A, S, n_obs))
    return TabularModel(P=P, R=R, start=start, discount=gamma, O=O, name=f"random{seed}")


def random_policy(model, seed):
    """A random stochastic policy, one Dirichlet(1) row per policy input."""
    return np.random.default_rng(seed).dirichlet(np.ones(model.n_actions), size=model.n_policy_inputs)


# -- the quick workflow, run once per test session ------------------------------------------


@pytest.fixture(scope="session")
def quick_workflow_run(tmp_path_factory):
    """``snakemake --cores 2 --configfile config/test/quick.yaml`` in a temporary copy of the
    workflow holding the committed default figures, run once for the session and shared
    (read-only) by every test that reads its outputs (workflow, determinism, soak, SLURM).
    Returns ``(workdir, wall seconds)``."""
    import shutil
    import time

    from workflow_helpers import QUICK, REPO, copy_workflow, snakemake

    workdir = copy_workflow(tmp_path_factory.mktemp("quick"))
    shutil.copytree(REPO / "figures", workdir / "figures")
    t0 = time.perf_counter()
    proc = snakemake(workdir, "--cores", "2", "--configfile", QUICK)
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-4000:]
    return workdir, elapsed
