"""Numba warm-up: compile, or load from the on-disk cache, every kernel the workflow uses.

Tooling above all layers (it touches models, sampling and evaluation), run once by the
workflow's ``warm_jit`` rule and by ``saem-repro warm-jit``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from saem_repro.sampling import kernels
from saem_repro.sampling.sampler import SaemSampler


# --------------------------------------------------------------------------------------
# JIT warm-up
# --------------------------------------------------------------------------------------
def _package_dispatchers() -> list:
    """Every Numba dispatcher defined at module level in an imported ``saem_repro`` module."""
    from numba.core.dispatcher import Dispatcher

    found = {}
    for name, module in list(sys.modules.items()):
        if module is not None and (name == "saem_repro" or name.startswith("saem_repro.")):
            for obj in vars(module).values():
                if isinstance(obj, Dispatcher):
                    found[id(obj)] = obj
    return list(found.values())


def _cache_counts(dispatchers) -> tuple[int, int]:
    """Total ``(cache_hits, cache_misses)`` over ``dispatchers`` (Numba's per-signature
    counters: a hit is an overload loaded from the on-disk cache, a miss a compilation)."""
    hits = sum(sum(d.stats.cache_hits.values()) for d in dispatchers)
    misses = sum(sum(d.stats.cache_misses.values()) for d in dispatchers)
    return hits, misses


def warm_jit():
    """Compile, or load from Numba's on-disk cache, every kernel signature the workflow uses.

    Runs each code path once on a small problem, in this order: :meth:`SaemSampler.statistic`
    (with the sampler's packed tables, :func:`~saem_repro.sampling.kernels.pack_table`) on the chain MDP and
    on the Hallway POMDP for each variant (``"infinite"`` with the workflow's ``delta``,
    ``"finite"``, ``"terminal"``), :meth:`SaemSampler.sample_trajectories`, the exact
    evaluation used by the SAEM loop (:func:`saem_repro.evaluation.exact.make_value_function`),
    the compiled SAEM iteration (two iterations of :func:`saem_repro.learners.saem.run_saem`)
    and :func:`~saem_repro.sampling.kernels.uniforms`.

    Returns a :class:`pandas.DataFrame` with one row per ``(kernel, model, variant)``:
    ``seconds`` (wall time of the call), ``cache_hits`` / ``cache_misses`` (overloads of
    ``saem_repro`` dispatchers loaded from disk / compiled during the call, inner kernels
    included) and ``source``: ``"compiled"`` if anything was compiled, ``"cache"`` if
    everything new came from the disk cache, ``"none"`` if nothing was compiled or loaded
    (the signature was already in memory from an earlier row -- all models and variants
    share one signature per kernel -- or the path has no Numba code, like the evaluation).
    """
    import pandas as pd

    from saem_repro.evaluation import exact as evaluation
    from saem_repro.learners.saem import run_saem
    from saem_repro.models.registry import EXPERIMENTS

    # The registry's settings (also the workflow's): chain with delta = gamma, Hallway 0.99.
    models = tuple(
        (EXPERIMENTS[env].build(), EXPERIMENTS[env].resolved_delta()) for env in ("chain", "hallway")
    )
    dispatchers = _package_dispatchers()
    rows = []

    def timed(kernel: str, model_name: str, variant: str, fn) -> None:
        before = _cache_counts(dispatchers)
        t0 = time.perf_counter()
        fn()
        seconds = time.perf_counter() - t0
        hits, misses = (a - b for a, b in zip(_cache_counts(dispatchers), before))
        source = "compiled" if misses else ("cache" if hits else "none")
        rows.append((kernel, model_name, variant, seconds, hits, misses, source))

    for model, delta in models:
        policy = model.uniform_policy()
        settings = {"infinite": {"delta": delta}, "finite": {"horizon": 5}, "terminal": {}}
        for variant, kwargs in settings.items():
            for parallel in (False, True):
                timed(
                    "statistic_parallel" if parallel else "statistic",
                    model.name,
                    variant,
                    lambda: SaemSampler(model, variant=variant, **kwargs).statistic(
                        policy, 8, 1, parallel=parallel
                    ),
                )
        sampler = SaemSampler(model, delta=delta)
        timed(
            "sample_trajectories", model.name, "infinite", lambda: sampler.sample_trajectories(policy, 8, 1)
        )
        timed("evaluation", model.name, "", lambda: evaluation.make_value_function(model)(policy))
        timed("saem_loop", model.name, "infinite", lambda: run_saem(model, 8, 2, 0, delta=delta))
    timed("uniforms", "", "", lambda: kernels.uniforms(np.uint64(1), 0, 4))
    return pd.DataFrame(
        rows, columns=["kernel", "model", "variant", "seconds", "cache_hits", "cache_misses", "source"]
    )
