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

Each section is one module of ``benchmarks/suite/`` (``suite.throughput.bench_throughput``
and so on; shared helpers in ``suite.common``, the printed tables in ``suite.report``).
This file is the command line; the suite's public names stay importable from ``bench``
(``bench.Config``, ``bench.Rows``, ``bench.bench_side_by_side``, ...).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# The sections live in benchmarks/suite/ and the comparison kernels in
# benchmarks/naive_kernel.py, both imported as top-level modules (Numba's cache records the
# module name of naive_kernel): put this folder on the path also when this file is imported
# as ``benchmarks.bench``.
if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))

from suite.common import ENV_DELTAS, Config, Rows, default_models, machine_info  # noqa: E402
from suite.evaluation import bench_evaluation  # noqa: E402
from suite.jit import JIT_PROBE, bench_jit  # noqa: E402
from suite.memory import bench_memory  # noqa: E402
from suite.parallel import bench_parallel  # noqa: E402
from suite.report import report  # noqa: E402
from suite.rng_floor import bench_rng_floor  # noqa: E402
from suite.saem_iterations import bench_saem_iterations  # noqa: E402
from suite.side_by_side import bench_side_by_side, naive_kernel_module  # noqa: E402
from suite.throughput import bench_throughput  # noqa: E402
from suite.workflow import REPO, bench_workflow  # noqa: E402

__all__ = [
    "ENV_DELTAS",
    "JIT_PROBE",
    "REPO",
    "SECTIONS",
    "Config",
    "Rows",
    "bench_evaluation",
    "bench_jit",
    "bench_memory",
    "bench_parallel",
    "bench_rng_floor",
    "bench_saem_iterations",
    "bench_side_by_side",
    "bench_throughput",
    "bench_workflow",
    "machine_info",
    "main",
    "naive_kernel_module",
    "report",
]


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
    models = default_models()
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
