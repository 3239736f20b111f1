"""One error hierarchy, one argument check, one policy check shared by every consumer."""

import numpy as np
import pytest

from saem_repro import errors
from saem_repro.analysis.theorem1 import mixture_likelihood_mc
from saem_repro.errors import ArgumentError, PolicyError, SaemReproError, check_int, check_real
from saem_repro.evaluation.exact import MemorylessEvaluator, expected_rewards
from saem_repro.evaluation.simulate import simulate_rewards
from saem_repro.models import chain, hallway
from saem_repro.models.tabular import MAX_ABS_REWARD, ModelError, TabularModel
from saem_repro.oracles.vectorized import VectorizedSampler
from saem_repro.sampling.sampler import SaemSampler


@pytest.mark.parametrize(
    "cls", [errors.ModelError, errors.PomdpFormatError, PolicyError, errors.ConfigError, ArgumentError]
)
def test_every_error_is_a_package_error_and_a_value_error(cls):
    assert issubclass(cls, SaemReproError) and issubclass(cls, ValueError)


@pytest.mark.parametrize(
    "value, kwargs, match",
    [
        (0, {"low": 1}, r"^m: expected a positive integer, got 0$"),
        (True, {"low": 1}, r"^m: expected a positive integer, got True$"),
        (2.0, {"low": 0}, r"^m: expected a non-negative integer, got 2.0$"),
        ("7", {}, r"^m: expected an integer, got '7'$"),
        (11, {"low": 0, "high": 10}, r"^m: expected an integer in \[0, 10\], got 11$"),
        (10**30, {"low": 1, "high": 10**9}, r"^m: .* got 100\.\.\. \(31 digits\)$"),
    ],
)
def test_check_int_refuses(value, kwargs, match):
    with pytest.raises(ArgumentError, match=match):
        check_int("m", value, **kwargs)


def test_check_int_and_real_accept_numpy_scalars_and_bounds():
    assert check_int("m", np.int64(5), low=1, high=5) == 5 and type(check_int("m", np.int64(5))) is int
    assert check_real("d", np.float32(0.5), low=0.0, high=1.0, high_open=True) == 0.5
    assert check_real("d", 0.0, low=0.0) == 0.0


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), True, "0.5", 1.0, 0.0])
def test_check_real_refuses(value):
    with pytest.raises(ArgumentError, match=r"^delta: expected a finite number in \(0, 1\), got "):
        check_real("delta", value, low=0.0, high=1.0, low_open=True, high_open=True)


def _bad_row(model):
    pi = model.uniform_policy()
    pi[2] = 0.7 / model.n_actions * 2  # the row sums to 1.4
    return pi


@pytest.mark.parametrize("make_model", [chain, hallway], ids=["mdp", "pomdp"])
def test_one_policy_check_for_every_consumer(make_model):
    """The sampler, the oracle, the evaluators, the simulator and Theorem 1 refuse the same
    table with the same message."""
    model = make_model()
    pi = _bad_row(model)
    kind = "observation" if model.is_pomdp else "state"
    calls = [
        lambda: SaemSampler(model, delta=0.995).statistic(pi, 4, 1),
        lambda: SaemSampler(model, delta=0.995).sample_trajectories(pi, 4, 1),
        lambda: VectorizedSampler(model, delta=0.995).contributions(pi, 4, 0),
        lambda: MemorylessEvaluator(model).value(pi),
        lambda: expected_rewards(model, pi, 3),
        lambda: simulate_rewards(model, pi, 4, 3, np.random.default_rng(0)),
        lambda: mixture_likelihood_mc(model, pi, 0.995, 4, seed=0),
    ]
    messages = set()
    for call in calls:
        with pytest.raises(PolicyError) as info:
            call()
        messages.add(str(info.value))
    assert messages == {f"policy row {kind}=2 sums to 1.4, not 1 (tolerance 1e-08)"}


def test_absurd_rewards_are_refused_at_construction():
    model = chain()
    R = np.array(model.R)
    R[0, 0, 1] = -1e308
    with pytest.raises(ModelError, match=r"^R\[0, 0, 1\] = -1e\+308: magnitude above 1e\+100$"):
        TabularModel(P=model.P, R=R, start=model.start, discount=model.discount)
    R[0, 0, 1] = -MAX_ABS_REWARD  # the bound itself is accepted
    TabularModel(P=model.P, R=R, start=model.start, discount=model.discount)


def test_abbreviate_int_keeps_short_integers_and_shortens_long_ones():
    assert errors.abbreviate_int(12345) == "12345"
    assert errors.abbreviate_int(10**19) == str(10**19)  # 20 digits: written out
    assert errors.abbreviate_int(10**30) == "100... (31 digits)"
