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

import numpy as np
import pandas as pd

from saem_repro.errors import ArgumentError, check_int, check_real
from saem_repro.evaluation.exact import (
    expected_reward_table,
    expected_rewards,
    policy_value,
)
from saem_repro.evaluation.simulate import VectorSimulator
from saem_repro.io import atomic_path, write_text_atomic
from saem_repro.models.tabular import TabularModel
from saem_repro.policies.tabular import check_memoryless_policy

__all__ = [
    "LikelihoodResult",
    "MCResult",
    "check_delta",
    "truncation_horizon",
    "mixture_likelihood_exact",
    "original_likelihood_exact",
    "mixture_likelihood_mc",
    "wilson_interval",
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
    E = expected_rewards(model, policy, t_max, rewards=model.scaled_rewards())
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
    E = expected_rewards(model, policy, t_max, rewards=model.scaled_rewards())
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


def mixture_likelihood_mc(
    model: TabularModel, policy, delta: float, n_samples: int, seed=None, confidence: float = 0.95
) -> MCResult:
    """Monte Carlo estimate of ``p(R=1)`` by sampling the generative model (27):
    ``T ~ a``, ``t ~ b``; if ``t <= T`` run the policy for ``t`` steps (a length-``t``
    trajectory) and draw ``R ~ Bernoulli(r01(x_t, u_t))`` (eq. 5, scaled expected
    reward), otherwise ``R = 0`` (eq. 18). The interval is the Wilson score interval at
    ``confidence``. ``seed`` is anything :func:`numpy.random.default_rng` accepts.
    """
    d = check_delta(model, delta)
    n = check_int("n_samples", n_samples, low=1)
    pi = check_memoryless_policy(model, policy)
    rng = np.random.default_rng(seed)
    gamma = model.discount
    # numpy's geometric counts trials up to the first success (>= 1); ours start at 0.
    T = rng.geometric(1.0 - d, size=n) - 1
    t = rng.geometric(1.0 - gamma / d, size=n) - 1
    t_live = np.sort(t[t <= T])[::-1]  # longest first: live set is a prefix
    hits = 0
    if t_live.size:
        sim = VectorSimulator(model, pi)
        r01 = expected_reward_table(model, model.scaled_rewards())
        s, o = sim.reset(t_live.size, rng)
        for step in range(int(t_live[0]) + 1):
            alive = int(np.searchsorted(-t_live, -step, side="right"))  # count of t_i >= step
            s, o = s[:alive], o[:alive]
            u = sim.act(o, rng)
            ending = t_live[:alive] == step
            if ending.any():
                p = r01[s[ending], u[ending]]
                hits += int(np.count_nonzero(rng.random(p.size) < p))
            if step < t_live[0]:
                s, _, o = sim.step(s, u, rng)
    lo, hi = wilson_interval(hits, n, confidence)
    return MCResult(hits / n, lo, hi, n, hits, confidence)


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
    "original_likelihood",
    "original_identity_error",
    "n_mc",
)


def theorem1_table(
    model: TabularModel, policies: dict[str, np.ndarray], deltas, n_mc: int, seed: int = 0, tol: float = 1e-13
) -> pd.DataFrame:
    """One row per (policy, delta): the exact value ``V`` (scaled rewards, linear solve),
    the exact mixture likelihood (double sum) and its ratio to ``V`` against the
    theorem's ``1 - gamma/delta``, a Monte Carlo estimate with 95% Wilson interval
    (independent stream per row from ``SeedSequence([seed, row])``), and the original
    identity ``V = p(R=1) / (1 - gamma)`` (eq. 8)."""
    deltas = [check_delta(model, d) for d in deltas]
    gamma = model.discount
    scaled = model.scaled_rewards()
    rows = []
    k = 0
    for name, pol in policies.items():
        value = policy_value(model, pol, rewards=scaled)
        orig = original_likelihood_exact(model, pol, tol=tol)
        for d in deltas:
            lik = mixture_likelihood_exact(model, pol, d, tol=tol)
            mc = mixture_likelihood_mc(model, pol, d, n_mc, np.random.SeedSequence([int(seed), k]))
            k += 1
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
                    "original_likelihood": orig.value,
                    "original_identity_error": abs(value - orig.value / (1.0 - gamma)),
                    "n_mc": int(n_mc),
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
