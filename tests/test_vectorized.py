"""The NumPy-vectorised SAEM statistic (saem_repro.oracles.vectorized) against the exact E[S].

Monte Carlo bound: the statistic is the mean of ``m`` i.i.d. per-trajectory terms, so each
entry is compared with ``expected_statistic`` within ``Z = 5`` standard errors estimated
from those terms (plus the exact evaluation's truncation bound). The normal limit behind
"5 SE" needs many non-zero terms. Under the uniform policy most Hallway trajectories never
reach the goal, so every entry's terms are mostly zero and the few non-zero ones are
products of a visit count and a discounted reward sum: a very skewed mean, whose
t-statistic has a long *left* tail (with 20 000 trajectories, entries with ~100 non-zero
terms reach t = -15; with ~1000, t = -4.8 in 24 seeds). The per-entry check is therefore
made where at least ``MIN_NONZERO`` terms are non-zero (|t| <= 3.6 over 24 seeds there),
and the total ``sum_xu S`` -- every trajectory's term -- is checked as well. The chain's
entries all qualify.
"""

from __future__ import annotations

import numpy as np
import pytest

from saem_repro.evaluation.expected_statistic import expected_statistic
from saem_repro.models import chain, hallway
from saem_repro.oracles.vectorized import InverseCdf, VectorizedSampler
from saem_repro.sampling.sampler import SaemSampler

Z = 5.0
MIN_NONZERO = 2000


@pytest.fixture(scope="module")
def models():
    return {"chain": chain(), "hallway": hallway()}


CASES = [
    # (env, variant, delta, horizon, m)
    ("chain", "infinite", None, None, 20_000),  # delta = gamma: b(t) == 1 (Section 6)
    ("hallway", "infinite", 0.99, None, 20_000),  # b(t) = (0.95/0.99)^t
    ("chain", "finite", None, 20, 10_000),  # eqs. 33-34
    ("chain", "terminal", None, None, 20_000),  # eqs. 15-16
]


@pytest.mark.parametrize("env, variant, delta, horizon, m", CASES)
def test_mean_matches_expected_statistic(models, env, variant, delta, horizon, m):
    model = models[env]
    pol = model.uniform_policy()
    vec = VectorizedSampler(model, variant=variant, delta=delta, horizon=horizon)
    terms, T = vec.contributions(pol, m, np.random.default_rng(20090614))
    exact = expected_statistic(model, pol, variant=variant, delta=delta, horizon=horizon)
    assert terms.shape == (m, model.n_policy_inputs, model.n_actions)
    mean = terms.mean(axis=0)
    se = terms.std(axis=0, ddof=1) / np.sqrt(m)
    slack = exact.truncation_bound + 1e-12
    well_sampled = (terms != 0).sum(axis=0) >= MIN_NONZERO
    assert well_sampled.any()  # the check below is not vacuous
    err = np.abs(mean - exact.S)
    bad = well_sampled & (err > Z * se + slack)
    assert not bad.any(), (np.argwhere(bad), mean[bad], exact.S[bad], se[bad])
    total = terms.sum(axis=(1, 2))
    assert abs(total.mean() - exact.S.sum()) <= Z * total.std(ddof=1) / np.sqrt(m) + mean.size * slack
    if variant == "finite":
        assert np.all(T == horizon)


@pytest.mark.parametrize("env, delta", [("chain", None), ("hallway", 0.99)])
def test_consumes_the_documented_number_of_uniforms(models, env, delta):
    """One ``Generator`` uniform per draw, as many as ``VectorizedSampler.uniforms_used``
    (for an MDP the kernels' number of words): the generator's state afterwards equals
    that of a twin that drew exactly that many."""
    model = models[env]
    vec = VectorizedSampler(model, delta=delta)
    rng, twin = np.random.default_rng(3), np.random.default_rng(3)
    res = vec.statistic(model.uniform_policy(), 500, rng)
    twin.random(vec.uniforms_used(res.env_steps, 500))
    if not model.is_pomdp:
        assert vec.uniforms_used(res.env_steps, 500) == SaemSampler(model, delta=delta).uniforms_used(
            res.env_steps, 500
        )
    assert rng.bit_generator.state == twin.bit_generator.state
    assert res.n_trajectories == 500 and res.S.shape == (model.n_policy_inputs, model.n_actions)


def test_pure_function_of_seed(models):
    model = models["hallway"]
    vec = VectorizedSampler(model, delta=0.99)
    pol = model.uniform_policy()
    a, b, c = (vec.statistic(pol, 300, seed) for seed in (11, 11, 12))
    assert np.array_equal(a.S, b.S) and a.env_steps == b.env_steps
    assert not np.array_equal(a.S, c.S)


def test_inverse_cdf_equals_searchsorted():
    """The guide-table search returns exactly the inverse CDF, ``searchsorted(cum, u, "right")``
    over the row's positive entries, including at cell boundaries and for clustered tiny
    probabilities (the case that needs forward steps)."""
    rng = np.random.default_rng(0)
    probs = rng.random((6, 12)) ** 10
    probs[rng.random(probs.shape) < 0.4] = 0.0
    probs[:, 3] += 1e-9
    probs[0] = 0.0
    probs[0, [2, 5, 7, 8]] = [1e-6, 2e-6, 0.5, 0.5 - 3e-6]
    table = InverseCdf(probs, cells=8)
    rows = rng.integers(0, 6, 50_000)
    u = rng.random(50_000)
    u[:64] = np.arange(64) / 64  # exact cell boundaries
    got = table.outcome[table.positions(rows, u)]
    want = np.empty_like(rows)
    for r in range(6):
        sel = rows == r
        cols = np.flatnonzero(probs[r] > 0)
        cum = np.cumsum(probs[r, cols])
        cum /= cum[-1]
        cum[-1] = 1.0
        want[sel] = cols[np.searchsorted(cum, u[sel], side="right")]
    assert np.array_equal(got, want)
    assert np.all(probs[rows, got] > 0)  # never an impossible outcome


def test_rejects_bad_arguments(models):
    model = models["chain"]
    with pytest.raises(ValueError, match="delta"):
        VectorizedSampler(model, delta=0.5)
    vec = VectorizedSampler(model)
    with pytest.raises(ValueError, match="m"):
        vec.statistic(model.uniform_policy(), 0, 1)
    with pytest.raises(ValueError, match="shape"):
        vec.statistic(np.full((3, 2), 0.5), 10, 1)
    with pytest.raises(ValueError, match="power of two"):
        InverseCdf(np.ones((2, 3)), cells=3)
