"""Numba kernels of the model-free baselines: MC control, Q-learning, Sarsa(lambda), REINFORCE.

Every method consumes the same kind of data as SAEM, drawn with the project's sampling
primitives (:mod:`saem_repro.sampling.kernels`, imported, not copied): episodes
``i = 0, 1, ...`` that start from the start distribution, each drawn from its own
xoshiro256** stream ``stream_state(key, i)`` / ``next_word``, with a geometric length
``T ~ (1 - delta) delta^T`` (the first word of the stream, converted by ``to_unit``, the
inversion of the kernels' ``_block_lengths``) and the model's packed alias tables
(:class:`~saem_repro.sampling.kernels.ModelTables`, drawn with ``_draw``). Words per
episode, in SAEM's order: ``T``, ``x_0`` (start table), for a POMDP ``o_0`` (table
``Z0``); then per step ``t``: the action ``u_t`` (a word converted to a uniform, see
below), the next state ``s_{t+1}`` (table ``P``) and, for a POMDP, the next observation
``o_{t+1}`` (table ``O``: rows ``s'`` when the model's observations do not depend on the
action, rows ``a S + s'`` otherwise), which is drawn at the last step too (the
bootstrapping methods need it; SAEM stops one draw earlier). The policy changes after
every step, so unlike SAEM no (observation, action) pair is drawn jointly. The policy input
``x_t`` is the state of an MDP and the current observation of a POMDP (memoryless
policies); Hallway's reset after the goal is part of its ``P``.

Discounting. Rewards are the model's scaled rewards ``r_t`` in [0, 1]. A truncated episode
is not a terminal event: with ``rho = gamma / delta`` the return

    G_t = sum_{k=t}^{T} rho^(k-t) r_k                                         (MC)

is, by the memorylessness of the geometric length, an unbiased estimate of the discounted
return-to-go ``E[sum_k gamma^(k-t) r_k | history up to (x_t, u_t)]`` (for ``delta = gamma``,
as on the chain, ``rho = 1``). The bootstrapping methods use ``gamma`` in their targets and
bootstrap at the truncation as at any other step.

Actions are drawn by inverting the cumulative behaviour distribution of the current row
with the action uniform (one uniform per action, as SAEM). Behaviour distributions:

* epsilon-greedy: ``p(u) = eps / A + (1 - eps) 1[u in argmax] / |argmax|`` (ties share the
  greedy mass, so no extra uniform and no index bias);
* softmax: ``p(u) ∝ exp((Q(x, u) - max_v Q(x, v)) / tau)``.

Method codes and the hyper-parameter vector ``hp`` (float64, length 6):

* ``MC`` (every-visit Monte Carlo control): ``hp = (kind, eps|tau, alpha, -, -, -)``;
  after each episode, backwards over its visits, ``N += 1`` and
  ``Q += a (G_t - Q)`` with ``a = 1/N(x, u)`` when ``alpha == 0`` (the sample mean of all
  returns observed) or the constant ``alpha``.
* ``QLEARNING``: ``hp = (0, eps, alpha, -, -, -)``, after each transition
  ``Q(x,u) += alpha (r + gamma max_v Q(x', v) - Q(x,u))``.
* ``SARSA`` (memoryless Sarsa(lambda) with replacing traces, Loch & Singh 1998):
  ``hp = (0, eps, alpha, lam, -, -)``; ``d = r + gamma Q(x', u') - Q(x, u)``,
  ``e(x, .) = 0, e(x, u) = 1`` (replacing), ``Q += alpha d e``, ``e *= gamma lam``; ``u'`` is
  drawn from the behaviour at ``x'`` before the update. At the truncation no ``u'`` is
  drawn: the target uses the behaviour expectation ``sum_v p(v|x') Q(x', v)``. Traces
  start at zero in every episode. (Replacing traces keep at most one non-zero trace per
  input, so the update visits at most ``X`` entries.)
* ``REINFORCE`` (softmax policy ``pi(u|x) ∝ exp(theta(x, u))`` with a per-input baseline):
  ``hp = (1, 1, alpha, -, beta, -)``; after each episode, with ``theta`` and ``b`` as they
  were during it, ``theta += alpha sum_t rho^t (G_t - b(x_t)) (e_{u_t} - pi(.|x_t))``
  (the likelihood-ratio gradient of ``V = E[sum_t gamma^t r_t]``; ``rho^t`` makes the
  truncated sum unbiased) and then ``b(x_t) += beta (G_t - b(x_t))`` for every visit.
  ``Q`` holds ``theta``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from saem_repro.sampling.kernels import (
    ML_ACTIONS,
    ML_O,
    ML_O_W,
    ML_OBS,
    ML_P,
    ML_P_W,
    ML_START,
    ML_START_W,
    ML_STATES,
    ML_Z0,
    ML_Z0_W,
    OBS_ACTION,
    OBS_NONE,
    _draw,
)
from saem_repro.sampling.rng import next_word, stream_state, to_unit

MC = 0
QLEARNING = 1
SARSA = 2
REINFORCE = 3

KIND_EPSILON = 0
KIND_SOFTMAX = 1

#: Length of the hyper-parameter vector ``hp``.
N_HP = 6


@njit(cache=True)
def behaviour_row(kind, param, q, x, n_actions, out):
    """Behaviour distribution of input ``x`` into ``out`` (length ``A``); see module doc."""
    base = x * n_actions
    best = q[base]
    for a in range(1, n_actions):
        if q[base + a] > best:
            best = q[base + a]
    if kind == KIND_EPSILON:
        n_best = 0
        for a in range(n_actions):
            if q[base + a] == best:
                n_best += 1
        share = (1.0 - param) / n_best
        for a in range(n_actions):
            out[a] = param / n_actions + (share if q[base + a] == best else 0.0)
    else:
        total = 0.0
        for a in range(n_actions):
            out[a] = math.exp((q[base + a] - best) / param)
            total += out[a]
        for a in range(n_actions):
            out[a] /= total


@njit(cache=True)
def draw_action(p, n_actions, u):
    """Inverse-CDF draw: the first ``a`` with ``u * sum(p) < p_0 + ... + p_a``."""
    total = 0.0
    for a in range(n_actions):
        total += p[a]
    target = u * total
    acc = 0.0
    for a in range(n_actions - 1):
        acc += p[a]
        if target < acc:
            return a
    return n_actions - 1


@njit(cache=True)
def run_episodes(
    method,
    hp,
    key,
    first_episode,
    stop_episode,
    steps_done,
    stop_at,
    log_delta,
    rho,
    gamma,
    model,
    q,
    visits,
    aux,
):
    """Run episodes ``first_episode, first_episode + 1, ...`` (at most up to
    ``stop_episode - 1``) while the total step count stays ``<= stop_at``; returns
    ``(next_episode, steps_done)``.

    ``q`` (flat ``X * A``: action values, or ``theta`` for REINFORCE), ``visits`` (flat
    ``X * A`` counts, int64) and ``aux`` (flat, ``X * A`` traces for Sarsa, ``X``
    baselines for REINFORCE) are updated in place. An episode is run only if it fits the
    budget entirely (its length is the first draw of its stream, so this is known before
    it starts); the first episode that does not fit is left for the next call.
    ``model`` is :class:`saem_repro.sampling.sampler.SaemSampler`'s ``model_tables``.
    """
    kind, param, alpha, lam, beta = np.int64(hp[0]), hp[1], hp[2], hp[3], hp[4]
    me, r01, ml = model.entries, model.rewards, model.layout
    n_states, n_actions, obs_kind = np.int64(ml[ML_STATES]), np.int64(ml[ML_ACTIONS]), ml[ML_OBS]
    is_pomdp = obs_kind != OBS_NONE
    # Observation rows: a*S + s' when O depends on the action, s' otherwise.
    o_row_a = n_states if obs_kind == OBS_ACTION else 0
    start_off, start_w, p_off, p_w = ml[ML_START], ml[ML_START_W], ml[ML_P], ml[ML_P_W]
    o_off, o_w, z_off, z_w = ml[ML_O], ml[ML_O_W], ml[ML_Z0], ml[ML_Z0_W]
    n_inputs_actions = q.size
    p = np.empty(n_actions)
    p_next = np.empty(n_actions)
    cap = 256
    buf_x = np.empty(cap, dtype=np.int64)
    buf_u = np.empty(cap, dtype=np.int64)
    buf_r = np.empty(cap)
    grad = np.zeros(n_inputs_actions) if method == REINFORCE else np.zeros(0)
    # MC and REINFORCE update after the episode: Q (theta) is fixed during it, so the
    # behaviour rows are computed once per episode (the operations of a per-step
    # computation, hence the same numbers).
    per_episode = method == MC or method == REINFORCE
    policy = np.zeros(n_inputs_actions) if per_episode else np.zeros(0)
    # Sarsa: replacing traces leave at most one non-zero trace per input x, at
    # (x, trace_action[x]); `traced` lists those inputs (in order of first use this episode),
    # so the trace update visits at most X entries instead of X * A. Each entry is updated
    # on its own, so the result is the dense loop's, bit for bit.
    n_inputs = n_inputs_actions // n_actions
    traced = np.empty(n_inputs if method == SARSA else 0, dtype=np.int64)
    trace_action = np.full(n_inputs if method == SARSA else 0, -1, dtype=np.int64)
    n_traced = 0
    a = 0
    i = first_episode
    while i < stop_episode:
        s0, s1, s2, s3 = stream_state(key, i)
        w, s0, s1, s2, s3 = next_word(s0, s1, s2, s3)
        T = np.int64(math.floor(math.log1p(-to_unit(w)) / log_delta))
        if steps_done + T + 1 > stop_at:
            break
        if T + 1 > cap:
            cap = max(2 * cap, T + 1)
            buf_x = np.empty(cap, dtype=np.int64)
            buf_u = np.empty(cap, dtype=np.int64)
            buf_r = np.empty(cap)
        w, s0, s1, s2, s3 = next_word(s0, s1, s2, s3)
        s = np.int64(_draw(me, start_off, start_w, w))
        if is_pomdp:
            w, s0, s1, s2, s3 = next_word(s0, s1, s2, s3)
            x = np.int64(_draw(me, z_off + np.uint64(s) * z_w, z_w, w))
        else:
            x = s
        if method == SARSA:
            for j in range(n_inputs_actions):
                aux[j] = 0.0
            for k in range(n_traced):
                trace_action[traced[k]] = -1
            n_traced = 0
            behaviour_row(KIND_EPSILON, param, q, x, n_actions, p)
            w, s0, s1, s2, s3 = next_word(s0, s1, s2, s3)
            u = to_unit(w)
            a = draw_action(p, n_actions, u)
        if per_episode:
            for y in range(n_inputs_actions // n_actions):
                behaviour_row(kind, param, q, y, n_actions, policy[y * n_actions : (y + 1) * n_actions])
        for t in range(T + 1):
            if per_episode:
                w, s0, s1, s2, s3 = next_word(s0, s1, s2, s3)
                u = to_unit(w)
                a = draw_action(policy[x * n_actions : (x + 1) * n_actions], n_actions, u)
            elif method != SARSA:
                behaviour_row(kind, param, q, x, n_actions, p)
                w, s0, s1, s2, s3 = next_word(s0, s1, s2, s3)
                u = to_unit(w)
                a = draw_action(p, n_actions, u)
            w, s0, s1, s2, s3 = next_word(s0, s1, s2, s3)
            row = a * n_states + s
            s_next = np.int64(_draw(me, p_off + np.uint64(row) * p_w, p_w, w))
            r = r01[row * n_states + s_next]
            if is_pomdp:
                w, s0, s1, s2, s3 = next_word(s0, s1, s2, s3)
                x_next = np.int64(_draw(me, o_off + np.uint64(a * o_row_a + s_next) * o_w, o_w, w))
            else:
                x_next = s_next
            xa = x * n_actions + a
            if method != MC:
                visits[xa] += 1
            if method == QLEARNING:
                nb = x_next * n_actions
                best = q[nb]
                for v in range(1, n_actions):
                    if q[nb + v] > best:
                        best = q[nb + v]
                q[xa] += alpha * (r + gamma * best - q[xa])
            elif method == SARSA:
                behaviour_row(KIND_EPSILON, param, q, x_next, n_actions, p_next)
                nb = x_next * n_actions
                if t < T:
                    w, s0, s1, s2, s3 = next_word(s0, s1, s2, s3)
                    u = to_unit(w)
                    a_next = draw_action(p_next, n_actions, u)
                    target = q[nb + a_next]
                else:
                    a_next = 0
                    target = 0.0
                    for v in range(n_actions):
                        target += p_next[v] * q[nb + v]
                d = r + gamma * target - q[xa]
                base = x * n_actions
                for v in range(n_actions):
                    aux[base + v] = 0.0
                aux[xa] = 1.0
                if trace_action[x] < 0:
                    traced[n_traced] = x
                    n_traced += 1
                trace_action[x] = a
                decay = gamma * lam
                for k in range(n_traced):
                    j = traced[k] * n_actions + trace_action[traced[k]]
                    if aux[j] != 0.0:
                        q[j] += alpha * d * aux[j]
                        aux[j] *= decay
                a = a_next
            else:
                buf_x[t] = x
                buf_u[t] = a
                buf_r[t] = r
            s = s_next
            x = x_next
        steps_done += T + 1
        i += 1
        if method == MC:
            g = 0.0
            for t in range(T, -1, -1):
                g = buf_r[t] + rho * g
                xa = buf_x[t] * n_actions + buf_u[t]
                # Counted here, in the order of the updates, so that 1/N makes Q(x, u)
                # the running mean of every return observed for (x, u).
                visits[xa] += 1
                step = 1.0 / visits[xa] if alpha == 0.0 else alpha
                q[xa] += step * (g - q[xa])
        elif method == REINFORCE:
            for j in range(n_inputs_actions):
                grad[j] = 0.0
            g = 0.0
            for t in range(T, -1, -1):
                g = buf_r[t] + rho * g
                x_t = buf_x[t]
                coef = (rho**t if rho != 1.0 else 1.0) * (g - aux[x_t])
                base = x_t * n_actions
                for v in range(n_actions):
                    grad[base + v] -= coef * policy[base + v]
                grad[base + buf_u[t]] += coef
            g = 0.0
            for t in range(T, -1, -1):
                g = buf_r[t] + rho * g
                aux[buf_x[t]] += beta * (g - aux[buf_x[t]])
            for j in range(n_inputs_actions):
                q[j] += alpha * grad[j]
    return i, steps_done
