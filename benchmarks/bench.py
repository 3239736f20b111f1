"""Performance benchmarks: ``python benchmarks/bench.py [--quick] [--out results/benchmarks.csv]``.

Measured side by side in one run (see ``benchmarks/README.md`` for what each number means):

* ``side_by_side`` -- one thread, pinned to one CPU, m = 1e4 and 1e5: the kernel
  (``drivers.statistic_serial``), its step alone (``naive_kernel.steps_floor``), the RNG
  floor (its xoshiro256** drawing the same words), a straightforward Numba version and the
  plain-Python reference, timed in the same rounds; ns/step, steps/s and ratios.
* ``saem_iterations`` -- SAEM iterations per second of :func:`run_saem` (learning only) at
  m = 10, 100, 1000, against the same iterations written as a Python loop.
* ``memory`` -- bytes of the packed alias tables per non-zero.
* ``throughput`` -- SAEM statistic (eq. 38) env steps per second on the chain
  (``delta = gamma``) and Hallway (``delta = 0.99``), uniform policy, ``m`` in
  {10, 100, 1000, 10000}: the Numba kernel (:meth:`SaemSampler.statistic`, 1 thread and
  all threads), the plain-Python reference (:func:`reference_sample_trajectories` +
  :func:`reference_statistic`; for large ``m`` a subset of trajectories is timed and the
  rate per step extrapolated, flagged in the ``extrapolated`` column) and the NumPy
  implementation (:class:`saem_repro.oracles.vectorized.VectorizedSampler`); speed-up ratios.
* ``rng_floor`` -- kernel time against the time NumPy's ``Generator.random`` needs for
  the number of uniforms the kernel consumed (:meth:`SaemSampler.uniforms_used`).
* ``parallel`` -- 1 vs 2 Numba threads at ``m`` = 1e4 and 1e5, with a check that ``S``
  is bit-identical.
* ``evaluation`` -- one exact policy evaluation (:func:`make_value_function`).
* ``jit`` -- cold compilation vs loading from the on-disk cache, in fresh subprocesses
  sharing a new ``NUMBA_CACHE_DIR``.
* ``workflow`` (``--workflow`` only) -- ``snakemake --cores 2`` end to end in a temporary
  copy of the workflow, with the default and the quick configuration.

Every timed call is repeated after a warm-up call (with the garbage collector off, as
:mod:`timeit` does); rates are reported as the best and the median repetition. The csv is
tidy, one measurement per row, with the machine description on every row.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import inspect
import json
import os
import platform
import random
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from datetime import UTC, datetime
from pathlib import Path

import numba
import numpy as np
import pandas as pd

from saem_repro.evaluation.exact import make_value_function
from saem_repro.models import chain, hallway
from saem_repro.models.registry import EXPERIMENTS
from saem_repro.oracles.reference import ReferenceSampler, reference_sample_trajectories, reference_statistic
from saem_repro.oracles.vectorized import VectorizedSampler
from saem_repro.sampling import drivers, kernels
from saem_repro.sampling.sampler import SaemSampler, iteration_key

#: Environments and the length parameter of the paper's experiments (Section 6), from the
#: experiment registry (the chain's delta = gamma, b(t) == 1).
ENV_DELTAS = {env: EXPERIMENTS[env].resolved_delta() for env in ("chain", "hallway")}

#: Targets (string form ``<op><value>``, checked by :func:`_meets`).
TARGET_SPEEDUP_REFERENCE = ">=100"  # kernel vs plain-Python reference, Hallway
TARGET_FLOOR_RATIO = "<=4"  # kernel time / RNG floor time
TARGET_PARALLEL = ">=1.7"  # 2-thread speed-up at m >= 1e4
TARGET_EVAL_S = "<=0.002"  # one exact evaluation
TARGET_BIT_IDENTICAL = "==1"
TARGET_KERNEL_RATE = ">=130000000"  # env steps/s, Hallway, one thread (<= 7.7 ns/step)
TARGET_SAEM_RATE = ">=30000"  # SAEM iterations/s, Hallway, m = 10, learning only

COLUMNS = [
    "benchmark",
    "env",
    "m",
    "implementation",
    "threads",
    "metric",
    "value",
    "unit",
    "target",
    "meets_target",
    "extrapolated",
    "note",
]

#: Uniforms per chunk for the chunked RNG floor: 512 KiB, cache-resident like the kernel's
#: own state (the kernel never stores its uniforms).
FLOOR_CHUNK = 1 << 16


# -- configuration ------------------------------------------------------------------------


class Config:
    """Sizes and repetitions of one run (``quick`` shrinks everything)."""

    def __init__(self, quick: bool):
        self.quick = quick
        self.ms = [10, 1000] if quick else [10, 100, 1000, 10000]
        self.repeats = 3 if quick else 7  # timed calls after the warm-up (at least)
        self.min_time = 0.05 if quick else 0.3  # ... and at least this many seconds of them
        self.max_calls = 200
        self.reference_cap = 30 if quick else 300  # trajectories timed for the reference
        self.reference_repeats = 1 if quick else 5
        self.parallel_ms = [10_000] if quick else [10_000, 100_000]
        self.floor_ms = [10_000] if quick else [10_000, 100_000]
        self.eval_min_time = 0.05 if quick else 0.2
        self.saem_ms = [10, 1000] if quick else [10, 100, 1000]


# -- helpers ------------------------------------------------------------------------------


def machine_info() -> dict:
    """CPU model, cores, versions and the 1-minute load average at the start of the run."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        usable = os.cpu_count()
    return {
        "cpu_model": cpu,
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "numba_threads": numba.config.NUMBA_NUM_THREADS,
        "python": platform.python_version(),
        "numba": numba.__version__,
        "numpy": np.__version__,
        "load_avg_1m": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else float("nan"),
        "timestamp": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def _meets(value: float, target: str) -> bool | None:
    """``value`` against a target such as ``">=100"``; None without a target."""
    if not target:
        return None
    for op in (">=", "<=", "=="):
        if target.startswith(op):
            bound = float(target[len(op) :])
            return {"<=": value <= bound, ">=": value >= bound, "==": value == bound}[op]
    raise ValueError(f"unknown target {target!r}")


class Rows:
    """Collects tidy result rows."""

    def __init__(self):
        self.rows: list[dict] = []

    def add(
        self,
        benchmark,
        env,
        m,
        implementation,
        threads,
        metric,
        value,
        unit,
        target="",
        extrapolated=False,
        note="",
    ):
        value = float(value)
        self.rows.append(
            {
                "benchmark": benchmark,
                "env": env,
                "m": m,
                "implementation": implementation,
                "threads": threads,
                "metric": metric,
                "value": value,
                "unit": unit,
                "target": target,
                "meets_target": _meets(value, target),
                "extrapolated": bool(extrapolated),
                "note": note,
            }
        )

    def frame(self, machine: dict) -> pd.DataFrame:
        frame = pd.DataFrame(self.rows, columns=COLUMNS)
        for key, val in machine.items():
            frame[key] = val
        return frame


def _timed(call, repeats: int, min_time: float, max_calls: int = 200):
    """``[(seconds, result), ...]`` of ``call(k)`` for ``k = 0, 1, ...`` after one warm-up.

    At least ``repeats`` calls and at least ``min_time`` seconds of them (at most
    ``max_calls``). The garbage collector is off during each call, as in :mod:`timeit`.
    """
    call(-1)
    out = []
    total = 0.0
    while len(out) < repeats or (total < min_time and len(out) < max_calls):
        gc.disable()
        try:
            t0 = time.perf_counter()
            res = call(len(out))
            dt = time.perf_counter() - t0
        finally:
            gc.enable()
        out.append((dt, res))
        total += dt
    return out


def _rates(runs) -> tuple[float, float]:
    """Best and median of ``steps / seconds`` over ``runs = [(seconds, steps), ...]``."""
    rates = [steps / dt for dt, steps in runs]
    return max(rates), statistics.median(rates)


def _models():
    return {"chain": chain(), "hallway": hallway()}


def _set_threads(n: int) -> None:
    numba.set_num_threads(n)


#: Whether ``SaemSampler.statistic`` takes ``parallel=`` (serial/threaded kernel choice).
HAS_PARALLEL_FLAG = "parallel" in inspect.signature(SaemSampler.statistic).parameters


def _statistic(sampler: SaemSampler, pol, m: int, key: int, parallel: bool | None = None):
    """``sampler.statistic``; ``parallel`` (None: the sampler's own choice) if supported."""
    if parallel is None or not HAS_PARALLEL_FLAG:
        return sampler.statistic(pol, m, key)
    return sampler.statistic(pol, m, key, parallel=parallel)


def _kernel_used(sampler: SaemSampler, m: int) -> str:
    """Which kernel the sampler's default choice runs for ``m`` trajectories (for notes)."""
    if not HAS_PARALLEL_FLAG:
        return "statistic_parallel"
    return "statistic_parallel" if sampler.threads_pay(m) else "statistic_serial"


# -- 1. throughput ------------------------------------------------------------------------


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
        gamma = model.discount
        for m in cfg.ms:
            best = {}
            # Numba kernel.
            for th in thread_counts:
                # The sampler's default kernel choice, i.e. what a SAEM run gets.
                _set_threads(th)
                note = f"default choice: drivers.{_kernel_used(kern, m)}"
                runs = _timed(
                    lambda k: kern.statistic(pol, m, iteration_key(1, k + 1)).env_steps,
                    cfg.repeats,
                    cfg.min_time,
                    cfg.max_calls,
                )
                b, med = _rates(runs)
                best[("numba", th)] = b
                rows.add("throughput", env, m, "numba", th, "steps_per_s_best", b, "steps/s", note=note)
                rows.add("throughput", env, m, "numba", th, "steps_per_s_median", med, "steps/s", note=note)
                rows.add("throughput", env, m, "numba", th, "ns_per_step_best", 1e9 / b, "ns", note=note)
            _set_threads(all_threads)

            # NumPy vectorised.
            runs = _timed(
                lambda k: vec.statistic(pol, m, 1000 + k).env_steps, cfg.repeats, cfg.min_time, cfg.max_calls
            )
            b, med = _rates(runs)
            best[("vectorized", 1)] = b
            rows.add("throughput", env, m, "vectorized", 1, "steps_per_s_best", b, "steps/s")
            rows.add("throughput", env, m, "vectorized", 1, "steps_per_s_median", med, "steps/s")
            rows.add("throughput", env, m, "vectorized", 1, "ns_per_step_best", 1e9 / b, "ns")

            # Plain-Python reference, on at most reference_cap trajectories; sampling and the
            # (O(T^2) per trajectory) statistic are timed separately.
            m_sub = min(m, cfg.reference_cap)
            extrap = m_sub < m
            note = (
                f"timed {m_sub} of {m} trajectories per repetition; rate per step extrapolated"
                if extrap
                else ""
            )
            samples = []
            for k in range(cfg.reference_repeats):
                rng = random.Random(2000 + k)
                gc.disable()
                try:
                    t0 = time.perf_counter()
                    trajs = reference_sample_trajectories(ref, pol, m_sub, rng, "infinite", delta)
                    t1 = time.perf_counter()
                    reference_statistic(
                        trajs, model.n_policy_inputs, model.n_actions, "infinite", gamma, delta
                    )
                    t2 = time.perf_counter()
                finally:
                    gc.enable()
                steps = sum(len(tr[0]) for tr in trajs)
                samples.append((t1 - t0, t2 - t1, steps))
            rates = [steps / (a + s) for a, s, steps in samples]
            b = max(rates)
            best[("reference", 1)] = b
            for metric, value, unit in (
                ("steps_per_s_best", b, "steps/s"),
                ("steps_per_s_median", statistics.median(rates), "steps/s"),
                ("ns_per_step_best", 1e9 / b, "ns"),
            ):
                rows.add(
                    "throughput", env, m, "reference", 1, metric, value, unit, extrapolated=extrap, note=note
                )
            a, s, steps = samples[int(np.argmax(rates))]
            rows.add(
                "throughput",
                env,
                m,
                "reference",
                1,
                "sampling_ns_per_step",
                1e9 * a / steps,
                "ns",
                extrapolated=extrap,
                note=note,
            )
            rows.add(
                "throughput",
                env,
                m,
                "reference",
                1,
                "statistic_ns_per_step",
                1e9 * s / steps,
                "ns",
                extrapolated=extrap,
                note=note,
            )

            # Ratios of best rates.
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
                        "throughput",
                        env,
                        m,
                        impl,
                        th,
                        "speedup_vs_vectorized",
                        rate / best[("vectorized", 1)],
                        "x",
                    )


# -- 2. RNG floor -------------------------------------------------------------------------

#: Uniforms per call when timing the kernel's own generator: 64 KiB outputs stay below
#: glibc's mmap threshold, so every call reuses heap memory instead of faulting in pages.
XOSHIRO_CHUNK = 1 << 13


def bench_rng_floor(rows: Rows, cfg: Config, models: dict) -> None:
    """Kernel (1 thread, serial kernel) ns/step against the RNG floor for the same uniforms.

    All contenders are timed in turn within each repetition and each keeps its best, so a
    change in the machine's load between them cannot tilt the ratio.
    """
    _set_threads(1)
    try:
        for env, model in models.items():
            kern = SaemSampler(model, delta=ENV_DELTAS[env])
            pol = model.uniform_policy()
            for m in cfg.floor_ms:
                # The same key every repetition: the floor below is for exactly its uniforms.
                key = iteration_key(7, 1)
                steps = _statistic(kern, pol, m, key, parallel=False).env_steps  # warm-up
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
                    "kernel": lambda: _statistic(kern, pol, m, key, parallel=False),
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
                            best[name] = min(best[name], _once(fn))
                        finally:
                            gc.enable()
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
    finally:
        _set_threads(numba.config.NUMBA_NUM_THREADS)


def _once(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


# -- 3. parallel scaling ------------------------------------------------------------------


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
                times = {v: [] for v in variants}
                results = {v: [] for v in variants}
                for v in variants:  # warm-up of each launch path
                    _set_threads(v[1])
                    _statistic(kern, pol, m, iteration_key(3, 0), parallel=v[2])
                # Interleaved key by key, so that a change in the machine's load hits all alike.
                for k in range(cfg.repeats):
                    key = iteration_key(3, k + 1)
                    for v in variants:
                        _set_threads(v[1])
                        gc.disable()
                        try:
                            t0 = time.perf_counter()
                            res = _statistic(kern, pol, m, key, parallel=v[2])
                            times[v].append(time.perf_counter() - t0)
                        finally:
                            gc.enable()
                        results[v].append(res)
                base = results[variants[0]]
                identical = all(
                    np.array_equal(a.S, b.S) and a.env_steps == b.env_steps
                    for v in variants[1:]
                    for a, b in zip(base, results[v])
                )
                all_identical &= identical
                steps = base[0].env_steps
                for v in variants:
                    impl, th, _ = v
                    note = "parallel=True" if v[2] else "parallel=False"
                    rows.add("parallel", env, m, impl, th, "seconds_best", min(times[v]), "s", note=note)
                    rows.add(
                        "parallel",
                        env,
                        m,
                        impl,
                        th,
                        "seconds_median",
                        statistics.median(times[v]),
                        "s",
                        note=note,
                    )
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
                    rows.add(
                        "parallel", env, m, "numba", 2, metric, value, "x", target=TARGET_PARALLEL, note=note
                    )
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
    finally:
        _set_threads(numba.config.NUMBA_NUM_THREADS)
    return all_identical


# -- side by side: kernel, straightforward Numba, plain Python, RNG floor ----------------


def naive_kernel_module():
    """``benchmarks/naive_kernel.py``, always imported as the top-level module
    ``naive_kernel``: Numba's on-disk cache records a function's module name, and a file
    cached under one name fails to load under another (``benchmarks.naive_kernel``)."""
    here = str(Path(__file__).resolve().parent)
    if here not in sys.path:
        sys.path.insert(0, here)
    import naive_kernel

    return naive_kernel


@contextlib.contextmanager
def _one_cpu():
    """Pin the calling thread to one of its CPUs for the block (one-thread timings: no
    migration between cores inside a timed call). Afterwards every thread of the process
    gets the previous CPU set back, including any the block started (a thread inherits
    its creator's set), so the threaded benchmarks after it can use every CPU."""
    if not hasattr(os, "sched_setaffinity"):
        yield
        return
    allowed = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {max(allowed)})
    try:
        yield
    finally:
        tasks = Path("/proc/self/task")
        for tid in [int(t.name) for t in tasks.iterdir()] if tasks.is_dir() else [0]:
            with contextlib.suppress(OSError):
                os.sched_setaffinity(tid, allowed)


def bench_side_by_side(rows: Rows, cfg: Config, models: dict) -> None:
    """One thread, the same key set for every contender, timed in turn in every round.

    ``kernel``: :func:`drivers.statistic_serial` (what :meth:`SaemSampler.statistic` runs on
    one thread); ``naive``: :func:`naive_kernel.naive_statistic` (NumPy's generator inside
    njit, searchsorted over cumulative rows); ``floor``: the kernel's own generator drawing
    the words the kernel drew, per trajectory stream (:func:`naive_kernel.words_floor`);
    ``reference``: plain Python on ``cfg.reference_cap`` trajectories, rate extrapolated.

    The calling thread is pinned to one CPU. ``steps`` (:func:`naive_kernel.steps_floor`) is the
    kernel's own step without its bookkeeping, timed in the same rounds: this guest's
    speed drifts by up to 1.7x between phases of tens of seconds (``benchmarks/README.md``),
    and the ratios between contenders of one round are steadier than their absolute times.
    """
    nk = naive_kernel_module()
    _set_threads(1)
    try:
        with _one_cpu():
            for env, model in models.items():
                _side_by_side_env(rows, cfg, env, model, nk)
    finally:
        _set_threads(numba.config.NUMBA_NUM_THREADS)


def _side_by_side_env(rows: Rows, cfg: Config, env: str, model, nk) -> None:
    """The measurements of :func:`bench_side_by_side` on one environment (pinned, one thread)."""
    delta = ENV_DELTAS[env]
    kern = SaemSampler(model, delta=delta)
    pol = model.uniform_policy()
    tables = kern.policy_tables(pol)
    naive_args = nk.naive_inputs(model, pol, delta)
    ref = ReferenceSampler(model)
    for m in cfg.floor_ms:
        keys = [np.uint64(iteration_key(11, k)) for k in range(cfg.repeats)]
        lens_per_key = [kernels.lengths(key, m, kern.variant_params) for key in keys]
        steps_per_key = [int(lens.sum()) + m for lens in lens_per_key]  # sum of T_i + 1
        counts = [
            np.array([kern.uniforms_used(int(T) + 1, 1) for T in lens], dtype=np.int64)
            for lens in lens_per_key
        ]
        n_lane = int(np.mean(steps_per_key)) // kernels.LANES
        contenders = {
            "kernel": lambda j: drivers.statistic_serial(
                kern.model_tables, tables, kern.variant_params, keys[j], m
            ),
            "naive": lambda j: nk.naive_statistic(j + 1, m, *naive_args),
            "floor": lambda j: nk.words_floor(keys[j], counts[j]),
            # The kernel's step alone, as many steps in all as the kernel's mean call.
            "steps": lambda j: nk.steps_floor(
                kern.model_tables, tables, kern.variant_params, keys[j], n_lane
            ),
        }
        for fn in contenders.values():
            fn(0)  # compile / warm up
        best = dict.fromkeys(contenders, np.inf)
        for _ in range(max(cfg.repeats, 5)):
            for j in range(len(keys)):
                steps_kernel = steps_per_key[j]
                for name, fn in contenders.items():
                    gc.disable()
                    try:
                        t0 = time.perf_counter()
                        res = fn(j)
                        dt = time.perf_counter() - t0
                    finally:
                        gc.enable()
                    if name == "naive":
                        steps = int(res[1])
                    elif name == "steps":
                        steps = kernels.LANES * n_lane
                    else:
                        steps = steps_kernel
                    best[name] = min(best[name], dt / steps)
        # Plain Python: sampling plus the O(T^2) statistic, on a subset.
        m_sub = min(m, cfg.reference_cap)
        ref_best = np.inf
        for k in range(cfg.reference_repeats):
            rng = random.Random(3000 + k)
            t0 = time.perf_counter()
            trajs = reference_sample_trajectories(ref, pol, m_sub, rng, "infinite", delta)
            reference_statistic(
                trajs, model.n_policy_inputs, model.n_actions, "infinite", model.discount, delta
            )
            ref_best = min(ref_best, (time.perf_counter() - t0) / sum(len(t[0]) for t in trajs))
        best["reference"] = ref_best
        words = float(np.mean([c.sum() for c in counts])) / np.mean(steps_per_key)
        for name, per_step in best.items():
            extrap = name == "reference" and m_sub < m
            note = {
                "kernel": "drivers.statistic_serial (packed tables, 4 lanes)",
                "naive": "np.random in njit, searchsorted on cumulative rows, one trajectory at a time",
                "floor": f"xoshiro256** words only, {words:.2f} words/step as the kernel",
                "steps": "the kernel's step on its 4 lanes, no lane switching or statistic",
                "reference": f"plain Python, {m_sub} trajectories timed",
            }[name]
            rows.add(
                "side_by_side",
                env,
                m,
                name,
                1,
                "ns_per_step_best",
                1e9 * per_step,
                "ns",
                extrapolated=extrap,
                note=note,
            )
            rows.add(
                "side_by_side",
                env,
                m,
                name,
                1,
                "steps_per_s_best",
                1.0 / per_step,
                "steps/s",
                target=TARGET_KERNEL_RATE if (name == "kernel" and env == "hallway") else "",
                extrapolated=extrap,
                note=note,
            )
            if name != "kernel":
                rows.add(
                    "side_by_side",
                    env,
                    m,
                    name,
                    1,
                    "kernel_speedup",
                    per_step / best["kernel"],
                    "x",
                    extrapolated=extrap,
                    note=f"{name} time / kernel time",
                )
        rows.add("side_by_side", env, m, "kernel", 1, "words_per_step", words, "words")


# -- SAEM iterations per second (learning only) -----------------------------------------


def bench_saem_iterations(rows: Rows, cfg: Config, models: dict) -> None:
    """Iterations/s of :func:`run_saem` (compiled iteration: sampling, eq. 38, eq. 40 and
    the rebuilt policy tables) from ``wall_time_s``, the learning time, with only the
    first and the last iterate evaluated (``eval_every``); and of the same iterations
    written as a Python loop (``sampler.statistic`` + ``saem_update_q`` + ``policy_from_q``)."""
    from saem_repro.learners.saem import parse_schedule, policy_from_q, run_saem, saem_update_q

    budget = 0.3 if cfg.quick else 1.5  # seconds of iterations per measurement
    for env, model in models.items():
        delta = ENV_DELTAS[env]
        for m in cfg.saem_ms:
            sampler = SaemSampler(model, delta=delta)
            n = 20
            run_saem(model, m, 2, 0, delta=delta, eval_every=2)  # compile / warm up
            while True:
                t = run_saem(model, m, n, 0, delta=delta, eval_every=n).table["wall_time_s"].iloc[-1]
                if t > budget / 3 or n > 10**6:
                    break
                n *= 4
            best = np.inf
            for rep in range(3):
                table = run_saem(model, m, n, rep, delta=delta, eval_every=n).table
                best = min(best, table["wall_time_s"].iloc[-1] / n)
            rows.add(
                "saem_iterations",
                env,
                m,
                "compiled",
                numba.get_num_threads(),
                "iterations_per_s_best",
                1.0 / best,
                "it/s",
                target=TARGET_SAEM_RATE if (env == "hallway" and m == 10) else "",
                note=f"run_saem, {n} iterations, evaluation excluded",
            )
            # The same iterations as a Python loop.
            steps = parse_schedule("constant:1")
            n_py = max(5, min(n, int(budget / 3 / max(best, 1e-7))) // 4)
            py_best = np.inf
            for rep in range(3):
                policy = model.uniform_policy()
                q = np.zeros_like(policy)
                t0 = time.perf_counter()
                for k in range(1, n_py + 1):
                    res = sampler.statistic(policy, m, iteration_key(rep, k))
                    q = saem_update_q(q, res.S, steps(k))
                    policy = policy_from_q(q, policy, res.S)
                py_best = min(py_best, (time.perf_counter() - t0) / n_py)
            rows.add(
                "saem_iterations",
                env,
                m,
                "python-loop",
                numba.get_num_threads(),
                "iterations_per_s_best",
                1.0 / py_best,
                "it/s",
                note=f"{n_py} iterations, same pieces in Python",
            )
            rows.add(
                "saem_iterations",
                env,
                m,
                "compiled",
                numba.get_num_threads(),
                "speedup_vs_python_loop",
                py_best / best,
                "x",
            )


# -- alias-table memory -----------------------------------------------------------------


def _sparse_model(n_states: int, seed: int = 0):
    """A generated sparse POMDP: 4 actions, 3 successors per transition row except 1 %
    of the rows (a reset) with 100, 8 observations with 2 per state, action-independent."""
    from saem_repro.models.tabular import TabularModel

    rng = np.random.default_rng(seed)
    A, O = 4, 8
    P = np.zeros((A, n_states, n_states))
    for a in range(A):
        for s in range(n_states):
            k = 100 if rng.random() < 0.01 else 3
            idx = rng.choice(n_states, size=min(k, n_states), replace=False)
            P[a, s, idx] = rng.dirichlet(np.ones(idx.size))
    Z = np.zeros((n_states, O))
    for s in range(n_states):
        idx = rng.choice(O, size=2, replace=False)
        Z[s, idx] = rng.dirichlet(np.ones(2))
    R = rng.random((A, n_states, n_states)) * (P > 0)
    start = rng.dirichlet(np.ones(n_states))
    return TabularModel(
        P=P, R=R, start=start, discount=0.95, O=np.broadcast_to(Z, (A, n_states, O)), name=f"sparse{n_states}"
    )


def bench_memory(rows: Rows, cfg: Config, models: dict) -> None:
    """Bytes of the packed alias tables against the non-zeros they represent, and the
    previous fixed-width format (16 bytes per column, every row as wide as the widest)."""

    def fixed_width_bytes(model) -> int:
        # The previous format (removed with saem_repro/sampling/legacy.py): per table
        # (start, P, and for a POMDP O and Z0) n_rows * widest support columns of a float64
        # threshold, an int32 outcome and an int32 alternative.
        S, A = model.n_states, model.n_actions
        tables = [model.start[None, :], model.P.reshape(A * S, S)]
        if model.is_pomdp:
            tables += [model.O.reshape(A * S, model.n_observations), model.initial_observation]
        return sum(16 * t.shape[0] * int((t > 0).sum(axis=1).max()) for t in tables)

    cases = dict(models)
    for n in (100, 300) if cfg.quick else (100, 300, 1000):
        cases[f"sparse{n}"] = _sparse_model(n)
    for env, model in cases.items():
        sampler = SaemSampler(model, delta=ENV_DELTAS.get(env, 0.99))
        mem = sampler.table_bytes()
        old = fixed_width_bytes(model)
        rows.add(
            "memory",
            env,
            0,
            "packed",
            1,
            "model_table_bytes",
            mem["model"],
            "B",
            note=f"{mem['model_nnz']} non-zeros (start, P, O, Z0)",
        )
        rows.add("memory", env, 0, "packed", 1, "bytes_per_nonzero", mem["model"] / mem["model_nnz"], "B")
        rows.add(
            "memory",
            env,
            0,
            "packed",
            1,
            "policy_table_bytes",
            mem["policy"],
            "B",
            note="uniform policy (with the joint (o, u) rows when O is action-independent)",
        )
        rows.add(
            "memory",
            env,
            0,
            "fixed-width",
            1,
            "model_table_bytes",
            old,
            "B",
            note="previous format: 8+4+4 bytes per column, rows padded to the widest",
        )
        rows.add("memory", env, 0, "fixed-width", 1, "bytes_per_nonzero", old / mem["model_nnz"], "B")


# -- 4. exact evaluation ------------------------------------------------------------------


def bench_evaluation(rows: Rows, cfg: Config, models: dict) -> None:
    """Seconds per exact evaluation call (the learning curves' per-iterate cost)."""
    rng = np.random.default_rng(5)
    for env, model in models.items():
        value = make_value_function(model)
        policies = {
            "uniform": model.uniform_policy(),
            "random": rng.dirichlet(np.ones(model.n_actions), size=model.n_policy_inputs),
        }
        impl = f"MemorylessEvaluator[{value.__self__.reduction}]"
        for name, pol in policies.items():
            value(pol)
            # Batches of calls, sized to ~10 ms, best and median batch.
            n = 1
            while _once(lambda: [value(pol) for _ in range(n)]) < 0.01:
                n *= 2
            per_call = []
            total = 0.0
            while len(per_call) < cfg.repeats or total < cfg.eval_min_time:
                dt = _once(lambda: [value(pol) for _ in range(n)])
                per_call.append(dt / n)
                total += dt
            rows.add(
                "evaluation",
                env,
                0,
                impl,
                1,
                "seconds_per_call_best",
                min(per_call),
                "s",
                target=TARGET_EVAL_S,
                note=f"{name} policy; make_value_function(model)",
            )
            rows.add(
                "evaluation",
                env,
                0,
                impl,
                1,
                "seconds_per_call_median",
                statistics.median(per_call),
                "s",
                target=TARGET_EVAL_S,
                note=f"{name} policy; make_value_function(model)",
            )


# -- 5. JIT: cold compile vs cache load --------------------------------------------------

JIT_PROBE = textwrap.dedent("""
    import json, time
    t0 = time.perf_counter()
    from saem_repro.sampling import drivers, kernels
    from saem_repro.models import hallway
    from saem_repro.sampling.sampler import SaemSampler
    t_import = time.perf_counter() - t0
    model = hallway()
    t0 = time.perf_counter()
    sampler = SaemSampler(model, delta=0.99)          # compiles/loads build_alias
    t_build = time.perf_counter() - t0
    pol = model.uniform_policy()
    t0 = time.perf_counter()
    sampler.statistic(pol, 10, 1)
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    sampler.statistic(pol, 10, 2)
    t_second = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:                                               # the threaded kernel, if separate
        sampler.statistic(pol, 10, 3, parallel=True)
    except TypeError:
        pass
    t_par = time.perf_counter() - t0
    t0 = time.perf_counter()
    sampler.sample_trajectories(pol, 10, 1)
    t_traj = time.perf_counter() - t0
    per_kernel = {}
    for module, name in [(m, n) for m in (kernels, drivers) for n in dir(m)]:
        disp = getattr(module, name)
        stats = getattr(disp, "stats", None)
        if stats is None or not hasattr(disp, "overloads"):
            continue
        compile_s = 0.0
        for ol in disp.overloads.values():
            timers = (getattr(ol, "metadata", None) or {}).get("timers") or {}
            compile_s += timers.get("compiler_lock", 0.0)
        per_kernel[f"{module.__name__.rsplit('.', 1)[1]}.{name}"] = {"hits": sum(stats.cache_hits.values()),
                            "misses": sum(stats.cache_misses.values()),
                            "compile_s": compile_s}
    print(json.dumps({"import_s": t_import, "build_s": t_build, "first_statistic_s": t_first,
                      "second_statistic_s": t_second, "first_parallel_statistic_s": t_par,
                      "first_trajectories_s": t_traj,
                      "kernels": per_kernel}))
""")


def bench_jit(rows: Rows, cfg: Config) -> None:
    """Two fresh interpreters sharing a new ``NUMBA_CACHE_DIR``: cold, then cached."""
    with tempfile.TemporaryDirectory(prefix="saem-numba-cache-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for phase in ("cold", "cached"):
            t0 = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, "-c", JIT_PROBE], env=env, capture_output=True, text=True, timeout=900
            )
            wall = time.perf_counter() - t0
            if proc.returncode != 0:
                raise RuntimeError(f"JIT probe ({phase}) failed:\n{proc.stderr[-3000:]}")
            res = json.loads(proc.stdout.strip().splitlines()[-1])
            add = lambda impl, metric, value, unit, target="", note="": rows.add(  # noqa: E731
                "jit",
                "hallway",
                10,
                impl,
                numba.config.NUMBA_NUM_THREADS,
                f"{metric}_{phase}",
                value,
                unit,
                target=target,
                note=note,
            )
            add("numba", "process_wall_s", wall, "s", note="whole subprocess")
            add("numba", "import_s", res["import_s"], "s")
            add("numba", "sampler_build_s", res["build_s"], "s", note="SaemSampler(...): build_alias")
            add(
                "numba",
                "first_statistic_call_s",
                res["first_statistic_s"],
                "s",
                note="m=10, default kernel choice, with its callees",
            )
            add("numba", "second_statistic_call_s", res["second_statistic_s"], "s", note="m=10, compiled")
            add(
                "numba",
                "first_parallel_statistic_call_s",
                res["first_parallel_statistic_s"],
                "s",
                note="m=10, parallel=True: the threaded kernel",
            )
            add(
                "numba",
                "first_trajectories_call_s",
                res["first_trajectories_s"],
                "s",
                note="sample_trajectories: lengths, trajectories",
            )
            for name, k in res["kernels"].items():
                if k["hits"] + k["misses"] == 0:
                    continue  # not used by the probe
                add(name, "cache_hits", k["hits"], "count")
                add(name, "cache_misses", k["misses"], "count", target="==0" if phase == "cached" else "")
                if phase == "cold":
                    add(
                        name,
                        "compile_s",
                        k["compile_s"],
                        "s",
                        note="dispatcher compiler_lock timer; includes compiling the callees it types",
                    )


# -- 6. end to end (optional) -------------------------------------------------------------

WORKFLOW_FILES = ("Snakefile", "config", "workflow", "profiles")
#: The repository holding the workflow (this package is installed editable from it).
REPO = Path(__file__).resolve().parents[1]


def bench_workflow(rows: Rows, cfg: Config, repo: Path) -> None:
    """``snakemake --cores 2`` in temporary copies: default config, then quick config."""
    if not (repo / "Snakefile").is_file():
        raise FileNotFoundError(f"no Snakefile in {repo}: --workflow needs the repository checkout")
    runs = [("quick", ["--configfile", "config/quick.yaml"])]
    if not cfg.quick:
        runs.insert(0, ("default", []))
    for name, extra in runs:
        with tempfile.TemporaryDirectory(prefix=f"saem-workflow-{name}-") as tmp:
            work = Path(tmp)
            for item in WORKFLOW_FILES:
                src = repo / item
                if src.is_dir():
                    shutil.copytree(
                        src, work / item, ignore=shutil.ignore_patterns(".snakemake", "__pycache__")
                    )
                elif src.is_file():
                    shutil.copy2(src, work / item)
            t0 = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, "-m", "snakemake", "--cores", "2", *extra],
                cwd=work,
                capture_output=True,
                text=True,
                timeout=4 * 3600,
            )
            wall = time.perf_counter() - t0
            ok = proc.returncode == 0
            done = re.findall(r"(\d+) of (\d+) steps", proc.stderr)
            jobs = f"{done[-1][0]} of {done[-1][1]} jobs" if done else "no jobs reported"
            rows.add(
                "workflow",
                "all",
                0,
                "snakemake",
                2,
                "wall_s",
                wall,
                "s",
                note=f"config {name}; {jobs}; {'ok' if ok else 'FAILED: ' + proc.stderr[-300:]}",
            )
            if not ok:
                print(proc.stderr[-3000:], file=sys.stderr)


# -- report -------------------------------------------------------------------------------


def _fmt(v: float) -> str:
    if v == 0 or not np.isfinite(v):
        return f"{v:g}"
    if abs(v) >= 1e5 or abs(v) < 1e-3:
        return f"{v:.3e}"
    return f"{v:.4g}"


def cfg_cap(rows: pd.DataFrame) -> int:
    """The reference's trajectory cap, read back from its notes ("timed N of M ...")."""
    return int(rows.note.iloc[0].split()[1])


def report(frame: pd.DataFrame, machine: dict) -> str:
    """The printed summary: machine, one table per benchmark, and the target checks."""
    lines = ["# SAEM benchmarks", ""]
    lines += [f"- {k}: {v}" for k, v in machine.items()]
    show = frame.copy()
    show["value"] = show["value"].map(_fmt)
    show["meets_target"] = show["meets_target"].map({True: "yes", False: "NO"}).fillna("")
    for bench, part in show.groupby("benchmark", sort=False):
        lines += ["", f"## {bench}", ""]
        if bench == "throughput":
            wide = part[
                part.metric.isin(
                    [
                        "steps_per_s_best",
                        "steps_per_s_median",
                        "speedup_vs_reference",
                        "speedup_vs_vectorized",
                    ]
                )
            ]
            wide = wide.assign(impl=wide.implementation + "/" + wide.threads.astype(str) + "t")
            table = wide.pivot_table(
                index=["env", "m", "impl"], columns="metric", values="value", aggfunc="first", sort=False
            ).reset_index()
            lines.append(table.to_markdown(index=False))
            ext = part[part.extrapolated]
            if len(ext):
                lines += [
                    "",
                    f"reference at m in {sorted(set(ext.m))}: at most {cfg_cap(ext)} trajectories timed "
                    "per repetition, rate per step extrapolated (column `extrapolated`)",
                ]
        else:
            cols = [c for c in COLUMNS if c not in ("benchmark", "extrapolated")]
            part = part.assign(note=part.note.str.slice(0, 50))
            lines.append(part[cols].to_markdown(index=False))
    checked = frame[frame.target != ""]
    lines += ["", "## targets", ""]
    if len(checked):
        summary = checked.assign(
            check=checked.benchmark + ":" + checked.metric,
            value=checked.value.map(_fmt),
            met=checked.meets_target.map({True: "yes", False: "NO"}),
        )
        lines.append(
            summary[["check", "env", "m", "implementation", "threads", "value", "target", "met"]].to_markdown(
                index=False
            )
        )
        n_bad = int((~checked.meets_target.astype(bool)).sum())
        lines += ["", f"{len(checked) - n_bad} of {len(checked)} target checks met"]
    else:
        lines.append("no target checks in this run")
    return "\n".join(lines)


SECTIONS = (
    "side_by_side",
    "saem_iterations",
    "memory",
    "throughput",
    "rng_floor",
    "parallel",
    "evaluation",
    "jit",
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/bench.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes and few repetitions (a smoke run)")
    parser.add_argument("--out", default="results/benchmarks.csv", help="tidy csv (written atomically)")
    parser.add_argument(
        "--workflow", action="store_true", help="also time snakemake end to end in temporary copies (minutes)"
    )
    parser.add_argument(
        "--only", nargs="+", choices=SECTIONS + ("workflow",), default=None, help="run only these benchmarks"
    )
    args = parser.parse_args(argv)
    sections = list(args.only) if args.only else list(SECTIONS) + (["workflow"] if args.workflow else [])

    from saem_repro.io import provenance, write_csv
    from saem_repro.provenance import record

    cfg = Config(args.quick)
    machine = machine_info()
    models = _models()
    rows = Rows()
    identical = True
    for section in sections:
        t0 = time.perf_counter()
        print(f"[bench] {section} ...", file=sys.stderr, flush=True)
        if section == "side_by_side":
            bench_side_by_side(rows, cfg, models)
        elif section == "saem_iterations":
            bench_saem_iterations(rows, cfg, models)
        elif section == "memory":
            bench_memory(rows, cfg, models)
        elif section == "throughput":
            bench_throughput(rows, cfg, models)
        elif section == "rng_floor":
            bench_rng_floor(rows, cfg, models)
        elif section == "parallel":
            identical = bench_parallel(rows, cfg, models)
        elif section == "evaluation":
            bench_evaluation(rows, cfg, models)
        elif section == "jit":
            bench_jit(rows, cfg)
        elif section == "workflow":
            bench_workflow(rows, cfg, REPO)
        print(f"[bench] {section} done in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    frame = rows.frame(machine)
    bench_config = {"quick": bool(args.quick), "sections": sections}
    with provenance(record(bench_config, models=models, benchmark=bench_config)):
        write_csv(frame, args.out)  # with results/benchmarks.csv.provenance.json
    print(report(frame, machine))
    print(f"\nwrote {args.out} ({len(frame)} rows)")
    if not identical:
        print("ERROR: S differs between 1 and 2 Numba threads", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
