"""RockSample(n, k) (:mod:`saem_repro.models.rocksample`): structure against the definition
(Smith & Simmons 2004, ZMDP's generators), the ``.pomdp`` round trip, the env specs and
the value of a fixed policy by the exact evaluator against simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from saem_repro.cli import main
from saem_repro.errors import ArgumentError
from saem_repro.evaluation.memoryless_value import policy_value
from saem_repro.evaluation.simulate import simulate_discounted_returns
from saem_repro.models.pomdp_format import read_pomdp, write_pomdp
from saem_repro.models.registry import ENV_SPECS, discount, experiment, load_env, resolve_delta
from saem_repro.models.rocksample import (
    PUBLISHED_VALUES,
    STANDARD_INSTANCES,
    RockSampleInstance,
    rocksample,
    rocksample_instance,
    rocksample_parts,
)

NORTH, EAST, SOUTH, WEST = range(4)
NONE, GOOD, BAD = range(3)


class Rows:
    """Reads one (a, s) row of the stacked sparse arrays, written against the definition."""

    def __init__(self, n, k, **kw):
        self.n, self.k = n, k
        self.inst = rocksample_instance(n, k)
        self.parts = rocksample_parts(self.inst, **kw)
        self.S, self.A = n * n * 2**k + 1, k + 5
        self.T = self.S - 1

    def s(self, x, y, good=()):
        """State of cell (x, y) with the rocks in ``good`` good (rock 0 the high bit)."""
        bits = sum(1 << (self.k - 1 - i) for i in good)
        return bits + 2**self.k * (y + self.n * x)

    @staticmethod
    def _row(m, r):
        lo, hi = m.indptr[r], m.indptr[r + 1]
        return dict(zip(m.indices[lo:hi].tolist(), m.data[lo:hi].tolist()))

    def step(self, a, s):
        """(successor, probability, reward) of the one successor of (s, a)."""
        t = self._row(self.parts.transitions, a * self.S + s)
        assert len(t) == 1
        (s2, p), (_, rew) = (
            next(iter(t.items())),
            next(iter(self._row(self.parts.rewards, a * self.S + s).items())),
        )
        return s2, p, rew

    def obs(self, a, s2):
        return self._row(self.parts.observations, a * self.S + s2)


@pytest.fixture(scope="module")
def rs78():
    return Rows(7, 8)


# Full tier: builds every standard instance, up to RockSample(11,11)
@pytest.mark.slow
def test_sizes_of_the_standard_instances():
    for (n, k), inst in STANDARD_INSTANCES.items():
        parts = rocksample_parts(inst)
        S, A = n * n * 2**k + 1, k + 5
        assert parts.transitions.shape == (A * S, S) and parts.observations.shape == (A * S, 3)
        assert parts.transitions.nnz == A * S  # one successor per row
        np.testing.assert_allclose(parts.transitions.sum(axis=1), 1.0, rtol=0, atol=0)
        np.testing.assert_allclose(parts.observations.sum(axis=1), 1.0, rtol=0, atol=1e-15)
        assert inst.start == (0, n // 2) and len(set(inst.rocks)) == k
    assert rocksample_parts(STANDARD_INSTANCES[(7, 8)]).n_states == 12_545


def test_moves_exit_and_illegal_moves(rs78):
    r, s = rs78, rs78.s(0, 3, good=(1, 4))
    assert r.step(NORTH, s) == (r.s(0, 4, (1, 4)), 1.0, 0.0)
    assert r.step(EAST, s) == (r.s(1, 3, (1, 4)), 1.0, 0.0)
    assert r.step(SOUTH, s) == (r.s(0, 2, (1, 4)), 1.0, 0.0)
    assert r.step(WEST, s) == (r.T, 1.0, -100.0)  # off the west edge: illegal
    assert r.step(EAST, r.s(6, 5)) == (r.T, 1.0, 10.0)  # the exit
    assert r.step(NORTH, r.s(2, 6)) == (r.T, 1.0, -100.0)
    assert r.step(SOUTH, r.s(4, 0)) == (r.T, 1.0, -100.0)


def test_sample_and_check(rs78):
    r = rs78
    rock3 = (6, 3)  # rock 3 of RockSample(7, 8)
    good = r.s(*rock3, good=(3, 7))
    assert r.step(4 + 8, good) == (r.s(*rock3, good=(7,)), 1.0, 10.0)  # good: +10, rock turns bad
    bad = r.s(*rock3, good=(7,))
    assert r.step(4 + 8, bad) == (bad, 1.0, -10.0)
    assert r.step(4 + 8, r.s(0, 3)) == (r.T, 1.0, -100.0)  # no rock at the start cell
    for i in range(8):
        assert r.step(4 + i, good) == (good, 1.0, 0.0)


@pytest.mark.parametrize("cell", [(0, 3), (6, 3), (2, 2), (6, 6)])
def test_check_observations_follow_the_efficiency_formula(rs78, cell):
    """P(right reading) = (1 + 2^(-d / 20)) / 2 at Euclidean distance d."""
    r = rs78
    for i, (rx, ry) in enumerate(r.inst.rocks):
        eta = 2.0 ** (-math.hypot(cell[0] - rx, cell[1] - ry) / 20.0)
        right, wrong = (1 + eta) / 2, (1 - eta) / 2
        for good in ((i,), ()):
            o = r.obs(4 + i, r.s(*cell, good=good))
            expect = {GOOD: right, BAD: wrong} if good else {GOOD: wrong, BAD: right}
            expect = {k: v for k, v in expect.items() if v > 0}  # d = 0: a perfect reading
            assert o.keys() == expect.keys()
            for key, p in expect.items():
                assert o[key] == pytest.approx(p, rel=1e-12, abs=1e-15)
    for a in (NORTH, EAST, 12):  # moves and sample observe nothing
        assert r.obs(a, r.s(*cell)) == {NONE: 1.0}


def test_half_efficiency_distances_of_the_small_instances():
    """(4, 4)'s generator uses eta = exp(-d) (d0 = ln 2); (5, 5) has d0 = 4."""
    r = Rows(4, 4)
    rx, ry = r.inst.rocks[0]
    o = r.obs(4, r.s(rx - 1, ry, good=(0,)))  # one cell west of rock 0
    assert o[GOOD] == pytest.approx((1 + math.exp(-1.0)) / 2, rel=1e-14)
    r = Rows(5, 5)
    rx, ry = r.inst.rocks[2]
    o = r.obs(6, r.s(rx - 2, ry))
    assert o[BAD] == pytest.approx((1 + 2.0 ** (-2 / 4)) / 2, rel=1e-14)


def test_terminal_is_absorbing_and_start_is_uniform_over_rocks(rs78):
    r = rs78
    for a in range(r.A):
        assert r.step(a, r.T) == (r.T, 1.0, 0.0)
        assert r.obs(a, r.T) == {NONE: 1.0}
    start = r.parts.start
    support = np.flatnonzero(start)
    np.testing.assert_array_equal(support, [r.s(0, 3) + b for b in range(256)])
    assert np.all(start[support] == 1 / 256)


def test_two_observation_variant_is_zmdps_file():
    """ZMDP's files emit 'good' where the three-observation model emits 'none'."""
    three = rocksample_parts(STANDARD_INSTANCES[(5, 5)]).observations.toarray()
    two = rocksample_parts(STANDARD_INSTANCES[(5, 5)], none_observation=False).observations.toarray()
    np.testing.assert_array_equal(two[:, 0], three[:, NONE] + three[:, GOOD])
    np.testing.assert_array_equal(two[:, 1], three[:, BAD])


def test_generated_instance_is_deterministic_and_valid():
    a, b = rocksample_instance(6, 3), rocksample_instance(6, 3)
    assert a == b and a.start == (0, 3) and a.half_efficiency_distance == 20.0
    assert len(set(a.rocks)) == 3 and all(0 <= x < 6 and 0 <= y < 6 for x, y in a.rocks)


@pytest.mark.parametrize(
    "args, match",
    [((0, 8), "n >= 1"), ((2, 5), "k <= n"), ((20, 12), "states, more than")],
)
def test_bad_sizes(args, match):
    with pytest.raises(ValueError, match=match):
        rocksample_instance(*args)


def test_bad_instance():
    with pytest.raises(ValueError, match="share a cell"):
        rocksample(instance=RockSampleInstance(3, (0, 1), ((1, 1), (1, 1)), 20.0))
    with pytest.raises(ValueError, match="outside"):
        rocksample(instance=RockSampleInstance(3, (0, 1), ((3, 1),), 20.0))


def test_published_values_name_their_source():
    assert all(v.source and 15 < v.value < 30 for v in PUBLISHED_VALUES[(7, 8)])


@pytest.mark.parametrize("n, k", [(4, 4), (3, 2)])
def test_pomdp_round_trip_is_exact(tmp_path, n, k):
    model = rocksample(n, k)
    write_pomdp(model, tmp_path / "rs.pomdp")
    back = read_pomdp(tmp_path / "rs.pomdp")
    for name in ("P", "R", "O", "start"):
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name), err_msg=name)
    assert back.discount == model.discount
    assert (back.state_names, back.action_names, back.observation_names) == (
        model.state_names,
        model.action_names,
        model.observation_names,
    )


def test_env_specs():
    assert "rocksample:N,K" in ENV_SPECS
    e = experiment("rocksample: 4,4")
    assert e.name == "rocksample:4,4" and e.iterations == 100 and e.resolved_delta() == 0.99
    assert resolve_delta("rocksample:7,8") == 0.99 and discount("rocksample:4,4") == 0.95
    model, direct = load_env("rocksample:4,4"), rocksample(4, 4)
    assert model.name == direct.name == "rocksample-4-4"
    np.testing.assert_array_equal(model.P, direct.P)
    np.testing.assert_array_equal(model.O, direct.O)


@pytest.mark.parametrize(
    "spec, message",
    [
        ("rocksample:0,8", "env 'rocksample:0,8': need N >= 1 and 1 <= K <= N^2, got N = 0, K = 8"),
        ("rocksample:7", "env 'rocksample:7': expected rocksample:N,K with integers N, K"),
        ("rocksample:x", "env 'rocksample:x': expected rocksample:N,K with integers N, K"),
        ("rocksample:7,-1", "env 'rocksample:7,-1': expected rocksample:N,K with integers N, K"),
        ("rocksample", "env 'rocksample': expected rocksample:N,K"),
        ("rocksample:3,10", "need N >= 1 and 1 <= K <= N^2, got N = 3, K = 10"),
        ("rocksample:20,12", "RockSample(20, 12) has 1,638,401 states, more than 1,100,000"),
    ],
)
def test_bad_env_specs_one_line(spec, message):
    with pytest.raises(ArgumentError) as info:
        load_env(spec)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_command_line_refuses_a_bad_spec_and_lists_the_families(tmp_path, capsys):
    out = tmp_path / "r.csv"
    assert main(["run", "--env", "rocksample:0,8", "--m", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "rocksample:0,8" in err and len(err.splitlines()) == 1 and not out.exists()
    assert main(["run", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "rocksample:N,K: RockSample(N, K)" in text and "gridnav:SIDE" in text


def test_exact_value_of_a_fixed_policy_matches_simulation():
    """RockSample(4, 4), a memoryless policy on (none, good, bad) that checks, samples and
    hits walls: the exact evaluator's value (about -62) lies within 4 standard errors (+ the
    truncation bound) of the mean of 20,000 simulated discounted returns."""
    model = rocksample(4, 4)
    pi = np.zeros((3, 9))
    pi[NONE, [NORTH, EAST, SOUTH]] = [0.2, 0.4, 0.1]
    pi[NONE, 4:8] = 0.05
    pi[NONE, 8] = 0.1
    pi[GOOD, [EAST, 8]] = [0.5, 0.5]
    pi[BAD, [NORTH, EAST]] = [0.3, 0.7]
    exact = policy_value(model, pi)
    horizon = 300
    returns = simulate_discounted_returns(model, pi, 20_000, horizon, np.random.default_rng(7))
    se = returns.std(ddof=1) / math.sqrt(returns.size)
    truncation = 0.95 ** (horizon + 1) * 100.0 / (1 - 0.95)
    assert abs(returns.mean() - exact) <= 4 * se + truncation
    assert 4 * se < 1.5  # the check has teeth: under 2.5 % of the value


def _bit(k: int, i: int) -> int:
    return 1 << (k - 1 - i)


def _plain_reference(inst: RockSampleInstance):
    """P, R, O of the definition, one (state, action) at a time (the module docstring's rules)."""
    n, k = inst.n, inst.k
    S, A = n * n * 2**k + 1, k + 5
    T = S - 1
    P, R, O = np.zeros((A, S, S)), np.zeros((A, S, S)), np.zeros((A, S, 3))
    O[:, T, NONE] = 1.0
    P[:, T, T] = 1.0
    for x in range(n):
        for y in range(n):
            for bits in range(2**k):
                s = bits + 2**k * (y + n * x)
                for a, (dx, dy) in enumerate([(0, 1), (1, 0), (0, -1), (-1, 0)]):
                    x2, y2 = x + dx, y + dy
                    if x2 == n:
                        P[a, s, T], R[a, s, T] = 1.0, 10.0
                    elif not (0 <= x2 < n and 0 <= y2 < n):
                        P[a, s, T], R[a, s, T] = 1.0, -100.0
                    else:
                        P[a, s, bits + 2**k * (y2 + n * x2)] = 1.0
                    O[a, s, NONE] = 1.0
                for i, (rx, ry) in enumerate(inst.rocks):
                    P[4 + i, s, s] = 1.0
                    eta = 2.0 ** (-math.hypot(x - rx, y - ry) / inst.half_efficiency_distance)
                    good = bool(bits & _bit(k, i))
                    O[4 + i, s, GOOD if good else BAD] = (1 + eta) / 2
                    O[4 + i, s, BAD if good else GOOD] = (1 - eta) / 2
                a = 4 + k
                O[a, s, NONE] = 1.0
                if (x, y) in inst.rocks:
                    i = inst.rocks.index((x, y))
                    good = bool(bits & _bit(k, i))
                    s2 = s - _bit(k, i) if good else s
                    P[a, s, s2], R[a, s, s2] = 1.0, 10.0 if good else -10.0
                else:
                    P[a, s, T], R[a, s, T] = 1.0, -100.0
    return P, R, O


@pytest.mark.parametrize("n, k", [(4, 4), (3, 2), (5, 5)])
def test_matches_a_plain_reference(n, k):
    inst = rocksample_instance(n, k)
    P, R, O = rocksample_parts(inst).dense()
    P_ref, R_ref, O_ref = _plain_reference(inst)
    np.testing.assert_array_equal(P, P_ref)
    np.testing.assert_array_equal(R, R_ref)
    np.testing.assert_allclose(O, O_ref, rtol=1e-13, atol=1e-15)


def _assert_same_sparse_model(a, b):
    """Same stored structure and numbers (the sparse model type's canonical arrays)."""
    for name in ("transitions", "observations"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        np.testing.assert_array_equal(x.indptr, y.indptr, err_msg=name)
        np.testing.assert_array_equal(x.indices, y.indices, err_msg=name)
        np.testing.assert_array_equal(x.data, y.data, err_msg=name)
    np.testing.assert_array_equal(a.transition_rewards, b.transition_rewards)
    np.testing.assert_array_equal(a.start, b.start)
    assert a.discount == b.discount and a.state_names == b.state_names


@pytest.mark.slow
def test_pomdp_round_trip_of_the_sparse_model_is_exact(tmp_path):
    """rocksample(7, 8) (12,545 states) through write_pomdp and read_pomdp."""
    model = rocksample(7, 8)
    write_pomdp(model, tmp_path / "big.pomdp")
    _assert_same_sparse_model(read_pomdp(tmp_path / "big.pomdp"), model)
