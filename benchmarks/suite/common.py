"""What every section of the benchmark suite shares: the environments, the targets, the
run's sizes (:class:`Config`), the tidy rows (:class:`Rows`), the machine description and
the timing helpers.

Timing method: one warm-up call, then at least ``repeats`` timed calls and at least
``min_time`` seconds of them, with the garbage collector off during each call (as
:mod:`timeit` does).
"""

from __future__ import annotations

import gc
import inspect
import os
import platform
import statistics
import time
from datetime import UTC, datetime
from pathlib import Path

import numba
import numpy as np
import pandas as pd

from saem_repro.models import chain, hallway
from saem_repro.models.registry import EXPERIMENTS
from saem_repro.sampling.sampler import SaemSampler

#: Environments and the length parameter of the paper's experiments (Section 6), from the
#: experiment registry (the chain's delta = gamma, b(t) == 1).
ENV_DELTAS = {env: EXPERIMENTS[env].resolved_delta() for env in ("chain", "hallway")}

#: Targets (string form ``<op><value>``, checked by :func:`meets`).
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


def meets(value: float, target: str) -> bool | None:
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
                "meets_target": meets(value, target),
                "extrapolated": bool(extrapolated),
                "note": note,
            }
        )

    def frame(self, machine: dict) -> pd.DataFrame:
        frame = pd.DataFrame(self.rows, columns=COLUMNS)
        for key, val in machine.items():
            frame[key] = val
        return frame


def timed(call, repeats: int, min_time: float, max_calls: int = 200):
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


def rate_stats(runs) -> tuple[float, float]:
    """Best and median of ``steps / seconds`` over ``runs = [(seconds, steps), ...]``."""
    rates = [steps / dt for dt, steps in runs]
    return max(rates), statistics.median(rates)


def default_models() -> dict:
    """The two environments of the benchmarks, by name."""
    return {"chain": chain(), "hallway": hallway()}


def set_threads(n: int) -> None:
    """Numba's thread count for the calls that follow."""
    numba.set_num_threads(n)


#: Whether ``SaemSampler.statistic`` takes ``parallel=`` (serial/threaded kernel choice).
HAS_PARALLEL_FLAG = "parallel" in inspect.signature(SaemSampler.statistic).parameters


def run_statistic(sampler: SaemSampler, pol, m: int, key: int, parallel: bool | None = None):
    """``sampler.statistic``; ``parallel`` (None: the sampler's own choice) if supported."""
    if parallel is None or not HAS_PARALLEL_FLAG:
        return sampler.statistic(pol, m, key)
    return sampler.statistic(pol, m, key, parallel=parallel)


def kernel_used(sampler: SaemSampler, m: int) -> str:
    """Which kernel the sampler's default choice runs for ``m`` trajectories (for notes)."""
    if not HAS_PARALLEL_FLAG:
        return "statistic_parallel"
    return "statistic_parallel" if sampler.threads_pay(m) else "statistic_serial"


def once(fn) -> float:
    """Seconds of one call of ``fn()``."""
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0
