"""The Numba SAEM kernels (:mod:`saem_repro.sampling.kernels` through :mod:`saem_repro.sampling.sampler`).

* the statistic of eq. 38 (and eqs. 33-34, 15-16) equals the O(T^2) pure-Python
  definition on the very same trajectories, for the chain MDP and the Hallway POMDP;
* its Monte Carlo mean matches the exact expectation of :mod:`saem_repro.evaluation.expected_statistic`;
* the sampled starts, observations, actions, transitions and lengths follow the model;
* the RNG streams, their documented consumption order (``uniforms_used``), determinism
  across keys and thread counts, the alias tables, and argument validation;
* :func:`saem_repro.warm_jit.warm_jit` and its CLI.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numba
import numpy as np
import pandas as pd
import pytest
from scipy import stats

from saem_repro.cli import main
from saem_repro.evaluation.expected_statistic import expected_statistic
from saem_repro.models import chain, hallway
from saem_repro.models.tabular import TabularModel
from saem_repro.oracles.reference import reference_statistic, replay_trajectories
from saem_repro.sampling import kernels
from saem_repro.sampling.sampler import SaemSampler, iteration_key
from saem_repro.warm_jit import warm_jit

CHAIN = chain()
HALLWAY = hallway()
MODELS = {"chain": CHAIN, "hallway": HALLWAY}
#: delta > gamma for the infinite variant (chain gamma = 0.99, Hallway gamma = 0.95).
DELTA_ABOVE_GAMMA = {"chain": 0.995, "hallway": 0.99}
HORIZON = 9

#: Significance level of every chi-square test. About a dozen such tests run, so the
#: chance that any of them fails for a correct sampler is about 1e-3 (the keys are
#: fixed, so a given version of the code either always passes or always fails).
ALPHA = 1e-4


def variant_kwargs(name: str, case: str) -> tuple[str, dict]:
    """``(variant, keyword arguments)`` of a test case label."""
    return {
        "infinite": ("infinite", {}),  # delta = gamma: b(t) == 1
        "infinite-delta>gamma": ("infinite", {"delta": DELTA_ABOVE_GAMMA[name]}),
        "finite": ("finite", {"horizon": HORIZON}),
        "terminal": ("terminal", {}),
    }[case]


CASES = ["infinite", "infinite-delta>gamma", "finite", "terminal"]


def random_policy(model: TabularModel, rng: np.random.Generator, zeros: bool = False) -> np.ndarray:
    """Dirichlet(1) rows; with ``zeros`` one action of every other row gets probability 0."""
    pi = rng.dirichlet(np.ones(model.n_actions), size=model.n_policy_inputs)
    if zeros:
        for x in range(0, model.n_policy_inputs, 2):
            pi[x, rng.integers(model.n_actions)] = 0.0
        pi /= pi.sum(axis=1, keepdims=True)
    return pi


@pytest.fixture
def one_thread():
    """Run kernels on one Numba thread: on a loaded machine, an OpenMP barrier for many
    small parallel calls costs far more than the work itself."""
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(before)


# ------------------------------------------------------------------------------------------
# Kernel statistic == the definition, on the same trajectories
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("name", ["chain", "hallway"])
def test_statistic_equals_reference_on_same_trajectories(name, case):
    model = MODELS[name]
    variant, kwargs = variant_kwargs(name, case)
    sampler = SaemSampler(model, variant=variant, **kwargs)
    rng = np.random.default_rng([list(MODELS).index(name), CASES.index(case)])
    policy = random_policy(model, rng, zeros=True)
    # The reference is O(T^2) in pure Python: about 1e6 inner steps per case, i.e.
    # m ~ 1e6 / E[(T+1)^2] with E[(T+1)^2] ~ 2 / (1 - delta)^2; at least 20 trajectories.
    # The terminal variant costs O(T) there but needs many trajectories to see a final
    # reward in Hallway.
    m = {"finite": 300, "terminal": 3000}.get(
        variant, int(np.clip(1e6 * (1 - sampler.delta) ** 2 / 2, 20, 300))
    )
    key = iteration_key(11, 3)

    result = sampler.statistic(policy, m, key)
    trajectories = sampler.sample_trajectories(policy, m, key)
    ref = np.array(
        reference_statistic(
            trajectories,
            sampler.n_inputs,
            sampler.n_actions,
            variant,
            sampler.gamma,
            delta=sampler.delta,
            horizon=sampler.horizon,
        )
    )
    assert result.S.shape == (model.n_policy_inputs, model.n_actions)
    assert ref.sum() > 0  # some trajectory saw a reward: the comparison is not vacuous
    np.testing.assert_allclose(result.S, ref, rtol=1e-12, atol=0)

    lengths = np.array([len(tr.inputs) for tr in trajectories])
    assert len(trajectories) == result.n_trajectories == m
    assert result.env_steps == lengths.sum()
    if variant == "finite":
        assert np.all(lengths == HORIZON + 1)  # T = H for every trajectory
    for tr in trajectories:
        assert len(tr.actions) == len(tr.rewards) == len(tr.inputs)
        # Zero-probability actions are never drawn; rewards are the scaled ones, in [0, 1].
        assert np.all(policy[tr.inputs, tr.actions] > 0)
        assert np.all((tr.rewards >= 0) & (tr.rewards <= 1))
        if not model.is_pomdp:
            # MDP inputs are states, so r_t = R01[u_t, s_t, s_{t+1}] is checkable for t < T.
            r01 = model.scaled_rewards()
            np.testing.assert_array_equal(
                tr.rewards[:-1], r01[tr.actions[:-1], tr.inputs[:-1], tr.inputs[1:]]
            )


@pytest.mark.slow
@pytest.mark.parametrize("env", ["chain", "hallway"])
def test_benchmark_steps_floor_records_the_kernels_trajectories(env):
    # The benchmark's step-only comparison point runs the kernel's step on its lanes:
    # lane l must record trajectory l of the kernel, step for step, up to T_l.
    from benchmarks.bench import naive_kernel_module

    nk = naive_kernel_module()
    STEPS_CHUNK, steps_floor = nk.STEPS_CHUNK, nk.steps_floor

    model = chain() if env == "chain" else hallway()
    sampler = SaemSampler(model, delta=0.99 if env == "hallway" else None)
    pol = model.uniform_policy()
    key, n = 12345, 60  # n < STEPS_CHUNK: no rewind
    xu, w = steps_floor(
        sampler.model_tables, sampler.policy_tables(pol), sampler._raw_params, np.uint64(key), n
    )
    trajs = sampler.sample_trajectories(pol, kernels.LANES, key)
    shift = sampler.action_shift
    for lane, traj in enumerate(trajs):
        k = min(len(traj.actions), n)
        at = lane * (STEPS_CHUNK + 1)
        np.testing.assert_array_equal(xu[at : at + k], (traj.inputs[:k] << shift) | traj.actions[:k])
        np.testing.assert_array_equal(w[at : at + k], traj.rewards[:k])


def test_trajectories_of_a_call_are_a_prefix_of_a_larger_call():
    # Trajectory i uses its own stream seeded by (key, i), independent of m.
    sampler = SaemSampler(HALLWAY, delta=0.99)
    policy = HALLWAY.uniform_policy()
    small = sampler.sample_trajectories(policy, 10, 5)
    large = sampler.sample_trajectories(policy, 25, 5)
    for a, b in zip(small, large[:10]):
        for field_a, field_b in zip(a, b):
            np.testing.assert_array_equal(field_a, field_b)


# ------------------------------------------------------------------------------------------
# Monte Carlo mean vs the exact expectation
# ------------------------------------------------------------------------------------------
#: (keys, trajectories per key). Hallway rewards are rare events, so it needs more
#: trajectories; its terminal variant (a whole-trajectory count times a rare final
#: reward) is the most heavy-tailed and gets the most.
def mc_sizes(name: str, case: str) -> tuple[int, int]:
    if name == "chain":
        return 100, 500
    return (100, 20_000) if case == "terminal" else (100, 4000)


#: Entries of E[S] below this fraction of its largest entry get only the support check.
MC_MIN_RELATIVE = 0.01


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("name", ["chain", "hallway"])
def test_monte_carlo_mean_matches_expected_statistic(name, case, one_thread):
    """``|mean_k S_k - E[S]| <= 5 SE + truncation_bound`` entrywise, over K = 100 keys.

    SE is the sample std of ``S_k`` across keys over sqrt(K). Under the normal
    approximation an entry fails with probability P(|t_99| > 5) ~ 3e-6, i.e. ~1e-3 for
    the ~400 tested entries of all cases together. The approximation needs many reward
    events per entry, so only entries with ``E[S] >= 1%`` of the largest entry are tested
    this way (all chain entries; 50-90% of Hallway's, carrying >= 96% of the mass), chosen
    from the exact value so that the choice does not depend on the sample. Calibration
    with other keys and policies at half these Hallway sizes (12-25 replications each of
    the delta = gamma, finite and terminal cases, ~3900 tested entries): the largest |z|
    was 3.99 and none exceeded 4 (a normal law predicts 0.25), consistent with the
    estimate above. The excluded rare entries (|z| up
    to 9.5 there: a handful of heavy-tailed events makes the sample SE far too small) get
    the support check only: S is a sum of non-negative terms, zero exactly
    where E[S] is zero.
    """
    model = MODELS[name]
    variant, kwargs = variant_kwargs(name, case)
    sampler = SaemSampler(model, variant=variant, **kwargs)
    rng = np.random.default_rng([7, list(MODELS).index(name), CASES.index(case)])
    # Mixed with the uniform policy so that every action keeps probability >= 0.5/A.
    policy = 0.5 * model.uniform_policy() + 0.5 * random_policy(model, rng)
    n_keys, m = mc_sizes(name, case)
    samples = np.stack([sampler.statistic(policy, m, iteration_key(2009, k)).S for k in range(n_keys)])
    exact = expected_statistic(model, policy, variant=variant, **kwargs)

    mean = samples.mean(axis=0)
    se = samples.std(axis=0, ddof=1) / math.sqrt(n_keys)
    tested = exact.S >= MC_MIN_RELATIVE * exact.S.max()
    if name == "chain":
        assert tested.all()
    assert exact.S[tested].sum() >= 0.9 * exact.S.sum()  # the test covers most of the mass
    bound = 5.0 * se + exact.truncation_bound
    bad = tested & (np.abs(mean - exact.S) > bound)
    assert not bad.any(), (
        f"{int(bad.sum())} entries off, e.g. {np.argwhere(bad)[0]}: "
        f"mean {mean[bad][0]:.6g} exact {exact.S[bad][0]:.6g} se {se[bad][0]:.3g}"
    )
    never = exact.S <= exact.truncation_bound
    assert np.all(samples[:, never] == 0.0)
    assert np.all(exact.S[(samples > 0).any(axis=0)] > 0)
    print(
        f"{name} {case}: {int(tested.sum())} of {tested.size} entries tested, "
        f"mass {exact.S[tested].sum() / exact.S.sum():.3f}, max z "
        f"{np.max(np.abs(mean - exact.S)[tested] / se[tested]):.2f}, "
        f"median relative SE {np.median(se[tested] / exact.S[tested]):.3g}"
    )


# ------------------------------------------------------------------------------------------
# Sampled distributions vs model probabilities
# ------------------------------------------------------------------------------------------
def pooled_chisquare(observed: np.ndarray, expected_probs: np.ndarray, min_expected: float = 5.0):
    """Chi-square p-value of counts vs probabilities; cells with expected count below
    ``min_expected`` are pooled into one cell (the chi-square approximation needs it)."""
    observed = np.asarray(observed, dtype=float).ravel()
    expected = np.asarray(expected_probs, dtype=float).ravel() * observed.sum()
    small = expected < min_expected
    obs = np.append(observed[~small], observed[small].sum())
    exp = np.append(expected[~small], expected[small].sum())
    keep = exp > 0
    assert np.all(obs[~keep] == 0)  # nothing observed where the probability is zero
    if keep.sum() < 2:
        return 1.0  # a single possible outcome: the support check above is the whole test
    return stats.chisquare(obs[keep], exp[keep]).pvalue


def small_random_mdp(rng: np.random.Generator) -> TabularModel:
    """4 states, 3 actions, a non-degenerate start and some impossible transitions."""
    S, A = 4, 3
    P = rng.dirichlet(np.ones(S), size=(A, S))
    P[rng.random((A, S, S)) < 0.3] = 0.0
    P[:, :, 0] += 0.05  # keep every row non-empty
    P /= P.sum(axis=2, keepdims=True)
    R = rng.random((A, S, S))
    start = np.array([0.1, 0.0, 0.6, 0.3])
    return TabularModel(P=P, R=R, start=start, discount=0.9, name="random-mdp")


def test_start_action_and_transition_frequencies_of_an_mdp():
    model = small_random_mdp(np.random.default_rng(42))
    sampler = SaemSampler(model, delta=0.9)
    policy = random_policy(model, np.random.default_rng(43), zeros=True)
    trajectories = sampler.sample_trajectories(policy, 4000, 77)
    S, A = model.n_states, model.n_actions

    first = np.bincount([tr.inputs[0] for tr in trajectories], minlength=S)
    assert pooled_chisquare(first, model.start) > ALPHA

    x = np.concatenate([tr.inputs for tr in trajectories])
    u = np.concatenate([tr.actions for tr in trajectories])
    # Actions given the input: one table of counts, compared row by row.
    counts = np.zeros((S, A))
    np.add.at(counts, (x, u), 1)
    for s in range(S):
        assert pooled_chisquare(counts[s], policy[s]) > ALPHA
    # Transitions s_t -> s_{t+1} for t < T (the state is the input of an MDP).
    trans = np.zeros((A, S, S))
    for tr in trajectories:
        np.add.at(trans, (tr.actions[:-1], tr.inputs[:-1], tr.inputs[1:]), 1)
    for a in range(A):
        for s in range(S):
            if trans[a, s].sum() > 0:
                assert pooled_chisquare(trans[a, s], model.P[a, s]) > ALPHA, (a, s)
    assert (trans.sum(axis=2) > 50).sum() >= 0.75 * A * S  # most rows are actually tested


def test_hallway_first_observation_and_first_step_frequencies():
    """``o_0 ~ sum_s start[s] Z0[s, :]`` and the joint law of ``(o_0, u_0, o_1)``:
    ``sum_{s, s'} start[s] Z0[s, o_0] pi[o_0, u_0] P[u_0, s, s'] O[u_0, s', o_1]``."""
    model = HALLWAY
    sampler = SaemSampler(model, variant="finite", horizon=1)
    policy = random_policy(model, np.random.default_rng(5), zeros=True)
    trajectories = sampler.sample_trajectories(policy, 40000, 123)
    o0 = np.array([tr.inputs[0] for tr in trajectories])
    u0 = np.array([tr.actions[0] for tr in trajectories])
    o1 = np.array([tr.inputs[1] for tr in trajectories])

    p_o0 = model.start @ model.initial_observation
    assert pooled_chisquare(np.bincount(o0, minlength=model.n_observations), p_o0) > ALPHA

    joint_state = model.start[:, None] * model.initial_observation  # (s, o0)
    after = np.einsum("so,ou,ust,uta->oua", joint_state, policy, model.P, model.O)
    counts = np.zeros_like(after)
    np.add.at(counts, (o0, u0, o1), 1)
    assert after.sum() == pytest.approx(1.0)
    assert pooled_chisquare(counts, after) > ALPHA


@pytest.mark.parametrize("variant, delta", [("infinite", None), ("infinite", 0.995), ("terminal", None)])
def test_length_distribution_is_geometric(variant, delta):
    """``T ~ (1 - p) p^T`` with ``p = delta`` (infinite) or ``gamma`` (terminal): T + 1 is
    scipy's geometric distribution with success probability ``1 - p``."""
    sampler = SaemSampler(CHAIN, variant=variant, delta=delta)
    p = sampler.delta
    lengths = np.array(
        [len(tr.inputs) for tr in sampler.sample_trajectories(CHAIN.uniform_policy(), 20000, 9)]
    )
    T = lengths - 1
    law = stats.geom(1.0 - p, loc=-1)
    # 40 bins of roughly equal probability: edges at the law's quantiles.
    edges = np.unique(law.ppf(np.linspace(0, 1, 41)[1:-1])).astype(int)
    bins = np.concatenate([[-0.5], edges + 0.5, [np.inf]])
    observed = np.histogram(T, bins=bins)[0]
    probs = np.diff(np.concatenate([[0.0], law.cdf(edges), [1.0]]))
    assert stats.chisquare(observed, probs * T.size).pvalue > ALPHA
    assert T.min() >= 0


# ------------------------------------------------------------------------------------------
# The RNG
# ------------------------------------------------------------------------------------------
def test_uniforms_range_moments_and_independence():
    n = 100_000
    key = np.uint64(iteration_key(1, 1))
    u = kernels.uniforms(key, 0, n)
    assert u.min() >= 0.0 and u.max() < 1.0
    scaled = u * 2.0**53
    assert np.array_equal(scaled, np.floor(scaled))  # 53-bit values
    assert abs(u.mean() - 0.5) < 5 * math.sqrt(1 / 12 / n)
    # SE of the sample variance of U(0, 1): sqrt((mu4 - sigma^4) / n), mu4 = 1/80.
    assert abs(u.var() - 1 / 12) < 5 * math.sqrt((1 / 80 - 1 / 144) / n)
    assert stats.kstest(u, "uniform").pvalue > ALPHA
    # A prefix of a stream is the stream's start (the stream does not depend on n).
    np.testing.assert_array_equal(kernels.uniforms(key, 0, 10), u[:10])

    # Neighbouring trajectory indices, neighbouring keys (one bit apart), and lag 1 within
    # a stream: |corr| < 5 / sqrt(n) (the SE of a correlation of independent variables).
    others = [
        kernels.uniforms(key, 1, n),
        kernels.uniforms(key, 2, n),
        kernels.uniforms(key ^ np.uint64(1), 0, n),
    ]
    limit = 5 / math.sqrt(n)
    for v in others:
        assert not np.array_equal(u, v)
        assert abs(np.corrcoef(u, v)[0, 1]) < limit
    assert abs(np.corrcoef(others[0], others[1])[0, 1]) < limit
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < limit


def replay(sampler: SaemSampler, policy, key: int, i: int):
    """Trajectory ``i`` re-drawn in plain Python from the documented streams
    (:func:`saem_repro.oracles.reference.replay_trajectories`); returns ``(inputs,
    actions, rewards, draws used)``."""
    return replay_trajectories(sampler, policy, i + 1, key)[i]


@pytest.mark.parametrize(
    "name, variant, kwargs",
    [
        ("chain", "infinite", {}),
        ("chain", "finite", {"horizon": 4}),
        ("chain", "terminal", {}),
        ("hallway", "infinite", {"delta": 0.99}),
        ("hallway", "finite", {"horizon": 4}),
        ("hallway", "terminal", {}),
    ],
)
def test_uniforms_used_counts_the_draws_in_documented_order(name, variant, kwargs):
    model = MODELS[name]
    sampler = SaemSampler(model, variant=variant, **kwargs)
    policy = random_policy(model, np.random.default_rng(8), zeros=True)
    m, key = 12, 31337
    trajectories = sampler.sample_trajectories(policy, m, key)
    total = 0
    for i, tr in enumerate(trajectories):
        inputs, actions, rewards, used = replay(sampler, policy, key, i)
        np.testing.assert_array_equal(tr.inputs, inputs)
        np.testing.assert_array_equal(tr.actions, actions)
        np.testing.assert_array_equal(tr.rewards, rewards)
        total += used
    env_steps = sum(len(tr.inputs) for tr in trajectories)
    assert sampler.statistic(policy, m, key).env_steps == env_steps
    assert sampler.uniforms_used(env_steps, m) == total


# ------------------------------------------------------------------------------------------
# Determinism
# ------------------------------------------------------------------------------------------
def _determinism_cases():
    """(label, sampler, policy, m): m = 3000 puts ~47 trajectories in each of the 64 blocks."""
    rng = np.random.default_rng(2024)
    return [
        ("chain-infinite", SaemSampler(CHAIN), random_policy(CHAIN, rng), 3000),
        ("chain-terminal", SaemSampler(CHAIN, variant="terminal"), random_policy(CHAIN, rng), 3000),
        ("hallway-infinite", SaemSampler(HALLWAY, delta=0.99), random_policy(HALLWAY, rng), 3000),
        (
            "hallway-finite",
            SaemSampler(HALLWAY, variant="finite", horizon=30),
            random_policy(HALLWAY, rng),
            3000,
        ),
    ]


def _statistic_hex() -> dict:
    return {label: s.statistic(pi, m, 4242).S.tobytes().hex() for label, s, pi, m in _determinism_cases()}


_SUBPROCESS = """
import json, numba
import tests.test_kernels as t
print(json.dumps({"threads": numba.get_num_threads(), "S": t._statistic_hex()}))
"""


def test_same_key_same_bits_other_key_other_values():
    for _, sampler, policy, m in _determinism_cases():
        a = sampler.statistic(policy, m, 99)
        b = sampler.statistic(policy, m, 99)
        c = sampler.statistic(policy, m, 100)
        assert a.S.tobytes() == b.S.tobytes() and a.env_steps == b.env_steps
        assert not np.array_equal(a.S, c.S)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
def test_bit_identical_for_one_and_two_threads_in_process():
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = _statistic_hex()
        traj_one = SaemSampler(HALLWAY, delta=0.99).sample_trajectories(HALLWAY.uniform_policy(), 500, 1)
        numba.set_num_threads(2)
        two = _statistic_hex()
        traj_two = SaemSampler(HALLWAY, delta=0.99).sample_trajectories(HALLWAY.uniform_policy(), 500, 1)
    finally:
        numba.set_num_threads(before)
    assert one == two
    for a, b in zip(traj_one, traj_two):
        for x, y in zip(a, b):
            assert x.tobytes() == y.tobytes()


@pytest.mark.slow
def test_bit_identical_for_numba_num_threads_1_and_2_subprocesses():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    procs = {}
    for threads in ("1", "2"):
        env = dict(os.environ, NUMBA_NUM_THREADS=threads)
        procs[threads] = subprocess.Popen(
            [sys.executable, "-c", _SUBPROCESS],
            cwd=root,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
    outputs = {}
    for threads, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        outputs[threads] = json.loads(out.strip().splitlines()[-1])
    assert outputs["1"]["threads"] == 1 and outputs["2"]["threads"] == 2
    assert outputs["1"]["S"] == outputs["2"]["S"]
    assert outputs["1"]["S"] == _statistic_hex()  # and the same as in this process


# ------------------------------------------------------------------------------------------
# Alias tables
# ------------------------------------------------------------------------------------------
def _random_rows(rng: np.random.Generator):
    rows = [
        np.array([3.7]),
        np.array([1e-300]),
        np.ones(7),
        np.array([1.0, 1e-15]),
        np.array([1e-12, 5.0, 1e-12, 2.0]),
        np.array([0.5, 0.5]),
    ]
    for _ in range(40):
        n = int(rng.integers(1, 13))
        row = rng.exponential(size=n) * 10.0 ** rng.uniform(-3, 3)  # any positive scale
        row[rng.random(n) < 0.2] *= 1e-14  # tiny entries
        rows.append(row)
    return rows


def test_build_alias_reproduces_row_probabilities():
    rows = _random_rows(np.random.default_rng(3))
    indptr = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int64)
    probs = np.concatenate(rows)
    threshold, alias = kernels.build_alias(indptr, probs)
    for r, row in enumerate(rows):
        lo, hi = indptr[r], indptr[r + 1]
        n = hi - lo
        thr, al = threshold[lo:hi], alias[lo:hi]
        assert np.all((thr >= 0) & (thr <= 1))
        assert np.all((al >= lo) & (al < hi))  # aliases stay in the row
        # P(k) = (threshold[k] + sum_{j != k, alias[j] = k} (1 - threshold[j])) / n
        implied = thr.copy()
        for j in range(n):
            if al[j] - lo != j:
                implied[al[j] - lo] += 1.0 - thr[j]
        implied /= n
        np.testing.assert_allclose(implied, row / row.sum(), rtol=1e-12, atol=0, err_msg=f"row {r}")


def test_alias_draw_frequencies_on_a_uniform_grid():
    """On the grid of words ``hi = (k + 1/2) 2^32 / N`` (the column half) times
    ``lo = (l + 1/2) 2^32 / N2`` (the keep/alias half) each column gets ``N/width`` values
    of ``hi`` and its threshold splits the ``lo`` values, so frequencies equal the
    probabilities to within ``width / N`` (plus ``1 / N2``); zero-probability outcomes
    (and the padding of narrower rows) are never drawn. The second table has more rows
    than 8 wide ones, so its wide row goes to the overflow area."""
    from saem_repro.sampling.sampler import _alias_table

    rows = np.array([[0.25, 0.0, 0.75, 0.0, 0.0, 0.0], [0.05, 0.3, 1e-9, 0.0, 0.15, 0.5]])
    narrow = np.zeros((9, 6))
    narrow[:, 0] = 1.0
    narrow[:8, 1] = 1.0  # eight rows of width 2; the ninth gets row 2 below (width 5)
    wide_rows = np.vstack([narrow[:8], rows[1:]])
    N, N2 = 2000, 64
    his = ((np.arange(N) + 0.5) * 2.0**32 / N).astype(np.uint64)
    los = ((np.arange(N2) + 0.5) * 2.0**32 / N2).astype(np.uint64)
    words = ((his[:, None] << np.uint64(32)) | los[None, :]).ravel()
    for table_rows, tested, expect_width in ((rows, (0, 1), 5), (wide_rows, (0, 8), 2)):
        table = _alias_table("test", table_rows)
        assert table.width == expect_width
        for r in tested:
            row = table_rows[r]
            picks = np.array(
                [kernels.draw_outcome(table.entries, r * table.width, table.width, int(w)) for w in words]
            )
            freq = np.bincount(picks, minlength=row.size) / picks.size
            assert np.all(freq[row == 0] == 0)
            np.testing.assert_allclose(freq, row / row.sum(), rtol=0, atol=table.width / N + 1 / N2)


# ------------------------------------------------------------------------------------------
# Argument validation
# ------------------------------------------------------------------------------------------
def _bad_policies():
    pi = CHAIN.uniform_policy()
    negative = pi.copy()
    negative[1] = [1.5, -0.5]
    not_one = pi.copy()
    not_one[2] = [0.5, 0.4]
    nan = pi.copy()
    nan[0, 1] = np.nan
    return [
        (pi[:4], "policy: expected shape"),
        (pi.T, "policy: expected shape"),
        (negative, r"policy\[1, 1\] .* negative"),
        (not_one, "policy row state=2 sums to"),
        (nan, r"policy\[0, 1\].*not finite"),
    ]


@pytest.mark.parametrize("policy, match", _bad_policies())
def test_bad_policy(policy, match):
    sampler = SaemSampler(CHAIN)
    with pytest.raises(ValueError, match=match):
        sampler.statistic(policy, 10, 1)
    with pytest.raises(ValueError, match=match):
        sampler.sample_trajectories(policy, 10, 1)


@pytest.mark.parametrize("m", [0, -5, 2.5, True, "10"])
def test_bad_m(m):
    with pytest.raises(ValueError, match="^m: "):
        SaemSampler(CHAIN).statistic(CHAIN.uniform_policy(), m, 1)


@pytest.mark.parametrize("key", [True, False, -1, 2**64, 1.0, "7"])
def test_bad_key(key):
    with pytest.raises(ValueError, match="^key: "):
        SaemSampler(CHAIN).statistic(CHAIN.uniform_policy(), 10, key)


def test_largest_key_is_accepted():
    assert SaemSampler(CHAIN).statistic(CHAIN.uniform_policy(), 3, 2**64 - 1).n_trajectories == 3


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"delta": 0.5}, ValueError, "^delta: "),  # below gamma = 0.99
        ({"delta": 1.0}, ValueError, "^delta: "),
        ({"delta": float("nan")}, ValueError, "^delta: "),
        ({"delta": True}, ValueError, "^delta: "),
        ({"variant": "terminal", "delta": 0.995}, ValueError, "^delta: "),
        ({"variant": "finite", "horizon": 5, "delta": 0.995}, ValueError, "^delta: "),
        ({"variant": "finite"}, ValueError, "^horizon: "),
        ({"variant": "finite", "horizon": 0}, ValueError, "^horizon: "),
        ({"variant": "finite", "horizon": 2.5}, ValueError, "^horizon: "),
        ({"horizon": 5}, ValueError, "^horizon: "),
        ({"variant": "terminal", "horizon": 5}, ValueError, "^horizon: "),
        ({"variant": "episodic"}, ValueError, "^variant: "),
    ],
)
def test_bad_sampler_arguments(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        SaemSampler(CHAIN, **kwargs)


def test_model_must_be_tabular():
    with pytest.raises(TypeError, match="^model: "):
        SaemSampler("chain")


# ------------------------------------------------------------------------------------------
# warm_jit
# ------------------------------------------------------------------------------------------
#: The columns of warm_jit's report, in order.
WARM_JIT_COLUMNS = "kernel model variant seconds cache_hits cache_misses source".split()


def _check_report(report: pd.DataFrame) -> None:
    assert list(report.columns) == WARM_JIT_COLUMNS
    keys = set(zip(report["kernel"], report["model"].fillna(""), report["variant"].fillna("")))
    for model in ("chain", "hallway"):
        for variant in ("infinite", "finite", "terminal"):
            assert ("statistic", model, variant) in keys
        assert ("sample_trajectories", model, "infinite") in keys
        assert ("evaluation", model, "") in keys
        assert ("saem_loop", model, "infinite") in keys
    assert (report["seconds"] >= 0).all()
    expected_source = np.where(
        report["cache_misses"] > 0, "compiled", np.where(report["cache_hits"] > 0, "cache", "none")
    )
    assert list(report["source"]) == list(expected_source)


@pytest.mark.slow
def test_warm_jit_in_a_fresh_process_loads_or_compiles(tmp_path):
    """A new process has no kernel in memory, so the first statistic row must load from the
    cache or compile; the CLI writes the same table as TSV (atomically: no temporary left)."""
    out = tmp_path / "jit" / "compile.tsv"
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.run(
        [sys.executable, "-m", "saem_repro", "warm-jit", "--out", str(out)],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    report = pd.read_csv(out, sep="\t", keep_default_na=False)
    _check_report(report)
    first = report.iloc[0]
    assert (first["kernel"], first["model"]) == ("statistic", "chain")
    assert first["source"] in ("cache", "compiled") and first["cache_hits"] + first["cache_misses"] > 0
    assert [p.name for p in out.parent.iterdir()] == ["compile.tsv"]


def test_warm_jit_in_process_after_use_needs_nothing_new():
    SaemSampler(CHAIN).statistic(CHAIN.uniform_policy(), 5, 1)
    report = warm_jit()
    _check_report(report)
    # The statistic signature is already in memory: nothing is loaded or compiled again.
    row = report[(report["kernel"] == "statistic") & (report["model"] == "chain")].iloc[0]
    assert row["source"] == "none"


def test_warm_jit_cli_prints_the_table(capsys):
    assert main(["warm-jit"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split("\t") == WARM_JIT_COLUMNS
    assert len(lines) == 1 + 19  # header + one row per (kernel, model, variant) of warm_jit


def test_warm_jit_warms_the_chosen_families_in_a_fixed_order():
    """``--kinds`` selects families; the report lists them in the order of KINDS, one row
    per timed call with the report's columns and a consistent ``source``."""
    from saem_repro.warm_jit import KINDS, parse_kinds

    assert parse_kinds("all") == KINDS
    assert parse_kinds(" fsc, saem ") == ("fsc", "saem")
    report = warm_jit(("perseus", "fsc"))
    assert list(report.columns) == WARM_JIT_COLUMNS
    assert list(report["kernel"]) == [
        "fsc_statistic",
        "fsc_statistic_parallel",
        "fsc_sampled_return",
        "perseus",
    ]
    expected_source = np.where(
        report["cache_misses"] > 0, "compiled", np.where(report["cache_hits"] > 0, "cache", "none")
    )
    assert list(report["source"]) == list(expected_source)


@pytest.mark.parametrize("kinds", ["gpu", "saem,,gpu", ","])
def test_warm_jit_cli_rejects_an_unknown_family(kinds, capsys):
    assert main(["warm-jit", "--kinds", kinds]) == 2
    err = capsys.readouterr().err
    assert err.startswith("saem-repro warm-jit: error: --kinds") and "saem, fsc, perseus, baselines" in err


@pytest.mark.parametrize("env", ["chain", "hallway"])
def test_serial_and_parallel_kernels_are_bit_identical(env):
    """The size-based choice between the two kernels can never change a result."""
    from saem_repro.models import chain as make_chain
    from saem_repro.models.hallway import hallway as make_hallway

    model = make_chain() if env == "chain" else make_hallway()
    sampler = SaemSampler(model, delta=None if env == "chain" else 0.99)
    rng = np.random.default_rng(5)
    policy = rng.dirichlet(np.ones(model.n_actions), size=model.n_policy_inputs)
    for m in (1, 7, 64, 65, 3000):
        a = sampler.statistic(policy, m, 99, parallel=False)
        b = sampler.statistic(policy, m, 99, parallel=True)
        assert a.S.tobytes() == b.S.tobytes() and a.env_steps == b.env_steps


# ------------------------------------------------------------------------------------------
# A POMDP whose observations depend on the action (the kernels' two-draw observe-act path)
# ------------------------------------------------------------------------------------------
def test_action_dependent_observations_reference_and_expectation(one_thread):
    """On a random POMDP with action-dependent ``O`` (Hallway's observations are
    action-independent and take the joint path): the replayed streams equal the kernel's
    trajectories, the statistic equals the O(T^2) definition on them, and over 100 keys
    its mean is within 5 SE of the exact expectation (the bound of
    :func:`test_monte_carlo_mean_matches_expected_statistic`)."""
    from tests.conftest import random_model

    model = random_model(17, S=5, A=3, n_obs=4, gamma=0.8, action_dependent_O=True)
    sampler = SaemSampler(model, delta=0.9)
    assert sampler.obs_kind == kernels.OBS_ACTION
    policy = 0.5 * model.uniform_policy() + 0.5 * random_policy(model, np.random.default_rng(3))
    key = iteration_key(5, 1)
    trajectories = sampler.sample_trajectories(policy, 200, key)
    replayed = replay_trajectories(sampler, policy, 200, key)
    for tr, (inputs, actions, rewards, _) in zip(trajectories, replayed):
        np.testing.assert_array_equal(tr.inputs, inputs)
        np.testing.assert_array_equal(tr.actions, actions)
        np.testing.assert_array_equal(tr.rewards, rewards)
    env_steps = sum(len(tr.inputs) for tr in trajectories)
    assert sampler.uniforms_used(env_steps, 200) == sum(r[3] for r in replayed)
    ref = np.array(
        reference_statistic(trajectories, sampler.n_inputs, sampler.n_actions, "infinite", 0.8, delta=0.9)
    )
    np.testing.assert_allclose(sampler.statistic(policy, 200, key).S, ref, rtol=1e-12, atol=0)

    n_keys = 100
    samples = np.stack([sampler.statistic(policy, 500, iteration_key(2010, k)).S for k in range(n_keys)])
    exact = expected_statistic(model, policy, variant="infinite", delta=0.9)
    se = samples.std(axis=0, ddof=1) / math.sqrt(n_keys)
    tested = exact.S >= MC_MIN_RELATIVE * exact.S.max()
    assert exact.S[tested].sum() >= 0.9 * exact.S.sum()
    bad = tested & (np.abs(samples.mean(axis=0) - exact.S) > 5.0 * se + exact.truncation_bound)
    assert not bad.any(), np.argwhere(bad)


# ------------------------------------------------------------------------------------------
# The compiled SAEM iteration (saem_repro.learners.saem_kernels) == the Python loop
# ------------------------------------------------------------------------------------------
def _python_saem(model, m, iterations, seed, schedule, **kwargs):
    """Section 5.2 written with the Python pieces: sampler.statistic, eq. 38, eq. 40."""
    from saem_repro.learners.saem import parse_schedule, policy_from_q, saem_update_q

    sampler = SaemSampler(model, **kwargs)
    steps = parse_schedule(schedule)
    policy = model.uniform_policy()
    q = np.zeros_like(policy)
    policies, env_steps = [policy], [0]
    for k in range(1, iterations + 1):
        result = sampler.statistic(policy, m, iteration_key(seed, k))
        q = saem_update_q(q, result.S, steps(k))
        policy = policy_from_q(q, policy, result.S)
        policies.append(policy)
        env_steps.append(env_steps[-1] + result.env_steps)
    return np.stack(policies), q, env_steps


@pytest.mark.parametrize(
    "name, m, schedule, kwargs, eval_every",
    [
        ("chain", 10, "constant:1", {}, 1),
        ("chain", 50, "power:0.6", {"variant": "terminal"}, 4),
        ("hallway", 10, "burnin:3,power:0.7", {"delta": 0.99}, 1),
        ("hallway", 300, "constant:0.5", {"variant": "finite", "horizon": 20}, 5),
        # >= PARALLEL_MIN_STEPS expected steps (the Python loop uses the threaded kernel).
        ("hallway", 300, "constant:0.5", {"delta": 0.99}, 3),
    ],
)
def test_compiled_saem_loop_equals_the_python_loop(name, m, schedule, kwargs, eval_every):
    """Policies of every iteration, the final Q and the cumulative env steps are
    bit-identical, for every variant and kinds of schedule, with ``eval_every`` (which
    chunks the compiled calls differently) and on the threaded branch."""
    from saem_repro.learners.saem import run_saem

    model = MODELS[name]
    iterations = 12
    want_pi, want_q, want_steps = _python_saem(model, m, iterations, 7, schedule, **kwargs)
    got = run_saem(
        model, m, iterations, 7, schedule=schedule, keep_policies=True, eval_every=eval_every, **kwargs
    )
    assert got.policies.tobytes() == want_pi.tobytes()
    assert got.q.tobytes() == want_q.tobytes()
    table = got.table.set_index("iteration")
    assert [int(table.loc[k, "env_steps"]) for k in table.index] == [want_steps[k] for k in table.index]
    assert list(table.index) == sorted({0, iterations, *range(0, iterations + 1, eval_every)})


def test_run_saem_is_the_same_on_one_and_two_threads():
    """A run large enough for the threaded driver (>= PARALLEL_MIN_STEPS expected steps per
    iteration) gives the same policies and step counts on one thread as on two."""
    from saem_repro.learners.saem import run_saem
    from saem_repro.sampling.sampler import PARALLEL_MIN_STEPS, SaemSampler

    model = MODELS["hallway"]
    assert SaemSampler(model, delta=0.99).expected_steps(300) >= PARALLEL_MIN_STEPS
    runs = {}
    before = numba.get_num_threads()
    try:
        for threads in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
            numba.set_num_threads(threads)
            runs[threads] = run_saem(model, 300, 6, 3, keep_policies=True, eval_every=6)
    finally:
        numba.set_num_threads(before)
    one = runs[1]
    for got in runs.values():
        assert got.policies.tobytes() == one.policies.tobytes()
        assert list(got.table["env_steps"]) == list(one.table["env_steps"])


def test_seed_sequence_key_equals_numpy():
    """The compiled iteration keys are numpy's SeedSequence keys (iteration_key)."""
    rng = np.random.default_rng(0)
    cases = [(0, 0), (1, 0), (2**32 - 1, 5), (2**32, 7), (2**63 + 5, 2**40 + 3), (2**64 - 1, 2**64 - 1)]
    cases += [(int(rng.integers(0, 2**63)), int(rng.integers(0, 2**33))) for _ in range(200)]
    for seed, k in cases:
        assert int(kernels.seed_sequence_key(np.uint64(seed), np.uint64(k))) == iteration_key(seed, k), (
            seed,
            k,
        )


def test_row_sums_are_numpys_pairwise_sums():
    from saem_repro.learners.saem_kernels import row_sums

    rng = np.random.default_rng(1)
    for n in [*range(1, 140), 257, 1000]:
        q = rng.exponential(size=(3, n)) * 10.0 ** rng.uniform(-5, 5, size=(3, n))
        assert row_sums(q).tobytes() == q.sum(axis=1).tobytes(), n
