"""``evaluation``: seconds per exact policy evaluation (the learning curves' cost per
iterate): :func:`make_value_function` on the uniform and a random policy, in batches of
calls of ~10 ms."""

from __future__ import annotations

import statistics

import numpy as np

from saem_repro.evaluation.exact import make_value_function

from .common import TARGET_EVAL_S, Config, Rows, once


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
            while once(lambda: [value(pol) for _ in range(n)]) < 0.01:
                n *= 2
            per_call = []
            total = 0.0
            while len(per_call) < cfg.repeats or total < cfg.eval_min_time:
                dt = once(lambda: [value(pol) for _ in range(n)])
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
