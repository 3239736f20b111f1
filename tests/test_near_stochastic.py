"""Models whose rows sum to 1 only within 1e-6 (as printed ``.pomdp`` files do).

The reader accepts rows with ``|sum - 1| <= 1e-5``; every sampler of the package must then
accept the model and draw only indices with positive mass. Checked on the SAEM kernels
(:class:`SaemSampler`), the finite-state-controller sampler, the solver's greedy-policy
simulation and belief collection, the baselines and the Gymnasium env.

A sampled (observation, action) sequence is *possible* if some state sequence explains
it with positive probability: the set of states consistent with the history stays
non-empty. Rewards are a trap: 0 on every transition with positive probability and 1 on
the others, so a draw of a zero-mass successor shows as a positive (scaled) reward.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from saem_repro.learners.baselines.kernels import draw_action
from saem_repro.learners.baselines.runner import run_baseline
from saem_repro.models.tabular import TabularModel
from saem_repro.planners import perseus as ps
from saem_repro.policies.fsc import FiniteStateController
from saem_repro.sampling.fsc_sampler import FscSampler
from saem_repro.sampling.sampler import SaemSampler

gym_module = pytest.importorskip("saem_repro.gym")

SETTINGS = settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _rows(rng: np.random.Generator, shape: tuple, slack: float) -> np.ndarray:
    """Sparse random rows (zeros anywhere, at least one positive entry), each off from
    summing to 1 by a factor in ``[1 - slack, 1 + slack]``."""
    n = shape[-1]
    mask = rng.random(shape) < 0.6
    flat = mask.reshape(-1, n)
    flat[np.arange(flat.shape[0]), rng.integers(n, size=flat.shape[0])] = True
    vals = np.where(mask, rng.uniform(0.05, 1.0, size=shape), 0.0)
    vals /= vals.sum(axis=-1, keepdims=True)
    off = 1.0 + rng.uniform(-slack, slack, size=shape[:-1] + (1,))
    return np.minimum(vals * off, 1.0)  # a single-entry row stays a probability


@st.composite
def near_stochastic_models(draw):
    S = draw(st.integers(2, 5))
    A = draw(st.integers(1, 3))
    n_obs = draw(st.integers(2, 4))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    P = _rows(rng, (A, S, S), 1e-6)
    O = _rows(rng, (A, S, n_obs), 1e-6)
    start = _rows(rng, (S,), 1e-6)
    R = np.where(P > 0, 0.0, 1.0)  # the trap: reward 1 only on impossible transitions
    return TabularModel(P=P, R=R, start=start, discount=0.9, O=O, name="near")


def _possible(model: TabularModel, inputs, actions) -> bool:
    """Some state sequence explains ``o_0, u_0, o_1, u_1, ...`` with positive probability."""
    states = (model.start > 0) & (model.initial_observation[:, inputs[0]] > 0)
    for t in range(1, len(inputs)):
        a, o = actions[t - 1], inputs[t]
        states = (states @ (model.P[a] > 0)).astype(bool) & (model.O[a, :, o] > 0)
        if not states.any():
            return False
    return bool(states.any())


@SETTINGS
@given(near_stochastic_models())
def test_saem_kernels_draw_possible_trajectories(model):
    sampler = SaemSampler(model, variant="finite", horizon=6)
    policy = np.full((model.n_policy_inputs, model.n_actions), 1.0 / model.n_actions)
    for tr in sampler.sample_trajectories(policy, 40, 3):
        assert _possible(model, tr.inputs, tr.actions)
        assert np.all(tr.rewards == 0.0), "a zero-mass transition was drawn"


@SETTINGS
@given(near_stochastic_models())
def test_fsc_sampler_draws_possible_trajectories(model):
    sampler = FscSampler(model, variant="finite", horizon=6)
    fsc = FiniteStateController.uniform(2, model.n_policy_inputs, model.n_actions)
    for tr in sampler.sample_fsc_trajectories(fsc, 40, 5):
        assert _possible(model, tr.inputs, tr.actions)
        assert np.all(tr.rewards == 0.0), "a zero-mass transition was drawn"


@SETTINGS
@given(near_stochastic_models())
def test_solver_simulation_and_belief_collection_accept_near_stochastic_rows(model):
    beliefs = ps.collect_beliefs(model, 20, seed=1, episode_length=10)
    assert np.all(np.isfinite(beliefs)) and np.allclose(beliefs.sum(axis=1), 1.0)
    vecs, acts = ps.blind_policy_vectors(model)
    for conv in ps.CONVENTIONS:
        mean, ci, _ = ps.simulate_greedy(
            model, vecs, acts, n_episodes=200, seed=2, convention=conv, horizon=8
        )
        assert mean == 0.0 and ci == 0.0, "a zero-mass transition was drawn"


@SETTINGS
@given(near_stochastic_models())
def test_baselines_accept_near_stochastic_rows(model):
    res = run_baseline(model, "qlearning", seed=0, max_env_steps=300, checkpoints=[300])
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.table["value"]))
    # Q-learning from Q = 0 on rewards that are 0 on every possible transition stays at 0.
    assert np.all(res.q == 0.0), "a zero-mass transition was drawn"


@SETTINGS
@given(near_stochastic_models())
def test_gym_env_steps_only_to_positive_mass(model):
    env = gym_module.TabularPomdpEnv(model)
    obs, info = env.reset(seed=0)
    s = info["state"]
    assert model.start[s] > 0 and model.initial_observation[s, obs] > 0
    rng = np.random.default_rng(0)
    for _ in range(60):
        a = int(rng.integers(model.n_actions))
        obs, reward, *_, info = env.step(a)
        assert model.P[a, s, info["state"]] > 0 and model.O[a, info["state"], obs] > 0 and reward == 0.0
        s = info["state"]


@given(
    st.lists(st.floats(0.0, 1.0), min_size=1, max_size=6).filter(lambda p: sum(p) > 0),
    st.floats(-1e-6, 1e-6),
    st.floats(0.0, 1.0, exclude_max=True),
)
@settings(max_examples=50, deadline=None)
def test_baseline_action_draw_lands_on_positive_mass(p, off, u):
    row = np.array(p) / sum(p) * (1.0 + off)
    a = draw_action(row, row.size, u)
    assert 0 <= a < row.size and row[a] > 0


class _FixedUniform:
    """A stand-in for the env's ``np_random`` whose every uniform is ``u``."""

    def __init__(self, u: float) -> None:
        self.u = u

    def random(self) -> float:
        return self.u


@SETTINGS
@given(near_stochastic_models(), st.sampled_from([0.0, 0.5, 1.0 - 2.0**-53]))
def test_gym_env_draws_positive_mass_at_the_extreme_uniforms(model, u):
    """The largest uniform below 1 is where a draw over a row summing to 1 - 1e-6 with
    trailing zeros can land on a zero-mass entry."""
    env = gym_module.TabularPomdpEnv(model)
    env.reset(seed=0)
    env._np_random = _FixedUniform(u)
    obs, info = env.reset()
    s = info["state"]
    assert model.start[s] > 0 and model.initial_observation[s, obs] > 0
    for a in range(model.n_actions):
        env.reset()
        s = env.unwrapped._state
        obs, _, *_, info = env.step(a)
        assert model.P[a, s, info["state"]] > 0 and model.O[a, info["state"], obs] > 0
