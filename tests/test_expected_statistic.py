"""The exact E-step statistic on models without dense views
(saem_repro.evaluation.expected_statistic, its sparse path)."""

import numpy as np
import pytest

from saem_repro.errors import ModelError
from saem_repro.evaluation.expected_statistic import expected_statistic
from saem_repro.models import chain, hallway, sparse, tabular, tiger
from saem_repro.models.registry import load_env
from tests.conftest import random_model


def _lower_limit(monkeypatch, limit: int) -> None:
    monkeypatch.setattr(tabular, "DENSE_VIEW_MAX_BYTES", limit)
    monkeypatch.setattr(sparse, "DENSE_VIEW_MAX_BYTES", limit)


# Full tier for Hallway (the marker tensor of 60 states); the smaller models stay fast.
@pytest.mark.parametrize(
    "name", ["chain", "tiger", pytest.param("hallway", marks=pytest.mark.slow), "random_pomdp"]
)
@pytest.mark.parametrize("variant", ["infinite", "finite", "terminal"])
def test_sparse_path_agrees_with_the_dense_one(name, variant, monkeypatch):
    """The same model and policy with and without its dense views, entry by entry."""
    model = {
        "chain": chain,
        "tiger": tiger,
        "hallway": hallway,
        "random_pomdp": lambda: random_model(3, S=7, A=3, n_obs=4, action_dependent_O=True),
    }[name]()
    pi = np.random.default_rng(1).dirichlet(np.ones(model.n_actions), size=model.n_policy_inputs)
    kw = {"variant": variant, "horizon": 25 if variant == "finite" else None, "tol": 1e-8}
    dense = expected_statistic(model, pi, **kw)
    # the dense views refused, the marker tensor (a few kB here) allowed
    monkeypatch.setattr(tabular, "DENSE_VIEW_MAX_BYTES", 0)
    assert not model.has_dense_view
    got = expected_statistic(model, pi, **kw)
    assert got.t_max == dense.t_max
    np.testing.assert_allclose(got.S, dense.S, rtol=1e-10, atol=1e-13)


def test_large_model_total_matches_the_reward_recursion(monkeypatch):
    """A grid navigation POMDP whose dense ``P`` exceeds the (lowered) view limit: the
    entries of ``E[S]`` sum to ``sum_t coef_t (t + 1) E[r_t]`` (every step counts ``t + 1``
    visits), with ``E[r_t]`` propagated by hand on the sparse blocks."""
    model = load_env("gridnav:40")
    A, S = model.n_actions, model.n_states
    _lower_limit(monkeypatch, 20_000_000)  # dense P is 82 MB, the marker tensor 15 MB
    with pytest.raises(ModelError, match="model.P"):
        _ = model.P
    pi = np.random.default_rng(2).dirichlet(np.ones(A), size=model.n_policy_inputs)
    H = 30
    got = expected_statistic(model, pi, variant="finite", horizon=H)
    t = model.transitions
    # r01[s, u] = sum_s' P[u, s, s'] R01[u, s, s'], row by row of the CSR data
    rows = np.repeat(np.arange(A * S), np.diff(t.indptr))
    r01 = np.bincount(rows, weights=t.data * model.scaled_transition_rewards(), minlength=A * S)
    r01 = r01.reshape(A, S).T  # (S, A)
    blocks, obs = model.transition_blocks(), model.observation_blocks()
    d = model.start[:, None] * model.initial_observation  # law of (s_t, o_t)
    total = 0.0
    for step in range(H + 1):
        q = d @ pi  # law of (s_t, u_t)
        total += (step + 1) / (H + 1) * float((q * r01).sum())
        d = sum((blocks[u].T @ q[:, u])[:, None] * obs[u].toarray() for u in range(A))
    assert got.S.sum() == pytest.approx(total, rel=1e-10)
    assert np.all(got.S >= 0.0)


def test_marker_tensor_beyond_the_limit_is_refused(monkeypatch):
    model = load_env("gridnav:40")
    _lower_limit(monkeypatch, 1_000_000)
    pi = model.uniform_policy()
    with pytest.raises(ModelError, match=r"expected_statistic: the marker tensor .*\(limit 1 MB\)"):
        expected_statistic(model, pi, variant="finite", horizon=3)
