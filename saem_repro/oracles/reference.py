"""Plain-Python reference for the SAEM statistic: the test oracle and the benchmark baseline.

Deliberately the obvious implementation: Python lists, the :mod:`random` module, and the
statistic computed straight from its definition (eqs. 30, 31, 36-38; eqs. 33-34; eqs.
15-16) with an explicit loop over the time step ``t`` and, inside it, over the prefix
``0..t`` that defines the count ``c_t^{xu}`` -- O(T^2) per trajectory, with no use of the
reverse-cumulative identity that the Numba kernels rely on. No NumPy is used here beyond
converting the model's arrays to lists once.
"""

from __future__ import annotations

import bisect
import math
import random


def reference_statistic(
    trajectories,
    n_inputs: int,
    n_actions: int,
    variant: str,
    gamma: float,
    delta: float | None = None,
    horizon: int | None = None,
):
    """``S[x][u]`` (nested lists) from trajectories ``(inputs, actions, rewards)``.

    * ``"infinite"`` (eq. 38 with eq. 30): ``S = (1/m) sum_i 1/(T_i+1) sum_t w_t c_t^{xu}``
      with ``w_t = (gamma/delta)^t r_t`` (``delta`` defaults to ``gamma``).
    * ``"finite"`` (eqs. 33-34): every ``T_i`` must equal ``horizon``;
      ``S = 1/(m (H+1)) sum_i sum_t r_t c_t^{xu}``.
    * ``"terminal"`` (eqs. 15-16): ``S = (1/m) sum_i r_{T_i} c^{xu}(xi_i)``.

    ``c_t^{xu}`` is the number of ``s <= t`` with ``(x_s, u_s) = (x, u)``.
    """
    m = len(trajectories)
    S = [[0.0] * n_actions for _ in range(n_inputs)]
    for inputs, actions, rewards in trajectories:
        inputs = [int(v) for v in inputs]
        actions = [int(v) for v in actions]
        rewards = [float(v) for v in rewards]
        T = len(inputs) - 1
        if variant == "terminal":
            for s in range(T + 1):
                S[inputs[s]][actions[s]] += rewards[T] / m
            continue
        if variant == "infinite":
            d = gamma if delta is None else delta
            weights = [(gamma / d) ** t * rewards[t] for t in range(T + 1)]
            norm = 1.0 / (T + 1)
        elif variant == "finite":
            if T != horizon:
                raise ValueError(f"trajectory of length {T + 1} in the finite variant with H={horizon}")
            weights = rewards
            norm = 1.0 / (horizon + 1)
        else:
            raise ValueError(f"variant: unknown {variant!r}")
        # sum_t w_t c_t^{xu}: for every t, each visit s <= t in the prefix counts once.
        totals = {}
        for t in range(T + 1):
            for s in range(t + 1):
                pair = (inputs[s], actions[s])
                totals[pair] = totals.get(pair, 0.0) + weights[t]
        for (x, u), total in totals.items():
            S[x][u] += norm * total / m
    return S


class _Row:
    """A discrete distribution as sorted cumulative weights over its positive entries."""

    def __init__(self, probs):
        self.outcomes = []
        self.cum = []
        acc = 0.0
        for j, p in enumerate(probs):
            if p > 0.0:
                acc += p
                self.outcomes.append(j)
                self.cum.append(acc)
        self.total = acc

    def draw(self, rng: random.Random) -> int:
        k = bisect.bisect_right(self.cum, rng.random() * self.total)
        return self.outcomes[min(k, len(self.outcomes) - 1)]


class ReferenceSampler:
    """Pure-Python trajectory sampler (same model semantics as :mod:`saem_repro.sampling.kernels`).

    Tables are converted once; each draw is a ``bisect`` over a row's cumulative weights.
    """

    def __init__(self, model) -> None:
        self.n_states = model.n_states
        self.n_actions = model.n_actions
        self.is_pomdp = model.is_pomdp
        self.gamma = model.discount
        P = model.P.tolist()
        R01 = model.scaled_rewards().tolist()
        self.start = _Row(model.start.tolist())
        self.trans = [[_Row(P[a][s]) for s in range(self.n_states)] for a in range(self.n_actions)]
        self.reward = R01
        if self.is_pomdp:
            O = model.O.tolist()
            self.obs = [[_Row(O[a][s]) for s in range(self.n_states)] for a in range(self.n_actions)]
            self.obs0 = [_Row(row) for row in model.initial_observation.tolist()]

    def trajectory(self, policy_rows, T: int, rng: random.Random):
        """``(inputs, actions, rewards)`` lists of one trajectory with steps ``0..T``."""
        inputs, actions, rewards = [], [], []
        s = self.start.draw(rng)
        x = self.obs0[s].draw(rng) if self.is_pomdp else s
        for t in range(T + 1):
            a = policy_rows[x].draw(rng)
            s2 = self.trans[a][s].draw(rng)
            inputs.append(x)
            actions.append(a)
            rewards.append(self.reward[a][s][s2])
            s = s2
            if t < T:
                x = self.obs[a][s].draw(rng) if self.is_pomdp else s
        return inputs, actions, rewards


def reference_sample_trajectories(
    model,
    policy,
    m: int,
    rng: random.Random,
    variant: str = "infinite",
    delta: float | None = None,
    horizon: int | None = None,
):
    """``m`` trajectories ``(inputs, actions, rewards)`` sampled in pure Python.

    Lengths: ``T ~ (1 - delta) delta^T`` (infinite; ``delta`` defaults to gamma),
    ``T = horizon`` (finite), ``T ~ (1 - gamma) gamma^T`` (terminal), by inversion
    ``T = floor(log(1 - U) / log p)``.
    """
    sampler = model if isinstance(model, ReferenceSampler) else ReferenceSampler(model)
    policy_rows = [_Row(row) for row in (policy.tolist() if hasattr(policy, "tolist") else policy)]
    p = sampler.gamma if (variant != "infinite" or delta is None) else delta
    out = []
    for _ in range(m):
        if variant == "finite":
            T = horizon
        else:
            T = int(math.floor(math.log1p(-rng.random()) / math.log(p)))
        out.append(sampler.trajectory(policy_rows, T, rng))
    return out
