"""Gymnasium environments (saem_repro.gym): API checks, kernel conventions, and Monte Carlo
returns of a fixed policy against the exact evaluator (within 4 standard errors plus the
stated truncation bias)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import random_model, random_policy
from gymnasium.utils.env_checker import check_env

import saem_repro.gym as sgym
from saem_repro.evaluation.exact import policy_value
from saem_repro.models import chain, hallway, tiger
from saem_repro.models.hallway import GOAL_STATES


@pytest.mark.parametrize("env_id", [sgym.CHAIN_ID, sgym.HALLWAY_ID])
def test_registered_envs_pass_check_env(env_id):
    env = gym.make(env_id, render_mode="ansi")
    check_env(env.unwrapped)
    assert isinstance(env.observation_space, gym.spaces.Discrete)
    assert isinstance(env.action_space, gym.spaces.Discrete)


def test_from_pomdp_file_and_model_pass_check_env(tmp_path):
    from saem_repro.models.pomdp_format import write_pomdp

    path = tmp_path / "tiger.pomdp"
    write_pomdp(tiger(), path)
    for env in (
        sgym.from_pomdp(path, render_mode="ansi"),
        sgym.from_pomdp(random_model(3, S=5, A=2, n_obs=3)),
    ):
        with (
            warnings.catch_warnings()
        ):  # no spec outside gymnasium.make: only the render-mode probe is skipped
            warnings.filterwarnings("ignore", message=".*not having a spec.*")
            check_env(env)
    env = sgym.from_pomdp(path)
    assert (env.observation_space.n, env.action_space.n) == (2, 3) and env.model.name == "tiger"


def test_spaces_and_seeded_reproducibility():
    env = gym.make(sgym.HALLWAY_ID)
    assert (env.observation_space.n, env.action_space.n) == (21, 5)
    runs = []
    for _ in range(2):
        obs, info = env.reset(seed=11)
        traj = [(obs, info["state"])]
        for t in range(50):
            obs, r, term, trunc, info = env.step(t % 5)
            traj.append((obs, info["state"], r, term, trunc))
        runs.append(traj)
    assert runs[0] == runs[1]
    assert env.unwrapped.discount == hallway().discount


def test_first_observation_and_goal_reset_follow_the_kernels():
    """o_0 ~ Z0[x_0] before any action; the goal is not terminal: entering it pays 1 and
    the next step leaves it for the start distribution (never back into the goal)."""
    env = sgym.HallwayEnv()
    model = env.model
    Z0 = model.initial_observation
    for seed in range(30):
        obs, info = env.reset(seed=seed)
        assert model.start[info["state"]] > 0 and Z0[info["state"], obs] > 0
    rng = np.random.default_rng(0)
    entered = left = 0
    obs, info = env.reset(seed=1)
    for _ in range(20000):
        was_goal = info["state"] in GOAL_STATES
        obs, r, term, trunc, info = env.step(int(rng.integers(5)))
        assert not term and not trunc
        if info["state"] in GOAL_STATES:
            assert r == 1.0 and not was_goal
            entered += 1
        else:
            assert r == 0.0
            left += was_goal
    assert entered > 10 and left == entered - (info["state"] in GOAL_STATES)


def test_hallway_render_draws_the_map_with_the_robot():
    env = gym.make(sgym.HALLWAY_ID, render_mode="ansi")
    obs, info = env.reset(seed=4)
    lines = env.render().splitlines()
    assert len(lines) == 3 and len(lines[0]) == len(lines[1]) == 11
    arrows = [(r, c) for r, row in enumerate(lines[:2]) for c, ch in enumerate(row) if ch in "^>v<"]
    assert len(arrows) == 1
    from saem_repro.models.hallway import STATE_COL, STATE_HEADING, STATE_ROW

    s = info["state"]
    assert (
        arrows[0] == (STATE_ROW[s], STATE_COL[s])
        and lines[arrows[0][0]][arrows[0][1]] == "^>v<"[STATE_HEADING[s]]
    )
    assert "G" in lines[1] or s in GOAL_STATES
    assert env.unwrapped.model.state_names[s] in lines[2]


def _discounted_returns(env, policy, n, H, seed):
    """n episodes of H + 1 steps with u ~ policy(.|o); returns sum_t gamma^t r_t."""
    rng = np.random.default_rng(seed)
    cum = np.cumsum(policy, axis=1)
    gamma = env.unwrapped.discount
    out = np.empty(n)
    for i in range(n):
        obs, _ = env.reset(seed=seed * 100_000 + i)
        total, g = 0.0, 1.0
        for _ in range(H + 1):
            u = min(int(np.searchsorted(cum[obs], rng.random(), side="right")), policy.shape[1] - 1)
            obs, r, _, _, _ = env.step(u)
            total += g * r
            g *= gamma
        out[i] = total
    return out


@pytest.mark.parametrize(
    "make, model_of",
    [
        (lambda: gym.make(sgym.HALLWAY_ID), lambda env: env.unwrapped.model),
        (lambda: sgym.from_pomdp(tiger()), lambda env: env.model),
        (lambda: gym.make(sgym.CHAIN_ID, discount=0.9), lambda env: env.unwrapped.model),
    ],
    ids=["hallway", "tiger", "chain-0.9"],
)
def test_empirical_return_matches_the_exact_value(make, model_of):
    env = make()
    model = model_of(env)
    policy = random_policy(model, 7)
    n, H = 200, 200
    ret = _discounted_returns(env, policy, n, H, seed=8)
    bias = model.discount ** (H + 1) * np.abs(model.R).max() / (1 - model.discount)
    se = ret.std(ddof=1) / np.sqrt(n)
    assert abs(ret.mean() - policy_value(model, policy)) <= 4 * se + bias


def test_bad_actions_and_step_before_reset():
    env = sgym.from_pomdp(chain())
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(7)
    with pytest.raises(TypeError, match="TabularModel"):
        sgym.TabularPomdpEnv("chain")
