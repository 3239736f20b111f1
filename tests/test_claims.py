"""Section 6 claims: verdicts from hand-built final/run tables."""

import pandas as pd
import pytest

from saem_repro.analysis.aggregate import final_values
from saem_repro.analysis.claims import section6_claims, summary_markdown

V_STAR = 354.7681
FIGS = {"fig1_m": 50, "fig2_m_thick": 1000, "fig2_m_runs": 100}


def _runs(finals: dict[tuple[str, int], list[float]], iterations: int = 300, early: float | None = None):
    rows = []
    for (env, m), values in finals.items():
        for seed, v in enumerate(values):
            for k in (0, 200, iterations):
                value = v if k == iterations else (early if (early is not None and k == 200) else v / 2)
                rows.append({"env": env, "m": m, "seed": seed, "iteration": k, "value": value})
    return pd.DataFrame(rows)


def _claims(runs):
    best = {"chain": (V_STAR, "exact"), "hallway": (float(runs[runs.env == "hallway"].value.max()), "best")}
    final = final_values(runs, best)
    return {c.claim.split(":")[0]: c for c in section6_claims(final, runs, None, FIGS)}


def test_paper_like_outcome_is_reproduced_everywhere():
    runs = _runs(
        {
            ("chain", 50): [V_STAR] * 5,
            ("chain", 10): [V_STAR, 300.0, 310.0, V_STAR, 250.0],
            ("hallway", 1000): [0.60, 0.59, 0.61, 0.60, 0.58],
            ("hallway", 100): [0.20, 0.25, 0.55, 0.57, 0.59],
        }
    )
    claims = _claims(runs)
    assert claims["Chain, m = 50"].verdict == "reproduced"
    assert claims["Chain, m = 10"].verdict == "reproduced"
    assert "3/5 runs suboptimal" in claims["Chain, m = 10"].measured
    assert claims["Hallway, m = 1000"].verdict == "reproduced"
    assert claims["Hallway, m = 100"].verdict == "reproduced"
    assert "2/5 runs trapped" in claims["Hallway, m = 100"].measured
    assert claims["Hallway"].verdict == "context"


def test_failures_are_reported_as_such():
    runs = _runs(
        {
            ("chain", 50): [V_STAR, V_STAR, 300.0, V_STAR, V_STAR],
            ("chain", 10): [V_STAR] * 5,
            ("hallway", 1000): [0.60, 0.20, 0.61, 0.60, 0.58],  # one bad run: spread not small
            ("hallway", 100): [0.55, 0.57, 0.59, 0.58, 0.56],
        },
        early=300.0,
    )
    claims = _claims(runs)
    assert claims["Chain, m = 50"].verdict == "partly reproduced"
    assert claims["Chain, m = 10"].verdict == "not reproduced"
    assert "at iteration 200: 5/5 runs more than 1% below" in claims["Chain, m = 10"].measured
    assert claims["Hallway, m = 1000"].verdict == "not reproduced"
    assert claims["Hallway, m = 100"].verdict == "not reproduced"


@pytest.mark.parametrize("profile", ["default", "quick"])
def test_markdown_has_one_row_per_claim_and_flags_the_quick_profile(profile):
    runs = _runs({("chain", 50): [V_STAR] * 2, ("chain", 10): [V_STAR] * 2})
    claims = list(_claims(runs).values())
    text = summary_markdown(claims, profile)
    assert text.count("\n| Chain") == len(claims) == 2
    assert ("too small for the verdicts" in text) == (profile == "quick")
