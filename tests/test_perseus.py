"""Perseus with point-based policy iteration (:mod:`saem_repro.planners.perseus`).

References written here in plain NumPy: the point-based backup, the policy-graph linear
system, and exact value iteration for 2-state POMDPs (alpha-vectors as lines on [0, 1],
pruned to their exact upper envelope).
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from conftest import random_model

from saem_repro.cli import main
from saem_repro.errors import ArgumentError
from saem_repro.evaluation.exact import MemorylessEvaluator
from saem_repro.models import hallway, tiger
from saem_repro.planners import perseus as ps

# -- plain-Python references ----------------------------------------------------------------------


def reference_backup(model, b, alphas):
    """``(value, action, vector, successors)`` of the point-based backup, dense NumPy."""
    P, O, r, g = model.P, model.O, model.r, model.discount
    best = None
    for a in range(model.n_actions):
        vec = r[:, a].copy()
        succ = []
        for o in range(model.n_observations):
            # G[s, i] = gamma sum_s' P[a,s,s'] O[a,s',o] alpha_i(s')
            G = g * (P[a] * O[a, :, o][None, :]) @ alphas.T
            if b @ P[a] @ O[a, :, o] > 0:
                i = int(np.argmax(b @ G))
            else:  # an impossible observation: the vector best on O[a, :, o]
                i = int(np.argmax(alphas @ O[a, :, o]))
            succ.append(i)
            vec += G[:, i]
        if best is None or b @ vec > best[0]:
            best = (b @ vec, a, vec, succ)
    return best


def reference_graph_value(model, actions, succ):
    """``W`` (n, S) from the dense linear system of the policy graph."""
    n, S = len(actions), model.n_states
    M = np.zeros((n * S, n * S))
    c = np.zeros(n * S)
    for k, a in enumerate(actions):
        for s in range(S):
            c[k * S + s] = model.r[s, a]
            for s2, o in itertools.product(range(S), range(model.n_observations)):
                M[k * S + s, succ[k, o] * S + s2] += model.P[a, s, s2] * model.O[a, s2, o]
    return np.linalg.solve(np.eye(n * S) - model.discount * M, c).reshape(n, S)


def _upper_envelope(V):
    """The vectors of ``V`` (n, 2) that are maximal on a sub-interval of [0, 1] of positive
    length (> 1e-9: dropping a vector that is best only on a shorter interval changes the
    value by less than 1e-9 times its slope gap), as lines ``c + m p`` in ``p = b(state 1)``
    (convex-hull trick). Vectors equal to 1e-10 are merged first."""
    V = np.unique(np.round(V, 10), axis=0)
    c, m = V[:, 0], V[:, 1] - V[:, 0]
    hull = []
    for k in np.lexsort((c, m)):  # slope ascending, then intercept
        while hull and np.isclose(m[hull[-1]], m[k], rtol=0, atol=1e-12):
            hull.pop()  # same slope: the later one has the larger intercept
        while len(hull) >= 2:
            i, j = hull[-2], hull[-1]
            # j is useless if k overtakes i no later than j does
            if (c[i] - c[k]) * (m[j] - m[i]) <= (c[i] - c[j]) * (m[k] - m[i]):
                hull.pop()
            else:
                break
        hull.append(k)
    keep = []
    for pos, k in enumerate(hull):
        lo = 0.0 if pos == 0 else (c[hull[pos - 1]] - c[k]) / (m[k] - m[hull[pos - 1]])
        hi = 1.0 if pos == len(hull) - 1 else (c[k] - c[hull[pos + 1]]) / (m[hull[pos + 1]] - m[k])
        if min(hi, 1.0) - max(lo, 0.0) > 1e-9:
            keep.append(k)
    return V[keep]


def exact_value_iteration_2state(model, tol=1e-7):
    """Exact alpha-vectors of the infinite-horizon optimum of a 2-state POMDP, to within
    ``tol`` (value iteration from the blind lower bound, ``gamma^H range/(1-gamma) <= tol``)."""
    assert model.n_states == 2
    g, P, O, r = model.discount, model.P, model.O, model.r
    V, _ = ps.blind_policy_vectors(model)
    span = float(np.ptp(model.r)) / (1 - g) + 1.0
    H = int(np.ceil(np.log(tol / span) / np.log(g)))
    for _ in range(H):
        new = []
        for a in range(model.n_actions):
            acc = r[:, a][None, :]
            for o in range(model.n_observations):
                G = _upper_envelope(g * V @ (P[a] * O[a, :, o][None, :]).T)  # g_{a,o}^i, pruned
                acc = _upper_envelope((acc[:, None, :] + G[None, :, :]).reshape(-1, 2))
            new.append(acc)
        V = _upper_envelope(np.vstack(new))
    return V


# -- tests ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_backup_matches_plain_python_reference(seed):
    model = random_model(seed, S=6, A=3, n_obs=4, gamma=0.9)
    rng = np.random.default_rng(seed + 10)
    alphas = rng.normal(size=(7, 6)) * 3
    beliefs = rng.dirichlet(np.ones(6), size=12)
    beliefs[:4, :3] = 0.0  # sparse beliefs: some observations become impossible
    beliefs /= beliefs.sum(axis=1, keepdims=True)
    vecs, acts, succ = ps.point_backup(model, beliefs, alphas)
    for k, b in enumerate(beliefs):
        val, a, vec, s = reference_backup(model, b, alphas)
        assert acts[k] == a
        np.testing.assert_array_equal(succ[k], s)
        np.testing.assert_allclose(vecs[k], vec, rtol=1e-12, atol=1e-12)
        assert b @ vecs[k] == pytest.approx(val, rel=1e-12)


@pytest.mark.parametrize("seed", [3, 4])
def test_policy_graph_value_matches_linear_solve(seed):
    model = random_model(seed, S=5, A=3, n_obs=3, gamma=0.9)
    rng = np.random.default_rng(seed)
    n = 4
    actions = rng.integers(3, size=n)
    succ = rng.integers(n, size=(n, 3))
    W, err = ps.evaluate_policy_graph(model, actions, succ, tol=1e-12)
    assert err <= 1e-12
    np.testing.assert_allclose(W, reference_graph_value(model, actions, succ), rtol=0, atol=1e-10)


def test_fast_informed_bound_matches_definition():
    model = random_model(5, S=4, A=2, n_obs=3, gamma=0.8)
    Q = ps.fast_informed_bound(model, tol=1e-13)
    P, O, g = model.P, model.O, model.discount
    rhs = np.empty_like(Q)
    for s, a in itertools.product(range(4), range(2)):
        tot = 0.0
        for o in range(3):
            tot += max(sum(P[a, s, t] * O[a, t, o] * Q[t, b] for t in range(4)) for b in range(2))
        rhs[s, a] = model.r[s, a] + g * tot
    np.testing.assert_allclose(Q, rhs, rtol=0, atol=1e-11)


@pytest.mark.parametrize("seed", [14, 17])
def test_two_state_value_equals_exact_value_iteration(seed):
    """On 2-state POMDPs (seeds whose optimum needs several vectors) the lower bound at the
    start equals the exact optimum in both conventions, never exceeds it anywhere, and the
    fast informed bound lies above it."""
    model = random_model(seed, S=2, A=3, n_obs=2, gamma=0.8, r_range=(-1.0, 1.0))
    exact = exact_value_iteration_2state(model)
    assert len(exact) >= 5
    res = ps.perseus(model, stages=60, n_beliefs=300, seed=1)
    v_exact = ps.bounds_at_start(model, exact)
    for conv in ps.CONVENTIONS:
        assert res.lower_bound[conv] == pytest.approx(v_exact[conv], abs=1e-6)
        assert res.upper_bound[conv] >= v_exact[conv] - 1e-9
    grid = np.linspace(0, 1, 1001)
    beliefs = np.stack([1 - grid, grid], axis=1)
    lower = np.max(beliefs @ res.alphas.T, axis=1)
    exact_on_grid = np.max(beliefs @ exact.T, axis=1)
    assert np.all(lower <= exact_on_grid + 1e-6)
    fib = np.max(beliefs @ res.Q_upper, axis=1)
    assert np.all(fib >= exact_on_grid - 1e-9)
    # Sawtooth backups at the belief set tighten the fast informed bound and stay valid.
    points = np.stack([1 - grid[::50], grid[::50]], axis=1)
    values, corner, Q = ps.sawtooth_upper_bound(model, points, max_sweeps=200)
    saw = ps.sawtooth_at(beliefs, points, values, corner, Q)
    assert np.all(saw <= fib + 1e-12) and np.all(saw >= exact_on_grid - 1e-9)
    assert np.mean(fib - saw) > 0


def test_tiger_reaches_the_literature_optimum():
    """Tiger (gamma = 0.95) at the uniform belief: 19.37 (Kaelbling, Littman & Cassandra
    1998; Cassandra's exact solution), within 0.1 %."""
    res = ps.perseus(tiger(), stages=60, n_beliefs=300, seed=0)
    assert res.lower_bound["b0"] == pytest.approx(19.37, rel=1e-3)
    assert res.lower_bound["b0"] <= res.upper_bound["b0"] < res.lower_bound["b0"] * 1.05


# Full tier for Hallway: 4,000 simulated episodes per convention on 60 states.
@pytest.mark.parametrize("name", ["tiger", pytest.param("hallway", marks=pytest.mark.slow)])
def test_bound_does_not_exceed_simulated_value(name):
    model = tiger() if name == "tiger" else hallway()
    res = ps.perseus(model, stages=40 if name == "tiger" else 8, n_beliefs=400, seed=0, upper_sweeps=2)
    table = ps.solve_table(model, res, n_episodes=4000, seed=3)
    for row in table.itertuples():
        assert row.lower_bound <= row.simulated_mean + row.simulated_ci95 + row.truncation_bound
        assert row.lower_bound <= row.upper_bound
    # The project's start (o0) observes before acting: never worth less than acting blind.
    lb = table.set_index("convention")["lower_bound"]
    assert lb["o0"] >= lb["b0"] - 1e-12


def test_lower_bound_above_memoryless_policies():
    """The optimum over belief-based policies dominates every memoryless policy, valued
    with the project's exact evaluator in the same convention (o0, original units)."""
    model = tiger()
    ev = MemorylessEvaluator(model)
    best = max(
        ev.value(np.eye(3)[list(acts)]) for acts in itertools.product(range(3), repeat=model.n_observations)
    )
    res = ps.perseus(model, stages=40, n_beliefs=200, seed=0)
    assert res.lower_bound["o0"] >= best
    hw = hallway()
    ev = MemorylessEvaluator(hw)
    rng = np.random.default_rng(0)
    values = [ev.value(hw.uniform_policy())]
    values += [ev.value(np.eye(5)[rng.integers(5, size=21)]) for _ in range(20)]
    # A few rounds of greedy improvement on W[s, u] weighted by P(s, o) under the start
    # distribution give a memoryless policy far better than random ones (0.61 here).
    weight = hw.start[:, None] * hw.O[0] + hw.O[0] / hw.n_states
    policy = hw.uniform_policy()
    for _ in range(10):
        policy = np.eye(5)[np.argmax(weight.T @ ev.action_values(policy), axis=1)]
        values.append(ev.value(policy))
    assert max(values) > 0.5  # the comparison has teeth
    res = ps.perseus(hw, stages=8, n_beliefs=400, seed=0, upper_sweeps=0)
    assert res.lower_bound["o0"] >= max(values)


def test_simulation_of_a_deterministic_return():
    """Always listening pays -1 per step: the truncated discounted return is exact."""
    model = tiger()
    alphas = np.full((1, 2), -20.0)
    H = 50
    mean, ci, trunc = ps.simulate_greedy(model, alphas, [0], n_episodes=100, horizon=H)
    assert mean == pytest.approx(-(1 - 0.95**H) / 0.05, rel=1e-12)
    assert ci < 1e-12  # all returns equal (up to the rounding of the sample std)
    assert trunc == pytest.approx(0.95**H * 100 / 0.05)


def test_deterministic_given_seed_and_stages():
    a = ps.perseus(tiger(), stages=5, n_beliefs=100, seed=2)
    b = ps.perseus(tiger(), stages=5, n_beliefs=100, seed=2)
    np.testing.assert_array_equal(a.alphas, b.alphas)
    np.testing.assert_array_equal(a.actions, b.actions)


def test_solve_command_writes_outputs(tmp_path, capsys):
    out = tmp_path / "solve"
    assert main(["solve", "--env", "tiger", "--stages", "30", "--episodes", "200", "--out", str(out)]) == 0
    table = pd.read_csv(out / "solve.csv")
    # The columns solve.csv must have (the table has more).
    for col in "lower_bound upper_bound simulated_mean simulated_ci95 seconds n_alpha n_beliefs".split():
        assert col in table.columns
    assert list(table["convention"]) == ["o0", "b0"]
    alphas = pd.read_csv(out / "alpha.csv")
    assert len(alphas) == table["n_alpha"].iloc[0]
    vecs = alphas[["s:tiger-left", "s:tiger-right"]].to_numpy()
    assert np.max(vecs @ [0.5, 0.5]) == pytest.approx(table["lower_bound"].iloc[1], rel=1e-12)
    assert len(pd.read_csv(out / "trace.csv")) == 30


@pytest.mark.parametrize(
    "args, key",
    [
        (["--seconds", "0"], "seconds"),
        (["--seconds", "nan"], "seconds"),
        (["--seconds", "-3"], "seconds"),
        ([], "--seconds, --stages"),
        (["--stages", "0"], "stages"),
        (["--stages", "2", "--episodes", "1"], "episodes"),
        (["--stages", "2", "--beliefs", "0"], "beliefs"),
    ],
)
def test_solve_command_refuses_bad_arguments(tmp_path, capsys, args, key):
    out = tmp_path / "solve"
    assert main(["solve", "--env", "tiger", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert key in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_solve_command_refuses_bad_env_and_out(tmp_path, capsys):
    out = tmp_path / "solve"
    assert main(["solve", "--env", "nope", "--stages", "1", "--out", str(out)]) == 2
    assert "--env" in capsys.readouterr().err and not out.exists()
    bad = tmp_path / "broken.pomdp"
    bad.write_text("discount: 0.9\nstates: 2\nactions: x\n")
    assert main(["solve", "--env", str(bad), "--stages", "1", "--out", str(out)]) == 2
    assert "broken.pomdp" in capsys.readouterr().err and not out.exists()
    file_out = tmp_path / "afile"
    file_out.write_text("x")
    assert main(["solve", "--env", "tiger", "--stages", "1", "--out", str(file_out)]) == 2
    assert "not a directory" in capsys.readouterr().err


def test_api_errors():
    model = tiger()
    with pytest.raises(ArgumentError, match="seconds, stages"):
        ps.perseus(model)
    with pytest.raises(ArgumentError, match="beliefs"):
        ps.point_backup(model, [[0.7, 0.7]], np.zeros((1, 2)))
    with pytest.raises(ArgumentError, match="alphas"):
        ps.point_backup(model, [[0.5, 0.5]], np.full((1, 2), np.nan))
    with pytest.raises(ArgumentError, match="succ"):
        ps.evaluate_policy_graph(model, [0], np.zeros((1, 3), dtype=int))
    with pytest.raises(ArgumentError, match="out of range"):
        ps.evaluate_policy_graph(model, [0], np.ones((1, 2), dtype=int))
    with pytest.raises(ArgumentError, match="convention"):
        ps.simulate_greedy(model, np.zeros((1, 2)), [0], convention="x")
