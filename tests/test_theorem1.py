"""Theorem 1 (eqs. 17-27) and eq. (8), checked numerically.

The exact likelihoods come from the truncated double sums over ``E[r_t]`` (forward
propagation); the values ``V`` from the linear solves. Agreement to 1e-10 is therefore a
check of the theorem *and* of both computations. Monte Carlo comparisons use the exact
binomial standard error ``sqrt(p(1-p)/n)`` of a mean of ``n`` Bernoulli(p) draws and a
``Z = 5`` bound (false-failure probability ~6e-7 each under the normal limit, valid here
because every ``n p`` is in the hundreds or more).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import random_model as _random_model
from conftest import random_policy
from scipy.stats import binomtest

from saem_repro.analysis.theorem1 import (
    SHIFT,
    THEOREM1_COLUMNS,
    check_delta,
    mixture_likelihood_exact,
    mixture_likelihood_mc,
    original_likelihood_exact,
    samples_for_precision,
    theorem1_policies,
    theorem1_table,
    truncation_horizon,
    wilson_interval,
    write_theorem1,
)
from saem_repro.evaluation.exact import PolicyError, policy_value
from saem_repro.models import chain
from saem_repro.models.hallway import hallway as build_hallway
from saem_repro.models.tabular import TabularModel

Z = 5.0


def random_model(seed, S=5, A=3, n_obs=None, gamma=0.9):
    """Rewards in [-2, 5]: the [0, 1] scaling of eq. (5) is then a genuine affine map."""
    return _random_model(seed, S=S, A=A, n_obs=n_obs, gamma=gamma, r_range=(-2.0, 5.0), p_support=3)


@pytest.fixture(scope="module")
def hallway():
    return build_hallway()


def _cases(hallway):
    yield chain(), chain().uniform_policy(), (0.991, 0.995, 0.999)
    yield chain(), random_policy(chain(), 1), (0.993,)
    yield hallway, hallway.uniform_policy(), (0.951, 0.97, 0.99)
    yield hallway, random_policy(hallway, 2), (0.96,)
    for seed in range(3):
        mdp = random_model(seed, gamma=0.8 + 0.05 * seed)
        yield mdp, random_policy(mdp, seed), (mdp.discount + 0.01, 0.97)
        pomdp = random_model(10 + seed, n_obs=3, gamma=0.9)
        yield pomdp, random_policy(pomdp, seed), (0.905, 0.95, 0.99)


def test_mixture_likelihood_ratio_is_one_minus_gamma_over_delta(hallway):
    """Eq. (26): p(R=1) = (1 - gamma/delta) V(pi), V with scaled rewards."""
    for model, pi, deltas in _cases(hallway):
        v01 = policy_value(model, pi, rewards=model.scaled_rewards())
        for delta in deltas:
            lik = mixture_likelihood_exact(model, pi, delta)
            expected = 1.0 - model.discount / delta
            err = abs(lik.value / v01 - expected)
            assert err <= 1e-10, (model.name, delta, err)
            # ... and within the stated truncation bound (plus float rounding).
            assert abs(lik.value - expected * v01) <= lik.truncation_bound + 1e-14


def test_original_identity_value_equals_likelihood_over_one_minus_gamma(hallway):
    """Eq. (8): V = p(R=1) / (1 - gamma) with p(T) = (1-gamma) gamma^T."""
    for model, pi, _ in _cases(hallway):
        v01 = policy_value(model, pi, rewards=model.scaled_rewards())
        orig = original_likelihood_exact(model, pi)
        assert abs(v01 - orig.value / (1 - model.discount)) <= 1e-10
        assert abs(orig.value - (1 - model.discount) * v01) <= orig.truncation_bound + 1e-14


def test_truncation_horizon_is_minimal_and_bound_is_honest():
    model, pi = chain(), chain().uniform_policy()
    for ratio, tol in [(0.99, 1e-13), (0.5, 1e-3), (0.999, 1e-9)]:
        t_max = truncation_horizon(ratio, tol)
        assert ratio ** (t_max + 1) <= tol < ratio**t_max
    coarse = mixture_likelihood_exact(model, pi, 0.995, tol=1e-4)
    fine = mixture_likelihood_exact(model, pi, 0.995, tol=1e-14)
    assert coarse.truncation_bound <= 1e-4 and coarse.t_max < fine.t_max
    # The neglected tail is nonnegative and no larger than the bound.
    assert 0.0 <= fine.value - coarse.value <= coarse.truncation_bound


@pytest.mark.parametrize("which", ["chain", "hallway", "random_pomdp"])
def test_mixture_monte_carlo_matches_exact(which, hallway):
    """MC estimate vs exact p within 5 binomial standard errors; the returned interval at
    confidence 1 - 1e-6 must cover p (its failure probability is ~1e-6 for any seed)."""
    if which == "chain":
        model, pi, delta, n = chain(), chain().uniform_policy(), 0.995, 100_000
    elif which == "hallway":
        model, pi, delta, n = hallway, hallway.uniform_policy(), 0.99, 200_000
    else:
        model = random_model(4, n_obs=3, gamma=0.9)
        pi, delta, n = random_policy(model, 5), 0.95, 100_000
    p = mixture_likelihood_exact(model, pi, delta).value
    mc = mixture_likelihood_mc(model, pi, delta, n, seed=123, confidence=1 - 1e-6)
    assert n * p > 300
    assert mc.n_samples == n and mc.estimate == mc.n_hits / n
    assert abs(mc.estimate - p) <= Z * np.sqrt(p * (1 - p) / n)
    assert mc.ci_low <= p <= mc.ci_high


def delay_line(k, gamma):
    """Deterministic line 0 -> 1 -> ... -> k+1 (absorbing); the only reward (1) is paid on
    the step taken in state k, so E[r_t] = 1 if t == k else 0 and, by eqs. (19)-(22),
    p(R=1) = a(T >= k) b(k) = delta^k (1 - gamma/delta) (gamma/delta)^k = (1 - gamma/delta) gamma^k."""
    S = k + 2
    P = np.zeros((1, S, S))
    P[0, np.arange(S), np.minimum(np.arange(S) + 1, S - 1)] = 1.0
    R = np.zeros((1, S, S))
    R[0, k, k + 1] = 1.0
    start = np.eye(S)[0]
    return TabularModel(P=P, R=R, start=start, discount=gamma, name=f"line{k}")


@pytest.mark.parametrize("k", [0, 3])
def test_mc_sampler_on_a_delay_line_matches_the_hand_derived_likelihood(k):
    """Sensitive to off-by-one errors in T, t or the reward step: each would change p by a
    factor delta or gamma/delta (here >= 25%), far beyond 5 standard errors (~3.5%)."""
    gamma, delta, n = 0.5, 0.75, 100_000
    model = delay_line(k, gamma)
    pi = np.ones((model.n_states, 1))
    p = (1 - gamma / delta) * gamma**k
    lik = mixture_likelihood_exact(model, pi, delta)
    assert 0.0 <= p - lik.value <= lik.truncation_bound + 1e-15  # the tail is what is missing
    mc = mixture_likelihood_mc(model, pi, delta, n, seed=k)
    assert abs(mc.estimate - p) <= Z * np.sqrt(p * (1 - p) / n)


def test_mc_95_percent_interval_is_calibrated():
    """Over 200 independent replications the 95% Wilson interval covers the exact p about
    190 times; coverage count ~ Binomial(200, ~0.95), sd ~3.1, so >= 175 is a 5-sd bound."""
    model = random_model(7, S=4, A=2, gamma=0.8)
    pi = random_policy(model, 8)
    delta = 0.9
    p = mixture_likelihood_exact(model, pi, delta).value
    seeds = np.random.SeedSequence(2024).spawn(200)
    covers = 0
    for ss in seeds:
        mc = mixture_likelihood_mc(model, pi, delta, 2000, seed=ss)
        covers += mc.ci_low <= p <= mc.ci_high
    assert 175 <= covers <= 200, covers


def test_wilson_interval_matches_scipy():
    for hits, n in [(0, 50), (3, 50), (25, 50), (50, 50), (166, 100_000)]:
        ref = binomtest(hits, n).proportion_ci(confidence_level=0.95, method="wilson")
        lo, hi = wilson_interval(hits, n, 0.95)
        assert lo == pytest.approx(ref.low, abs=1e-12) and hi == pytest.approx(ref.high, abs=1e-12)


def test_theorem1_table_columns_and_identities():
    model = chain()
    policies = theorem1_policies(model, learned=np.tile([0.9, 0.1], (5, 1)), n_random=2, seed=1)
    assert list(policies) == ["uniform", "dirichlet-1", "dirichlet-2", "learned"]
    for pol in policies.values():
        assert pol.shape == (5, 2) and np.allclose(pol.sum(axis=1), 1.0)
    df = theorem1_table(model, policies, deltas=[0.995, 0.999], n_mc=3000, seed=0)
    assert tuple(df.columns) == THEOREM1_COLUMNS and len(df) == 8
    assert (df["ratio_error"] <= 1e-10).all() and (df["original_identity_error"] <= 1e-10).all()
    np.testing.assert_allclose(df["expected_ratio"], 1 - 0.99 / df["delta"], rtol=1e-15)
    for name, pol in policies.items():
        rows = df[df["policy"] == name]
        np.testing.assert_allclose(rows["value_original_units"], policy_value(model, pol), rtol=1e-10)
    assert df["mc_covers"].dtype == bool
    assert (df["mc_ci_low"] <= df["likelihood_mc"]).all() and (df["likelihood_mc"] <= df["mc_ci_high"]).all()
    # Each row has its own MC stream: identical (policy, delta) inputs never reuse draws.
    again = theorem1_table(
        model, {"u1": model.uniform_policy(), "u2": model.uniform_policy()}, deltas=[0.995], n_mc=3000, seed=0
    )
    assert again["likelihood_mc"].iloc[0] != again["likelihood_mc"].iloc[1]


# Full tier for Hallway (its Monte Carlo columns at full size); the chain stays fast.
@pytest.mark.parametrize("env", ["chain", pytest.param("hallway", marks=pytest.mark.slow)])
def test_mc_column_has_the_power_to_reject_a_delta_shifted_by_0002(env, hallway):
    """With the pilot-sized sample every interval is at most 2 % of p wide (half-width) and
    excludes the exact likelihood of delta -/+ 0.002 (on Hallway 4.8 % away from p at
    delta = 0.99, i.e. about 4.7 standard errors); the estimate stays within 4 standard
    errors of the exact p."""
    from saem_repro.learners.saem import run_saem

    if env == "chain":
        model, delta = chain(), 0.995
        pol = model.uniform_policy()
    else:
        model, delta = hallway, 0.99
        pol = run_saem(model, 1000, 15, seed=0, delta=0.99).policy  # value ~0.55: p ~ 0.02
    df = theorem1_table(model, {"p": pol}, deltas=[delta], n_mc=100_000, seed=3, rel_halfwidth=0.02)
    row = df.iloc[0]
    assert row["mc_rel_halfwidth"] <= 0.02
    assert row["mc_rejects_shift"]
    p = row["likelihood_exact"]
    for d2 in (delta - SHIFT, delta + SHIFT):
        p2 = mixture_likelihood_exact(model, pol, d2).value
        assert not row["mc_ci_low"] <= p2 <= row["mc_ci_high"]
    assert abs(row["likelihood_mc"] - p) <= 4 * np.sqrt(p * (1 - p) / row["n_mc"])


def test_samples_for_precision():
    from scipy.stats import norm

    z = norm.ppf(0.975)
    n = samples_for_precision(0.01, 0.02)
    assert n == int(np.ceil(z * z * 0.99 / (0.0004 * 0.01)))
    with pytest.raises(ValueError, match="p"):
        samples_for_precision(0.0)


def test_write_theorem1_outputs(tmp_path):
    model = chain()
    df = theorem1_table(model, theorem1_policies(model, n_random=1), deltas=[0.995], n_mc=1000, seed=0)
    csv, md, tex = tmp_path / "t.csv", tmp_path / "sub" / "t.md", tmp_path / "t.tex"
    write_theorem1(df, csv, md, tex)
    back = pd.read_csv(csv)
    pd.testing.assert_frame_equal(back, df, check_exact=True)  # floats round-trip exactly
    lines = md.read_text().splitlines()
    assert len(lines) == 2 + len(df)
    assert all(line.count("|") == len(df.columns) + 1 for line in lines)
    assert lines[0].startswith("| env | policy | gamma | delta |")
    text = tex.read_text()
    assert "\\begin{tabular}" in text and "ratio\\_error" in text
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["t.csv", "t.md", "t.tex"]


# -- error paths ----------------------------------------------------------------------------


def test_delta_must_lie_strictly_between_gamma_and_one():
    model, pi = chain(), chain().uniform_policy()
    for bad in (0.99, 0.5, 1.0, 1.2, float("nan")):
        with pytest.raises(ValueError, match="gamma < delta < 1"):
            mixture_likelihood_exact(model, pi, bad)
        with pytest.raises(ValueError, match="gamma < delta < 1"):
            mixture_likelihood_mc(model, pi, bad, 10, seed=0)
    with pytest.raises(ValueError, match="gamma < delta < 1"):
        theorem1_table(model, {"u": pi}, deltas=[0.995, 0.9], n_mc=10)
    assert check_delta(model, 0.995) == 0.995


def test_bad_policy_and_sizes_are_rejected(hallway):
    with pytest.raises(PolicyError, match=r"expected shape \(21, 5\)"):
        mixture_likelihood_exact(hallway, np.full((60, 5), 0.2), 0.99)
    with pytest.raises(PolicyError, match=r"expected shape \(5, 2\)"):
        mixture_likelihood_mc(chain(), np.full((5, 3), 1 / 3), 0.995, 10, seed=0)
    with pytest.raises(PolicyError):
        theorem1_policies(chain(), learned=np.full((5, 2), 0.7))
    with pytest.raises(ValueError, match="n_samples"):
        mixture_likelihood_mc(chain(), chain().uniform_policy(), 0.995, 0, seed=0)
    with pytest.raises(ValueError, match="tol"):
        mixture_likelihood_exact(chain(), chain().uniform_policy(), 0.995, tol=0.0)


def test_csr_sampling_tables_equal_the_dense_ones(hallway):
    """The Monte Carlo sampler's inverse-CDF tables built from the CSR non-zeros are the
    dense construction's, entry for entry (so the Monte Carlo column is unchanged)."""
    from saem_repro.analysis.theorem1 import _csr_cumulative, _sparse_cumulative

    for model in (hallway, random_model(4, n_obs=3), chain()):
        A = model.n_actions
        pairs = [(model.transitions, model.P)] + ([(model.observations, model.O)] if model.is_pomdp else [])
        for csr, dense in pairs:
            got, want = _csr_cumulative(csr, A), _sparse_cumulative(dense)
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])


# Full tier: Hallway twice, with and without dense views, 2·10⁴ Monte Carlo draws each
@pytest.mark.slow
def test_theorem1_without_dense_views_agrees(hallway, monkeypatch):
    """The exact likelihoods, the value and the Monte Carlo estimate on the same model with
    and without its dense views; the table's identities hold on the sparse path."""
    from saem_repro.models import sparse, tabular

    pol = random_policy(hallway, 3)
    d = 0.97
    dense = (
        mixture_likelihood_exact(hallway, pol, d).value,
        original_likelihood_exact(hallway, pol).value,
        mixture_likelihood_mc(hallway, pol, d, 20_000, seed=5),
    )
    df_dense = theorem1_table(hallway, {"p": pol}, deltas=[d], n_mc=2000, seed=0)
    for mod in (tabular, sparse):
        monkeypatch.setattr(mod, "DENSE_VIEW_MAX_BYTES", 0)
    assert not hallway.has_dense_view
    with pytest.raises(tabular.ModelError, match="model.P"):
        _ = hallway.P
    assert mixture_likelihood_exact(hallway, pol, d).value == pytest.approx(dense[0], rel=1e-10)
    assert original_likelihood_exact(hallway, pol).value == pytest.approx(dense[1], rel=1e-10)
    assert mixture_likelihood_mc(hallway, pol, d, 20_000, seed=5) == dense[2]  # same tables, same draws
    df = theorem1_table(hallway, {"p": pol}, deltas=[d], n_mc=2000, seed=0)
    assert df["ratio_error"].iloc[0] <= 1e-10 and df["original_identity_error"].iloc[0] <= 1e-10
    for col in ("value", "likelihood_exact", "original_likelihood"):
        assert df[col].iloc[0] == pytest.approx(df_dense[col].iloc[0], rel=1e-10)
    assert df["likelihood_mc"].iloc[0] == df_dense["likelihood_mc"].iloc[0]


# Full tier: a model past the dense-view limit
@pytest.mark.slow
def test_theorem1_on_a_model_beyond_the_dense_view_limit(monkeypatch):
    """Grid navigation with its dense ``P`` (82 MB) over a lowered limit: the exact
    likelihood / value ratio is ``1 - gamma/delta`` and the Monte Carlo estimate lies within
    ``Z`` standard errors of the exact likelihood."""
    from saem_repro.models import sparse, tabular
    from saem_repro.models.registry import load_env

    model = load_env("gridnav:40")
    for mod in (tabular, sparse):
        monkeypatch.setattr(mod, "DENSE_VIEW_MAX_BYTES", 20_000_000)
    assert not model.has_dense_view
    pol = random_policy(model, 1)
    df = theorem1_table(model, {"p": pol}, deltas=[0.97], n_mc=200_000, seed=0)
    row = df.iloc[0]
    assert row["ratio_error"] <= 1e-10 and row["original_identity_error"] <= 1e-10
    p = row["likelihood_exact"]
    assert abs(row["likelihood_mc"] - p) <= Z * np.sqrt(p * (1 - p) / row["n_mc"])
