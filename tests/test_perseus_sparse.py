"""Perseus on the sparse model: a model too large for dense views, and sparse-built models.

The large model is a noisy ring POMDP built with :meth:`TabularModel.from_sparse`; its dense
``(A, S, S)`` arrays would need 21.6 GB, so every step of the solver (belief collection,
blind policies, backups, policy graphs, bounds, simulation) has to run from the CSR matrices.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse
from conftest import random_model

from saem_repro.errors import ModelError
from saem_repro.models import hallway, tiger
from saem_repro.models.tabular import TabularModel
from saem_repro.planners import perseus as ps


def noisy_ring(S: int, gamma: float = 0.9, goal: int = 3, start=(3, 10)) -> TabularModel:
    """A ring of ``S`` cells: ``left`` / ``right`` move one cell (p 0.8), stay (0.1) or
    move two (0.1); ``wait`` stays. Arriving in a goal cell ``s' < goal`` pays +1, any
    other move -0.05. Observations ``goal``, ``landmark`` (``s' % 10 == 0``), ``nothing``,
    right with probability 0.9. Start uniform on ``start``. Rows have 3 or 1 successors."""
    s = np.arange(S)
    rows, cols, vals, rew = [], [], [], []
    for a, step in enumerate((-1, 1)):
        for d, p in ((step, 0.8), (0, 0.1), (2 * step, 0.1)):
            t = (s + d) % S
            rows.append(a * S + s)
            cols.append(t)
            vals.append(np.full(S, p))
            rew.append(np.where(t < goal, 1.0, -0.05))
    rows.append(2 * S + s)
    cols.append(s)
    vals.append(np.ones(S))
    rew.append(np.where(s < goal, 1.0, 0.0))
    rows, cols, vals, rew = map(np.concatenate, (rows, cols, vals, rew))
    P = scipy.sparse.csr_array((vals, (rows, cols)), shape=(3 * S, S))
    R = scipy.sparse.csr_array((rew, (rows, cols)), shape=(3 * S, S))
    kind = np.where(s < goal, 0, np.where(s % 10 == 0, 1, 2))
    O = np.full((S, 3), 0.05)
    O[s, kind] = 0.9
    b0 = np.zeros(S)
    b0[start[0] : start[1]] = 1.0 / (start[1] - start[0])
    return TabularModel.from_sparse(
        P, R, b0, gamma, scipy.sparse.csr_array(np.tile(O, (3, 1))), name=f"ring{S}"
    )


# Full tier: a 30,000-state model
@pytest.mark.slow
def test_large_sparse_model_bounds_against_simulation():
    """30,000 states (dense P and R: 21.6 GB each): a few stages; the lower bound at the start does
    not exceed the simulated value of the greedy policy, nor the upper bound fall below
    it, beyond the 95 % half-width and the truncation bound; and the stages improved on the
    blind policies (the comparison has teeth)."""
    model = noisy_ring(30_000)
    for view in ("P", "R"):
        with pytest.raises(ModelError, match=f"model.{view}: the dense"):
            getattr(model, view)
    res = ps.perseus(model, stages=3, n_beliefs=60, seed=0, upper_points=20, upper_sweeps=1)
    assert len(res.trace) == 3 and res.alphas.shape[1] == 30_000
    table = ps.solve_table(model, res, n_episodes=2000, seed=1)
    for row in table.itertuples():
        slack = row.simulated_ci95 + row.truncation_bound
        assert row.lower_bound <= row.simulated_mean + slack
        assert row.upper_bound >= row.simulated_mean - slack
        assert row.lower_bound <= row.upper_bound
    blind, _ = ps.blind_policy_vectors(model)
    assert res.lower_bound["b0"] > float(np.max(blind @ model.start)) + 1.0


def _rebuilt(model: TabularModel) -> tuple[TabularModel, TabularModel]:
    """``model`` built again from its dense views and from its sparse matrices."""
    dense = TabularModel(model.P, model.R, model.start, model.discount, O=model.O, name=model.name)
    sparse = TabularModel.from_sparse(
        model.transitions,
        model.transition_rewards,
        model.start,
        model.discount,
        model.observations,
        name=model.name,
    )
    return dense, sparse


@pytest.mark.parametrize("name", ["tiger", "hallway"])
def test_sparse_built_model_gives_the_same_solution_bit_for_bit(name):
    model = tiger() if name == "tiger" else hallway()
    results = []
    for m in _rebuilt(model):
        res = ps.perseus(m, stages=4 if name == "tiger" else 2, n_beliefs=150, seed=0, upper_sweeps=1)
        results.append((res, ps.solve_table(m, res, n_episodes=300, seed=2)))
    (a, ta), (b, tb) = results
    np.testing.assert_array_equal(a.alphas, b.alphas)
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.Q_upper, b.Q_upper)
    assert a.lower_bound == b.lower_bound and a.upper_bound == b.upper_bound
    cols = ["lower_bound", "upper_bound", "simulated_mean", "simulated_ci95", "truncation_bound"]
    np.testing.assert_array_equal(ta[cols].to_numpy(), tb[cols].to_numpy())


@pytest.mark.parametrize("n_obs", [3, None])
def test_sparse_arithmetic_agrees_with_the_dense_one(n_obs):
    """Belief collection and blind policies from the CSR matrices (what a large model uses)
    against the dense views on a small POMDP and MDP: the same beliefs, values to rounding."""
    model = random_model(21, S=9, A=3, n_obs=n_obs, gamma=0.9)
    dense = ps.collect_beliefs(model, 120, seed=4, dense=True)
    sparse = ps.collect_beliefs(model, 120, seed=4, dense=False)
    assert dense.shape == sparse.shape and dense.shape[0] > 5
    np.testing.assert_allclose(sparse, dense, rtol=0, atol=1e-12)
    v_dense, acts = ps.blind_policy_vectors(model, dense=True)
    v_sparse, acts_sparse = ps.blind_policy_vectors(model, dense=False)
    np.testing.assert_allclose(v_sparse, v_dense, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(acts, acts_sparse)
    # Each blind vector is the policy's value: v_a = r[:, a] + gamma P_a v_a.
    for a, block in enumerate(model.transition_blocks()):
        np.testing.assert_allclose(
            v_sparse[a], model.r[:, a] + model.discount * (block @ v_sparse[a]), atol=1e-10
        )


def test_ordered_belief_updates_give_the_returns_of_first_touch_order():
    """gridnav:60 (3,600 states, no dense views; beliefs from the uniform start cover most
    of the grid): the simulation with supports kept ascending (the wide update and the
    sorted narrow one) gives the returns of the first-touch order of small models, to
    rounding, episode by episode; the same greedy actions, so the same draws."""
    from saem_repro.models.registry import load_env
    from saem_repro.planners.perseus.simulate import _simulate_kernel, _simulation_arrays
    from saem_repro.planners.perseus.sparse import sparse_model

    model = load_env("gridnav:60")
    assert not model.has_dense_view
    sm = sparse_model(model)
    vecs, acts = ps.blind_policy_vectors(model)
    # vectors that prefer different actions in different places, so the policy switches
    rng = np.random.default_rng(3)
    alphas = np.vstack([vecs, vecs + rng.normal(scale=0.05, size=vecs.shape)])
    acts = np.concatenate([acts, acts[::-1]])
    key = np.uint64(12345)
    for with_o0 in (True, False):
        first_touch = _simulate_kernel(key, 40, 120, with_o0, alphas, acts, _simulation_arrays(sm, False))
        ordered = _simulate_kernel(key, 40, 120, with_o0, alphas, acts, _simulation_arrays(sm, True))
        np.testing.assert_allclose(ordered, first_touch, rtol=1e-12, atol=1e-12)
        assert np.ptp(first_touch) > 0.1  # the episodes differ: the comparison has teeth


def test_the_sparse_belief_update_normalises_as_numpy_sums():
    """The sparse collection's normaliser is NumPy's pairwise sum bit for bit (so a large
    model's belief set is the one the NumPy formulation gives), at sizes around its
    block boundaries and at 10^5 and 10^6 entries."""
    from saem_repro.planners.perseus.beliefs import _pairwise_sum

    rng = np.random.default_rng(1)
    plain_differs = 0
    for n in (1, 7, 8, 9, 127, 128, 129, 136, 257, 8193, 12_545, 100_489, 10**6):
        x = rng.random(n) * (rng.random(n) < 0.3) * 10.0 ** rng.integers(-8, 3, size=n)
        assert _pairwise_sum(x, n) == np.sum(x), n
        plain_differs += float(np.cumsum(x)[-1]) != np.sum(x)
    assert plain_differs >= 3  # a left-to-right sum would not do
