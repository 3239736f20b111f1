"""pytest-benchmark wrappers around the main measurements of ``python benchmarks/bench.py``.

Not part of the default test run (``testpaths = ["tests"]``); run with

    python -m pytest benchmarks/ --benchmark-only

The full side-by-side comparison, targets and csv are produced by ``benchmarks.bench``;
these wrappers give pytest-benchmark's statistics and its ``--benchmark-compare`` history
for the same calls. The assertions only check that each call did its work.
"""

from __future__ import annotations

import random

import numpy as np
import pytest
from bench import ENV_DELTAS

from saem_repro.evaluation.exact import make_value_function
from saem_repro.models import chain, hallway
from saem_repro.oracles.reference import ReferenceSampler, reference_sample_trajectories, reference_statistic
from saem_repro.oracles.vectorized import VectorizedSampler
from saem_repro.sampling.sampler import SaemSampler, iteration_key

ENVS = ("chain", "hallway")


@pytest.fixture(scope="module")
def models():
    return {"chain": chain(), "hallway": hallway()}


@pytest.mark.parametrize("env", ENVS)
@pytest.mark.parametrize("m", [100, 10_000])
def test_numba_statistic(benchmark, models, env, m):
    model = models[env]
    sampler = SaemSampler(model, delta=ENV_DELTAS[env])
    pol = model.uniform_policy()
    sampler.statistic(pol, 10, 0)  # compile or load outside the timing
    res = benchmark(sampler.statistic, pol, m, iteration_key(0, 1))
    benchmark.extra_info["env_steps"] = res.env_steps
    assert res.env_steps >= m and np.all(np.isfinite(res.S))


@pytest.mark.parametrize("env", ENVS)
def test_vectorized_statistic(benchmark, models, env):
    model = models[env]
    sampler = VectorizedSampler(model, delta=ENV_DELTAS[env])
    res = benchmark(sampler.statistic, model.uniform_policy(), 1000, 1)
    benchmark.extra_info["env_steps"] = res.env_steps
    assert res.env_steps >= 1000 and np.all(np.isfinite(res.S))


@pytest.mark.parametrize("env", ENVS)
def test_reference_statistic(benchmark, models, env):
    model = models[env]
    ref = ReferenceSampler(model)
    delta = ENV_DELTAS[env]
    pol = model.uniform_policy()

    def run():
        trajs = reference_sample_trajectories(ref, pol, 20, random.Random(1), "infinite", delta)
        return reference_statistic(
            trajs, model.n_policy_inputs, model.n_actions, "infinite", model.discount, delta
        )

    S = benchmark.pedantic(run, rounds=3, warmup_rounds=1)
    assert len(S) == model.n_policy_inputs and all(np.isfinite(v) for row in S for v in row)


@pytest.mark.parametrize("env", ENVS)
def test_exact_evaluation(benchmark, models, env):
    model = models[env]
    value = make_value_function(model)
    v = benchmark(value, model.uniform_policy())
    assert np.isfinite(v) and v >= 0.0


def test_rng_floor(benchmark):
    """NumPy's generator alone, for 3 million uniforms (Hallway at m = 1e4 uses ~3e6)."""
    rng = np.random.default_rng(0)
    buf = np.empty(3_000_000)
    benchmark(rng.random, out=buf)
    assert 0.0 <= buf.min() and buf.max() < 1.0
