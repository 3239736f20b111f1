"""SAEM for finite-state controllers: kernel vs definition, sampling law, N = 1 == memoryless."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from conftest import random_model

from saem_repro.evaluation.fsc import FscEvaluator
from saem_repro.learners.saem import run_saem
from saem_repro.learners.saem_fsc import initial_controller, parse_init, run_saem_fsc
from saem_repro.models import hallway as make_hallway
from saem_repro.planners.fsc_gradient import controller_from_logits
from saem_repro.policies.fsc import ControllerError, FiniteStateController
from saem_repro.sampling.fsc_sampler import FscSampler
from saem_repro.sampling.sampler import SaemSampler

HALLWAY = make_hallway()
VARIANTS = [("infinite", {"delta": 0.97}), ("finite", {"horizon": 12}), ("terminal", {})]


def _reference_statistic(trajs, N, O, A, variant, ratio, horizon):
    """Eq. 38 by its definition: prefix counts ``c_it`` of each law times ``w_it``."""
    s_pi, s_eta, s_iota = np.zeros((N, O, A)), np.zeros((N, O, N)), np.zeros((O, N))
    for tr in trajs:
        T = tr.actions.size - 1
        if variant == "terminal":
            weights = [(T, tr.rewards[T])]
            scale = 1.0
        else:
            b = [ratio**t for t in range(T + 1)] if variant == "infinite" else [1.0] * (T + 1)
            weights = [(t, b[t] * tr.rewards[t]) for t in range(T + 1)]
            scale = 1.0 / (T + 1)
        for t, w in weights:
            for s in range(t + 1):
                s_pi[tr.nodes[s], tr.inputs[s], tr.actions[s]] += scale * w
                if s >= 1:
                    s_eta[tr.nodes[s - 1], tr.inputs[s], tr.nodes[s]] += scale * w
            s_iota[tr.inputs[0], tr.nodes[0]] += scale * w
    m = len(trajs)
    return s_pi / m, s_eta / m, s_iota / m


@pytest.mark.parametrize(
    "env,variant,kw",
    # Hallway's terminal weight r_T is almost always 0 for a random controller: omitted.
    [("random", v, kw) for v, kw in VARIANTS] + [("hallway", v, kw) for v, kw in VARIANTS[:2]],
)
def test_statistic_equals_definition_on_the_same_trajectories(env, variant, kw):
    model = HALLWAY if env == "hallway" else random_model(3, S=6, A=3, n_obs=4, r_range=(0.0, 1.0))
    if variant == "infinite" and env == "random":
        kw = {"delta": 0.95}
    sampler = FscSampler(model, variant=variant, **kw)
    fsc = FiniteStateController.dirichlet(np.random.default_rng(1), 3, model.n_policy_inputs, model.n_actions)
    m = 300 if env == "hallway" else 40  # Hallway's goal is rare under a random controller
    trajs = sampler.sample_fsc_trajectories(fsc, m, 7)
    got = sampler.fsc_statistic(fsc, m, 7)
    assert got.env_steps == sum(t.actions.size for t in trajs)
    want = _reference_statistic(trajs, 3, model.n_policy_inputs, model.n_actions, variant, sampler._ratio, 12)
    for g, w in zip((got.action, got.node, got.initial), want):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-15)
    assert got.action.sum() > 0


def test_sampled_trajectories_follow_the_controller_and_the_model():
    """Unbiased return estimate: with ``T ~ Geom(delta)``, ``E[sum_{t<=T} (gamma/delta)^t r_t]``
    equals the exact value ``V`` (``P(T >= t) = delta^t``); 5 standard errors, m = 20 000.
    Also the node transitions' empirical frequencies against ``eta`` (5 binomial SEs)."""
    rng = np.random.default_rng(5)
    theta = [rng.normal(0, 2, size=s) for s in ((3, 21, 5), (3, 21, 3), (21, 3))]
    fsc = controller_from_logits(theta)
    sampler = FscSampler(HALLWAY, delta=0.97)
    trajs = sampler.sample_fsc_trajectories(fsc, 20_000, 3)
    ratio = HALLWAY.discount / 0.97
    ret = np.array([np.sum(ratio ** np.arange(t.rewards.size) * t.rewards) for t in trajs])
    exact = FscEvaluator(HALLWAY, 3).value(fsc)
    assert abs(ret.mean() - exact) < 5 * ret.std(ddof=1) / np.sqrt(ret.size)
    counts = np.zeros((3, 21, 3))
    for t in trajs:
        np.add.at(counts, (t.nodes[:-1], t.inputs[1:], t.nodes[1:]), 1.0)
    rows = counts.sum(axis=2)
    busy = rows > 400
    p = fsc.node[busy]
    freq = counts[busy] / rows[busy][:, None]
    se = np.sqrt(p * (1 - p) / rows[busy][:, None]) + 1e-12
    assert busy.sum() >= 10 and np.all(np.abs(freq - p) < 5 * se + 1e-9)


@pytest.mark.parametrize("variant,kw", VARIANTS)
def test_one_node_statistic_is_the_memoryless_statistic_bit_for_bit(variant, kw):
    pol = np.random.default_rng(2).dirichlet(np.ones(5), size=21)
    a = SaemSampler(HALLWAY, variant=variant, **kw).statistic(pol, 300, 11)
    b = FscSampler(HALLWAY, variant=variant, **kw).fsc_statistic(
        FiniteStateController.from_memoryless(pol), 300, 11
    )
    assert a.S.tobytes() == b.action[0].tobytes() and a.env_steps == b.env_steps


@pytest.mark.parametrize("schedule,every", [("constant:1", 1), ("power:0.7", 5)])
def test_one_node_run_is_the_memoryless_run_bit_for_bit(schedule, every):
    a = run_saem(HALLWAY, 60, 12, 4, schedule=schedule, delta=0.99, eval_every=every)
    b = run_saem_fsc(HALLWAY, 1, 60, 12, 4, schedule=schedule, delta=0.99, eval_every=every)
    cols = list(a.table.columns.drop("wall_time_s"))
    assert a.table[cols].equals(b.table[cols])
    assert a.policy.tobytes() == b.controller.action[0].tobytes()
    assert a.q.tobytes() == b.q[0].tobytes()


def test_serial_and_threaded_kernels_are_bit_identical():
    fsc = FiniteStateController.dirichlet(np.random.default_rng(0), 4, 21, 5)
    sampler = FscSampler(HALLWAY, delta=0.99)
    before = numba.get_num_threads()
    try:
        outs = []
        for threads, parallel in ((1, False), (1, True), (min(2, numba.config.NUMBA_NUM_THREADS), True)):
            numba.set_num_threads(threads)
            s = sampler.fsc_statistic(fsc, 2000, 9, parallel=parallel)
            outs.append(s.action.tobytes() + s.node.tobytes() + s.initial.tobytes())
    finally:
        numba.set_num_threads(before)
    assert outs[0] == outs[1] == outs[2]


def test_multi_node_run_learns_and_is_reproducible():
    """20 iterations at m = 200 lift a 2-node controller well above the uniform policy's
    0.044, each law stays a distribution, and the run is a pure function of the seed."""
    kw = dict(schedule="constant:0.5", delta=0.99, init="dirichlet:1")
    a = run_saem_fsc(HALLWAY, 2, 200, 20, 1, **kw)
    b = run_saem_fsc(HALLWAY, 2, 200, 20, 1, **kw)
    assert a.table["value"].equals(b.table["value"])
    assert a.table["value"].iloc[-1] > 0.2
    assert a.table["value"].iloc[-1] == pytest.approx(FscEvaluator(HALLWAY, 2).value(a.controller), rel=1e-12)
    assert {"n_nodes", "init"} <= set(a.table.columns) and (a.table["n_nodes"] == 2).all()


def test_initialisations_and_bad_input():
    u = initial_controller(HALLWAY, 3, "uniform", 0)
    assert np.all(u.node == 1 / 3)
    d = initial_controller(HALLWAY, 3, "dirichlet:0.5", 0)
    assert np.all(d.action == 0.2) and not np.allclose(d.node, 1 / 3)
    assert np.array_equal(d.node, initial_controller(HALLWAY, 3, "dirichlet:0.5", 0).node)
    assert not np.array_equal(d.node, initial_controller(HALLWAY, 3, "dirichlet:0.5", 1).node)
    assert not np.allclose(initial_controller(HALLWAY, 3, "dirichlet-all:1", 0).action, 0.2)
    for bad in ("dirichlet:0", "dirichlet:x", "uniform:2", "split:-1", "splitting"):
        with pytest.raises(ValueError, match="init"):
            parse_init(bad)
    with pytest.raises(ControllerError, match="n_nodes"):
        run_saem_fsc(HALLWAY, 0, 10, 1, 0)
    with pytest.raises(ValueError, match="finite"):
        run_saem_fsc(HALLWAY, 2, 10, 1, 0, variant="finite", horizon=5)
    with pytest.raises(ControllerError, match="inputs"):
        FscSampler(HALLWAY).fsc_statistic(FiniteStateController.uniform(2, 5, 5), 10, 0)


def test_cli_nodes_one_equals_the_memoryless_cli_run_and_bad_arguments_exit_2(tmp_path, capsys):
    import pandas as pd

    from saem_repro.cli import main

    base = ["run", "--env", "hallway", "--m", "40", "--iterations", "6", "--seed", "2", "--no-progress"]
    assert main(base + ["--out", str(tmp_path / "a.csv")]) == 0
    assert main(base + ["--nodes", "1", "--out", str(tmp_path / "b.csv")]) == 0
    a, b = pd.read_csv(tmp_path / "a.csv"), pd.read_csv(tmp_path / "b.csv")
    assert a["value"].tolist() == b["value"].tolist() and a["env_steps"].tolist() == b["env_steps"].tolist()
    out = tmp_path / "c.csv"
    args = [
        "--nodes",
        "3",
        "--init",
        "dirichlet:0.5",
        "--out",
        str(out),
        "--policy-out",
        str(tmp_path / "p.csv"),
    ]
    assert main(base + args) == 0
    c = pd.read_csv(out)
    assert (c["n_nodes"] == 3).all() and (c["init"] == "dirichlet:0.5").all()
    laws = pd.read_csv(tmp_path / "p.csv").groupby(["law", "node", "input"])["probability"].sum()
    np.testing.assert_allclose(laws.to_numpy(), 1.0, atol=1e-12)
    capsys.readouterr()
    for bad, msg in (
        (["--nodes", "0"], "--nodes"),
        (["--nodes", "2", "--init", "dirichlet:-1"], "--init"),
        (["--init", "uniform"], "--init needs --nodes"),
    ):
        target = tmp_path / "bad.csv"
        assert main(base + bad + ["--out", str(target)]) == 2
        err = capsys.readouterr().err.strip()
        assert msg in err and "\n" not in err
        assert not target.exists()


def test_node_splitting_keeps_the_value_and_the_statistic_scale():
    from saem_repro.learners.saem_fsc import split_nodes, split_schedule

    rng = np.random.default_rng(4)
    f = FiniteStateController.dirichlet(rng, 3, 21, 5)
    q = (f.action * 2.0, f.node * 3.0, f.initial * 4.0)
    g, q2 = split_nodes(f, q, 5, rng, 1.0)
    assert g.n_nodes == 5
    assert FscEvaluator(HALLWAY, 5).value(g) == pytest.approx(FscEvaluator(HALLWAY, 3).value(f), rel=1e-12)
    for a, b in zip(q, q2):
        assert b.sum() == pytest.approx(a.sum(), rel=1e-12)
    assert not np.allclose(g.node[:, :, 0], g.node[:, :, 3])  # the copies are reached differently
    assert split_schedule(16, 200) == {40: 2, 80: 4, 120: 8, 160: 16}
    assert split_schedule(5, 100) == {25: 2, 50: 4, 75: 5}
    r = run_saem_fsc(HALLWAY, 4, 60, 9, 0, schedule="constant:0.7", delta=0.99, init="split:1")
    assert r.table["active_nodes"].tolist() == [1, 1, 1, 2, 2, 2, 4, 4, 4, 4]
    assert r.controller.n_nodes == 4
    # Until the first split the run is the memoryless run.
    a = run_saem(HALLWAY, 60, 2, 0, schedule="constant:0.7", delta=0.99)
    assert a.table["value"].tolist() == r.table["value"].iloc[:3].tolist()
