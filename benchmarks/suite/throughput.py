"""``throughput``: env steps per second of the SAEM statistic (eq. 38) on the chain
(``delta = gamma``) and Hallway (``delta = 0.99``), uniform policy, for every ``m`` of the run.

Three implementations: the Numba kernel (:meth:`SaemSampler.statistic`, 1 thread and all
threads), the NumPy implementation (:class:`saem_repro.oracles.vectorized.VectorizedSampler`)
and the plain-Python reference (:func:`reference_sample_trajectories` +
:func:`reference_statistic`; for large ``m`` a subset of trajectories is timed and the rate
per step extrapolated, flagged in the ``extrapolated`` column); ratios of the best rates.
"""

from __future__ import annotations

import gc
import random
import statistics
import time

import numba
import numpy as np

from saem_repro.oracles.reference import ReferenceSampler, reference_sample_trajectories, reference_statistic
from saem_repro.oracles.vectorized import VectorizedSampler
from saem_repro.sampling.sampler import SaemSampler, iteration_key

from .common import (
    ENV_DELTAS,
    TARGET_SPEEDUP_REFERENCE,
    Config,
    Rows,
    kernel_used,
    rate_stats,
    set_threads,
    timed,
)


def bench_throughput(rows: Rows, cfg: Config, models: dict) -> None:
    """Env steps/s of the three implementations, and their ratios."""
    all_threads = numba.config.NUMBA_NUM_THREADS
    thread_counts = [1] if all_threads == 1 else [1, all_threads]
    for env, model in models.items():
        delta = ENV_DELTAS[env]
        pol = model.uniform_policy()
        kern = SaemSampler(model, delta=delta)
        vec = VectorizedSampler(model, delta=delta)
        ref = ReferenceSampler(model)
        for m in cfg.ms:
            best = {}
            _numba_rates(rows, cfg, env, m, kern, pol, thread_counts, best)
            set_threads(all_threads)
            _vectorized_rates(rows, cfg, env, m, vec, pol, best)
            extrap, note = _reference_rates(rows, cfg, env, m, model, ref, pol, delta, best)
            _ratio_rows(rows, env, m, best, extrap, note)


def _numba_rates(rows: Rows, cfg: Config, env: str, m: int, kern, pol, thread_counts, best: dict) -> None:
    """The kernel on each thread count: the sampler's default kernel choice, i.e. what a
    SAEM run gets. Each repetition uses a different key (the rate averages over lengths)."""
    for th in thread_counts:
        set_threads(th)
        note = f"default choice: drivers.{kernel_used(kern, m)}"
        runs = timed(
            lambda k: kern.statistic(pol, m, iteration_key(1, k + 1)).env_steps,
            cfg.repeats,
            cfg.min_time,
            cfg.max_calls,
        )
        b, med = rate_stats(runs)
        best[("numba", th)] = b
        rows.add("throughput", env, m, "numba", th, "steps_per_s_best", b, "steps/s", note=note)
        rows.add("throughput", env, m, "numba", th, "steps_per_s_median", med, "steps/s", note=note)
        rows.add("throughput", env, m, "numba", th, "ns_per_step_best", 1e9 / b, "ns", note=note)


def _vectorized_rates(rows: Rows, cfg: Config, env: str, m: int, vec, pol, best: dict) -> None:
    """NumPy vectorised, one thread, a different seed per repetition."""
    runs = timed(
        lambda k: vec.statistic(pol, m, 1000 + k).env_steps, cfg.repeats, cfg.min_time, cfg.max_calls
    )
    b, med = rate_stats(runs)
    best[("vectorized", 1)] = b
    rows.add("throughput", env, m, "vectorized", 1, "steps_per_s_best", b, "steps/s")
    rows.add("throughput", env, m, "vectorized", 1, "steps_per_s_median", med, "steps/s")
    rows.add("throughput", env, m, "vectorized", 1, "ns_per_step_best", 1e9 / b, "ns")


def _reference_rates(
    rows: Rows, cfg: Config, env: str, m: int, model, ref, pol, delta: float, best: dict
) -> tuple[bool, str]:
    """Plain-Python reference on at most ``cfg.reference_cap`` trajectories; sampling and
    the (O(T^2) per trajectory) statistic are timed separately. Returns whether the rate
    is extrapolated and the note saying so."""
    m_sub = min(m, cfg.reference_cap)
    extrap = m_sub < m
    note = f"timed {m_sub} of {m} trajectories per repetition; rate per step extrapolated" if extrap else ""
    samples = []
    for k in range(cfg.reference_repeats):
        rng = random.Random(2000 + k)
        gc.disable()
        try:
            t0 = time.perf_counter()
            trajs = reference_sample_trajectories(ref, pol, m_sub, rng, "infinite", delta)
            t1 = time.perf_counter()
            reference_statistic(
                trajs, model.n_policy_inputs, model.n_actions, "infinite", model.discount, delta
            )
            t2 = time.perf_counter()
        finally:
            gc.enable()
        steps = sum(len(tr[0]) for tr in trajs)
        samples.append((t1 - t0, t2 - t1, steps))
    rates = [steps / (a + s) for a, s, steps in samples]
    b = max(rates)
    best[("reference", 1)] = b
    a, s, steps = samples[int(np.argmax(rates))]
    for metric, value, unit in (
        ("steps_per_s_best", b, "steps/s"),
        ("steps_per_s_median", statistics.median(rates), "steps/s"),
        ("ns_per_step_best", 1e9 / b, "ns"),
        ("sampling_ns_per_step", 1e9 * a / steps, "ns"),
        ("statistic_ns_per_step", 1e9 * s / steps, "ns"),
    ):
        rows.add("throughput", env, m, "reference", 1, metric, value, unit, extrapolated=extrap, note=note)
    return extrap, note


def _ratio_rows(rows: Rows, env: str, m: int, best: dict, extrap: bool, note: str) -> None:
    """Ratios of the best rates: against the reference and, for Numba, the NumPy code."""
    for (impl, th), rate in best.items():
        if impl == "reference":
            continue
        target = TARGET_SPEEDUP_REFERENCE if (impl == "numba" and env == "hallway") else ""
        rows.add(
            "throughput",
            env,
            m,
            impl,
            th,
            "speedup_vs_reference",
            rate / best[("reference", 1)],
            "x",
            target=target,
            extrapolated=extrap,
            note=note,
        )
        if impl == "numba":
            rows.add(
                "throughput", env, m, impl, th, "speedup_vs_vectorized", rate / best[("vectorized", 1)], "x"
            )
