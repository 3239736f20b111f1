"""The SAEM iteration in compiled code: E-step statistic, eq. 38 update, eq. 40 M-step.

:func:`saem_iterations` runs iterations ``k0 .. k0 + n - 1`` of
:func:`saem_repro.learners.saem.run_saem` without returning to Python: the key
``iteration_key(seed, k)`` (:func:`saem_repro.sampling.kernels.seed_sequence_key`), the
policy's sampling tables (:func:`saem_repro.sampling.kernels.policy_tables`), the
statistic ``S_k`` (the serial or the threaded driver: bit-identical), then

    Q_k = (1 - alpha_k) Q_{k-1} + alpha_k S_k                                   (eq. 38)
    pi_k(u | x) = Q_k(x, u) / sum_u' Q_k(x, u')   for rows with positive mass   (eq. 40)

where a row whose ``S_k`` row is zero keeps ``pi_{k-1}`` exactly (``Q_k`` is then
``Q_{k-1}`` scaled, eq. 40 is scale-invariant), and the sampling tables are rebuilt only
when some row changed: at small ``m`` most iterations see no reward (Hallway, m = 10:
about 80 %), and the rebuild of the joint ``(o, u)`` table costs several times the
sampling.

with the same floating-point operations as the Python functions
:func:`~saem_repro.learners.saem.saem_update_q` and
:func:`~saem_repro.learners.saem.policy_from_q` (including NumPy's pairwise summation
of a row), so a run is bit-identical to the Python loop.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from saem_repro.sampling.drivers import statistic_serial
from saem_repro.sampling.kernels import policy_tables, seed_sequence_key


@njit(cache=True)
def _pairwise_sum(a, lo, n):
    """``sum(a[lo:lo+n])`` by NumPy's pairwise summation (``pairwise_sum`` of its add
    reduction: plain loop below 8 terms, 8 accumulators up to 128, halves above)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        i = 8
        while i < n - (n % 8):
            r0 += a[lo + i]
            r1 += a[lo + i + 1]
            r2 += a[lo + i + 2]
            r3 += a[lo + i + 3]
            r4 += a[lo + i + 4]
            r5 += a[lo + i + 5]
            r6 += a[lo + i + 6]
            r7 += a[lo + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[lo + i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise_sum(a, lo, n2) + _pairwise_sum(a, lo + n2, n - n2)


@njit(cache=True)
def row_sums(q):
    """``q.sum(axis=1)`` of a C-contiguous 2-d array, bit for bit."""
    n_rows, n_cols = q.shape
    flat = q.ravel()
    out = np.empty(n_rows)
    for x in range(n_rows):
        out[x] = _pairwise_sum(flat, x * n_cols, n_cols)
    return out


@njit(cache=True)
def saem_iterations(model, var, obs_kind, obs, shift, seed, k0, alphas, m, q, pi, out_pi, out_steps):
    """Iterations ``k0 .. k0 + alphas.size - 1`` in place on ``q`` and ``pi`` (both
    ``(n_inputs, A)``, C-contiguous); ``out_steps[j]`` receives iteration ``k0 + j``'s
    sampled steps and, if ``out_pi`` has rows, ``out_pi[j]`` its policy.

    The statistic runs on the calling thread: the threaded driver called from here
    crashed Numba (segmentation fault), so :func:`~saem_repro.learners.saem.run_saem`
    runs iterations large enough for threads in Python around
    :meth:`~saem_repro.sampling.sampler.SaemSampler.statistic` instead (the two drivers
    are bit-identical)."""
    n_inputs, n_actions = q.shape
    keep = out_pi.shape[0] > 0
    pol = policy_tables(pi, obs_kind, obs, shift)
    for j in range(alphas.size):
        key = seed_sequence_key(np.uint64(seed), np.uint64(k0 + j))
        S, steps = statistic_serial(model, pol, var, key, m)
        alpha = alphas[j]
        for x in range(n_inputs):
            for a in range(n_actions):
                q[x, a] = (1.0 - alpha) * q[x, a] + alpha * S[x * n_actions + a]
        totals = row_sums(q)
        changed = False
        for x in range(n_inputs):
            sampled = False
            for a in range(n_actions):
                if S[x * n_actions + a] != 0.0:
                    sampled = True
            if sampled and totals[x] > 0.0:
                changed = True
                for a in range(n_actions):
                    pi[x, a] = q[x, a] / totals[x]
        if changed and j + 1 < alphas.size:
            pol = policy_tables(pi, obs_kind, obs, shift)
        out_steps[j] = steps
        if keep:
            out_pi[j] = pi
