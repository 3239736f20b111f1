"""Exact FSC evaluation (Hansen 1998) and its gradient: simulation, N = 1, finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_model, random_policy

from saem_repro.evaluation.exact import MemorylessEvaluator
from saem_repro.evaluation.fsc import FscEvaluator, fsc_value, simulate_fsc_returns
from saem_repro.models import hallway as make_hallway
from saem_repro.planners.fsc_gradient import ascend, controller_from_logits, logit_gradient, softmax_rows
from saem_repro.policies.fsc import ControllerError, FiniteStateController


@pytest.fixture(scope="module")
def hallway():
    return make_hallway()


def _unchecked(action, node, initial):
    """A controller whose rows need not sum to one (finite differences perturb entries)."""
    f = object.__new__(FiniteStateController)
    for k, v in (("action", action), ("node", node), ("initial", initial)):
        object.__setattr__(f, k, v)
    return f


@pytest.mark.parametrize("dep", [True, False])
@pytest.mark.parametrize("seed", [0, 1])
def test_one_node_equals_memoryless_evaluator(seed, dep):
    model = random_model(seed, S=6, A=3, n_obs=4, action_dependent_O=dep)
    pol = random_policy(model, seed)
    ev = FscEvaluator(model, 1)
    assert ev.n_channels == (3 if dep else 1)
    got = ev.value(FiniteStateController.from_memoryless(pol))
    assert got == pytest.approx(MemorylessEvaluator(model).value(pol), rel=1e-12, abs=1e-12)


def test_one_node_equals_memoryless_on_hallway_and_mdp(hallway):
    pol = random_policy(hallway, 3)
    assert fsc_value(hallway, FiniteStateController.from_memoryless(pol)) == pytest.approx(
        MemorylessEvaluator(hallway).value(pol), rel=1e-12
    )
    mdp = random_model(4, S=5, A=2)
    pol = random_policy(mdp, 4)
    assert fsc_value(mdp, FiniteStateController.from_memoryless(pol)) == pytest.approx(
        MemorylessEvaluator(mdp).value(pol), rel=1e-12
    )


def test_copies_of_a_memoryless_policy_keep_its_value_and_relabelling_nodes_changes_nothing():
    model = random_model(5, S=6, A=3, n_obs=4)
    pol = random_policy(model, 5)
    assert fsc_value(model, FiniteStateController.from_memoryless(pol, 3)) == pytest.approx(
        MemorylessEvaluator(model).value(pol), rel=1e-12
    )
    rng = np.random.default_rng(0)
    f = FiniteStateController.dirichlet(rng, 3, 4, 3)
    perm = np.array([2, 0, 1])
    g = FiniteStateController(f.action[perm], f.node[perm][:, :, perm], f.initial[:, perm])
    assert fsc_value(model, g) == pytest.approx(fsc_value(model, f), rel=1e-12)
    # a genuinely different controller has a different value (the check can fail)
    h = FiniteStateController(f.action[::-1], f.node, f.initial)
    assert abs(fsc_value(model, h) - fsc_value(model, f)) > 1e-6


@pytest.mark.parametrize("dep", [True, False])
def test_value_vs_monte_carlo_random_pomdp(dep):
    """5 standard errors of 20 000 discounted returns; truncation bias < 1e-9."""
    model = random_model(7, S=6, A=3, n_obs=3, action_dependent_O=dep, gamma=0.8)
    f = FiniteStateController.dirichlet(np.random.default_rng(7), 3, 3, 3)
    ret = simulate_fsc_returns(model, f, 20_000, 120, np.random.default_rng(1))
    se = ret.std(ddof=1) / np.sqrt(ret.size)
    assert abs(ret.mean() - fsc_value(model, f)) < 5 * se


# Full tier: Hallway's Monte Carlo check (the random POMDP's stays in the fast tier)
@pytest.mark.slow
def test_value_vs_monte_carlo_hallway_four_nodes(hallway):
    """A partly trained 4-node controller (80 Adam steps, value far above the uniform
    policy's 0.044): 5 standard errors of 10 000 returns (truncation bias < 4e-6)."""
    ev = FscEvaluator(hallway, 4)
    f = ascend(ev, np.random.default_rng(11), steps=80, lr=0.1).controller
    exact = ev.value(f)
    assert exact > 0.3
    ret = simulate_fsc_returns(hallway, f, 10_000, 300, np.random.default_rng(2))
    se = ret.std(ddof=1) / np.sqrt(ret.size)
    assert abs(ret.mean() - exact) < 5 * se


@pytest.mark.parametrize("dep", [True, False])
def test_gradient_matches_central_finite_differences(dep):
    model = random_model(8, S=5, A=3, n_obs=3, action_dependent_O=dep)
    rng = np.random.default_rng(8)
    f = FiniteStateController.dirichlet(rng, 3, 3, 3)
    ev = FscEvaluator(model, 3)
    g = ev.gradient(f)
    assert g.value == pytest.approx(ev.value(f), rel=1e-13)
    h = 1e-6
    for name in ("action", "node", "initial"):
        arr = getattr(f, name)
        fd = np.empty(arr.shape)
        for idx in np.ndindex(arr.shape):
            tables = {k: np.array(getattr(f, k)) for k in ("action", "node", "initial")}
            tables[name][idx] += h
            up = ev.value(_unchecked(**tables))
            tables[name][idx] -= 2 * h
            fd[idx] = (up - ev.value(_unchecked(**tables))) / (2 * h)
        np.testing.assert_allclose(getattr(g, name), fd, rtol=1e-5, atol=1e-7)


def test_logit_gradient_matches_finite_differences_on_hallway(hallway):
    rng = np.random.default_rng(9)
    theta = [rng.normal(0, 1, size=s) for s in ((2, 21, 5), (2, 21, 2), (21, 2))]
    ev = FscEvaluator(hallway, 2)
    f = controller_from_logits(theta)
    g = ev.gradient(f)
    grads = [
        logit_gradient(f.action, g.action),
        logit_gradient(f.node, g.node),
        logit_gradient(f.initial, g.initial),
    ]
    h = 1e-5
    for i, shape in enumerate(t.shape for t in theta):
        for _ in range(5):
            idx = tuple(int(rng.integers(0, s)) for s in shape)
            tp = [t.copy() for t in theta]
            tp[i][idx] += h
            tm = [t.copy() for t in theta]
            tm[i][idx] -= h
            fd = (ev.value(controller_from_logits(tp)) - ev.value(controller_from_logits(tm))) / (2 * h)
            assert grads[i][idx] == pytest.approx(fd, rel=1e-4, abs=1e-9)
    np.testing.assert_allclose(softmax_rows(np.array([[1000.0, 0.0]])), [[1.0, 0.0]])


def test_bad_controllers_are_rejected(hallway):
    with pytest.raises(ControllerError, match="node row"):
        FiniteStateController(np.full((2, 3, 2), 0.5), np.full((2, 3, 2), 0.4), np.full((3, 2), 0.5))
    with pytest.raises(ControllerError, match="initial: expected shape"):
        FiniteStateController(np.full((2, 3, 2), 0.5), np.full((2, 3, 2), 0.5), np.full((2, 2), 0.5))
    with pytest.raises(ControllerError, match="not finite"):
        FiniteStateController(np.full((1, 3, 2), np.nan), np.ones((1, 3, 1)), np.ones((3, 1)))
    with pytest.raises(ControllerError, match="n_nodes"):
        FscEvaluator(hallway, 0)
    with pytest.raises(ControllerError, match="expected \\(nodes, inputs, actions\\)"):
        FscEvaluator(hallway, 2).value(FiniteStateController.uniform(3, 21, 5))


def test_gradient_ascent_beats_every_deterministic_memoryless_policy_at_one_node():
    """On a small POMDP (8 deterministic memoryless policies) the ascent ends above the
    second-best deterministic policy and within 2e-4 (relative) of the best one: softmax
    logits grow only linearly under Adam, so a deterministic optimum is approached, not
    reached, in 300 steps. Restarts are reproducible."""
    from itertools import product

    from saem_repro.planners.fsc_gradient import fsc_gradient_reference

    model = random_model(12, S=5, A=2, n_obs=3, action_dependent_O=False)
    ev = MemorylessEvaluator(model)
    det = sorted(ev.value(np.eye(2)[list(a)]) for a in product(range(2), repeat=3))
    table, fsc = fsc_gradient_reference(model, 1, restarts=2, steps=300, lr=0.3)
    assert det[-2] < table["value"].max()
    assert table["value"].max() == pytest.approx(det[-1], rel=2e-4)
    assert fsc_value(model, fsc) == pytest.approx(table["value"].max(), rel=1e-12)
    again, _ = fsc_gradient_reference(model, 1, restarts=2, steps=300, lr=0.3)
    assert again["value"].tolist() == table["value"].tolist()


def test_polish_climbs_from_adam_to_a_stationary_point_and_rejects_bad_settings():
    """L-BFGS-B from Adam's best (a few steps, far from converged) ends higher, at a point
    whose logit gradient is small against the start's, and its controller's value is the
    one reported; its bad settings are refused by name."""
    from saem_repro.planners.fsc_gradient import polish

    model = random_model(5, S=6, A=3, n_obs=3, action_dependent_O=False)
    ev = FscEvaluator(model, 2)
    start = ascend(ev, np.random.default_rng(3), steps=10, lr=0.05)

    def logit_grad_norm(f):
        g = ev.gradient(f)
        parts = zip((f.action, f.node, f.initial), (g.action, g.node, g.initial))
        return np.sqrt(sum(float(np.sum(logit_gradient(p, d) ** 2)) for p, d in parts))

    res = polish(ev, start.controller, steps=200)
    assert res.value > start.value + 1e-6
    assert res.value == pytest.approx(ev.value(res.controller), rel=1e-12)
    assert logit_grad_norm(res.controller) < 1e-3 * logit_grad_norm(start.controller)
    assert res.trace["value"].is_monotonic_increasing
    for bad in ({"steps": 0}, {"steps": 1.5}, {"floor": 0.0}, {"floor": 1.0}):
        with pytest.raises(ValueError, match="steps" if "steps" in bad else "floor"):
            polish(ev, start.controller, **bad)
