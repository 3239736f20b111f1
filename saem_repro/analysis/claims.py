"""The claims of the paper's Section 6, each with our measured figure and a verdict.

Every claim is turned into a measurable criterion (stated in the summary next to the
verdict) so that a reader can see exactly what "reproduced" means here.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from saem_repro.analysis.aggregate import WITHIN

#: "often" in the paper: at least this fraction of the runs.
OFTEN = 0.4
#: A Hallway run is "trapped" when its final value is below this fraction of the m=1000 mean.
TRAPPED = 0.9
#: The chain claims are also reported at this iteration (the paper gives no iteration count).
EARLY_ITERATION = 200


@dataclass(frozen=True)
class Claim:
    claim: str
    criterion: str
    measured: str
    verdict: str  # "reproduced", "partly reproduced", "not reproduced", "context"


def _early_shortfall(runs: pd.DataFrame, env: str, m: int, best: float, k: int) -> str:
    """``"; at k = ..: a/n runs more than 1 % below"`` -- the picture before convergence."""
    sub = runs[(runs["env"] == env) & (runs["m"] == m) & (runs["iteration"] == k)]
    if sub.empty or k >= int(runs[(runs["env"] == env) & (runs["m"] == m)]["iteration"].max()):
        return ""
    below = int((sub["value"] < best - WITHIN * abs(best)).sum())
    return f"; at iteration {k}: {below}/{len(sub)} runs more than {WITHIN:.0%} below"


def _row(final: pd.DataFrame, env: str, m: int) -> pd.Series | None:
    sel = final[(final["env"] == env) & (final["m"] == m)]
    return None if sel.empty else sel.iloc[0]


def _finals(runs: pd.DataFrame, env: str, m: int) -> pd.Series:
    sub = runs[(runs["env"] == env) & (runs["m"] == m)]
    return sub.loc[sub.groupby("seed")["iteration"].idxmax()].set_index("seed")["value"]


def section6_claims(
    final: pd.DataFrame,
    runs: pd.DataFrame,
    theorem1: pd.DataFrame | None,
    figures: dict,
    hallway_mdp_value: float | None = None,
) -> list[Claim]:
    """Evaluate each Section 6 claim that the configured experiments can speak to."""
    claims: list[Claim] = []
    m1 = figures["fig1_m"]
    row = _row(final, "chain", m1)
    if row is not None:
        ok = row["n_within_1pct"] == row["n"]
        claims.append(
            Claim(
                f"Chain, m = {m1}: SAEM locates the optimal policy in all runs (Fig. 1).",
                f"every run's final value within {WITHIN:.0%} of V*(1)",
                f"{row['n_within_1pct']}/{row['n']} runs within 1 % of V*(1) = {row['best_known']:.4f}; "
                f"final value {row['final_mean']:.4f} ± {row['final_std']:.4f} after {row['iterations']} iterations"
                + _early_shortfall(runs, "chain", m1, row["best_known"], EARLY_ITERATION),
                "reproduced"
                if ok
                else ("partly reproduced" if row["n_within_1pct"] > 0 else "not reproduced"),
            )
        )
    row = _row(final, "chain", 10)
    if row is not None:
        bad = int(row["n"] - row["n_within_1pct"])
        frac = bad / row["n"]
        early = _early_shortfall(runs, "chain", 10, row["best_known"], EARLY_ITERATION)
        claims.append(
            Claim(
                "Chain, m = 10: SAEM often converges to suboptimal policies (local maxima).",
                f"at least {OFTEN:.0%} of runs end more than {WITHIN:.0%} below V*(1)",
                f"{bad}/{row['n']} runs suboptimal; final value {row['final_mean']:.4f} ± {row['final_std']:.4f} "
                f"(min {row['final_min']:.4f}) vs V*(1) = {row['best_known']:.4f}" + early,
                "reproduced" if frac >= OFTEN else ("partly reproduced" if bad > 0 else "not reproduced"),
            )
        )
    mt, mr = figures["fig2_m_thick"], figures["fig2_m_runs"]
    big, small = _row(final, "hallway", mt), _row(final, "hallway", mr)
    if big is not None and small is not None:
        ok = big["final_std"] < small["final_std"] and big["final_min"] >= TRAPPED * big["final_mean"]
        claims.append(
            Claim(
                f"Hallway, m = {mt}: SAEM consistently heads for high-value policies (small error bars, Fig. 2).",
                f"spread over seeds smaller than at m = {mr}, and no run below {TRAPPED:.0%} of the mean",
                f"final value {big['final_mean']:.4f} ± {big['final_std']:.4f} (min {big['final_min']:.4f}); "
                f"at m = {mr}: {small['final_mean']:.4f} ± {small['final_std']:.4f}",
                "reproduced" if ok else "not reproduced",
            )
        )
        finals = _finals(runs, "hallway", mr)
        trapped = int((finals < TRAPPED * big["final_mean"]).sum())
        claims.append(
            Claim(
                f"Hallway, m = {mr}: SAEM often gets trapped in local maxima (e.g. two of the five runs in Fig. 2).",
                f"runs ending below {TRAPPED:.0%} of the m = {mt} mean; 'often' = at least {OFTEN:.0%}",
                f"{trapped}/{len(finals)} runs trapped; final values "
                + ", ".join(f"{v:.3f}" for v in finals.sort_values()),
                "reproduced"
                if trapped / len(finals) >= OFTEN
                else ("partly reproduced" if trapped else "not reproduced"),
            )
        )
        best = float(final[final["env"] == "hallway"]["final_max"].max())
        bound = (
            f"; the fully observable MDP optimum from the same start is {hallway_mdp_value:.4f}"
            if hallway_mdp_value is not None
            else ""
        )
        claims.append(
            Claim(
                "Hallway: state-of-the-art model-based POMDP solvers reach a value of about 1 (footnote 3).",
                "context only: we run no model-based POMDP solver; a memoryless policy cannot beat the best "
                "belief-based policy",
                f"best memoryless value found by SAEM {best:.4f}{bound}",
                "context",
            )
        )
    if theorem1 is not None and not theorem1.empty:
        err = float(theorem1["ratio_error"].abs().max())
        ident = float(theorem1["original_identity_error"].abs().max())
        cover = int(theorem1["mc_covers"].sum())
        claims.append(
            Claim(
                "Theorem 1: p(R=1) of the new mixture (17) equals (1 - γ/δ) V(π); eq. (8): V = p(R=1)/(1 - γ).",
                "ratio error below 1e-10 for every policy and δ; Monte Carlo 95 % intervals cover the exact value "
                "(about 95 % of rows expected)",
                f"max |ratio - (1 - γ/δ)| = {err:.2e}; max |V - p(R=1)/(1-γ)| = {ident:.2e}; "
                f"MC intervals cover {cover}/{len(theorem1)}",
                "reproduced" if err < 1e-10 and ident < 1e-10 else "not reproduced",
            )
        )
    return claims


def summary_markdown(claims: list[Claim], profile: str) -> str:
    """The claims as a markdown document."""
    lines = [
        "# Section 6 claims: paper vs this replication",
        "",
        f"Configuration profile: `{profile}`."
        + (
            " This is the reduced *quick* profile: sizes are too small for the verdicts to mean "
            "anything; run the default configuration."
            if profile == "quick"
            else ""
        ),
        "",
        "| claim | criterion | measured | verdict |",
        "| --- | --- | --- | --- |",
    ]
    for c in claims:
        lines.append(f"| {c.claim} | {c.criterion} | {c.measured} | **{c.verdict}** |")
    lines.append("")
    return "\n".join(lines)
