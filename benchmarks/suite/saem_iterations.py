"""``saem_iterations``: SAEM iterations per second, learning only, ``m`` in {10, 100, 1000}:
:func:`run_saem` with only the first and last iterate evaluated, against the same
iterations as a Python loop (``statistic`` + ``saem_update_q`` + ``policy_from_q``)."""

from __future__ import annotations

import time

import numba
import numpy as np

from saem_repro.sampling.sampler import SaemSampler, iteration_key

from .common import ENV_DELTAS, TARGET_SAEM_RATE, Config, Rows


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
