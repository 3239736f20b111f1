"""``rng_floor``: the serial kernel's time (1 thread, one fixed key) against the cost of its
random numbers alone, ``m`` = 1e4, 1e5.

Contenders: NumPy's ``Generator.random`` producing :meth:`SaemSampler.uniforms_used`
uniforms, *chunked* (into a reused 512 KiB buffer: generation only) and *bulk* (one
``random(n)`` call: allocation and page faults included), and the kernel's own
xoshiro256** alone (``kernels.uniforms`` in calls of :data:`XOSHIRO_CHUNK`, call cost
subtracted). All contenders are timed in turn in every repetition, best of each.
"""

from __future__ import annotations

import gc

import numba
import numpy as np

from saem_repro.sampling import kernels
from saem_repro.sampling.sampler import SaemSampler, iteration_key

from .common import ENV_DELTAS, TARGET_FLOOR_RATIO, Config, Rows, once, run_statistic, set_threads

#: Uniforms per chunk for the chunked RNG floor: 512 KiB, cache-resident like the kernel's
#: own state (the kernel never stores its uniforms).
FLOOR_CHUNK = 1 << 16

#: Uniforms per call when timing the kernel's own generator: 64 KiB outputs stay below
#: glibc's mmap threshold, so every call reuses heap memory instead of faulting in pages.
XOSHIRO_CHUNK = 1 << 13


def bench_rng_floor(rows: Rows, cfg: Config, models: dict) -> None:
    """Kernel (1 thread, serial kernel) ns/step against the RNG floor for the same uniforms.

    All contenders are timed in turn within each repetition and each keeps its best, so a
    change in the machine's load between them cannot tilt the ratio.
    """
    set_threads(1)
    try:
        for env, model in models.items():
            kern = SaemSampler(model, delta=ENV_DELTAS[env])
            pol = model.uniform_policy()
            for m in cfg.floor_ms:
                _floor_case(rows, cfg, env, kern, pol, m)
    finally:
        set_threads(numba.config.NUMBA_NUM_THREADS)


def _floor_case(rows: Rows, cfg: Config, env: str, kern, pol, m: int) -> None:
    """The rows of one environment and ``m``: every contender timed in turn, best of each."""
    # The same key every repetition: the floor below is for exactly its uniforms.
    key = iteration_key(7, 1)
    steps = run_statistic(kern, pol, m, key, parallel=False).env_steps  # warm-up
    n = kern.uniforms_used(steps, m)
    rng = np.random.default_rng(12345)
    buf = np.empty(FLOOR_CHUNK)
    full, rest = divmod(n, FLOOR_CHUNK)
    tail = np.empty(rest)
    n_calls = max(1, min(n, 1 << 22) // XOSHIRO_CHUNK)
    ukey = np.uint64(key)
    kernels.uniforms(ukey, 0, XOSHIRO_CHUNK)

    def chunked():
        for _ in range(full):
            rng.random(out=buf)
        rng.random(out=tail)

    def xoshiro(size):
        for i in range(n_calls):  # each output dropped at once: memory is reused
            kernels.uniforms(ukey, i, size)

    contenders = {
        "kernel": lambda: run_statistic(kern, pol, m, key, parallel=False),
        # NumPy's Generator (PCG64), generation only: a reused cache-resident buffer.
        "chunked": chunked,
        # As specified: one random(n) call (allocation and page faults included).
        "bulk": lambda: rng.random(n),
        # The kernel's own xoshiro256** alone, per call of XOSHIRO_CHUNK uniforms,
        # minus the cost of as many calls that draw one uniform.
        "xoshiro": lambda: xoshiro(XOSHIRO_CHUNK),
        "xoshiro_calls": lambda: xoshiro(1),
    }
    best = {name: float("inf") for name in contenders}
    chunked()
    for _ in range(max(cfg.repeats, 5)):
        for name, fn in contenders.items():
            gc.disable()
            try:
                best[name] = min(best[name], once(fn))
            finally:
                gc.enable()
    _floor_rows(rows, env, m, steps, n, n_calls, best)


def _floor_rows(rows: Rows, env: str, m: int, steps: int, n: int, n_calls: int, best: dict) -> None:
    """Per-step times, per-uniform costs and the kernel's ratios to each floor, from the
    best times of :func:`_floor_case` (``n`` uniforms over ``steps`` env steps)."""
    t_kernel, t_chunk, t_bulk = best["kernel"], best["chunked"], best["bulk"]
    t_x = max(best["xoshiro"] - best["xoshiro_calls"], 0.0) / (n_calls * (XOSHIRO_CHUNK - 1))
    add = lambda metric, value, unit, target="", note="": rows.add(  # noqa: E731
        "rng_floor", env, m, "numba", 1, metric, value, unit, target=target, note=note
    )
    add("env_steps", steps, "steps")
    add("uniforms_per_step", n / steps, "uniforms")
    add("kernel_ns_per_step", 1e9 * t_kernel / steps, "ns", note="parallel=False")
    add(
        "floor_chunked_ns_per_step",
        1e9 * t_chunk / steps,
        "ns",
        note=f"Generator.random(out=buf), buffer of {FLOOR_CHUNK} doubles reused",
    )
    add(
        "floor_bulk_ns_per_step",
        1e9 * t_bulk / steps,
        "ns",
        note="one Generator.random(n) call, allocation included",
    )
    add("numpy_ns_per_uniform", 1e9 * t_chunk / n, "ns")
    add(
        "xoshiro_ns_per_uniform",
        1e9 * t_x,
        "ns",
        note=f"kernels.uniforms, {n_calls} calls of {XOSHIRO_CHUNK}, call cost removed",
    )
    add("xoshiro_ns_per_step", 1e9 * t_x * n / steps, "ns", note="the kernel's own RNG share")
    add("kernel_over_floor_chunked", t_kernel / t_chunk, "x", TARGET_FLOOR_RATIO)
    add("kernel_over_floor_bulk", t_kernel / t_bulk, "x", TARGET_FLOOR_RATIO)
    add("kernel_over_xoshiro", t_kernel / (t_x * n), "x", note="kernel time / its own RNG's time")
