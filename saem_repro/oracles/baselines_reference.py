"""Plain-Python reference of the baseline kernels (test oracle, ~10^5 steps/s).

Written from the equations in :mod:`saem_repro.learners.baselines.kernels`, not from the
kernel code: an episode is an explicit loop over Python floats that reads its words from
the project's streams (:func:`saem_repro.sampling.kernels.words`, stream ``i`` of the
run's key; a word ``w`` is the uniform ``(w >> 11) 2^-53``) and draws outcomes from the
sampler's packed alias tables (:func:`saem_repro.sampling.kernels.draw_outcome`, the draw
rule that the sampler's tests check against a plain-Python one), in the order the
kernels' module docstring states. Given the same inputs it must produce the same
trajectories (hence the same visit counts) and the same tables up to rounding.

The oracle takes no defaults and no validation from the learners: every hyper-parameter of
the method is given explicitly (:data:`HYPER_PARAMETERS`), and the behaviour kind
(epsilon-greedy or softmax) follows from the method's name.
"""

from __future__ import annotations

import math

import numpy as np

from saem_repro.models.tabular import TabularModel
from saem_repro.sampling import kernels as sk
from saem_repro.sampling.kernels import draw_outcome as packed_draw
from saem_repro.sampling.sampler import SaemSampler, iteration_key

#: The hyper-parameters of each method, all required (the learners' table of methods and
#: their defaults is deliberately not imported: the oracle is written from the equations).
HYPER_PARAMETERS = {
    "mc_egreedy": ("eps", "alpha"),
    "mc_softmax": ("tau", "alpha"),
    "qlearning": ("eps", "alpha"),
    "sarsa_lambda": ("eps", "alpha", "lam"),
    "reinforce": ("alpha", "beta"),
}

#: Behaviour kinds of :func:`_behaviour` (the kernels' ``KIND_EPSILON``, ``KIND_SOFTMAX``).
_EPSILON, _SOFTMAX = 0, 1


class _Stream:
    """The words of one episode stream, consumed in order (enough for any episode of
    length ``T``: at most 3 per step and 5 before the first)."""

    def __init__(self, key: int, i: int) -> None:
        self._key, self._i = np.uint64(key), i
        self._w = [int(sk.words(self._key, i, 1)[0])]
        self._k = 0

    def reserve(self, T: int) -> None:
        self._w = [int(w) for w in sk.words(self._key, self._i, 3 * T + 8)]

    def word(self) -> int:
        w = self._w[self._k]
        self._k += 1
        return w

    def unit(self) -> float:
        return (self.word() >> 11) / 9007199254740992.0


def _behaviour(kind: int, param: float, row: list[float]) -> list[float]:
    A = len(row)
    best = max(row)
    if kind == _EPSILON:
        ties = [a for a in range(A) if row[a] == best]
        return [param / A + ((1.0 - param) / len(ties) if row[a] == best else 0.0) for a in range(A)]
    z = [math.exp((v - best) / param) for v in row]
    return [v / sum(z) for v in z]


def _draw(p: list[float], u: float) -> int:
    target, acc = u * sum(p), 0.0
    for a, pa in enumerate(p[:-1]):
        acc += pa
        if target < acc:
            return a
    return len(p) - 1


def reference_run(
    model: TabularModel, method: str, *, seed: int, n_episodes: int, delta=None, q0: float = 0.0, **hyper
):
    """``(q, visits, aux, env_steps)`` after ``n_episodes`` episodes of ``method``.

    ``hyper`` holds exactly the method's :data:`HYPER_PARAMETERS` (``eps`` or ``tau`` is the
    behaviour's parameter; REINFORCE's softmax has temperature 1)."""
    if method not in HYPER_PARAMETERS:
        raise ValueError(f"method: {method!r} is not one of {', '.join(HYPER_PARAMETERS)}")
    if set(hyper) != set(HYPER_PARAMETERS[method]):
        raise ValueError(f"{method}: give exactly {', '.join(HYPER_PARAMETERS[method])}, got {sorted(hyper)}")
    h = {k: float(v) for k, v in hyper.items()}
    kind = _SOFTMAX if method == "mc_softmax" else _EPSILON
    param = h.get("eps", h.get("tau", 1.0))
    sampler = SaemSampler(model, variant="infinite", delta=delta)
    me = sampler.model_tables.entries
    lay = [int(v) for v in sampler.model_tables.layout]
    r01 = sampler.model_tables.rewards.tolist()
    start, start_w = lay[sk.ML_START], lay[sk.ML_START_W]
    p_off, p_w = lay[sk.ML_P], lay[sk.ML_P_W]
    o_off, o_w = lay[sk.ML_O], lay[sk.ML_O_W]
    z_off, z_w = lay[sk.ML_Z0], lay[sk.ML_Z0_W]
    # Observation rows s' (O independent of the action) or a*S + s'.
    o_row_a = model.n_states if lay[sk.ML_OBS] == sk.OBS_ACTION else 0
    S, A, X = model.n_states, model.n_actions, model.n_policy_inputs
    gamma, d = float(model.discount), float(sampler.delta)
    rho = gamma / d
    reinforce = method == "reinforce"
    Q = [[0.0 if reinforce else float(q0)] * A for _ in range(X)]
    N = [[0] * A for _ in range(X)]
    base = [0.0] * X
    E = [[0.0] * A for _ in range(X)]
    key = int(iteration_key(seed, 0))
    steps = 0
    for i in range(n_episodes):
        rng = _Stream(key, i)
        rnd = rng.unit
        T = math.floor(math.log1p(-rnd()) / math.log(d))
        rng.reserve(T)
        s = packed_draw(me, start, start_w, rng.word())
        x = packed_draw(me, z_off + s * z_w, z_w, rng.word()) if model.is_pomdp else s
        E = [[0.0] * A for _ in range(X)]
        if method == "sarsa_lambda":
            a = _draw(_behaviour(_EPSILON, param, Q[x]), rnd())
        episode = []
        for t in range(T + 1):
            if method != "sarsa_lambda":
                p = _behaviour(_SOFTMAX if reinforce else kind, 1.0 if reinforce else param, Q[x])
                a = _draw(p, rnd())
            s2 = packed_draw(me, p_off + (a * S + s) * p_w, p_w, rng.word())
            r = float(r01[(a * S + s) * S + s2])
            x2 = packed_draw(me, o_off + (a * o_row_a + s2) * o_w, o_w, rng.word()) if model.is_pomdp else s2
            if method == "qlearning":
                N[x][a] += 1
                Q[x][a] += h["alpha"] * (r + gamma * max(Q[x2]) - Q[x][a])
            elif method == "sarsa_lambda":
                N[x][a] += 1
                p2 = _behaviour(_EPSILON, param, Q[x2])
                if t < T:
                    a2 = _draw(p2, rnd())
                    target = Q[x2][a2]
                else:
                    a2 = 0
                    target = sum(pv * qv for pv, qv in zip(p2, Q[x2]))
                err = r + gamma * target - Q[x][a]
                E[x] = [0.0] * A
                E[x][a] = 1.0
                for y in range(X):
                    for v in range(A):
                        if E[y][v] != 0.0:
                            Q[y][v] += h["alpha"] * err * E[y][v]
                            E[y][v] *= gamma * h["lam"]
                a = a2
            else:
                episode.append((x, a, r))
            s, x = s2, x2
        steps += T + 1
        returns = [0.0] * (T + 1)
        g = 0.0
        for t in range(T, -1, -1):
            g = episode[t][2] + rho * g if episode else 0.0
            returns[t] = g
        if method in ("mc_egreedy", "mc_softmax"):
            for t in range(T, -1, -1):
                x_t, a_t, _ = episode[t]
                N[x_t][a_t] += 1
                step = 1.0 / N[x_t][a_t] if h["alpha"] == 0.0 else h["alpha"]
                Q[x_t][a_t] += step * (returns[t] - Q[x_t][a_t])
        elif reinforce:
            grad = [[0.0] * A for _ in range(X)]
            for t in range(T, -1, -1):
                x_t, a_t, _ = episode[t]
                N[x_t][a_t] += 1
                p = _behaviour(_SOFTMAX, 1.0, Q[x_t])
                c = rho**t * (returns[t] - base[x_t])
                for v in range(A):
                    grad[x_t][v] += c * ((1.0 if v == a_t else 0.0) - p[v])
            for t in range(T, -1, -1):
                base[episode[t][0]] += h["beta"] * (returns[t] - base[episode[t][0]])
            for y in range(X):
                for v in range(A):
                    Q[y][v] += h["alpha"] * grad[y][v]
    aux = np.array(base) if reinforce else np.array(E).reshape(-1)
    return np.array(Q), np.array(N), aux, steps
