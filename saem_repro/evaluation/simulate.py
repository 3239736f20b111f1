"""Vectorised Monte Carlo simulation of MDPs and memoryless POMDP policies.

Many episodes advance in lock-step (NumPy arrays over episodes, a Python loop over
time). Per step ``t``: the agent sees ``o_t`` (the state for an MDP), draws
``u_t ~ pi(.|o_t)``; the world draws ``x_{t+1} ~ P[u_t, x_t, .]``, pays
``R[u_t, x_t, x_{t+1}]`` and emits ``o_{t+1} ~ O[u_t, x_{t+1}, .]``. The first
observation is ``o_0 ~ Z0[x_0, .]`` (``model.initial_observation``).

Used by the tests (evaluators vs simulation) and by the Monte Carlo column of the
Theorem 1 table; the SAEM learner has its own sampler.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from saem_repro.models.tabular import TabularModel, check_rewards
from saem_repro.policies.tabular import check_memoryless_policy

__all__ = [
    "Categorical",
    "VectorSimulator",
    "Episodes",
    "simulate_episodes",
    "simulate_rewards",
    "simulate_discounted_returns",
    "simulate_agent_returns",
    "mean_interval",
]


class Categorical:
    """Sampler for many categorical distributions given as rows of ``probs[..., K]``.

    Each row keeps only its support (padded to the largest support size), so a draw for
    ``n`` rows costs ``n * max_support`` comparisons: Hallway's transition rows have at
    most a handful of successors although there are 60 states. Rows are renormalised and
    the last cumulative value is set to exactly 1, so a uniform draw in [0, 1) always
    lands inside the support even when a file's rows sum to 1 - 1e-6.
    """

    def __init__(self, probs: np.ndarray):
        probs = np.asarray(probs, dtype=np.float64)
        self.batch_shape = probs.shape[:-1]
        flat = probs.reshape(-1, probs.shape[-1])
        totals = flat.sum(axis=1)
        if np.any(totals <= 0):
            raise ValueError(f"Categorical: row {int(np.flatnonzero(totals <= 0)[0])} has no mass")
        positive = flat > 0
        width = max(1, int(positive.sum(axis=1).max()))
        n_rows = flat.shape[0]
        support = np.zeros((n_rows, width), dtype=np.int64)
        cdf = np.ones((n_rows, width))
        for i in range(n_rows):
            idx = np.flatnonzero(positive[i])
            c = np.cumsum(flat[i, idx]) / totals[i]
            c[-1] = 1.0
            support[i, : idx.size] = idx
            support[i, idx.size :] = idx[-1]
            cdf[i, : idx.size] = c
        self._support = support
        self._cdf = cdf
        self._width = width

    def sample(self, rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One draw for each entry of ``rows`` (flat row indices into ``probs``)."""
        rows = np.asarray(rows, dtype=np.int64)
        u = rng.random(rows.shape)
        if self._width == 1:
            return self._support[rows, 0]
        k = (self._cdf[rows] < u[..., None]).sum(axis=-1)
        return self._support[rows, np.minimum(k, self._width - 1)]


class VectorSimulator:
    """One model + one policy, stepping arrays of episodes.

    ``policy`` is (observations, actions) for a POMDP and (states, actions) for an MDP.
    ``rewards`` replaces ``model.R`` (e.g. ``model.scaled_rewards()``).
    """

    def __init__(self, model: TabularModel, policy, rewards=None):
        self.model = model
        self.policy = check_memoryless_policy(model, policy)
        self.R = check_rewards(model, rewards)
        S, A = model.n_states, model.n_actions
        self._start = Categorical(model.start)
        self._P = Categorical(model.P)  # rows a * S + s
        self._pi = Categorical(self.policy)
        self.is_pomdp = model.is_pomdp
        if self.is_pomdp:
            self._Z0 = Categorical(model.initial_observation)
            self._O = Categorical(model.O)  # rows a * S + s'
        self._S, self._A = S, A

    def reset(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``(x_0, o_0)`` for ``n`` episodes (``o_0 = x_0`` for an MDP)."""
        s = self._start.sample(np.zeros(n, dtype=np.int64), rng)
        o = self._Z0.sample(s, rng) if self.is_pomdp else s
        return s, o

    def act(self, o: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``u_t ~ pi(. | o_t)``."""
        return self._pi.sample(o, rng)

    def step(
        self, s: np.ndarray, u: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x_{t+1}, R[u_t, x_t, x_{t+1}], o_{t+1})``."""
        s2 = self._P.sample(u * self._S + s, rng)
        reward = self.R[u, s, s2]
        o2 = self._O.sample(u * self._S + s2, rng) if self.is_pomdp else s2
        return s2, reward, o2


@dataclass(frozen=True)
class Episodes:
    """Arrays of shape (n_episodes, horizon + 1); ``rewards[:, t] = R[u_t, x_t, x_{t+1}]``."""

    states: np.ndarray
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray


def _check_run(n_episodes: int, horizon: int) -> tuple[int, int]:
    n_episodes, horizon = int(n_episodes), int(horizon)
    if n_episodes < 1:
        raise ValueError(f"n_episodes: must be >= 1, got {n_episodes}")
    if horizon < 0:
        raise ValueError(f"horizon: must be >= 0, got {horizon}")
    return n_episodes, horizon


def simulate_episodes(
    model: TabularModel, policy, n_episodes: int, horizon: int, rng: np.random.Generator, rewards=None
) -> Episodes:
    """Simulate ``n_episodes`` trajectories of steps ``t = 0..horizon``."""
    n, H = _check_run(n_episodes, horizon)
    rng = np.random.default_rng(rng)
    sim = VectorSimulator(model, policy, rewards)
    states = np.empty((n, H + 1), dtype=np.int64)
    obs = np.empty_like(states)
    acts = np.empty_like(states)
    rew = np.empty((n, H + 1))
    s, o = sim.reset(n, rng)
    for t in range(H + 1):
        u = sim.act(o, rng)
        states[:, t], obs[:, t], acts[:, t] = s, o, u
        s, rew[:, t], o = sim.step(s, u, rng)
    return Episodes(states, obs, acts, rew)


def simulate_rewards(
    model: TabularModel, policy, n_episodes: int, horizon: int, rng: np.random.Generator, rewards=None
) -> np.ndarray:
    """Per-step rewards ``r_t`` (n_episodes, horizon + 1); column means estimate ``E[r_t]``."""
    n, H = _check_run(n_episodes, horizon)
    rng = np.random.default_rng(rng)
    sim = VectorSimulator(model, policy, rewards)
    rew = np.empty((n, H + 1))
    s, o = sim.reset(n, rng)
    for t in range(H + 1):
        u = sim.act(o, rng)
        s, rew[:, t], o = sim.step(s, u, rng)
    return rew


def simulate_discounted_returns(
    model: TabularModel, policy, n_episodes: int, horizon: int, rng: np.random.Generator, rewards=None
) -> np.ndarray:
    """``sum_{t=0}^{horizon} gamma^t r_t`` per episode (n_episodes,), eq. (1) truncated.

    The truncation bias is at most ``gamma^(horizon+1) max|R| / (1 - gamma)``.
    """
    n, H = _check_run(n_episodes, horizon)
    rng = np.random.default_rng(rng)
    sim = VectorSimulator(model, policy, rewards)
    gamma = model.discount
    ret = np.zeros(n)
    disc = 1.0
    s, o = sim.reset(n, rng)
    for _ in range(H + 1):
        u = sim.act(o, rng)
        s, r, o = sim.step(s, u, rng)
        ret += disc * r
        disc *= gamma
    return ret


def simulate_agent_returns(
    model: TabularModel, act, n_episodes: int, horizon: int, rng: np.random.Generator, rewards=None
) -> np.ndarray:
    """``sum_{t=0}^{horizon} gamma^t r_t`` per episode (n_episodes,) for an agent with memory.

    ``act(o, first)`` maps the observations ``o`` (n_episodes,) int64 and ``first``
    (n_episodes,) bool (True at ``t = 0`` only: the episodes start together and never
    terminate) to actions (n_episodes,); the agent keeps its own memory (e.g. an LSTM's
    state) between calls and draws its own randomness. The world's draws come from ``rng``
    as in :func:`simulate_discounted_returns`, whose value this is for
    ``act = lambda o, first: pi-sample(o)``. The truncation bias is at most
    ``gamma^(horizon+1) max|R| / (1 - gamma)``.
    """
    n, H = _check_run(n_episodes, horizon)
    rng = np.random.default_rng(rng)
    R = check_rewards(model, rewards)
    S, A = model.n_states, model.n_actions
    start, P = Categorical(model.start), Categorical(model.P)  # P rows a * S + s
    s = start.sample(np.zeros(n, dtype=np.int64), rng)
    if model.is_pomdp:
        Z0, Obs = Categorical(model.initial_observation), Categorical(model.O)  # O rows a * S + s'
        o = Z0.sample(s, rng)
    else:
        o = s
    ret, disc = np.zeros(n), 1.0
    first = np.ones(n, dtype=bool)
    for _ in range(H + 1):
        u = np.asarray(act(o, first), dtype=np.int64).reshape(n)
        if u.min() < 0 or u.max() >= A:
            raise ValueError(f"act: actions must lie in 0 .. {A - 1}, got {u.min()} .. {u.max()}")
        s2 = P.sample(u * S + s, rng)
        ret += disc * R[u, s, s2]
        disc *= model.discount
        s = s2
        o = Obs.sample(u * S + s, rng) if model.is_pomdp else s
        first = np.zeros(n, dtype=bool)
    return ret


def mean_interval(returns) -> tuple[float, float]:
    """Mean of independent returns (n,) and the half-width of its 95 % normal interval,
    ``1.96 * std(ddof=1) / sqrt(n)`` (NaN for n = 1)."""
    x = np.asarray(returns, dtype=np.float64).ravel()
    if x.size == 0:
        raise ValueError("returns: expected at least one value")
    half = 1.96 * x.std(ddof=1) / np.sqrt(x.size) if x.size > 1 else float("nan")
    return float(x.mean()), float(half)
