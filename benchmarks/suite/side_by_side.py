"""``side_by_side``: one thread, pinned to one CPU, ``m`` = 1e4 and 1e5, both environments.

In the same rounds: ``kernel`` (:func:`drivers.statistic_serial`), ``steps``
(``naive_kernel.steps_floor``: the kernel's step on its lanes without its bookkeeping),
``floor`` (the kernel's xoshiro256** drawing the words the kernel drew), ``naive``
(``naive_kernel.naive_statistic``: NumPy's generator in njit, searchsorted rows) and
``reference`` (plain Python, extrapolated); ns/step, steps/s and ``kernel_speedup``
(contender time / kernel time).
"""

from __future__ import annotations

import contextlib
import gc
import os
import random
import sys
import time
from pathlib import Path

import numba
import numpy as np

from saem_repro.oracles.reference import ReferenceSampler, reference_sample_trajectories, reference_statistic
from saem_repro.sampling import drivers, kernels
from saem_repro.sampling.sampler import SaemSampler, iteration_key

from .common import ENV_DELTAS, TARGET_KERNEL_RATE, Config, Rows, set_threads

#: ``benchmarks/``, the folder of ``naive_kernel.py``.
BENCHMARKS_DIR = Path(__file__).resolve().parents[1]


def naive_kernel_module():
    """``benchmarks/naive_kernel.py``, always imported as the top-level module
    ``naive_kernel``: Numba's on-disk cache records a function's module name, and a file
    cached under one name fails to load under another (``benchmarks.naive_kernel``)."""
    here = str(BENCHMARKS_DIR)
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
    set_threads(1)
    try:
        with _one_cpu():
            for env, model in models.items():
                _side_by_side_env(rows, cfg, env, model, nk)
    finally:
        set_threads(numba.config.NUMBA_NUM_THREADS)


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
        best = _time_contenders(cfg, contenders, len(keys), steps_per_key, n_lane)
        m_sub = min(m, cfg.reference_cap)
        best["reference"] = _reference_per_step(cfg, model, ref, pol, m_sub, delta)
        words = float(np.mean([c.sum() for c in counts])) / np.mean(steps_per_key)
        _side_by_side_rows(rows, env, m, m_sub, best, words)


def _time_contenders(cfg: Config, contenders: dict, n_keys: int, steps_per_key: list, n_lane: int) -> dict:
    """Best seconds per env step of each contender ``fn(j)`` (key ``j``), all timed in
    turn in every round. ``steps_per_key``: the kernel's env steps for each key (also the
    floor's); ``naive`` reports its own; ``steps`` runs ``n_lane`` steps on each lane."""
    for fn in contenders.values():
        fn(0)  # compile / warm up
    best = dict.fromkeys(contenders, np.inf)
    for _ in range(max(cfg.repeats, 5)):
        for j in range(n_keys):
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
    return best


def _reference_per_step(cfg: Config, model, ref, pol, m_sub: int, delta: float) -> float:
    """Best seconds per env step of plain Python: sampling plus the O(T^2) statistic, on
    ``m_sub`` trajectories."""
    ref_best = np.inf
    for k in range(cfg.reference_repeats):
        rng = random.Random(3000 + k)
        t0 = time.perf_counter()
        trajs = reference_sample_trajectories(ref, pol, m_sub, rng, "infinite", delta)
        reference_statistic(trajs, model.n_policy_inputs, model.n_actions, "infinite", model.discount, delta)
        ref_best = min(ref_best, (time.perf_counter() - t0) / sum(len(t[0]) for t in trajs))
    return ref_best


#: The ``note`` of each contender's rows.
NOTES = {
    "kernel": "drivers.statistic_serial (packed tables, 4 lanes)",
    "naive": "np.random in njit, searchsorted on cumulative rows, one trajectory at a time",
    "floor": "xoshiro256** words only, {words:.2f} words/step as the kernel",
    "steps": "the kernel's step on its 4 lanes, no lane switching or statistic",
    "reference": "plain Python, {m_sub} trajectories timed",
}


def _side_by_side_rows(rows: Rows, env: str, m: int, m_sub: int, best: dict, words: float) -> None:
    """ns/step, steps/s and time relative to the kernel of every contender, from ``best``
    (seconds per step); ``words``: xoshiro256** words per step the kernel drew."""
    for name, per_step in best.items():
        extrap = name == "reference" and m_sub < m
        note = NOTES[name].format(words=words, m_sub=m_sub)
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
