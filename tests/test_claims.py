"""Section 6 claims: verdicts, counts and Wilson intervals from hand-built tables."""

import numpy as np
import pandas as pd
import pytest

from saem_repro.analysis.claims import CLAIM_COLUMNS, claims_table, section6_claims, summary_markdown
from saem_repro.analysis.references import REFERENCE_COLUMNS
from saem_repro.analysis.theorem1 import wilson_interval

V_STAR = 354.7681
BEST = 0.616
FIGS = {"fig1_m": 50, "fig2_m_thick": 1000, "fig2_m_runs": 100}
REFS = pd.DataFrame(
    [
        ("chain", "optimal", V_STAR, "exact"),
        ("hallway", "best_stochastic_memoryless", BEST, "gradient"),
        ("hallway", "best_deterministic_memoryless", 0.6146, "local search"),
        ("hallway", "mdp_optimum", 1.5358, "mdp"),
    ],
    columns=REFERENCE_COLUMNS,
)


def _runs(finals: dict[tuple[str, int], list[float]], iterations: int = 300):
    rows = []
    for (env, m), values in finals.items():
        for seed, v in enumerate(values):
            for k in (0, 200, iterations):
                rows.append(
                    {
                        "env": env,
                        "m": m,
                        "seed": seed,
                        "iteration": k,
                        "value": v if k == iterations else v / 2,
                    }
                )
    return pd.DataFrame(rows)


def _claims(runs, theorem1=None):
    return {c.claim.split(":")[0]: c for c in section6_claims(runs, REFS, theorem1, FIGS)}


def test_paper_like_outcome_is_reproduced_everywhere():
    runs = _runs(
        {
            ("chain", 50): [V_STAR] * 5,
            ("chain", 10): [V_STAR, 300.0, 310.0, V_STAR, 250.0],
            ("hallway", 1000): [0.60, 0.59, 0.61, 0.60, 0.58],
            ("hallway", 100): [0.20, 0.25, 0.56, 0.57, 0.59],
        }
    )
    claims = _claims(runs)
    assert claims["Chain, m = 50"].verdict == "reproduced"
    c10 = claims["Chain, m = 10"]
    assert c10.verdict == "reproduced" and (c10.successes, c10.n_runs) == (3, 5)
    assert (c10.ci_low, c10.ci_high) == pytest.approx(wilson_interval(3, 5))
    assert c10.mean == pytest.approx(np.mean([V_STAR, 300.0, 310.0, V_STAR, 250.0]))
    assert c10.mean_ci_low < c10.mean < c10.mean_ci_high
    assert claims["Hallway, m = 1000"].verdict == "reproduced"
    h100 = claims["Hallway, m = 100"]
    assert h100.verdict == "reproduced" and h100.successes == 2  # 0.20, 0.25 < 0.9 * 0.616
    assert claims["Hallway"].verdict == "context"
    assert "0.6160" in claims["Hallway"].measured


def test_failures_are_reported_as_such():
    runs = _runs(
        {
            ("chain", 50): [V_STAR] * 4 + [300.0],  # 4/5 = 80 %: partly
            ("chain", 10): [V_STAR] * 5,
            ("hallway", 1000): [0.60, 0.20, 0.61, 0.60, 0.58],  # one trapped run
            ("hallway", 100): [0.56, 0.57, 0.59, 0.58, 0.56],
        }
    )
    claims = _claims(runs)
    assert claims["Chain, m = 50"].verdict == "partly reproduced"
    assert claims["Chain, m = 10"].verdict == "not reproduced" and claims["Chain, m = 10"].successes == 0
    assert claims["Hallway, m = 1000"].verdict == "partly reproduced"
    assert claims["Hallway, m = 100"].verdict == "not reproduced"


def test_high_value_claim_needs_the_smaller_spread_too():
    runs = _runs(
        {("hallway", 1000): [0.56, 0.616, 0.57, 0.615], ("hallway", 100): [0.60, 0.601, 0.60, 0.601]}
    )
    claim = _claims(runs)["Hallway, m = 1000"]
    assert claim.successes == 4 and claim.verdict == "partly reproduced"


def test_often_threshold_is_a_quarter_of_the_runs():
    base = [V_STAR] * 20
    assert _claims(_runs({("chain", 10): [300.0] * 5 + base[5:]}))["Chain, m = 10"].verdict == "reproduced"
    assert (
        _claims(_runs({("chain", 10): [300.0] * 4 + base[4:]}))["Chain, m = 10"].verdict
        == "partly reproduced"
    )


def _theorem1(n_rows=20, covers=19, halfwidth=0.015, rejects=True):
    return pd.DataFrame(
        {
            "ratio_error": [1e-15] * n_rows,
            "original_identity_error": [1e-15] * n_rows,
            "mc_covers": [True] * covers + [False] * (n_rows - covers),
            "mc_rel_halfwidth": [halfwidth] * n_rows,
            "mc_rejects_shift": [rejects] * n_rows,
            "n_mc": [10**6] * n_rows,
        }
    )


def test_theorem1_monte_carlo_verdict_needs_precision_power_and_calibration():
    runs = _runs({("chain", 50): [V_STAR] * 2})
    name = "Theorem 1, independently"
    assert _claims(runs, _theorem1())[name].verdict == "reproduced"
    assert _claims(runs, _theorem1(halfwidth=0.03))[name].verdict == "not reproduced"
    assert _claims(runs, _theorem1(rejects=False))[name].verdict == "not reproduced"
    assert _claims(runs, _theorem1(covers=12))[name].verdict == "not reproduced"  # 60 % coverage
    assert _claims(runs, _theorem1())["Theorem 1"].verdict == "reproduced"


@pytest.mark.parametrize("profile", ["default", "quick"])
def test_csv_and_markdown_have_one_row_per_claim(profile):
    runs = _runs({("chain", 50): [V_STAR] * 2, ("chain", 10): [V_STAR] * 2})
    claims = list(_claims(runs).values())
    table = claims_table(claims)
    assert list(table.columns) == CLAIM_COLUMNS and len(table) == 2
    assert (table["n_runs"] == 2).all()
    text = summary_markdown(claims, profile)
    assert text.count("\n| Chain") == len(claims) == 2
    assert ("too small for the verdicts" in text) == (profile != "default")
