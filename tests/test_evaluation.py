"""Exact evaluators vs plain-Python references, vs each other and vs Monte Carlo.

Monte Carlo bounds: a sample mean of ``n`` i.i.d. terms is compared with its exact
expectation within ``Z = 5`` standard errors (plus any stated deterministic truncation
bias). For a normal limit the chance of a false failure is 5.7e-7 per comparison, so the
fixed seeds below are not tuned: any seed passes with overwhelming probability.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import random_model, random_policy

from saem_repro.evaluation import exact as exact_module
from saem_repro.evaluation.exact import (
    FiniteHorizonEvaluator,
    MemorylessEvaluator,
    PairEvaluator,
    PolicyError,
    SparseMemorylessEvaluator,
    check_policy,
    choose_solver,
    envelope,
    expected_rewards,
    make_value_function,
    mdp_policy_q,
    mdp_policy_value,
    memoryless_policy_value,
    memoryless_policy_value_pairs,
    policy_value,
)
from saem_repro.evaluation.simulate import (
    Categorical,
    simulate_discounted_returns,
    simulate_episodes,
    simulate_rewards,
)
from saem_repro.models import chain
from saem_repro.models.hallway import hallway as build_hallway
from saem_repro.models.tabular import DiscountError, TabularModel
from saem_repro.planners.mdp import optimal_mdp

Z = 5.0


# -- model builders ---------------------------------------------------------------------


def chain_as_pomdp():
    """The chain with O = identity for every action: the observation reveals the state."""
    m = chain()
    O = np.broadcast_to(np.eye(m.n_states), (m.n_actions, m.n_states, m.n_states))
    return TabularModel(P=m.P, R=m.R, start=m.start, discount=m.discount, O=O, name="chain-pomdp")


@pytest.fixture(scope="module")
def hallway():
    return build_hallway()


# -- plain-Python references --------------------------------------------------------------


def reference_mdp_value(model, pi, sweeps=3000):
    """Gauss-Seidel iteration of the Bellman equation with explicit loops."""
    S, A, g = model.n_states, model.n_actions, model.discount
    V = [0.0] * S
    for _ in range(sweeps):
        for s in range(S):
            V[s] = sum(
                pi[s][a] * sum(model.P[a][s][t] * (model.R[a][s][t] + g * V[t]) for t in range(S))
                for a in range(A)
            )
    return np.array(V)


def reference_memoryless_value(model, pi, sweeps=400):
    """Fixed-point iteration of the (state, observation) equations, explicit loops."""
    S, A, n_obs, g = model.n_states, model.n_actions, model.n_observations, model.discount
    P, O, R = model.P.tolist(), model.O.tolist(), model.R.tolist()
    V = [[0.0] * n_obs for _ in range(S)]
    for _ in range(sweeps):
        new = [[0.0] * n_obs for _ in range(S)]
        for s in range(S):
            for o in range(n_obs):
                tot = 0.0
                for u in range(A):
                    q = 0.0
                    for s2 in range(S):
                        cont = sum(O[u][s2][o2] * V[s2][o2] for o2 in range(n_obs))
                        q += P[u][s][s2] * (R[u][s][s2] + g * cont)
                    tot += pi[o][u] * q
                new[s][o] = tot
        V = new
    Z0 = model.initial_observation
    return sum(model.start[s] * Z0[s][o] * V[s][o] for s in range(S) for o in range(n_obs))


def reference_expected_reward(model, pi, t):
    """``E[r_t]`` by enumerating every (s, o, u) path of length t (tiny models only)."""
    S, A, n_obs = model.n_states, model.n_actions, model.n_observations
    Z0, r = model.initial_observation, model.r

    def rec(s, o, depth):
        total = 0.0
        for u in range(A):
            pu = pi[o][u]
            if depth == t:
                total += pu * r[s][u]
                continue
            for s2 in range(S):
                for o2 in range(n_obs):
                    w = pu * model.P[u][s][s2] * model.O[u][s2][o2]
                    if w:
                        total += w * rec(s2, o2, depth + 1)
        return total

    return sum(
        model.start[s] * Z0[s][o] * rec(s, o, 0)
        for s in range(S)
        for o in range(n_obs)
        if model.start[s] * Z0[s][o]
    )


# -- MDP: chain ---------------------------------------------------------------------------


def test_chain_optimal_policy_is_always_a():
    model = chain()
    for method in ("policy_iteration", "value_iteration"):
        V, pol = optimal_mdp(model, method=method)
        assert pol.shape == (5, 2)
        assert np.array_equal(pol, np.tile([1.0, 0.0], (5, 1))), method


def test_chain_vstar_satisfies_bellman_optimality_and_dominates_all_deterministic_policies():
    model = chain()
    V, pol = optimal_mdp(model)
    Q = model.r + model.discount * np.einsum("ast,t->sa", model.P, V)
    np.testing.assert_allclose(V, Q.max(axis=1), rtol=0, atol=1e-10 * np.abs(V).max())
    # V* is the elementwise maximum over all 2^5 deterministic policies.
    best = np.full(5, -np.inf)
    for actions in itertools.product(range(2), repeat=5):
        det = np.eye(2)[list(actions)]
        best = np.maximum(best, mdp_policy_value(model, det))
    np.testing.assert_allclose(V, best, rtol=1e-12)
    V_vi, _ = optimal_mdp(model, method="value_iteration", tol=1e-8)
    assert np.max(np.abs(V_vi - V)) <= 1e-8


def test_mdp_value_matches_plain_python_reference_and_q_is_consistent():
    for seed in range(3):
        model = random_model(seed, S=5, A=3)
        pi = random_policy(model, seed + 10)
        V = mdp_policy_value(model, pi)
        np.testing.assert_allclose(V, reference_mdp_value(model, pi.tolist(), sweeps=400), rtol=0, atol=1e-9)
        Q = mdp_policy_q(model, pi)
        np.testing.assert_allclose((pi * Q).sum(axis=1), V, rtol=0, atol=1e-10)


def test_policy_value_original_units_equals_unscaled_scaled_value():
    model = chain()  # rewards 0..10: scale 10, so the map is non-trivial
    pi = random_policy(model, 3)
    v = policy_value(model, pi)
    v01 = policy_value(model, pi, rewards=model.scaled_rewards())
    assert model.reward_scaling() == (0.0, 10.0)
    assert abs(model.unscale_value(v01) - v) <= 1e-10 * abs(v)
    assert v == pytest.approx(float(model.start @ mdp_policy_value(model, pi)), rel=1e-13)


@pytest.mark.parametrize("start_uniform", [False, True])
def test_chain_value_vs_monte_carlo(start_uniform):
    """Discounted returns truncated at H; bias <= gamma^(H+1) max R / (1-gamma)."""
    m = chain()
    start = np.full(5, 0.2) if start_uniform else m.start
    model = TabularModel(P=m.P, R=m.R, start=start, discount=m.discount)
    pi = random_policy(model, 7)
    H, n = 1200, 8000
    bias = model.discount ** (H + 1) * 10.0 / (1 - model.discount)  # ~5.7e-3
    ret = simulate_discounted_returns(model, pi, n, H, np.random.default_rng(11 + start_uniform))
    se = ret.std(ddof=1) / np.sqrt(n)
    exact = policy_value(model, pi)
    assert abs(ret.mean() - exact) <= Z * se + bias, (ret.mean(), exact, se)


def _check_per_step_rewards(model, pi, H, n, seed):
    """Column means of simulated r_t vs E[r_t], with the exact variance from the model:
    Var r_t = E[r_t^2] - E[r_t]^2, E[r_t^2] = expected_rewards with R**2 (same paths)."""
    rew = simulate_rewards(model, pi, n, H, np.random.default_rng(seed))
    assert rew.shape == (n, H + 1)
    mean = expected_rewards(model, pi, H)
    second = expected_rewards(model, pi, H, rewards=np.asarray(model.R) ** 2)
    var = np.maximum(second - mean**2, 0.0)
    err = np.abs(rew.mean(axis=0) - mean)
    assert np.all(err <= Z * np.sqrt(var / n) + 1e-12), np.max(err / np.sqrt(var / n + 1e-300))


def test_expected_rewards_vs_simulated_rewards_chain_and_pomdp(hallway):
    _check_per_step_rewards(chain(), random_policy(chain(), 1), H=25, n=20000, seed=1)
    pomdp = random_model(5, S=4, A=2, n_obs=3)
    _check_per_step_rewards(pomdp, random_policy(pomdp, 2), H=25, n=20000, seed=2)
    _check_per_step_rewards(hallway, random_policy(hallway, 3), H=25, n=20000, seed=3)


def test_expected_rewards_matches_path_enumeration():
    model = random_model(21, S=2, A=2, n_obs=2)
    pi = random_policy(model, 4)
    E = expected_rewards(model, pi, 3)
    ref = [reference_expected_reward(model, pi.tolist(), t) for t in range(4)]
    np.testing.assert_allclose(E, ref, rtol=1e-12, atol=1e-14)


def test_discounted_expected_rewards_sum_to_value(hallway):
    """sum_t gamma^t E[r_t] (forward propagation) = V (linear solve); tail <= gamma^(H+1) max|r|/(1-gamma)."""
    for model, pi in [
        (chain(), random_policy(chain(), 0)),
        (random_model(8, S=5, A=3, n_obs=4), None),
        (hallway, hallway.uniform_policy()),
    ]:
        if pi is None:
            pi = random_policy(model, 9)
        g = model.discount
        H = int(np.ceil(np.log(1e-14) / np.log(g)))
        tail = g ** (H + 1) * np.abs(model.R).max() / (1 - g)
        E = expected_rewards(model, pi, H)
        assert abs(E @ g ** np.arange(H + 1) - policy_value(model, pi)) <= tail + 1e-11


# -- memoryless POMDP evaluation ------------------------------------------------------------


def test_identity_observations_give_the_mdp_value():
    pomdp, mdp = chain_as_pomdp(), chain()
    for seed in range(3):
        pi = random_policy(mdp, seed)
        v_mdp = mdp_policy_value(mdp, pi)
        for reduction in ("auto", "state", "state_action"):
            ev = MemorylessEvaluator(pomdp, reduction=reduction)
            assert abs(ev.value(pi) - v_mdp[0]) <= 1e-10 * abs(v_mdp[0])
            np.testing.assert_allclose(np.diag(ev.state_observation_values(pi)), v_mdp, rtol=1e-12)
        assert abs(memoryless_policy_value_pairs(pomdp, pi) - v_mdp[0]) <= 1e-10 * abs(v_mdp[0])
    assert MemorylessEvaluator(pomdp).reduction == "state"


def test_memoryless_value_matches_plain_python_reference():
    for seed, dep in [(1, True), (2, False)]:
        model = random_model(seed, S=3, A=2, n_obs=2, gamma=0.8, action_dependent_O=dep)
        pi = random_policy(model, seed + 5)
        ref = reference_memoryless_value(model, pi.tolist())
        assert abs(memoryless_policy_value(model, pi) - ref) <= 1e-10
        assert abs(memoryless_policy_value_pairs(model, pi) - ref) <= 1e-10


@pytest.mark.parametrize("seed,dep", [(0, True), (1, True), (2, False), (3, False), (4, True)])
def test_pairs_and_reduced_solvers_agree_on_random_pomdps(seed, dep):
    model = random_model(seed, S=6, A=3, n_obs=4, gamma=0.95, action_dependent_O=dep)
    ev, pe = MemorylessEvaluator(model), PairEvaluator(model)
    assert ev.reduction == ("state_action" if dep else "state")
    for k in range(4):
        pi = random_policy(model, 100 + k)
        assert abs(ev.value(pi) - pe.value(pi)) <= 1e-10
        ps, po, V = pe.pair_values(pi)
        np.testing.assert_allclose(ev.state_observation_values(pi)[ps, po], V, rtol=0, atol=1e-10)
        if not dep:
            sa = MemorylessEvaluator(model, reduction="state_action")
            assert abs(sa.value(pi) - pe.value(pi)) <= 1e-10


def test_pairs_and_reduced_solvers_agree_on_hallway(hallway):
    ev, sa, pe = (
        MemorylessEvaluator(hallway),
        MemorylessEvaluator(hallway, reduction="state_action"),
        PairEvaluator(hallway),
    )
    assert ev.reduction == "state"
    for k in range(3):
        pi = hallway.uniform_policy() if k == 0 else random_policy(hallway, k)
        v = pe.value(pi)
        assert abs(ev.value(pi) - v) <= 1e-10
        assert abs(sa.value(pi) - v) <= 1e-10


def test_memoryless_value_vs_monte_carlo_random_pomdp():
    model = random_model(12, S=5, A=3, n_obs=3, gamma=0.9)
    pi = random_policy(model, 13)
    H, n = 300, 20000
    bias = model.discount ** (H + 1) * np.abs(model.R).max() / (1 - model.discount)  # ~5e-13
    ret = simulate_discounted_returns(model, pi, n, H, np.random.default_rng(14))
    se = ret.std(ddof=1) / np.sqrt(n)
    assert abs(ret.mean() - memoryless_policy_value(model, pi)) <= Z * se + bias


# Full tier: Hallway's Monte Carlo check (the chain's and the random POMDP's stay in the fast tier)
@pytest.mark.slow
def test_memoryless_value_vs_monte_carlo_hallway(hallway):
    pi = random_policy(hallway, 21)
    H, n = 400, 15000
    bias = hallway.discount ** (H + 1) * 1.0 / (1 - hallway.discount)  # ~2.4e-8
    ret = simulate_discounted_returns(hallway, pi, n, H, np.random.default_rng(22))
    se = ret.std(ddof=1) / np.sqrt(n)
    assert abs(ret.mean() - policy_value(hallway, pi)) <= Z * se + bias


def test_value_function_factory_on_hallway(hallway):
    # Speed (target 2 ms/policy) is measured by the benchmark suite, not asserted here.
    value_of = make_value_function(hallway)
    pis = [random_policy(hallway, k) for k in range(10)]
    for pi in pis:
        assert value_of(pi) == pytest.approx(memoryless_policy_value_pairs(hallway, pi), abs=1e-10)


# -- simulator --------------------------------------------------------------------------------


def test_categorical_respects_support_and_frequencies():
    probs = np.array([[0.0, 0.3, 0.0, 0.7], [0.5, 0.5 - 1e-6, 0.0, 0.0]])  # row 2 sums to 1 - 1e-6
    cat = Categorical(probs)
    rng = np.random.default_rng(0)
    n = 40000
    for row in range(2):
        x = cat.sample(np.full(n, row), rng)
        assert set(np.unique(x)) <= set(np.flatnonzero(probs[row]))
        p = probs[row] / probs[row].sum()
        freq = np.bincount(x, minlength=4) / n
        assert np.all(np.abs(freq - p) <= Z * np.sqrt(p * (1 - p) / n) + 1e-12)


def test_simulated_episodes_follow_the_model_support():
    model = random_model(3, S=5, A=2, n_obs=3)
    pi = random_policy(model, 1)
    ep = simulate_episodes(model, pi, 500, 20, np.random.default_rng(0))
    s, o, u = ep.states, ep.observations, ep.actions
    assert np.all(model.start[s[:, 0]] > 0)
    assert np.all(model.initial_observation[s[:, 0], o[:, 0]] > 0)
    assert np.all(model.P[u[:, :-1], s[:, :-1], s[:, 1:]] > 0)
    assert np.all(model.O[u[:, :-1], s[:, 1:], o[:, 1:]] > 0)
    assert np.all(pi[o, u] > 0)
    np.testing.assert_array_equal(ep.rewards[:, :-1], model.R[u[:, :-1], s[:, :-1], s[:, 1:]])


# -- error paths ------------------------------------------------------------------------------


def test_bad_policies_are_rejected_with_clear_errors(hallway):
    m = chain()
    with pytest.raises(PolicyError, match=r"expected shape \(5, 2\)"):
        mdp_policy_value(m, np.full((4, 2), 0.5))
    bad = m.uniform_policy()
    bad[2] = [0.7, 0.7]
    with pytest.raises(PolicyError, match="row state=2 sums to 1.4"):
        policy_value(m, bad)
    neg = m.uniform_policy()
    neg[1] = [1.5, -0.5]
    with pytest.raises(PolicyError, match=r"policy\[1, 1\] = -0.5 is negative"):
        mdp_policy_value(m, neg)
    nan = m.uniform_policy()
    nan[0, 0] = np.nan
    with pytest.raises(PolicyError, match="not finite"):
        check_policy(nan, 5, 2)
    with pytest.raises(PolicyError, match=r"\(observations, actions\)"):
        MemorylessEvaluator(hallway).value(np.full((60, 5), 0.2))  # a state policy on a POMDP
    with pytest.raises(PolicyError):
        expected_rewards(hallway, np.full((21, 4), 0.25), 3)


def test_other_bad_inputs():
    m = chain()
    with pytest.raises(ValueError, match="method"):
        optimal_mdp(m, method="magic")
    with pytest.raises(ValueError, match="rewards: expected shape"):
        policy_value(m, m.uniform_policy(), rewards=np.zeros((2, 5)))
    with pytest.raises(ValueError, match="reduction='state' needs"):
        MemorylessEvaluator(random_model(0, n_obs=3), reduction="state")
    with pytest.raises(ValueError, match="reduction"):
        MemorylessEvaluator(m, reduction="fast")
    with pytest.raises(ValueError, match="no observation model"):
        PairEvaluator(m)
    with pytest.raises(ValueError, match="horizon"):
        expected_rewards(m, m.uniform_policy(), -1)
    with pytest.raises(ValueError, match="n_episodes"):
        simulate_rewards(m, m.uniform_policy(), 0, 5, np.random.default_rng(0))


# -- undiscounted models and the finite-horizon evaluator -------------------------------------
def test_finite_horizon_value_matches_path_enumeration_for_gamma_one():
    """V_H = sum_{t<=H} E[r_t] (eq. 32) on an undiscounted POMDP and MDP, against the
    plain-Python path enumeration; gamma plays no part."""
    for model in (random_model(21, S=3, A=2, n_obs=2, gamma=1.0), random_model(22, S=3, A=2, gamma=1.0)):
        pi = random_policy(model, 4)
        ev = FiniteHorizonEvaluator(model, 3)
        if model.is_pomdp:
            ref = [reference_expected_reward(model, pi.tolist(), t) for t in range(4)]
        else:  # the dense forward propagation (another implementation)
            ref = expected_rewards(model, pi, 3)
        np.testing.assert_allclose(ev.expected_rewards(pi), ref, rtol=1e-12, atol=1e-14)
        assert ev.value(pi) == pytest.approx(sum(ref), rel=1e-12)
        # Same rewards with another discount: the same V_H.
        assert FiniteHorizonEvaluator(model.with_discount(0.5), 3).value(pi) == pytest.approx(ev.value(pi))


def test_finite_horizon_value_vs_monte_carlo_gamma_one():
    model = random_model(23, S=4, A=2, n_obs=3, gamma=1.0)
    pi = random_policy(model, 5)
    H, n = 6, 20000
    sims = simulate_rewards(model, pi, n, H, np.random.default_rng(6))
    totals = sims.sum(axis=1)
    se = totals.std(ddof=1) / np.sqrt(n)
    assert abs(totals.mean() - FiniteHorizonEvaluator(model, H).value(pi)) <= 5 * se


@pytest.mark.parametrize(
    "call",
    [
        lambda m: MemorylessEvaluator(m),
        lambda m: PairEvaluator(m),
        lambda m: policy_value(m, m.uniform_policy()),
        lambda m: optimal_mdp(m),
        lambda m: mdp_policy_value(m, np.full((m.n_states, m.n_actions), 0.5)),
    ],
)
def test_discounted_evaluators_refuse_gamma_one_with_a_clear_message(call):
    model = random_model(24, S=3, A=2, n_obs=2, gamma=1.0)
    with pytest.raises(
        DiscountError, match=r"^discount 1\.0: .* needs gamma < 1 .*--variant finite --horizon H"
    ):
        call(model)


# -- sparse exact evaluation -------------------------------------------------------------------
def _partly_shared_O(seed, S=12, A=3, n_obs=4):
    """A random POMDP whose actions observe alike at some states only (the grouped case)."""
    model = random_model(seed, S=S, A=A, n_obs=n_obs, gamma=0.95)
    O = np.array(model.O)
    shared = np.random.default_rng(seed).random(S) < 0.5
    O[1:, shared] = O[0, shared]
    return TabularModel(P=model.P, R=model.R, start=model.start, discount=model.discount, O=O)


SPARSE_CASES = {
    "mdp": lambda: random_model(30, S=9, A=3),
    "O ignores the action": lambda: random_model(31, S=9, A=3, n_obs=4, action_dependent_O=False),
    "O depends on the action": lambda: random_model(32, S=9, A=3, n_obs=4),
    "O shared at some states": lambda: _partly_shared_O(33),
    "chain": chain,
}


@pytest.mark.parametrize("case", SPARSE_CASES)
@pytest.mark.parametrize("solver", ["direct", "iterative", "dense"])
def test_sparse_solvers_agree_with_the_dense_solve(case, solver):
    """Every solver of the sparse (grouped) system = the dense reference system to 1e-10
    relative, values and W(s, u)."""
    model = SPARSE_CASES[case]()
    dense = MemorylessEvaluator(model, solver="dense")
    sparse = MemorylessEvaluator(model, solver=solver)
    assert dense.solver == "dense" and sparse.solver == solver
    for k in range(3):
        pi = random_policy(model, 200 + k)
        v = dense.value(pi)
        assert abs(sparse.value(pi) - v) <= 1e-10 * abs(v)
        np.testing.assert_allclose(sparse.action_values(pi), dense.action_values(pi), rtol=1e-10, atol=0)


def test_grouped_unknowns_merge_actions_that_observe_alike():
    model = _partly_shared_O(34)
    shared = np.all(model.O == model.O[:1], axis=(0, 2))
    ev = SparseMemorylessEvaluator(list(model.P), list(model.O), model.r, model.start, model.discount)
    assert ev.n_unknowns == shared.sum() + model.n_actions * (~shared).sum()
    ignore = random_model(35, S=9, A=3, n_obs=4, action_dependent_O=False)
    assert (
        SparseMemorylessEvaluator(list(ignore.P), list(ignore.O), ignore.r, ignore.start, 0.9).n_unknowns == 9
    )


@pytest.mark.parametrize("name", ["Hallway.pomdp", "Hallway2.pomdp", "Tiger.pomdp"])
def test_sparse_solvers_on_the_reference_files(name):
    from conftest import shared_file

    from saem_repro.models.pomdp_format import read_pomdp

    model = read_pomdp(shared_file(name))
    evs = [MemorylessEvaluator(model, solver=s) for s in ("dense", "direct", "iterative")]
    assert evs[0].solver == MemorylessEvaluator(model).solver == "dense"  # auto keeps the paper's solve
    for k in range(2):
        pi = model.uniform_policy() if k == 0 else random_policy(model, k)
        v = evs[0].value(pi)
        for ev in evs[1:]:
            assert abs(ev.value(pi) - v) <= 1e-10 * abs(v)


def test_automatic_solver_choice_follows_size_and_structure():
    import scipy.sparse

    assert choose_solver(500, 10) == "dense"
    assert choose_solver(1500, 300_000) == "dense"  # dense enough
    n = 3000
    band = scipy.sparse.diags([np.ones(n - 1), np.ones(n), np.ones(n - 1)], [-1, 0, 1], format="csr")
    assert envelope(band) == n - 1 and choose_solver(n, band.nnz, band) == "direct"
    assert choose_solver(n, band.nnz, band, lift=40) == "iterative"  # 40 unknowns per state
    rng = np.random.default_rng(0)
    rows, cols = np.repeat(np.arange(n), 4), rng.integers(0, n, size=4 * n)
    expander = scipy.sparse.csr_matrix((np.ones(4 * n), (rows, cols)), shape=(n, n)) + band
    assert choose_solver(n, expander.nnz, expander) == "iterative"


def test_iterative_solver_meets_its_residual_tolerance_on_a_large_random_pomdp():
    """10^3 states, every action observing differently (4000 unknowns, auto -> BiCGSTAB):
    the relative residual of the solved system is within the stated tolerance, and the
    value agrees with an independent forward propagation sum_t gamma^t E[r_t]."""
    import scipy.sparse

    rng = np.random.default_rng(5)
    S, A, N, k = 1000, 4, 30, 4

    def rows(n_cols, width):
        cols = np.stack([rng.choice(n_cols, size=width, replace=False) for _ in range(S)])
        vals = rng.dirichlet(np.ones(width), size=S)
        return scipy.sparse.csr_matrix(
            (vals.ravel(), cols.ravel(), np.arange(0, S * width + 1, width)), (S, n_cols)
        )

    P, O = [rows(S, k) for _ in range(A)], [rows(N, 2) for _ in range(A)]
    r, start, gamma = rng.uniform(size=(S, A)), np.full(S, 1 / S), 0.9
    ev = SparseMemorylessEvaluator(P, O, r, start, gamma)
    assert ev.solver == "iterative" and ev.n_unknowns == A * S
    pi = rng.dirichlet(np.ones(A), size=N)
    M = np.asarray(ev._O_flat @ pi)
    b = np.einsum("ju,ju->j", M[ev._j_rep], r[ev._j_state])
    x = ev._solve(M, b)  # matrix-free BiCGSTAB
    # The assembled matrix of the direct path (built independently) has the operator's
    # diagonal, and x solves it to the stated relative residual.
    system = SparseMemorylessEvaluator(P, O, r, start, gamma, solver="direct")._system.matrix(M.ravel())
    np.testing.assert_allclose(ev._operator(M[ev._j_rep]).diag, system.diagonal(), rtol=1e-15)
    assert np.linalg.norm(b - system @ x) <= 10 * exact_module.ITERATIVE_RTOL * np.linalg.norm(b)
    # forward propagation of d_t(s, o) with the sparse P (no linear solve)
    d, total = start[:, None] * (sum(O[1:], O[0]) / A).toarray(), 0.0
    for t in range(400):  # gamma^400 / (1 - gamma) < 1e-17
        q = d @ pi
        total += gamma**t * np.sum(q * r)
        d = sum(O[u].toarray() * (P[u].T @ q[:, u])[:, None] for u in range(A))
    assert abs(ev.value(pi) - total) <= 1e-10 * abs(total)
