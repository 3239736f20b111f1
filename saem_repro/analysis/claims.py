"""The claims of the paper's Section 6, each decided by a criterion fixed in advance.

Every claim becomes a count: ``successes`` of ``n_runs`` runs (or table rows) meet a
per-run criterion, with a Wilson 95 % interval for the fraction, and a verdict rule on
that fraction written down here (and in paper_notes.md, "Verdict criteria") before any
result was looked at. Claims about values also carry the mean final value with a 95 %
t interval. :func:`claims_table` is ``results/claims.csv``; :func:`summary_markdown`
renders it as ``results/summary.md``.

Thresholds:

* "finds the optimum": final value within :data:`WITHIN` (1 %) of the reference (chain:
  ``V*(1)``; Hallway: the best stochastic memoryless value, never the best run);
* "high-value" / "trapped" on Hallway: final value at least / below :data:`HIGH` (90 %)
  of the best memoryless value;
* "often": at least :data:`OFTEN` (25 %) of the runs; "all runs" means every run, with
  "partly reproduced" from :data:`MOST` (80 %) of the runs.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from saem_repro.analysis.aggregate import WITHIN
from saem_repro.analysis.references import best_reference
from saem_repro.analysis.theorem1 import SHIFT, wilson_interval

__all__ = [
    "OFTEN",
    "MOST",
    "HIGH",
    "Claim",
    "CLAIM_COLUMNS",
    "section6_claims",
    "claims_table",
    "summary_markdown",
]

#: "often" in the paper: at least this fraction of the runs.
OFTEN = 0.25
#: "all runs" is partly reproduced when at least this fraction of the runs qualify.
MOST = 0.8
#: A Hallway run is high-value (not trapped) when its final value reaches this fraction
#: of the best memoryless value.
HIGH = 0.9
#: Theorem 1's exact identities must hold to this absolute error.
IDENTITY_TOL = 1e-10
#: Largest Monte Carlo half-width, relative to the exact likelihood.
MC_REL_HALFWIDTH = 0.02

CLAIM_COLUMNS = [
    "claim",
    "verdict",
    "criterion",
    "n_runs",
    "successes",
    "fraction",
    "ci_low",
    "ci_high",
    "mean",
    "mean_ci_low",
    "mean_ci_high",
    "measured",
]


@dataclass(frozen=True)
class Claim:
    claim: str
    verdict: str  # "reproduced", "partly reproduced", "not reproduced", "context"
    criterion: str
    n_runs: int
    successes: int
    fraction: float
    ci_low: float
    ci_high: float
    mean: float = float("nan")
    mean_ci_low: float = float("nan")
    mean_ci_high: float = float("nan")
    measured: str = ""


def _finals(runs: pd.DataFrame, env: str, m: int) -> np.ndarray:
    sub = runs[(runs["env"] == env) & (runs["m"] == m)]
    if sub.empty:
        return np.array([])
    last = sub.loc[sub.groupby("seed")["iteration"].idxmax()]
    return last.sort_values("seed")["value"].to_numpy(dtype=float)


def _mean_ci(values: np.ndarray) -> tuple[float, float, float]:
    """Mean with a 95 % Student-t interval (NaN bounds for a single value)."""
    from scipy.stats import t as student

    n = values.size
    mean = float(values.mean())
    if n < 2:
        return mean, float("nan"), float("nan")
    half = float(student.ppf(0.975, n - 1) * values.std(ddof=1) / np.sqrt(n))
    return mean, mean - half, mean + half


def _count(
    claim: str,
    criterion: str,
    ok: np.ndarray,
    verdict_of,
    values: np.ndarray | None = None,
    measured: str = "",
) -> Claim:
    n, k = int(ok.size), int(ok.sum())
    lo, hi = wilson_interval(k, n, 0.95)
    mean = _mean_ci(values) if values is not None and values.size else (float("nan"),) * 3
    return Claim(claim, verdict_of(k / n), criterion, n, k, k / n, lo, hi, *mean, measured)


def _all_runs(frac: float) -> str:
    return "reproduced" if frac == 1.0 else ("partly reproduced" if frac >= MOST else "not reproduced")


def _often(frac: float) -> str:
    return "reproduced" if frac >= OFTEN else ("partly reproduced" if frac > 0 else "not reproduced")


def _values(values: np.ndarray) -> str:
    return ", ".join(f"{v:.4g}" for v in np.sort(values))


def _chain_claims(runs: pd.DataFrame, references: pd.DataFrame, figures: dict) -> list[Claim]:
    """Fig. 1's claims: m = ``figures["fig1_m"]`` finds the optimum in all runs; m = 10 is often trapped."""
    claims: list[Claim] = []
    v_star, _ = best_reference(references, "chain")
    m1 = figures["fig1_m"]
    finals = _finals(runs, "chain", m1)
    if finals.size:
        claims.append(
            _count(
                f"Chain, m = {m1}: SAEM locates the optimal policy in all runs (Fig. 1).",
                f"a run succeeds when its final value is within {WITHIN:.0%} of V*(1) = {v_star:.4f}; "
                f"reproduced if all runs succeed, partly if at least {MOST:.0%} do",
                finals >= v_star - WITHIN * abs(v_star),
                _all_runs,
                finals,
                f"final values {_values(finals)}",
            )
        )
    finals = _finals(runs, "chain", 10)
    if finals.size:
        claims.append(
            _count(
                "Chain, m = 10: SAEM often converges to suboptimal policies (local maxima).",
                f"a run succeeds when its final value is more than {WITHIN:.0%} below V*(1); "
                f"'often' = at least {OFTEN:.0%} of runs (partly: at least one)",
                finals < v_star - WITHIN * abs(v_star),
                _often,
                finals,
                f"final values {_values(finals)}",
            )
        )
    return claims


def _hallway_claims(runs: pd.DataFrame, references: pd.DataFrame, mt: int, mr: int) -> list[Claim]:
    """Fig. 2's claims: m = ``mt`` consistently heads for high values; m = ``mr`` is often trapped."""
    claims: list[Claim] = []
    best, _ = best_reference(references, "hallway")
    big, small = _finals(runs, "hallway", mt), _finals(runs, "hallway", mr)
    if big.size:
        spread = small.std(ddof=1) if small.size > 1 else float("nan")
        narrower = bool(big.size > 1 and big.std(ddof=1) < spread)
        claims.append(
            _count(
                f"Hallway, m = {mt}: SAEM consistently heads for high-value policies (small error bars, Fig. 2).",
                f"a run succeeds when its final value is at least {HIGH:.0%} of the best memoryless value "
                f"{best:.4f}; reproduced if all runs succeed and the spread (std) is smaller than at m = {mr}, "
                f"partly if at least {MOST:.0%} succeed",
                big >= HIGH * best,
                lambda f: (
                    "reproduced"
                    if f == 1.0 and narrower
                    else ("partly reproduced" if f >= MOST else "not reproduced")
                ),
                big,
                f"std {big.std(ddof=1):.3g} at m = {mt} vs {spread:.3g} at m = {mr}; "
                f"{int((big >= best - WITHIN * best).sum())}/{big.size} within {WITHIN:.0%} of the best memoryless value",
            )
        )
    if small.size:
        claims.append(
            _count(
                f"Hallway, m = {mr}: SAEM often gets trapped in local maxima (e.g. two of the five runs in Fig. 2).",
                f"a run succeeds (is trapped) when its final value is below {HIGH:.0%} of the best memoryless "
                f"value {best:.4f}; 'often' = at least {OFTEN:.0%} of runs (partly: at least one)",
                small < HIGH * best,
                _often,
                small,
                f"final values {_values(small)}",
            )
        )
    return claims


def _hallway_context(runs: pd.DataFrame, references: pd.DataFrame) -> Claim:
    """Footnote 3 (model-based solvers reach about 1): context only, no verdict."""
    best, _ = best_reference(references, "hallway")
    ref = references[references["env"] == "hallway"].set_index("reference")["value"]
    all_final = np.concatenate(
        [_finals(runs, "hallway", int(m)) for m in sorted(runs[runs["env"] == "hallway"]["m"].unique())]
    )
    return Claim(
        "Hallway: model-based POMDP solvers reach a value of about 1 (footnote 3).",
        "context",
        "context only: a memoryless policy (SAEM's class) cannot beat the best belief-based policy",
        0,
        0,
        float("nan"),
        float("nan"),
        float("nan"),
        measured=(
            f"best memoryless value {best:.4f} (deterministic {ref.get('best_deterministic_memoryless', float('nan')):.4f}); "
            f"best SAEM run {all_final.max():.4f}; fully observable MDP optimum {ref.get('mdp_optimum', float('nan')):.4f}"
        ),
    )


def _theorem1_claims(theorem1: pd.DataFrame) -> list[Claim]:
    """Theorem 1: the exact identities hold to IDENTITY_TOL; the Monte Carlo check agrees with them."""
    claims: list[Claim] = []
    exact_ok = (theorem1["ratio_error"].abs() <= IDENTITY_TOL) & (
        theorem1["original_identity_error"].abs() <= IDENTITY_TOL
    )
    claims.append(
        _count(
            "Theorem 1: p(R=1) of the new mixture (17) equals (1 - γ/δ) V(π); eq. (8): V = p(R=1)/(1 - γ).",
            f"a (policy, δ) row succeeds when both identities hold to {IDENTITY_TOL:g} (exact double sum vs "
            "linear solve); reproduced if all rows do",
            exact_ok.to_numpy(),
            _all_runs,
            measured=f"max |ratio - (1 - γ/δ)| = {theorem1['ratio_error'].abs().max():.2e}",
        )
    )
    covers = theorem1["mc_covers"].to_numpy(dtype=bool)
    precise = bool((theorem1.get("mc_rel_halfwidth", pd.Series([np.inf])) <= MC_REL_HALFWIDTH).all())
    rejects = bool(theorem1.get("mc_rejects_shift", pd.Series([False])).all())
    lo, hi = wilson_interval(int(covers.sum()), covers.size, 0.95)
    calibrated = lo <= 0.95 <= hi
    claims.append(
        _count(
            "Theorem 1, independently: a Monte Carlo estimate sampling (T, t, ξ) as eq. (27) agrees with it.",
            f"a row succeeds when its 95 % interval covers the exact likelihood; reproduced if the coverage "
            f"interval contains 0.95, every half-width is at most {MC_REL_HALFWIDTH:.0%} of the likelihood and "
            f"every interval excludes the likelihood at δ ± {SHIFT}",
            covers,
            lambda f: "reproduced" if calibrated and precise and rejects else "not reproduced",
            measured=(
                f"max relative half-width {theorem1['mc_rel_halfwidth'].max():.4f}; "
                f"δ ± {SHIFT} rejected in {int(theorem1['mc_rejects_shift'].sum())}/{len(theorem1)} rows; "
                f"{int(theorem1['n_mc'].min()):,}–{int(theorem1['n_mc'].max()):,} samples per row"
            )
            if "mc_rel_halfwidth" in theorem1
            else "",
        )
    )
    return claims


def section6_claims(
    runs: pd.DataFrame, references: pd.DataFrame, theorem1: pd.DataFrame | None, figures: dict
) -> list[Claim]:
    """Evaluate each Section 6 claim that the configured experiments can speak to.

    In order: the chain's (Fig. 1), Hallway's (Fig. 2 and footnote 3, context only) and
    Theorem 1's, each only when its env or table is present."""
    claims: list[Claim] = []
    envs = set(runs["env"])
    if "chain" in envs:
        claims += _chain_claims(runs, references, figures)
    mt, mr = figures["fig2_m_thick"], figures["fig2_m_runs"]
    if "hallway" in envs:
        claims += _hallway_claims(runs, references, mt, mr)
        claims.append(_hallway_context(runs, references))
    if theorem1 is not None and not theorem1.empty:
        claims += _theorem1_claims(theorem1)
    return claims


def claims_table(claims: list[Claim]) -> pd.DataFrame:
    """``results/claims.csv``: one row per claim, columns :data:`CLAIM_COLUMNS`."""
    return pd.DataFrame([asdict(c) for c in claims], columns=CLAIM_COLUMNS)


def _fmt(x: float, digits: int = 3) -> str:
    return "" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.{digits}g}"


def summary_markdown(claims: list[Claim], profile: str, provenance: dict | None = None) -> str:
    """The claims table as a markdown document (the same rows as ``claims.csv``);
    ``provenance`` (a :func:`saem_repro.provenance.record`) is stated at the top."""
    lines = [
        "# Section 6 claims: paper vs this replication",
        "",
    ]
    if provenance is not None:
        from saem_repro.provenance import format_provenance_line

        lines += [format_provenance_line(provenance), ""]
    lines += [
        f"Configuration profile: `{profile}`."
        + (
            " This is a reduced profile: sizes are too small for the verdicts to mean "
            "anything; run the default configuration."
            if profile != "default"
            else ""
        ),
        "",
        "| claim | criterion (fixed in advance) | successes / n (Wilson 95 %) | mean final value (95 % t) | "
        "measured | verdict |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for c in claims:
        count = f"{c.successes}/{c.n_runs} [{c.ci_low:.2f}, {c.ci_high:.2f}]" if c.n_runs else ""
        mean = (
            f"{_fmt(c.mean, 5)} [{_fmt(c.mean_ci_low, 5)}, {_fmt(c.mean_ci_high, 5)}]"
            if not np.isnan(c.mean)
            else ""
        )
        cells = [c.claim, c.criterion, count, mean, c.measured, f"**{c.verdict}**"]
        lines.append("| " + " | ".join(x.replace("|", "\\|") for x in cells) + " |")
    lines.append("")
    return "\n".join(lines)
