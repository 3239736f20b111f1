"""Perseus under a time budget: the pieces a deadline cuts the fast informed bound, the
sawtooth sweep, the policy-graph evaluation and the simulation into give the numbers of
one uninterrupted run when the deadline is not reached, and valid bounds when it is."""

from __future__ import annotations

import time

import numpy as np

from saem_repro.models import hallway
from saem_repro.models.registry import load_env
from saem_repro.planners import perseus as ps
from saem_repro.planners.perseus.bounds import _sawtooth_run
from saem_repro.planners.perseus.simulate import SIM_MIN_EPISODES, _simulate_returns
from saem_repro.planners.perseus.sparse import sparse_model

FAR = 1e12  # a deadline never reached


def test_pieces_reproduce_the_uninterrupted_numbers():
    model = hallway()
    sm = sparse_model(model)
    Q = ps.fast_informed_bound(sm)
    np.testing.assert_array_equal(ps.fast_informed_bound(sm, deadline=time.perf_counter() + FAR), Q)
    pts = ps.collect_beliefs(model, 40, seed=0, Q=Q)
    a = _sawtooth_run(sm, pts, Q, 5, None)
    b = _sawtooth_run(sm, pts, Q, 5, time.perf_counter() + FAR)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    res = ps.perseus(model, stages=2, n_beliefs=60, seed=1)
    ret, H = _simulate_returns(model, res.alphas, res.actions, 300, 4, "o0", None, time.perf_counter() + FAR)
    mean, ci, _ = ps.simulate_greedy(model, res.alphas, res.actions, n_episodes=300, seed=4, convention="o0")
    assert ret.size == 300 and float(np.mean(ret)) == mean
    full = ps.solve_table(model, res, n_episodes=300, seed=4)
    budget = ps.solve_table(model, res, n_episodes=300, seed=4, seconds=FAR)
    assert full.equals(budget)


def test_a_passed_deadline_still_gives_bounds():
    """Deadlines already passed: one piece each; the bounds stay bounds and the
    simulation reports the episodes it ran (the first ones of the full run)."""
    model = load_env("gridnav:12")
    sm = sparse_model(model)
    Q = ps.fast_informed_bound(sm)
    Q_cut = ps.fast_informed_bound(sm, deadline=0.0)
    assert np.all(Q_cut >= Q) and np.any(Q_cut > Q)
    res = ps.perseus(model, stages=1, n_beliefs=30, seed=0)
    ret, _ = _simulate_returns(model, res.alphas, res.actions, 500, 0, "b0", None, 0.0)
    full, _ = _simulate_returns(model, res.alphas, res.actions, 500, 0, "b0", None, None)
    assert SIM_MIN_EPISODES <= ret.size < 500  # a passed deadline still simulates the minimum
    np.testing.assert_array_equal(ret, full[: ret.size])
    table = ps.solve_table(model, res, n_episodes=500, seed=0, seconds=1e-9)
    assert (table["episodes"] < 500).all() and (table["episodes"] >= SIM_MIN_EPISODES).all()
    few, _ = _simulate_returns(model, res.alphas, res.actions, 10, 0, "b0", None, 0.0)
    assert few.size == 10  # fewer asked for than the minimum: all of them
    # a tiny budget: the command's bounds still bracket the lower bound
    tight = ps.perseus(model, seconds=1e-3, n_beliefs=30, seed=0)
    for conv in ("o0", "b0"):
        assert tight.lower_bound[conv] <= tight.upper_bound[conv]
