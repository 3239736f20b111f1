"""``jit``: cold compilation against loading from Numba's on-disk cache, in two fresh
interpreters sharing a new ``NUMBA_CACHE_DIR`` (:data:`JIT_PROBE`); per kernel, the
dispatcher's cache hits/misses and compile time."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time

import numba

from .common import Config, Rows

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
