"""``parallel``: 1 vs 2 Numba threads at ``m`` = 1e4, 1e5 on both environments
(``numba.set_num_threads``), the thread counts timed interleaved key by key, with a check
that ``S`` and ``env_steps`` are bit-identical for every key (``bit_identical``).
"""

from __future__ import annotations

import gc
import statistics
import time

import numba
import numpy as np

from saem_repro.sampling.sampler import SaemSampler, iteration_key

from .common import (
    ENV_DELTAS,
    HAS_PARALLEL_FLAG,
    TARGET_BIT_IDENTICAL,
    TARGET_PARALLEL,
    Config,
    Rows,
    run_statistic,
    set_threads,
)


def bench_parallel(rows: Rows, cfg: Config, models: dict) -> bool:
    """1 vs 2 threads; returns whether every ``S`` was bit-identical across the variants.

    Variants: the threaded kernel (``parallel=True``) on 1 and on 2 threads -- the scaling
    of one kernel -- and, when the sampler has one, the serial kernel (``parallel=False``),
    which is what 1 thread runs by default.
    """
    if numba.config.NUMBA_NUM_THREADS < 2:
        rows.add("parallel", "all", 0, "numba", 1, "skipped", 1, "", note="NUMBA_NUM_THREADS < 2")
        return True
    variants = [("numba", 1, True), ("numba", 2, True)]
    if HAS_PARALLEL_FLAG:
        variants.insert(0, ("numba-serial", 1, False))
    all_identical = True
    try:
        for env, model in models.items():
            kern = SaemSampler(model, delta=ENV_DELTAS[env])
            pol = model.uniform_policy()
            for m in cfg.parallel_ms:
                times, results = _time_variants(cfg, kern, pol, m, variants)
                base = results[variants[0]]
                identical = all(
                    np.array_equal(a.S, b.S) and a.env_steps == b.env_steps
                    for v in variants[1:]
                    for a, b in zip(base, results[v])
                )
                all_identical &= identical
                _parallel_rows(rows, cfg, env, m, variants, times, base[0].env_steps, identical)
    finally:
        set_threads(numba.config.NUMBA_NUM_THREADS)
    return all_identical


def _time_variants(cfg: Config, kern, pol, m: int, variants: list) -> tuple[dict, dict]:
    """Seconds and results per variant ``(impl, threads, parallel)``, ``cfg.repeats`` keys,
    interleaved key by key, so that a change in the machine's load hits all alike."""
    times = {v: [] for v in variants}
    results = {v: [] for v in variants}
    for v in variants:  # warm-up of each launch path
        set_threads(v[1])
        run_statistic(kern, pol, m, iteration_key(3, 0), parallel=v[2])
    for k in range(cfg.repeats):
        key = iteration_key(3, k + 1)
        for v in variants:
            set_threads(v[1])
            gc.disable()
            try:
                t0 = time.perf_counter()
                res = run_statistic(kern, pol, m, key, parallel=v[2])
                times[v].append(time.perf_counter() - t0)
            finally:
                gc.enable()
            results[v].append(res)
    return times, results


def _parallel_rows(
    rows: Rows, cfg: Config, env: str, m: int, variants: list, times: dict, steps: int, identical: bool
) -> None:
    """Times per variant, the 1 -> 2 thread speed-ups and the bit-identity check
    (``steps``: env steps of the first key)."""
    for v in variants:
        impl, th, _ = v
        note = "parallel=True" if v[2] else "parallel=False"
        rows.add("parallel", env, m, impl, th, "seconds_best", min(times[v]), "s", note=note)
        rows.add("parallel", env, m, impl, th, "seconds_median", statistics.median(times[v]), "s", note=note)
        rows.add(
            "parallel",
            env,
            m,
            impl,
            th,
            "ns_per_step_best",
            1e9 * min(times[v]) / steps,
            "ns",
            note=f"{note}; first key: {steps} steps",
        )
    one, two = times[("numba", 1, True)], times[("numba", 2, True)]
    speedups = [
        ("speedup_best", min(one) / min(two), "threaded kernel, 1 -> 2 threads"),
        (
            "speedup_median",
            statistics.median(one) / statistics.median(two),
            "threaded kernel, 1 -> 2 threads",
        ),
    ]
    if HAS_PARALLEL_FLAG:
        serial = times[("numba-serial", 1, False)]
        speedups.append(
            (
                "speedup_vs_serial_best",
                min(serial) / min(two),
                "serial kernel -> threaded kernel on 2 threads",
            )
        )
    for metric, value, note in speedups:
        rows.add("parallel", env, m, "numba", 2, metric, value, "x", target=TARGET_PARALLEL, note=note)
    rows.add(
        "parallel",
        env,
        m,
        "numba",
        2,
        "bit_identical",
        float(identical),
        "bool",
        target=TARGET_BIT_IDENTICAL,
        note=f"S and env_steps of {cfg.repeats} keys equal across "
        + ", ".join(f"{i}/{t}t" for i, t, _ in variants),
    )
