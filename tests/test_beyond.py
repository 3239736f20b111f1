"""The beyond analyses: the footnote's update in expectation, exact EM, the summaries, and a
quick configuration of ``snakemake --cores 2 beyond`` end to end."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import random_model, random_policy

from saem_repro.analysis import beyond
from saem_repro.evaluation.expected_statistic import expected_statistic
from saem_repro.learners.saem import DEFAULT_SCHEDULE, parse_schedule, policy_from_q
from saem_repro.models import chain, hallway
from saem_repro.planners.mdp import optimal_mdp
from saem_repro.sampling.sampler import SaemSampler, iteration_key

REPO = Path(__file__).resolve().parents[1]
QUICK = "config/test/beyond_quick.yaml"
RES = "results/beyond-quick"  # the quick configuration's profile (workflow_config.output_dirs)
FIG = "figures/beyond-quick"


@pytest.mark.parametrize("seed", [0, 1])
def test_footnote_is_exact_for_the_single_reward_model(seed):
    """Eq. 16 in expectation: E[S](x, u) = (1 - gamma) d_gamma(x) pi(u|x) Q^pi(x, u), so the EM
    update is exactly pi_k ∝ pi_{k-1} Q^{pi_{k-1}} with the discounted occupancy as the
    visit factor (random MDPs, random stochastic policies)."""
    model = random_model(seed, S=5, A=3, gamma=0.85)
    check = beyond.footnote_check(model, random_policy(model, seed), variant="terminal", delta=None)
    assert check["max_policy_deviation"] < 1e-10
    assert check["max_ratio_spread"] < 1e-9
    assert check["max_rel_dev_from_occupancy"] < 1e-9


def test_footnote_is_approximate_for_all_rewards_and_improves_with_delta():
    """Eq. 38 weights every visit by 1/(T+1), which correlates with the return that follows,
    so the footnote holds only approximately: on the chain the expected update is within
    0.02 of the normalised pi Q but not within 1e-3, and the gap shrinks as delta -> 1."""
    model = chain()
    pi = model.uniform_policy()
    gaps = [
        beyond.footnote_check(model, pi, variant="infinite", delta=d)["max_policy_deviation"]
        for d in (0.99, 0.995, 0.999)
    ]
    assert 1e-3 < gaps[0] < 0.02
    assert gaps[0] > gaps[1] > gaps[2]


def test_exact_em_first_step_is_the_large_m_limit_of_saem():
    """pi_1 of exact EM equals the mean of SAEM's pi_1 over large samples (within 5 standard
    errors over 8 keys, m = 2000, chain)."""
    model = chain()
    _, policies = beyond.exact_em(model, 1, delta=None, tol=1e-10)
    sampler = SaemSampler(model)
    uniform = model.uniform_policy()
    draws = np.stack(
        [policy_from_q(sampler.statistic(uniform, 2000, iteration_key(s, 1)).S, uniform) for s in range(8)]
    )
    mean, se = draws.mean(axis=0), draws.std(axis=0, ddof=1) / math.sqrt(len(draws))
    assert np.all(np.abs(mean - policies[1]) <= 5 * se + 1e-12)
    assert not np.allclose(policies[1], uniform)


def test_exact_em_uses_the_expected_statistic():
    model = hallway()
    table, policies = beyond.exact_em(model, 2, delta=0.99, tol=1e-6)
    alpha = parse_schedule(DEFAULT_SCHEDULE)
    q = alpha(1) * expected_statistic(model, policies[0], delta=0.99, tol=1e-6).S
    np.testing.assert_allclose(policies[1], policy_from_q(q, policies[0]), rtol=1e-12)
    # eq. 38 with the expected statistic: Q_2 = (1 - alpha_2) Q_1 + alpha_2 E[S; pi_1]
    q = (1 - alpha(2)) * q + alpha(2) * expected_statistic(model, policies[1], delta=0.99, tol=1e-6).S
    np.testing.assert_allclose(policies[2], policy_from_q(q, policies[1]), rtol=1e-12)
    assert list(table.iteration) == [0, 1, 2] and table.value.iloc[2] > table.value.iloc[0]


def test_value_at_and_steps_to_fraction_on_a_hand_built_curve():
    curves = pd.DataFrame(
        {"seed": [0, 0, 0, 1, 1, 1], "env_steps": [0, 100, 300, 0, 200, 400], "value": [0, 5, 9, 0, 2, 10]}
    )
    np.testing.assert_array_equal(
        beyond.value_at(curves[curves.seed == 0], [50, 100, 299, 1000]), [0, 5, 5, 9]
    )
    first, per_seed = beyond.steps_to_fraction(curves, 7.0, [100, 200, 300, 400])
    # mean curve: 100 -> 2.5, 200 -> 3.5, 300 -> 5.5, 400 -> 9.5
    assert first == 400 and per_seed == [300, 400]
    first, per_seed = beyond.steps_to_fraction(curves, 11.0, [100, 400])
    assert math.isnan(first) and all(math.isnan(x) for x in per_seed)


def test_tuning_picks_the_best_grid_point_on_tuning_seeds():
    tuned = beyond.tune(
        chain(),
        "qlearning",
        {"eps": [0.1], "alpha": [1e-4, 0.2]},
        seeds=[7],
        budget=300_000,
        score_steps=[300_000],
        delta=None,
    )
    assert len(tuned) == 2 and beyond.choose(tuned) == {"eps": 0.1, "alpha": 0.2}
    assert tuned.score.iloc[1] > tuned.score.iloc[0]


@pytest.mark.parametrize(
    "env, variant, horizon",
    # Full tier for Hallway and the finite horizon: each runs the comparison twice to 10⁵ steps.
    [
        ("chain", "infinite", None),
        pytest.param("hallway", "infinite", None, marks=pytest.mark.slow),
        pytest.param("chain", "finite", 20, marks=pytest.mark.slow),
    ],
)
def test_checkpoint_curve_reads_like_a_run_evaluating_every_iterate(env, variant, horizon):
    """saem_curve evaluates only the iterates a summary reads; value_at on its steps must equal
    value_at on a run that evaluates every iterate (same seed, same learning), and it stops
    at the last iterate within the budget."""
    from saem_repro.learners.saem import run_saem

    model = chain() if env == "chain" else hallway()
    delta = 0.99 if env == "hallway" else None
    budget, m = 100_000, 2
    steps = beyond.eval_steps(budget, [12_345])
    curve = beyond.saem_curve(
        model, m=m, budget=budget, seed=4, delta=delta, steps=steps, variant=variant, horizon=horizon,
        objective_steps=[12_345],
    )  # fmt: skip
    assert len(curve) < 0.3 * curve.iteration.iloc[-1]  # it did skip iterates
    full = run_saem(
        model, m, int(curve.iteration.iloc[-1]) + 3, 4, delta=delta, variant=variant, horizon=horizon
    )
    table = full.table
    assert table.env_steps.iloc[-1] > budget >= curve.env_steps.iloc[-1]
    assert table.env_steps[table.iteration == curve.iteration.iloc[-1] + 1].iloc[0] > budget
    within = table[table.env_steps <= budget]
    if variant == "finite":  # run_saem's value is the H-step objective; saem_curve's is discounted
        np.testing.assert_array_equal(
            beyond.value_at(curve, [12_345], "value_horizon"), beyond.value_at(within, [12_345])
        )
    else:
        np.testing.assert_array_equal(beyond.value_at(curve, steps), beyond.value_at(within, steps))
    np.testing.assert_array_equal(
        curve.env_steps, within.set_index("iteration").env_steps.loc[curve.iteration].to_numpy()
    )


def test_reported_and_tuning_seeds_must_be_disjoint():
    with pytest.raises(ValueError, match="beyond.tune_seeds: seed 3"):
        beyond.reported_seeds({"seeds": 5, "tune_seeds": [3, 100]})


# -- the workflow target -------------------------------------------------------------------


def _copy(dest: Path) -> None:
    for name in ("Snakefile", "config", "workflow", "profiles"):
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns(".snakemake", "__pycache__"))
        else:
            shutil.copy2(src, dest / name)


def _snakemake(cwd: Path, *args):
    return subprocess.run(
        [sys.executable, "-m", "snakemake", *args], cwd=cwd, capture_output=True, text=True, timeout=600
    )


@pytest.mark.slow
def test_quick_beyond_target(tmp_path):
    """The whole beyond DAG on the quick configuration: every table, the report and the
    figures, values bounded by the optimum and by the uniform policy's neighbourhood."""
    _copy(tmp_path)
    proc = _snakemake(tmp_path, "beyond", "--cores", "2", "--configfile", QUICK)
    assert proc.returncode == 0, proc.stderr[-3000:]
    cfg = yaml.safe_load((tmp_path / QUICK).read_text())["beyond"]
    for t in ("baselines", "tuning", "terminal", "deltas", "horizons", "exact_em", "footnote"):
        assert (tmp_path / f"{RES}/beyond/{t}.csv").stat().st_size > 0
    for f in ("learners", "ablations"):
        for ext in ("pdf", "png"):
            assert (tmp_path / f"{FIG}/beyond/{f}.{ext}").stat().st_size > 1000
    table = pd.read_csv(tmp_path / f"{RES}/beyond/baselines.csv")
    assert len(table) == len(cfg["envs"]) * len(cfg["algos"]) * len(cfg["report_steps"])
    assert set(table.n) == {cfg["seeds"]}
    for env in cfg["envs"]:
        model = chain() if env == "chain" else hallway()
        v_star = float(model.start @ optimal_mdp(model)[0])
        assert table[table.env == env]["mean"].max() <= v_star + 1e-9
        assert table[table.env == env]["mean"].min() > 0
    tuning = pd.read_csv(tmp_path / f"{RES}/beyond/tuning.csv")
    assert tuning.groupby(["env", "algo"]).chosen.sum().eq(1).all()
    md = (tmp_path / f"{RES}/beyond.md").read_text()
    assert md.count("snakemake --cores 2 beyond") >= 6 and "Best δ" in md
    # The reference lines come from the target's own reference values and solver run.
    assert "not available when this report was made" not in md
    solve = pd.read_csv(tmp_path / f"{RES}/solve/hallway/solve.csv")
    assert (solve.lower_bound <= solve.upper_bound + 1e-9).all()
    foot = pd.read_csv(tmp_path / f"{RES}/beyond/footnote.csv")
    assert foot[foot.variant == "terminal"].max_policy_deviation.max() < 1e-10


@pytest.mark.slow
def test_overlapping_seeds_stop_the_workflow_naming_the_key(tmp_path):
    _copy(tmp_path)
    cfg = yaml.safe_load((tmp_path / QUICK).read_text())
    cfg["beyond"]["tune_seeds"] = [1]
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(cfg))
    proc = _snakemake(tmp_path, "-n", "beyond", "--configfile", "bad.yaml")
    assert proc.returncode != 0
    assert "beyond.tune_seeds: seed 1 is also a reported seed" in proc.stderr + proc.stdout
    assert not (tmp_path / "results").exists()
