"""The sections of the benchmark suite, one module each; ``benchmarks/bench.py`` is the
command line that runs them.

* :mod:`.common` -- environments, targets, :class:`~.common.Config`, :class:`~.common.Rows`,
  the machine description and the timing helpers;
* :mod:`.side_by_side`, :mod:`.saem_iterations`, :mod:`.memory`, :mod:`.throughput`,
  :mod:`.rng_floor`, :mod:`.parallel`, :mod:`.evaluation`, :mod:`.jit` (the JIT probe),
  :mod:`.workflow` -- one benchmark each, ``bench_<section>(rows, cfg, ...)``;
* :mod:`.report` -- the printed tables.

Imported as the top-level package ``suite`` (``benchmarks/`` on ``sys.path``, as for
``naive_kernel``).
"""
