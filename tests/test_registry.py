"""The experiment registry and the learner interface."""

import numpy as np
import pandas as pd
import pytest

from saem_repro.errors import ArgumentError
from saem_repro.learners.base import TABLE_COLUMNS, available_learners, get_learner
from saem_repro.learners.saem import run_saem
from saem_repro.models import chain, hallway, load_env, tiger
from saem_repro.models.registry import EXPERIMENTS, default_delta, discount, experiment, resolve_delta


@pytest.mark.parametrize("name, build", [("chain", chain), ("hallway", hallway), ("tiger", tiger)])
def test_registry_builds_the_named_model_and_reads_its_discount(name, build):
    model = load_env(name)
    assert model.name == build().name and np.array_equal(model.P, build().P)
    assert discount(name) == build().discount == EXPERIMENTS[name].discount
    delta = EXPERIMENTS[name].resolved_delta()
    assert model.discount <= delta < 1.0


def test_paper_settings():
    assert EXPERIMENTS["chain"].resolved_delta() == 0.99 and EXPERIMENTS["chain"].iterations == 1000
    assert EXPERIMENTS["hallway"].resolved_delta() == 0.99 and EXPERIMENTS["hallway"].iterations == 200


@pytest.mark.parametrize("gamma", [0.0, 0.5, 0.95, 0.98, 0.99, 0.999, 0.999999, 1 - 2**-40])
def test_default_delta_is_valid_for_every_discount_below_one(gamma):
    delta = default_delta(gamma)
    assert gamma <= delta < 1.0 and (gamma < delta or gamma == 0.99)
    if gamma <= 0.99:
        assert delta == 0.99  # the paper's setting, unchanged wherever it is valid


def test_resolve_delta_is_the_one_rule_for_the_default():
    """A number stays; 'gamma' is the discount; None is the experiment's own delta for a
    built-in name and default_delta of the discount otherwise (a file, a model given directly)."""
    assert resolve_delta("hallway", 0.995) == 0.995 and resolve_delta(None, 0.9, gamma=0.5) == 0.9
    assert resolve_delta("chain", "gamma") == discount("chain") == resolve_delta("chain")
    assert resolve_delta(None, "gamma", gamma=0.7) == 0.7
    for name, e in EXPERIMENTS.items():
        assert resolve_delta(name) == e.resolved_delta() == resolve_delta(name, e.delta)
    assert resolve_delta(None, gamma=0.999) == default_delta(0.999) == pytest.approx(0.9995)
    assert resolve_delta("g.pomdp", gamma=0.5) == 0.99  # a file name is not a built-in
    with pytest.raises(ArgumentError, match="unknown env"):
        resolve_delta(None)  # no discount to default from


def test_unknown_env_names_the_known_ones():
    with pytest.raises(ArgumentError, match="chain, hallway, tiger"):
        experiment("maze")
    with pytest.raises(ArgumentError, match="chain, hallway, tiger or a .pomdp file"):
        load_env("maze")


def test_workflow_config_check_reads_the_registry():
    from saem_repro.workflow_config import ConfigError, check_config, resolve_delta

    assert resolve_delta("chain", "gamma") == chain().discount
    config = {"seeds": [0], "envs": {"maze": {"delta": 0.99, "ms": [10]}}}
    with pytest.raises(ConfigError, match=r"'envs.maze': unknown env \(expected one of \['chain', 'hallway'"):
        check_config(config)
    config["envs"] = {"hallway": {"delta": 0.9, "ms": [10]}}
    with pytest.raises(ConfigError, match="gamma = 0.95 < delta"):
        check_config(config)


def test_saem_through_the_learner_interface_is_run_saem():
    learner = get_learner("saem")
    assert "saem" in available_learners() and learner.name == "saem"
    model = hallway()
    via = learner.run(model, m=30, iterations=3, seed=4, delta=0.99)
    direct = run_saem(model, 30, 3, 4, delta=0.99)
    assert set(TABLE_COLUMNS) <= set(via.table.columns)
    pd.testing.assert_frame_equal(
        via.table.drop(columns="wall_time_s"), direct.table.drop(columns="wall_time_s")
    )
    np.testing.assert_array_equal(via.policy, direct.policy)


def test_learner_refuses_unknown_options_and_names():
    with pytest.raises(ArgumentError, match="eps: not an option of learner 'saem'"):
        get_learner("saem").run(chain(), m=2, iterations=1, seed=0, eps=0.1)
    with pytest.raises(ArgumentError, match="unknown learner 'magic': expected one of saem"):
        get_learner("magic")
