"""Model-free baselines: kernels vs the plain-Python reference, and properties that can fail."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import random_model

from saem_repro.evaluation.exact import mdp_policy_q, policy_value
from saem_repro.learners.baselines import METHODS, behaviour_policy, greedy_policy, run_baseline
from saem_repro.learners.baselines import kernels as bk
from saem_repro.learners.baselines.runner import _hyper
from saem_repro.models import chain
from saem_repro.oracles.baselines_reference import reference_run
from saem_repro.planners.mdp import optimal_mdp
from saem_repro.sampling import kernels as sk
from saem_repro.sampling.sampler import SaemSampler, iteration_key

HYPER = {
    "mc_egreedy": {"eps": 0.3, "alpha": 0.0},
    "mc_softmax": {"tau": 0.2, "alpha": 0.05},
    "qlearning": {"eps": 0.2, "alpha": 0.3},
    "sarsa_lambda": {"eps": 0.2, "alpha": 0.2, "lam": 0.8},
    "reinforce": {"alpha": 0.05, "beta": 0.2},
}


def _kernel(
    model,
    method,
    seed,
    first,
    steps_done,
    stop_at,
    q,
    visits,
    aux,
    delta=None,
    sampler=None,
    stop_episode=2**62,
    **hyper,
):
    meth = METHODS[method]
    _, hp = _hyper(meth, hyper)
    sampler = sampler or SaemSampler(model, variant="infinite", delta=delta)
    d = sampler.delta
    return bk.run_episodes(
        meth.code,
        hp,
        np.uint64(iteration_key(seed, 0)),
        first,
        stop_episode,
        steps_done,
        stop_at,
        math.log(d),
        model.discount / d,
        model.discount,
        sampler.model_tables,
        q,
        visits,
        aux,
    )


@pytest.mark.parametrize("method", sorted(METHODS))
@pytest.mark.parametrize("obs", ["mdp", "pomdp_action_O", "pomdp_state_O"])
def test_kernel_matches_python_reference(method, obs):
    """Same streams and tables -> identical trajectories (visit counts) and the same tables,
    for an MDP and for POMDPs whose observations do (rows ``a S + s'``) or do not (rows
    ``s'``, Hallway's case) depend on the action."""
    model = random_model(
        7, S=5, A=3, n_obs=None if obs == "mdp" else 4, gamma=0.9, action_dependent_O=obs == "pomdp_action_O"
    )
    kinds = {"mdp": sk.OBS_NONE, "pomdp_action_O": sk.OBS_ACTION, "pomdp_state_O": sk.OBS_JOINT}
    assert SaemSampler(model).obs_kind == kinds[obs]
    delta, n_episodes = 0.93, 40
    q_ref, n_ref, aux_ref, steps_ref = reference_run(
        model, method, seed=3, n_episodes=n_episodes, delta=delta, q0=0.5, **HYPER[method]
    )
    X, A = model.n_policy_inputs, model.n_actions
    q = np.full(X * A, 0.0 if method == "reinforce" else 0.5)
    visits = np.zeros(X * A, dtype=np.int64)
    aux = np.zeros(X if method == "reinforce" else X * A)
    episodes, steps = _kernel(model, method, 3, 0, 0, steps_ref, q, visits, aux, delta=delta, **HYPER[method])
    assert (episodes, steps) == (n_episodes, steps_ref)
    np.testing.assert_array_equal(visits.reshape(X, A), n_ref)
    np.testing.assert_allclose(q.reshape(X, A), q_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(aux, aux_ref, rtol=1e-10, atol=1e-12)
    assert not np.allclose(q, q[0])  # the run learned something


def test_episode_limit_stops_the_kernel():
    model = random_model(2, S=4, A=2, n_obs=3)
    n = model.n_policy_inputs * model.n_actions
    state = [np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n)]
    episodes, steps = _kernel(model, "qlearning", 0, 0, 0, 10**9, *state, stop_episode=7, eps=0.1, alpha=0.1)
    assert episodes == 7 and steps == state[1].sum() > 7


def test_budget_is_respected_and_resumes_identically():
    """Two calls (budget split at 3000 steps) equal one call: episodes resume in order."""
    model = random_model(2, S=4, A=2, n_obs=3)
    n = model.n_policy_inputs * model.n_actions
    one = [np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n)]
    two = [np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n)]
    e1, s1 = _kernel(model, "qlearning", 0, 0, 0, 8000, *one, eps=0.1, alpha=0.1)
    e2, s2 = _kernel(model, "qlearning", 0, 0, 0, 3000, *two, eps=0.1, alpha=0.1)
    assert s2 <= 3000
    e2, s2 = _kernel(model, "qlearning", 0, e2, s2, 8000, *two, eps=0.1, alpha=0.1)
    assert (e1, s1) == (e2, s2) and s1 <= 8000
    np.testing.assert_array_equal(one[0], two[0])


def test_behaviour_policies():
    q = np.array([[1.0, 3.0, 3.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(greedy_policy(q), [[0, 0.5, 0.5], [1 / 3] * 3])
    np.testing.assert_allclose(behaviour_policy(0, 0.3, q)[0], [0.1, 0.45, 0.45])
    sm = behaviour_policy(1, 2.0, q)[0]
    np.testing.assert_allclose(sm, np.exp(q[0] / 2) / np.exp(q[0] / 2).sum())
    out = np.empty(3)
    bk.behaviour_row(1, 2.0, q.ravel(), 0, 3, out)
    np.testing.assert_allclose(out, sm, rtol=1e-14)


def test_qlearning_reaches_v_star_on_chain():
    """Q-learning (eps = 0.1, alpha = 0.1) is a convergent off-policy method on an MDP:
    its greedy policy attains V*(1) within 0.1 % after 10^6 steps, in each of 3 seeds."""
    model = chain()
    v_star = float(model.start @ optimal_mdp(model)[0])
    for seed in range(3):
        res = run_baseline(model, "qlearning", seed=seed, max_env_steps=10**6, eps=0.1, alpha=0.1)
        assert res.table.value.iloc[-1] == pytest.approx(v_star, rel=1e-3)


def test_mc_estimates_match_exact_q_of_the_uniform_policy():
    """eps = 1 freezes the behaviour at the uniform policy, so every-visit MC with 1/N steps
    estimates Q^uniform (scaled rewards, delta = gamma). The mean over 12 seeds must be within
    5 standard errors (of the seed spread) of the exact Q, entry by entry."""
    model = chain()
    exact = mdp_policy_q(model, model.uniform_policy(), rewards=model.scaled_rewards())
    est = np.stack(
        [
            run_baseline(model, "mc_egreedy", seed=s, max_env_steps=200_000, eps=1.0, alpha=0.0).q
            for s in range(12)
        ]
    )
    mean, se = est.mean(axis=0), est.std(axis=0, ddof=1) / math.sqrt(len(est))
    assert np.all(se > 0)
    assert np.all(np.abs(mean - exact) <= 5 * se), (mean, exact, se)


def test_reinforce_update_is_an_unbiased_policy_gradient():
    """With beta = 0 and a fixed constant baseline b, alpha = 1, one episode's update of theta is
    sum_t rho^t (G_t - b) grad log pi(u_t|x_t); its mean over episodes must match the finite-
    difference gradient of the exact (scaled) value of the memoryless softmax policy
    within 5 standard errors, on a random POMDP with delta > gamma (rho < 1)."""
    model = random_model(11, S=4, A=2, n_obs=3, gamma=0.7, r_range=(0.0, 1.0))
    delta = 0.8
    sampler = SaemSampler(model, variant="infinite", delta=delta)
    X, A = model.n_policy_inputs, model.n_actions
    theta0 = np.random.default_rng(0).normal(size=X * A)
    rewards = model.scaled_rewards()

    def value(theta):
        return policy_value(model, behaviour_policy(1, 1.0, theta.reshape(X, A)), rewards=rewards)

    h = 1e-6
    fd = np.array([(value(theta0 + h * e) - value(theta0 - h * e)) / (2 * h) for e in np.eye(X * A)])
    # A constant baseline keeps the estimator unbiased (it does not depend on the action)
    # and removes most of its variance.
    baseline = np.full(X, value(theta0))
    n_ep = 20_000
    lengths = sk.lengths(np.uint64(iteration_key(5, 0)), n_ep, sampler.variant_params)
    grads = np.empty((n_ep, X * A))
    for i in range(n_ep):
        q = theta0.copy()
        _kernel(
            model,
            "reinforce",
            5,
            i,
            0,
            int(lengths[i]) + 1,
            q,
            np.zeros(X * A, dtype=np.int64),
            baseline,
            sampler=sampler,
            alpha=1.0,
            beta=0.0,
        )
        grads[i] = q - theta0
    mean, se = grads.mean(axis=0), grads.std(axis=0, ddof=1) / math.sqrt(n_ep)
    assert np.all(np.abs(mean - fd) <= 5 * se + 1e-6), (mean, fd, se)
    assert np.abs(fd).max() > 6 * se.max()  # resolved: a zero estimate would fail the check above


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"method": "dqn"}, "method"),
        ({"method": "qlearning", "eps": 1.5}, "eps"),
        ({"method": "qlearning", "alpha": 0.0}, "alpha"),
        ({"method": "qlearning", "tau": 0.1}, "tau"),
        ({"method": "mc_softmax", "tau": float("nan")}, "tau"),
        ({"method": "sarsa_lambda", "lam": 2.0}, "lam"),
        ({"method": "reinforce", "max_env_steps": 0}, "max_env_steps"),
    ],
)
def test_bad_arguments_name_the_parameter(kwargs, match):
    kwargs = {"max_env_steps": 1000, **kwargs}
    with pytest.raises(ValueError, match=match):
        run_baseline(chain(), seed=0, **kwargs)


@pytest.mark.parametrize("method", ["qlearning", "reinforce"])
def test_learner_interface_runs_the_same_episodes(method):
    """``--algo NAME`` (iteration k = k*m episodes) learns exactly what run_baseline learns
    from the same episodes: same env steps, same final value."""
    from saem_repro.learners.base import get_learner

    model = random_model(4, S=4, A=3, n_obs=3)
    res = get_learner(method).run(model, m=5, iterations=4, seed=3, **HYPER[method])
    table = res.table
    assert list(table.iteration) == [0, 1, 2, 3, 4] and np.all(np.diff(table.env_steps) > 0)
    ref = run_baseline(model, method, seed=3, max_env_steps=int(table.env_steps.iloc[-1]), **HYPER[method])
    assert ref.table.episodes.iloc[-1] == 20 and ref.table.env_steps.iloc[-1] == table.env_steps.iloc[-1]
    assert ref.table.value.iloc[-1] == table.value.iloc[-1]
    np.testing.assert_array_equal(ref.policy, res.policy)
