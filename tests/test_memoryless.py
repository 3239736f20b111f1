"""Model-based optimisation of memoryless policies (saem_repro.planners.memoryless)."""

import numpy as np
import pytest

from saem_repro.evaluation.exact import MemorylessEvaluator
from saem_repro.learners.saem import run_saem
from saem_repro.models import chain, hallway
from saem_repro.planners.mdp import optimal_mdp
from saem_repro.planners.memoryless import (
    MemorylessGradient,
    best_deterministic_memoryless,
    best_stochastic_memoryless,
    softmax_policy,
)
from tests.conftest import random_model


def _models():
    return {
        "mdp": random_model(1, S=5, A=3),
        "state": random_model(2, S=6, A=3, n_obs=4, action_dependent_O=False),
        "state_action": random_model(3, S=6, A=3, n_obs=4, action_dependent_O=True),
        "hallway": hallway(),
    }


@pytest.mark.parametrize("kind", ["mdp", "state", "state_action", "hallway"])
def test_gradient_matches_finite_differences(kind):
    model = _models()[kind]
    grad = MemorylessGradient(model)
    assert grad.reduction == ("state" if kind == "hallway" else kind)
    rng = np.random.default_rng(7)
    theta = rng.standard_normal((model.n_policy_inputs, model.n_actions))
    v, g = grad.softmax_value_and_gradient(theta)
    assert v == pytest.approx(MemorylessEvaluator(model).value(softmax_policy(theta)), rel=1e-12)
    for _ in range(3):
        d = rng.standard_normal(theta.shape)
        eps = 1e-5
        fd = (
            grad.softmax_value_and_gradient(theta + eps * d)[0]
            - grad.softmax_value_and_gradient(theta - eps * d)[0]
        ) / (2 * eps)
        assert float(np.sum(g * d)) == pytest.approx(fd, rel=1e-6, abs=1e-10)
    # and the gradient in policy space, one entry at a time (the direction leaves the simplex,
    # which is fine: V is a rational function of the table, defined off the simplex too)
    pi = softmax_policy(theta)
    _, G = grad.value_and_gradient(pi)
    o, a = model.n_policy_inputs - 1, 0
    step = np.zeros_like(pi)
    step[o, a] = 1e-6
    fd = (grad._value_unchecked(pi + step) - grad._value_unchecked(pi - step)) / 2e-6
    assert G[o, a] == pytest.approx(fd, rel=1e-5, abs=1e-10)


def test_chain_memoryless_optimum_is_the_mdp_optimum():
    model = chain()
    v_star = float(model.start @ optimal_mdp(model)[0])
    search = best_stochastic_memoryless(model, n_restarts=3, seed=0)
    assert search.best <= v_star + 1e-9
    assert search.best == pytest.approx(v_star, rel=1e-4)
    det = best_deterministic_memoryless(model, n_starts=3, seed=0)
    assert det.best == pytest.approx(v_star, rel=1e-12)


# Full tier: 12 ascents on Hallway and a 30-iteration SAEM run (the chain's test stays in the fast tier)
@pytest.mark.slow
def test_hallway_optimum_dominates_deterministic_runs_and_random_policies():
    model = hallway()
    stoch = best_stochastic_memoryless(model, n_restarts=12, seed=0)
    det = best_deterministic_memoryless(model, n_starts=3, seed=0)
    value_of = MemorylessEvaluator(model).value
    assert stoch.best == pytest.approx(value_of(stoch.policy), rel=1e-12)
    assert stoch.best >= det.best - 1e-12
    assert stoch.values.min() <= stoch.median <= stoch.best
    # a deterministic local optimum: no single-observation change improves it
    pol = det.policy(model.n_actions)
    for o in range(model.n_policy_inputs):
        for a in range(model.n_actions):
            trial = pol.copy()
            trial[o] = 0.0
            trial[o, a] = 1.0
            assert value_of(trial) <= det.best + 1e-12
    rng = np.random.default_rng(0)
    for _ in range(50):
        assert value_of(rng.dirichlet(np.ones(model.n_actions), size=model.n_policy_inputs)) < stoch.best
    run = run_saem(model, 1000, 30, seed=0, delta=0.99)
    assert run.table["value"].max() <= stoch.best


def test_bad_arguments():
    model = chain()
    with pytest.raises(ValueError, match="n_restarts"):
        best_stochastic_memoryless(model, n_restarts=0)
    with pytest.raises(ValueError, match="n_starts"):
        best_deterministic_memoryless(model, n_starts=0)
    with pytest.raises(ValueError, match="shape"):
        MemorylessGradient(model).value_and_gradient(np.ones((2, 2)) / 2)


def _fd_directional(grad, theta, d, eps=1e-5):
    return (
        grad.softmax_value_and_gradient(theta + eps * d)[0]
        - grad.softmax_value_and_gradient(theta - eps * d)[0]
    ) / (2 * eps)


@pytest.mark.parametrize("kind", ["mdp", "state", "state_action", "hallway"])
@pytest.mark.parametrize("solver", ["dense", "direct", "iterative"])
def test_sparse_gradient_agrees_with_the_dense_one(kind, solver, monkeypatch):
    """The sparse path (the one models without dense views take), each of its solvers,
    against the dense adjoint gradient on the same model, and against finite differences."""
    from saem_repro.evaluation.memoryless_sparse import SparseMemorylessEvaluator
    from saem_repro.models import tabular

    model = _models()[kind]
    rng = np.random.default_rng(11)
    pi = softmax_policy(rng.standard_normal((model.n_policy_inputs, model.n_actions)))
    v_dense, g_dense = MemorylessGradient(model).value_and_gradient(pi)
    monkeypatch.setattr(tabular, "DENSE_VIEW_MAX_BYTES", 0)
    assert not model.has_dense_view
    grad = MemorylessGradient(model)
    assert grad.reduction == ("mdp" if kind == "mdp" else "sparse")
    sparse = SparseMemorylessEvaluator(
        model.transition_blocks(),
        model.observation_blocks(),
        model.r,
        model.start,
        model.discount,
        solver=solver,
    )
    v, g = sparse.value_and_gradient(pi)
    assert v == pytest.approx(v_dense, rel=1e-10)
    np.testing.assert_allclose(g, g_dense, rtol=1e-10, atol=1e-11)
    np.testing.assert_allclose(grad.value_and_gradient(pi)[1], g_dense, rtol=1e-10, atol=1e-11)
    # one entry off the simplex
    o, a = model.n_policy_inputs - 1, model.n_actions - 1
    step = np.zeros_like(pi)
    step[o, a] = 1e-6
    fd = (
        sparse.table_value_and_gradient(pi + step)[0] - sparse.table_value_and_gradient(pi - step)[0]
    ) / 2e-6
    assert g[o, a] == pytest.approx(fd, rel=1e-5, abs=1e-10)


def test_gradient_on_a_model_without_dense_views(monkeypatch):
    """A grid navigation POMDP whose dense ``P`` exceeds a lowered view limit: value against
    the sparse evaluator, gradient against finite differences, and ascent improves on the
    uniform policy."""
    from saem_repro.models import sparse, tabular
    from saem_repro.models.registry import load_env

    model = load_env("gridnav:12")
    limit = sparse.dense_bytes(model.n_actions, model.n_states) * 10  # far below A S^2 doubles
    monkeypatch.setattr(tabular, "DENSE_VIEW_MAX_BYTES", limit)
    monkeypatch.setattr(sparse, "DENSE_VIEW_MAX_BYTES", limit)
    assert not model.has_dense_view
    with pytest.raises(tabular.ModelError, match="model.P"):
        _ = model.P
    grad = MemorylessGradient(model)
    rng = np.random.default_rng(4)
    theta = rng.standard_normal((model.n_policy_inputs, model.n_actions))
    v, g = grad.softmax_value_and_gradient(theta)
    assert v == pytest.approx(MemorylessEvaluator(model).value(softmax_policy(theta)), rel=1e-10)
    for _ in range(2):
        d = rng.standard_normal(theta.shape)
        assert float(np.sum(g * d)) == pytest.approx(_fd_directional(grad, theta, d), rel=1e-6, abs=1e-10)
    search = best_stochastic_memoryless(model, n_restarts=2, seed=0, max_iter=50)
    assert search.best == pytest.approx(MemorylessEvaluator(model).value(search.policy), rel=1e-10)
    assert search.best > MemorylessEvaluator(model).value(model.uniform_policy())


@pytest.mark.parametrize("kind", ["state", "state_action"])
def test_iterative_solves_that_miss_their_tolerance_fall_back_to_the_lu(kind, monkeypatch):
    """With an unreachable BiCGSTAB tolerance every iterative solve fails its residual
    check; the value and the adjoint gradient then come from the SuperLU factors and equal
    the direct solver's."""
    from saem_repro.evaluation import linear_systems
    from saem_repro.evaluation.memoryless_sparse import SparseMemorylessEvaluator

    model = _models()[kind]
    pi = softmax_policy(np.random.default_rng(5).standard_normal((model.n_policy_inputs, model.n_actions)))
    args = (model.transition_blocks(), model.observation_blocks(), model.r, model.start, model.discount)
    v_direct, g_direct = SparseMemorylessEvaluator(*args, solver="direct").value_and_gradient(pi)
    iterative = SparseMemorylessEvaluator(*args, solver="iterative")
    monkeypatch.setattr(linear_systems, "ITERATIVE_RTOL", 1e-300)
    with pytest.raises(RuntimeError, match="BiCGSTAB"):
        linear_systems._sparse_solve(
            iterative._operator(np.full((iterative.n_unknowns, model.n_actions), 0.5)),
            np.ones(iterative.n_unknowns),
            "iterative",
        )
    v, g = iterative.value_and_gradient(pi)
    assert v == pytest.approx(v_direct, rel=1e-12)
    np.testing.assert_allclose(g, g_direct, rtol=1e-12, atol=1e-14)
    assert iterative.value(pi) == pytest.approx(v_direct, rel=1e-12)
