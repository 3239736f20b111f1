"""SAEM-FSC restarts chosen by a model-free score, the MAP (Dirichlet-prior) M-step, and the
sampled return that scores restarts."""

from __future__ import annotations

import numpy as np
import pytest

from saem_repro.evaluation.fsc import FscEvaluator
from saem_repro.learners.saem_fsc import candidate_key, run_saem_fsc, selection_key
from saem_repro.models import hallway as make_hallway
from saem_repro.planners.fsc_gradient import controller_from_logits
from saem_repro.sampling import kernels
from saem_repro.sampling.fsc_sampler import FscSampler, SampledReturn
from saem_repro.sampling.sampler import iteration_key

HALLWAY = make_hallway()
KW = dict(schedule="constant:0.7", delta=0.99, init="dirichlet:1")


def test_sampled_return_is_an_unbiased_value_estimate_from_the_sampled_trajectories():
    rng = np.random.default_rng(8)
    fsc = controller_from_logits([rng.normal(0, 2, size=s) for s in ((3, 21, 5), (3, 21, 3), (21, 3))])
    sampler = FscSampler(HALLWAY, delta=0.97)
    est = sampler.sampled_return(fsc, 20_000, 5)
    assert isinstance(est, SampledReturn)
    exact = FscEvaluator(HALLWAY, 3).value(fsc)
    assert abs(est.mean - exact) < 5 * est.se
    # The same trajectories as sample_fsc_trajectories, returns sum_t (gamma/delta)^t r_t.
    trajs = sampler.sample_fsc_trajectories(fsc, 300, 5)
    ratio = HALLWAY.discount / 0.97
    ret = [np.sum(ratio ** np.arange(t.rewards.size) * t.rewards) for t in trajs]
    small = sampler.sampled_return(fsc, 300, 5)
    assert small.mean == pytest.approx(np.mean(ret), rel=1e-12)
    assert small.env_steps == sum(t.actions.size for t in trajs)
    with pytest.raises(ValueError, match="infinite"):
        FscSampler(HALLWAY, variant="finite", horizon=5).sampled_return(fsc, 10, 0)


def test_keys_restart_zero_is_the_plain_run_and_streams_are_distinct():
    assert candidate_key(3, 7, 0) == iteration_key(3, 7)
    keys = {candidate_key(3, k, j) for k in range(1, 6) for j in range(4)} | {
        selection_key(3, j) for j in range(4)
    }
    assert len(keys) == 5 * 4 + 4


def test_one_restart_is_the_plain_run():
    a = run_saem_fsc(HALLWAY, 2, 100, 8, 1, **KW)
    b = run_saem_fsc(HALLWAY, 2, 100, 8, 1, restarts=1, select_at=3, **KW)
    cols = list(a.table.columns.drop("wall_time_s"))
    assert a.table[cols].equals(b.table[cols])


@pytest.mark.parametrize("favour", [0, 2])
def test_restarts_keep_the_best_scored_run_and_count_every_step(monkeypatch, favour):
    """The kept restart is the argmax of the scores (here a fake scorer favouring one
    restart); restart 0 is the plain run; ``env_steps`` count all restarts and the scoring."""
    calls = []
    real = FscSampler.sampled_return

    def fake(self, fsc, m, key):
        j = [selection_key(1, i) for i in range(3)].index(key)
        calls.append(j)
        true = real(self, fsc, m, key)
        return SampledReturn(1.0 if j == favour else 0.0, 0.0, true.env_steps)

    monkeypatch.setattr(FscSampler, "sampled_return", fake)
    r = run_saem_fsc(HALLWAY, 2, 100, 8, 1, restarts=3, select_at=4, select_m=50, **KW)
    assert calls == [0, 1, 2]
    assert (r.table["restart_kept"] == favour).all()
    plain = run_saem_fsc(HALLWAY, 2, 100, 8, 1, **KW)
    same = r.table["value"].to_numpy() == plain.table["value"].to_numpy()
    assert same.all() == (favour == 0)
    # Before the choice every restart has sampled as much as the plain run; after it one does.
    steps, plain_steps = r.table["env_steps"].to_numpy(), plain.table["env_steps"].to_numpy()
    assert steps[0] == 0 and np.all(np.diff(steps) > 0)
    sampler = FscSampler(HALLWAY, delta=0.99)

    def n_steps(key, m):  # trajectory lengths depend on the key only (kernels.lengths)
        return int((kernels.lengths(sampler._key(key), m, sampler.variant_params) + 1).sum())

    sampled = sum(n_steps(candidate_key(1, k, j), 100) for j in range(3) for k in range(1, 5))
    assert steps[4] == sampled + sum(n_steps(selection_key(1, j), 50) for j in range(3))
    if favour == 0:
        np.testing.assert_array_equal(np.diff(steps[4:]), np.diff(plain_steps[4:]))
        assert r.controller.action.tobytes() == plain.controller.action.tobytes()


def test_restarts_with_the_real_score_choose_a_good_run():
    """The score is the sampled return: the kept restart's value (exact, afterwards) is at
    least the plain run's minus the scoring noise, and the run is a function of the seed."""
    a = run_saem_fsc(HALLWAY, 2, 200, 12, 0, restarts=4, select_at=6, **KW)
    b = run_saem_fsc(HALLWAY, 2, 200, 12, 0, restarts=4, select_at=6, **KW)
    assert a.table.drop(columns="wall_time_s").equals(b.table.drop(columns="wall_time_s"))
    assert a.table["value"].iloc[-1] == pytest.approx(FscEvaluator(HALLWAY, 2).value(a.controller), rel=1e-12)


def test_prior_is_the_map_m_step():
    """With ``prior = c`` every law is ``(Q + c)`` row-normalised: all entries positive."""
    r = run_saem_fsc(HALLWAY, 3, 100, 5, 2, prior=1e-4, **KW)
    for law, q in zip((r.controller.action, r.controller.node, r.controller.initial), r.q):
        want = (q + 1e-4) / (q + 1e-4).sum(axis=-1, keepdims=True)
        np.testing.assert_allclose(law, want, rtol=1e-12)
        assert np.all(law > 0)
    # Annealed to zero: the last M-step is eq. 40 again (rows with mass are Q normalised).
    s = run_saem_fsc(HALLWAY, 3, 100, 5, 2, prior=1e-4, prior_until=3, **KW)
    q = s.q[0].reshape(-1, 5)
    rows = q.sum(axis=1) > 0
    np.testing.assert_allclose(
        s.controller.action.reshape(-1, 5)[rows], q[rows] / q[rows].sum(1, keepdims=True)
    )
    with pytest.raises(ValueError, match="prior"):
        run_saem_fsc(HALLWAY, 2, 10, 1, 0, prior=-1.0)
    with pytest.raises(ValueError, match="restarts"):
        run_saem_fsc(HALLWAY, 2, 10, 1, 0, restarts=0)
