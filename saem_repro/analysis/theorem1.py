"""Numerical checks of Theorem 1 (eqs. 17-27) and of the original identity (eq. 8).

With rewards scaled into [0, 1] (``model.scaled_rewards()``, so that
``p(R=1 | u, x) = r(u, x)`` is a probability, eq. 5):

* eq. (8):  ``p(R=1) = sum_T p(T) E[r_T; pi]`` with ``p(T) = (1-gamma) gamma^T``, hence
  ``V(pi) = p(R=1) / (1-gamma)``;
* Theorem 1: with ``a(T) = (1-delta) delta^T`` (eq. 19) and
  ``b(t) = (1-gamma/delta) (gamma/delta)^t`` (eq. 20), ``gamma < delta < 1``,

      p(R=1) = sum_T a(T) sum_{t<=T} b(t) E[r_t; pi]          (eqs. 21-22)
             = (1 - gamma/delta) V(pi)                        (eq. 26).

The exact likelihoods below are computed from the *sums* (with ``E[r_t]`` from forward
propagation, :func:`saem_repro.evaluation.exact.expected_rewards`), never from the closed
form, and compared with ``V(pi)`` from the linear solve; the Monte Carlo estimate samples
the generative process of eq. (27).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
import pandas as pd

from saem_repro.errors import ArgumentError, check_int, check_real
from saem_repro.evaluation.finite_horizon import expected_rewards
from saem_repro.evaluation.mdp_value import expected_reward_table
from saem_repro.evaluation.memoryless_value import policy_value
from saem_repro.io import atomic_path, write_text_atomic
from saem_repro.models.tabular import TabularModel
from saem_repro.policies.tabular import check_memoryless_policy

__all__ = [
    "LikelihoodResult",
    "MCResult",
    "check_delta",
    "scaled_rewards",
    "truncation_horizon",
    "mixture_likelihood_exact",
    "original_likelihood_exact",
    "mixture_likelihood_mc",
    "wilson_interval",
    "samples_for_precision",
    "theorem1_policies",
    "theorem1_table",
    "theorem1_markdown",
    "write_theorem1",
    "THEOREM1_COLUMNS",
]


class LikelihoodResult(NamedTuple):
    """A truncated series: ``value`` plus a proven bound on the neglected tail."""

    value: float
    truncation_bound: float
    t_max: int


class MCResult(NamedTuple):
    """Monte Carlo estimate of ``p(R=1)`` with a Wilson score interval."""

    estimate: float
    ci_low: float
    ci_high: float
    n_samples: int
    n_hits: int
    confidence: float


def scaled_rewards(model: TabularModel) -> np.ndarray:
    """The rewards mapped into [0, 1]: ``model.scaled_rewards()`` (A, S, S) for a model with
    dense views, else one per transition non-zero, ``model.scaled_transition_rewards()``."""
    return model.scaled_rewards() if model.has_dense_view else model.scaled_transition_rewards()


def check_delta(model: TabularModel, delta) -> float:
    """``delta`` as a float, or an :class:`~saem_repro.errors.ArgumentError` unless ``gamma < delta < 1`` (Theorem 1)."""
    gamma = model.discount
    try:
        return check_real("delta", delta, low=gamma, high=1.0, low_open=True, high_open=True)
    except ArgumentError:
        raise ArgumentError(
            f"delta: Theorem 1 needs gamma < delta < 1 (gamma = {gamma:g}), got {delta!r}"
        ) from None


def truncation_horizon(ratio: float, tol: float) -> int:
    """Smallest ``T_max >= 0`` with ``ratio^(T_max + 1) <= tol`` (geometric tail bound)."""
    if not 0.0 < tol < 1.0:
        raise ValueError(f"tol: must be in (0, 1), got {tol!r}")
    t_max = max(0, math.ceil(math.log(tol) / math.log(ratio)) - 1)
    while ratio ** (t_max + 1) > tol:  # guard against rounding in the logarithms
        t_max += 1
    return t_max


def mixture_likelihood_exact(
    model: TabularModel, policy, delta: float, tol: float = 1e-13
) -> LikelihoodResult:
    """``p(R=1)`` of the mixture (17) as the explicit double sum (21)-(22):

        sum_{T=0}^{T_max} a(T) sum_{t=0}^{T} b(t) E[r_t; pi]

    (the inner sum is a running cumulative sum over ``t``). Rewards are
    ``model.scaled_rewards()``. Tail bound: since ``0 <= E[r_t] <= 1`` and
    ``sum_t b(t) = 1``, the neglected terms ``T > T_max`` add at most
    ``sum_{T > T_max} a(T) = delta^(T_max + 1)``, and ``T_max`` is the smallest horizon
    making this ``<= tol``. The closed form (26) is deliberately *not* used.
    """
    d = check_delta(model, delta)
    gamma = model.discount
    t_max = truncation_horizon(d, tol)
    E = expected_rewards(model, policy, t_max, rewards=scaled_rewards(model))
    steps = np.arange(t_max + 1)
    a = (1.0 - d) * d**steps
    b = (1.0 - gamma / d) * (gamma / d) ** steps
    inner = np.cumsum(b * E)  # inner[T] = sum_{t <= T} b(t) E[r_t]
    return LikelihoodResult(float(a @ inner), float(d ** (t_max + 1)), t_max)


def original_likelihood_exact(model: TabularModel, policy, tol: float = 1e-13) -> LikelihoodResult:
    """``p(R=1)`` of the original mixture, eq. (8): ``sum_T (1-gamma) gamma^T E[r_T; pi]``
    with scaled rewards, truncated at the smallest ``T_max`` with tail bound
    ``gamma^(T_max+1) <= tol`` (again because ``E[r_T] <= 1``). Then
    ``V(pi) = p(R=1) / (1 - gamma)``."""
    gamma = model.discount
    t_max = truncation_horizon(gamma, tol)
    E = expected_rewards(model, policy, t_max, rewards=scaled_rewards(model))
    p_T = (1.0 - gamma) * gamma ** np.arange(t_max + 1)
    return LikelihoodResult(float(p_T @ E), float(gamma ** (t_max + 1)), t_max)


def wilson_interval(hits: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (Wilson 1927)."""
    from scipy.stats import norm

    if n < 1:
        raise ValueError(f"n: must be >= 1, got {n}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: must be in (0, 1), got {confidence!r}")
    z = float(norm.ppf(0.5 + confidence / 2.0))
    p = hits / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def _sparse_cumulative(p) -> tuple[np.ndarray, np.ndarray]:
    """Inverse-CDF tables over each row's support: ``(index, cum)`` of shape
    ``p.shape[:-1] + (W,)`` with ``W`` the widest support. ``cum`` ends in exactly 1 and
    padding repeats the last entry, so a linear scan for the first ``cum > u`` stops
    within the support; Hallway's rows have 1-4 nonzeros, so a draw costs a few compares."""
    p = np.asarray(p, dtype=np.float64)
    flat = p.reshape(-1, p.shape[-1])
    width = max(1, int((flat > 0).sum(axis=1).max()))
    index = np.zeros((flat.shape[0], width), dtype=np.int64)
    cum = np.ones((flat.shape[0], width))
    for i, row in enumerate(flat):
        nz = np.flatnonzero(row > 0)
        if nz.size == 0:
            continue  # an unreachable row; never drawn from
        index[i, : nz.size] = nz
        index[i, nz.size :] = nz[-1]
        cum[i, : nz.size] = np.cumsum(row[nz])
        cum[i, nz.size - 1 :] = 1.0
    shape = p.shape[:-1] + (width,)
    return np.ascontiguousarray(index.reshape(shape)), np.ascontiguousarray(cum.reshape(shape))


def _csr_cumulative(matrix, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_sparse_cumulative` of the dense ``(A, S, K)`` blocks of a canonical CSR
    ``(A*S, K)`` matrix (``model.transitions``, ``model.observations``), from its non-zeros:
    the same tables entry for entry (the support is the stored entries, the cumulative sums
    run in the same order), without the dense array."""
    indptr, indices = matrix.indptr, matrix.indices
    n = matrix.shape[0]
    counts = np.diff(indptr)
    width = max(1, int(counts.max()))
    index = np.zeros((n, width), dtype=np.int64)
    cum = np.ones((n, width))
    rows = np.repeat(np.arange(n), counts)
    pos = np.arange(indices.size) - np.repeat(indptr[:-1], counts)
    index[rows, pos] = indices
    cum[rows, pos] = _segment_cumsum(np.asarray(matrix.data, dtype=np.float64), indptr)
    k = np.arange(width)[None, :]
    full = counts[:, None] > 0
    last = indices[np.maximum(indptr[1:] - 1, 0)] if indices.size else np.zeros(n, np.int64)
    index = np.where(full & (k >= counts[:, None]), last[:, None], index)
    cum[full & (k >= counts[:, None] - 1)] = 1.0
    shape = (n_actions, n // n_actions, width)
    return np.ascontiguousarray(index.reshape(shape)), np.ascontiguousarray(cum.reshape(shape))


@numba.njit(cache=True)
def _segment_cumsum(data, indptr):
    """Running sums of ``data`` within each row ``indptr[i]:indptr[i+1]`` (in order, as
    ``np.cumsum`` of the row)."""
    out = np.empty_like(data)
    for i in range(indptr.size - 1):
        acc = 0.0
        for j in range(indptr[i], indptr[i + 1]):
            acc += data[j]
            out[j] = acc
    return out


@numba.njit(cache=True, inline="always")
def _draw(index_row, cum_row, u):
    j = 0
    while u >= cum_row[j] and j < cum_row.size - 1:
        j += 1
    return index_row[j]


@numba.njit(cache=True)
def _mc_hits(n, seed, log_delta, log_ratio, start, z0, pi, P, O, r01, observe):
    """Count ``R = 1`` over ``n`` draws of eq. (27): ``T ~ a``, ``t ~ b``, and for ``t <= T``
    a length-``t`` trajectory with ``R ~ Bernoulli(r01[x_t, u_t])``; ``R = 0`` for ``t > T``.

    ``T = floor(log U / log delta)`` has ``P(T >= k) = delta^k`` (eq. 19); likewise ``t``
    with ``gamma/delta`` (eq. 20). Each distribution is an ``(index, cum)`` pair from
    :func:`_sparse_cumulative`. ``observe`` is False for an MDP (the policy sees the
    state). Numba's generator, seeded here, makes the count a pure function of ``seed``.
    """
    np.random.seed(seed)
    s_i, s_c = start
    z_i, z_c = z0
    p_i, p_c = pi
    P_i, P_c = P
    O_i, O_c = O
    hits = 0
    for _ in range(n):
        T = np.floor(np.log(1.0 - np.random.random()) / log_delta)
        t = np.floor(np.log(1.0 - np.random.random()) / log_ratio)
        if t > T:
            continue  # eq. (18): p(R=1 | xi, T) = 0 for |xi| > T
        s = _draw(s_i, s_c, np.random.random())
        o = _draw(z_i[s], z_c[s], np.random.random()) if observe else s
        u = _draw(p_i[o], p_c[o], np.random.random())
        for _step in range(int(t)):
            s2 = _draw(P_i[u, s], P_c[u, s], np.random.random())
            o = _draw(O_i[u, s2], O_c[u, s2], np.random.random()) if observe else s2
            s = s2
            u = _draw(p_i[o], p_c[o], np.random.random())
        if np.random.random() < r01[s, u]:
            hits += 1
    return hits


def mixture_likelihood_mc(
    model: TabularModel, policy, delta: float, n_samples: int, seed=None, confidence: float = 0.95
) -> MCResult:
    """Monte Carlo estimate of ``p(R=1)`` by sampling the generative model (27):
    ``T ~ a``, ``t ~ b``; if ``t <= T`` run the policy for ``t`` steps (a length-``t``
    trajectory) and draw ``R ~ Bernoulli(r01(x_t, u_t))`` (eq. 5, scaled expected
    reward), otherwise ``R = 0`` (eq. 18). The interval is the Wilson score interval at
    ``confidence``.

    The sampler is a Numba loop of its own (inverse-CDF draws over each row's support),
    sharing nothing with the exact double sum or with the SAEM kernels, so it is an
    independent route to the likelihood; 10^7-10^8 samples take seconds. ``seed`` is
    anything :class:`numpy.random.SeedSequence` accepts (or a ``SeedSequence``); the
    32-bit seed of Numba's generator is drawn from it.
    """
    d = check_delta(model, delta)
    n = check_int("n_samples", n_samples, low=1)
    pi = check_memoryless_policy(model, policy)
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    seed32 = int(ss.generate_state(1, dtype=np.uint32)[0])
    gamma = model.discount
    r01 = np.ascontiguousarray(expected_reward_table(model, scaled_rewards(model)))
    observe = model.is_pomdp
    A = model.n_actions
    O = _csr_cumulative(model.observations, A) if observe else _sparse_cumulative(np.ones((1, 1, 1)))
    z0 = _sparse_cumulative(model.initial_observation) if observe else _sparse_cumulative(np.ones((1, 1)))
    tables = (
        _sparse_cumulative(model.start),
        z0,
        _sparse_cumulative(pi),
        _csr_cumulative(model.transitions, A),
        O,
    )
    hits = int(_mc_hits(n, seed32, math.log(d), math.log(gamma / d), *tables, r01, observe))
    lo, hi = wilson_interval(hits, n, confidence)
    return MCResult(hits / n, lo, hi, n, hits, confidence)


def samples_for_precision(p: float, rel_halfwidth: float = 0.02, confidence: float = 0.95) -> int:
    """Samples ``n`` for a binomial interval of half-width ``rel_halfwidth * p`` (normal
    approximation): ``n = z^2 (1 - p) / (rel_halfwidth^2 p)``."""
    from scipy.stats import norm

    if not 0.0 < p < 1.0:
        raise ArgumentError(f"p: must be in (0, 1), got {p!r}")
    z = float(norm.ppf(0.5 + confidence / 2.0))
    return math.ceil(z * z * (1.0 - p) / (rel_halfwidth * rel_halfwidth * p))


def theorem1_policies(
    model: TabularModel, learned=None, n_random: int = 3, seed: int = 0
) -> dict[str, np.ndarray]:
    """Policies for the Theorem 1 table: uniform, ``n_random`` with rows drawn from a flat
    Dirichlet, and ``learned`` if given."""
    rng = np.random.default_rng(seed)
    shape = (model.n_policy_inputs, model.n_actions)
    out = {"uniform": model.uniform_policy()}
    for i in range(int(n_random)):
        out[f"dirichlet-{i + 1}"] = rng.dirichlet(np.ones(model.n_actions), size=shape[0])
    if learned is not None:
        out["learned"] = check_memoryless_policy(model, learned).copy()
    return out


#: The delta shift the Monte Carlo column must be able to tell apart (``mc_rejects_shift``).
SHIFT = 0.002

#: Column order of :func:`theorem1_table`.
THEOREM1_COLUMNS = (
    "env",
    "policy",
    "gamma",
    "delta",
    "value",
    "value_original_units",
    "likelihood_exact",
    "truncation_bound",
    "ratio",
    "expected_ratio",
    "ratio_error",
    "likelihood_mc",
    "mc_ci_low",
    "mc_ci_high",
    "mc_covers",
    "mc_rel_halfwidth",
    "mc_rejects_shift",
    "original_likelihood",
    "original_identity_error",
    "n_mc",
)


def theorem1_table(
    model: TabularModel,
    policies: dict[str, np.ndarray],
    deltas,
    n_mc: int,
    seed: int = 0,
    tol: float = 1e-13,
    rel_halfwidth: float | None = None,
    safety: float = 1.1,
    max_mc: int = 200_000_000,
    shift: float = SHIFT,
) -> pd.DataFrame:
    """One row per (policy, delta): the exact value ``V`` (scaled rewards, linear solve),
    the exact mixture likelihood (double sum) and its ratio to ``V`` against the
    theorem's ``1 - gamma/delta``, a Monte Carlo estimate with 95% Wilson interval
    (independent stream per row from ``SeedSequence([seed, row])``), and the original
    identity ``V = p(R=1) / (1 - gamma)`` (eq. 8).

    Sample size: with ``rel_halfwidth`` None every row uses ``n_mc`` samples. Otherwise
    ``n_mc`` samples are a pilot (stream ``SeedSequence([seed, row, 1])``, then discarded)
    whose 95 % lower bound ``p0`` sets ``n = safety * samples_for_precision(p0, rel_halfwidth)``
    (at most ``max_mc``) for the reported estimate, so that the half-width is about
    ``rel_halfwidth`` of ``p`` without using the exact value. Power: ``mc_rejects_shift``
    says whether the exact likelihoods at ``delta - shift`` and ``delta + shift`` (those
    inside ``(gamma, 1)``) both fall outside the interval.
    """
    deltas = [check_delta(model, d) for d in deltas]
    gamma = model.discount
    scaled = scaled_rewards(model)
    rows = []
    k = 0
    for name, pol in policies.items():
        value = policy_value(model, pol, rewards=scaled)
        orig = original_likelihood_exact(model, pol, tol=tol)
        for d in deltas:
            lik = mixture_likelihood_exact(model, pol, d, tol=tol)
            n = int(n_mc)
            if rel_halfwidth is not None:
                pilot = mixture_likelihood_mc(model, pol, d, n_mc, np.random.SeedSequence([int(seed), k, 1]))
                p0 = max(pilot.ci_low, 1.0 / n_mc)  # a lower bound: errs towards more samples
                n = min(int(max_mc), math.ceil(safety * samples_for_precision(min(p0, 0.5), rel_halfwidth)))
            mc = mixture_likelihood_mc(model, pol, d, n, np.random.SeedSequence([int(seed), k]))
            k += 1
            shifted = [
                mixture_likelihood_exact(model, pol, d2, tol=tol).value
                for d2 in (d - shift, d + shift)
                if gamma < d2 < 1.0
            ]
            ratio = lik.value / value
            expected = 1.0 - gamma / d
            rows.append(
                {
                    "env": model.name,
                    "policy": name,
                    "gamma": gamma,
                    "delta": d,
                    "value": value,
                    "value_original_units": float(model.unscale_value(value)),
                    "likelihood_exact": lik.value,
                    "truncation_bound": lik.truncation_bound,
                    "ratio": ratio,
                    "expected_ratio": expected,
                    "ratio_error": abs(ratio - expected),
                    "likelihood_mc": mc.estimate,
                    "mc_ci_low": mc.ci_low,
                    "mc_ci_high": mc.ci_high,
                    "mc_covers": bool(mc.ci_low <= lik.value <= mc.ci_high),
                    "mc_rel_halfwidth": (mc.ci_high - mc.ci_low) / 2.0 / lik.value,
                    "mc_rejects_shift": bool(shifted)
                    and all(not mc.ci_low <= v <= mc.ci_high for v in shifted),
                    "original_likelihood": orig.value,
                    "original_identity_error": abs(value - orig.value / (1.0 - gamma)),
                    "n_mc": n,
                }
            )
    return pd.DataFrame(rows, columns=list(THEOREM1_COLUMNS))


def _fmt(x) -> str:
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        x = float(x)
        if x != 0.0 and (abs(x) < 1e-3 or abs(x) >= 1e6):
            return f"{x:.2e}"
        return f"{x:.6g}"
    return str(x).replace("|", "\\|")


def theorem1_markdown(df: pd.DataFrame) -> str:
    """A GitHub-flavoured markdown table of ``df`` (no ``tabulate`` dependency)."""
    header = "| " + " | ".join(str(c) for c in df.columns) + " |"
    rule = "| " + " | ".join("---" for _ in df.columns) + " |"
    body = ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([header, rule, *body]) + "\n"


def write_theorem1(df: pd.DataFrame, csv_path, md_path, tex_path) -> None:
    """Write the table as CSV (full precision), markdown and LaTeX, each atomically."""
    with atomic_path(csv_path) as tmp:
        df.to_csv(tmp, index=False)  # floats as shortest round-trip repr
    write_text_atomic(md_path, theorem1_markdown(df))
    tex = df.to_latex(index=False, escape=True, formatters={c: _fmt for c in df.columns})
    write_text_atomic(tex_path, tex)
