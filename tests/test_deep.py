"""The deep-RL anchors (saem_repro.deep_rl, saem_repro.analysis.deep_report, the deep target).

The readout and the simulated-return estimator are checked without torch; the tests that
train or build a Stable-Baselines3 agent skip with the reason when the extra ``deep`` is not
installed; the workflow run at test size is in the full tier.
"""

from __future__ import annotations

import json
import sys

import numpy as np
import pandas as pd
import pytest

from saem_repro.analysis.deep_report import deep_markdown, summarise_deep
from saem_repro.deep_rl import MissingExtraError, read_out_policy, require_sb3
from saem_repro.evaluation.memoryless_value import memoryless_policy_value
from saem_repro.evaluation.simulate import Categorical, mean_interval, simulate_agent_returns
from saem_repro.models.hallway import hallway
from saem_repro.models.tiger import tiger

SB3_REASON = 'the optional extra "deep" (torch, stable-baselines3, sb3-contrib) is not installed'


def _sb3_or_skip():
    try:
        return require_sb3()
    except MissingExtraError:
        pytest.skip(SB3_REASON)


def _random_policy(model, seed):
    return np.random.default_rng(seed).dirichlet(np.ones(model.n_actions), size=model.n_policy_inputs)


# -- the readout --------------------------------------------------------------------------------
def test_readout_returns_the_hand_made_table_row_by_observation():
    model = hallway()
    table = _random_policy(model, 0)
    seen = []

    def probs(obs):
        seen.append(obs.copy())
        return table[obs].astype(np.float32)  # a network's float32 output

    pi = read_out_policy(probs, model.n_policy_inputs)
    assert seen[0].tolist() == list(range(model.n_policy_inputs))
    np.testing.assert_allclose(pi, table, rtol=0, atol=1e-7)
    assert pi.dtype == np.float64 and np.allclose(pi.sum(axis=1), 1, rtol=0, atol=1e-15)
    # its exact value is the evaluator's on the table itself
    assert memoryless_policy_value(model, pi) == pytest.approx(
        memoryless_policy_value(model, table), abs=1e-6
    )


@pytest.mark.parametrize(
    "probs, needle",
    [
        (lambda o: np.full((len(o) - 1, 5), 0.2), "expected shape"),
        (lambda o: np.full((len(o), 5), 0.3), "sum to 1"),
        (lambda o: np.tile([1.2, -0.2, 0, 0, 0], (len(o), 1)), ">= 0"),
    ],
)
def test_readout_refuses_what_is_not_a_policy(probs, needle):
    with pytest.raises(ValueError, match=needle):
        read_out_policy(probs, 21)


# -- the simulated-return estimator -------------------------------------------------------------
@pytest.mark.parametrize("make", [hallway, tiger], ids=["hallway", "tiger"])
def test_simulated_return_of_a_memoryless_agent_brackets_its_exact_value(make):
    """An agent that samples a fixed memoryless table: the estimate lies within 1.7 of its
    95 % half-widths (3.3 standard errors, a 1e-3 event) of the exact value, once the
    truncation bias gamma^(H+1) r_max / (1 - gamma) is negligible (below 1e-5 here)."""
    model = make()
    pi = _random_policy(model, 1)
    sampler, rng = Categorical(pi), np.random.default_rng(7)
    firsts = []

    def act(o, first):
        firsts.append(bool(first.all()) if len(firsts) == 0 else bool(first.any()))
        return sampler.sample(o, rng)

    horizon = 400
    R = np.abs(model.R).max()
    assert model.discount ** (horizon + 1) * R / (1 - model.discount) < 1e-5
    ret = simulate_agent_returns(model, act, 4000, horizon, np.random.default_rng(3))
    mean, half = mean_interval(ret)
    exact = memoryless_policy_value(model, pi)
    assert ret.shape == (4000,) and 0 < half < 0.1 * max(1.0, abs(exact))
    assert abs(mean - exact) < 1.7 * half, (mean, half, exact)
    assert firsts[0] is True and not any(firsts[1:]) and len(firsts) == horizon + 1


def test_simulated_return_refuses_actions_out_of_range():
    model = hallway()
    with pytest.raises(ValueError, match="actions must lie in 0 .. 4"):
        simulate_agent_returns(model, lambda o, first: np.full(len(o), 5), 3, 2, 0)


def test_mean_interval_is_the_normal_interval():
    x = np.array([0.0, 1.0, 2.0, 3.0])
    mean, half = mean_interval(x)
    assert mean == 1.5 and half == pytest.approx(1.96 * np.std(x, ddof=1) / 2)
    assert np.isnan(mean_interval([1.0])[1])


# -- the table ----------------------------------------------------------------------------------
def _runs():
    rows = []
    for seed, (v1, v2) in enumerate([(0.1, 0.5), (0.2, 0.6), (0.3, 0.9)]):
        for k, (steps, v) in enumerate([(1024, v1), (3072, v2)]):
            rows.append(dict(env="hallway", algo="ppo", setting="default", seed=seed, checkpoint=[1000, 3000][k],
                             steps=steps, value=v, interval=0.0, greedy_value=v + 0.1, estimate="exact",
                             wall_s=0.001 * steps, cpu_s=0.0005 * steps))  # fmt: skip
    return pd.DataFrame(rows)


def test_summary_gives_the_t_interval_over_seeds_and_time_per_step():
    from scipy import stats

    t = summarise_deep(_runs())
    assert list(t["checkpoint"]) == [1000, 3000] and list(t["seeds"]) == [3, 3]
    last = t.iloc[1]
    x = np.array([0.5, 0.6, 0.9])
    assert last["mean"] == pytest.approx(x.mean())
    assert last["ci95"] == pytest.approx(stats.t.ppf(0.975, 2) * x.std(ddof=1) / np.sqrt(3))
    assert last["s_per_step"] == pytest.approx(0.001) and last["cpu_s_per_step"] == pytest.approx(0.0005)
    md = deep_markdown(t)
    assert "## hallway" in md and "| PPO" in md and f"{x.mean():.3f} ± {last['ci95']:.3f}" in md


# -- the library's side (needs the extra) -------------------------------------------------------
def test_missing_extra_is_one_line_naming_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "sb3_contrib", None)  # import sb3_contrib -> ImportError
    with pytest.raises(MissingExtraError, match=r'pip install -e "\.\[deep\]"') as err:
        require_sb3()
    assert "\n" not in str(err.value)


def test_cli_without_the_extra_exits_2_and_writes_nothing(monkeypatch, tmp_path, capsys):
    from saem_repro.cli.deep import main

    monkeypatch.setitem(sys.modules, "sb3_contrib", None)
    out = tmp_path / "x.csv"
    argv = ["runs", "--env", "hallway", "--label", "hallway", "--algo", "ppo", "--setting", "default"]
    assert main([*argv, "--seeds", "0", "--checkpoints", "100", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and ".[deep]" in err and not out.exists()


def test_cli_refuses_an_unknown_algorithm_or_bad_params(tmp_path, capsys):
    from saem_repro.cli.deep import main

    out = tmp_path / "x.csv"
    base = ["runs", "--env", "hallway", "--label", "h", "--setting", "s", "--seeds", "0", "--out", str(out)]
    assert main([*base, "--algo", "dqn", "--checkpoints", "100"]) == 2
    assert main([*base, "--algo", "ppo", "--checkpoints", "0"]) == 2
    assert main([*base, "--algo", "ppo", "--checkpoints", "100", "--params", "[1]"]) == 2
    assert not out.exists()
    errs = capsys.readouterr().err.splitlines()
    assert len(errs) == 3 and "dqn" in errs[0] and "positive" in errs[1] and "JSON object" in errs[2]


def test_ppo_readout_of_a_hand_set_network_is_its_table():
    """PPO's MlpPolicy without hidden layers: logits = W one_hot(o) + b. With W[:, o] =
    log pi[o] and b = 0 the readout must give back pi row by row."""
    torch, PPO, _ = _sb3_or_skip()
    from saem_repro.deep_rl import ppo_action_probabilities
    from saem_repro.gym import from_pomdp

    model = hallway()
    pi = _random_policy(model, 2)
    agent = PPO("MlpPolicy", from_pomdp(model), policy_kwargs={"net_arch": []}, device="cpu", seed=0)
    with torch.no_grad():
        agent.policy.action_net.weight.copy_(torch.tensor(np.log(pi).T, dtype=torch.float32))
        agent.policy.action_net.bias.zero_()
    got = read_out_policy(ppo_action_probabilities(agent), model.n_policy_inputs)
    np.testing.assert_allclose(got, pi, rtol=1e-5, atol=1e-6)


def test_ppo_curve_is_a_function_of_the_seed_and_its_value_is_exact():
    _sb3_or_skip()
    from saem_repro.deep_rl import train_curve

    model = hallway()
    params = {"n_steps": 128, "batch_size": 64, "n_epochs": 1}
    a, b, c = (train_curve(model, "ppo", params, s, [128, 256], eval_episodes=10) for s in (0, 0, 1))
    cols = ["checkpoint", "steps", "value", "greedy_value"]
    pd.testing.assert_frame_equal(a[cols], b[cols])
    assert not a["value"].equals(c["value"])
    assert list(a["steps"]) == [128, 256] and (a["estimate"] == "exact").all()
    assert (a["interval"] == 0).all() and a["wall_s"].is_monotonic_increasing


def test_unknown_hyper_parameter_is_refused_naming_it():
    _sb3_or_skip()
    from saem_repro.deep_rl import train_curve
    from saem_repro.errors import ArgumentError

    with pytest.raises(ArgumentError, match="'n_step'"):
        train_curve(hallway(), "ppo", {"n_step": 64}, 0, [64])


# -- the workflow at test size (full tier) ------------------------------------------------------
@pytest.mark.slow
def test_deep_target_at_test_size(tmp_path):
    """``snakemake --cores 1 deep`` on config/test/deep_quick.yaml: the table has every
    (algo, checkpoint) with both seeds; PPO's value is the exact evaluator's on the policy
    read out of the trained agent (re-trained here: the runs are a function of the seed);
    RecurrentPPO's simulated interval is positive and small against the value range."""
    _sb3_or_skip()
    import yaml
    from workflow_helpers import copy_workflow, snakemake

    from saem_repro.deep_rl import train_curve

    work = copy_workflow(tmp_path / "wf")
    quick = "config/test/deep_quick.yaml"
    out = snakemake(work, "--cores", "1", "deep", "--configfile", quick, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    cfg = yaml.safe_load((work / quick).read_text())["deep"]
    table = pd.read_csv(work / "results/deep-quick/deep.csv")
    runs = pd.read_csv(work / "results/deep-quick/deep/runs/hallway/ppo/default.csv")
    assert (work / "results/deep-quick/deep.md").read_text().count("| PPO") == 2
    for run in cfg["runs"]:
        got = table[table["algo"] == run["algo"]]
        assert list(got["checkpoint"]) == run["checkpoints"] and (got["seeds"] == cfg["seeds"]).all()
        assert (got["steps"] >= got["checkpoint"]).all() and (got["s_per_step"] > 0).all()
    ppo_run = next(r for r in cfg["runs"] if r["algo"] == "ppo")
    again = train_curve(
        hallway(), "ppo", ppo_run["params"], 1, ppo_run["checkpoints"], train_horizon=cfg["train_horizon"]
    )
    mine = runs[runs["seed"] == 1].reset_index(drop=True)
    np.testing.assert_array_equal(mine["value"], again["value"])
    assert json.loads(runs["params"].iloc[0]) == ppo_run["params"]
    rppo = table[table["algo"] == "recurrent_ppo"]
    assert (rppo["estimate"] == "simulated").all() and (
        (rppo["sim_interval"] > 0) & (rppo["sim_interval"] < 0.1)
    ).all()


# -- the figures ---------------------------------------------------------------------------------
def test_fsc_and_beyond_figures_draw_the_anchors_only_when_given():
    from saem_repro.analysis.beyond import plot_learners
    from saem_repro.analysis.fsc_experiment import plot_fsc

    runs = pd.DataFrame(
        [
            dict(
                env="hallway",
                init="u",
                m=10,
                iterations=3,
                n_nodes=n,
                iteration=i,
                env_steps=1e4 * (i + 1),
                value=0.1 * i,
            )
            for n in (1, 2)
            for i in range(3)
        ]  # fmt: skip
    )
    grad = pd.DataFrame({"env": ["hallway"], "n_nodes": [2], "value": [0.8]})
    table = summarise_deep(pd.concat([_runs(), _runs().assign(algo="recurrent_ppo", env="other")]))
    plain = plot_fsc(runs, grad, "hallway").axes[0]
    with_deep = plot_fsc(runs, grad, "hallway", deep=table).axes[0]
    assert len(with_deep.lines) == len(plain.lines) + 1  # one (algo, setting) of hallway
    labels = [ln.get_label() for ln in with_deep.lines]
    assert "PPO (default)" in labels and "RecurrentPPO (default)" not in labels
    ppo = with_deep.lines[labels.index("PPO (default)")]
    np.testing.assert_array_equal(ppo.get_xdata(), [1024, 3072])
    np.testing.assert_allclose(ppo.get_ydata(), table[table.env == "hallway"]["mean"])
    curves = pd.DataFrame(
        [
            dict(env="hallway", algo="saem", seed=s, env_steps=x, value=0.1 + s * 0.01)
            for s in (0, 1)
            for x in (1000, 1e5)
        ]
    )
    base = plot_learners(curves, {}, 100_000).axes[0]
    more = plot_learners(curves, {}, 100_000, table).axes[0]
    assert len(more.lines) == len(base.lines) + 1


# -- the configuration ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda d: d["runs"][0].setdefault("params", {}).update(n_step=64), "deep.runs.0.params"),
        (lambda d: d["runs"][0].update(algo="dqn"), "deep.runs.0.algo"),
        (lambda d: d.update(seeds=0), "deep.seeds"),
        (lambda d: d["runs"][1].update(checkpoints=[]), "deep.runs.1.checkpoints"),
    ],
    ids=["unknown-param", "unknown-algo", "no-seeds", "no-checkpoints"],
)
def test_bad_deep_section_is_refused_naming_the_key(edit, needle):
    import copy

    import yaml

    from saem_repro.errors import ConfigError
    from saem_repro.workflow_config import check_schema

    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    schema = root / "workflow/schemas/config.schema.yaml"
    config = yaml.safe_load((root / "config/config.yaml").read_text())
    check_schema(config, schema)  # the shipped section is valid
    check_schema({**config, **yaml.safe_load((root / "config/test/deep_quick.yaml").read_text())}, schema)
    bad = copy.deepcopy(config)
    edit(bad["deep"])
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.")):
        check_schema(bad, schema)
