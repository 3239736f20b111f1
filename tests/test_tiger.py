"""The Tiger POMDP built by :mod:`saem_repro.models.tiger`: structure, the reference file,
the ``.pomdp`` round trip and the built-in env name."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_file

from saem_repro.evaluation.exact import MemorylessEvaluator
from saem_repro.models import ENV_NAMES, load_env
from saem_repro.models.pomdp_format import format_pomdp, parse_pomdp, read_pomdp
from saem_repro.models.tiger import LISTEN, OPEN_LEFT, OPEN_RIGHT, tiger


def _assert_same_model(a, b, atol=0.0):
    """Same arrays (within ``atol``: ``1 - 0.85`` is one ulp away from the file's ``0.15``)."""
    for name in ("P", "R", "O", "start"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=atol, err_msg=name)
    assert a.discount == b.discount
    assert a.state_names == b.state_names
    assert a.action_names == b.action_names
    assert a.observation_names == b.observation_names


def test_structure():
    m = tiger()
    assert (m.n_states, m.n_actions, m.n_observations, m.discount) == (2, 3, 2, 0.95)
    np.testing.assert_array_equal(m.P[LISTEN], np.eye(2))
    np.testing.assert_array_equal(m.P[OPEN_LEFT], np.full((2, 2), 0.5))
    # Expected immediate rewards r[s, a]: listen -1, the tiger's door -100, the other +10.
    np.testing.assert_array_equal(m.r, [[-1.0, -100.0, 10.0], [-1.0, 10.0, -100.0]])
    np.testing.assert_allclose(m.O[LISTEN], [[0.85, 0.15], [0.15, 0.85]], rtol=0, atol=1e-16)
    np.testing.assert_array_equal(m.O[OPEN_RIGHT], np.full((2, 2), 0.5))
    # The project's first observation averages O over actions: (0.85 + 0.5 + 0.5) / 3.
    np.testing.assert_allclose(m.initial_observation[0], [1.85 / 3, 1.15 / 3], rtol=0, atol=1e-15)
    assert tiger(0.9, listen_accuracy=0.7).O[LISTEN, 1, 1] == 0.7


def test_values_of_simple_memoryless_policies():
    """Always listening is worth -1/(1-gamma) = -20; opening left blindly pays
    (10 - 100)/2 per step, -45/(1-gamma) = -900."""
    m = tiger()
    ev = MemorylessEvaluator(m)
    listen = np.zeros((2, 3))
    listen[:, LISTEN] = 1.0
    blind = np.zeros((2, 3))
    blind[:, OPEN_LEFT] = 1.0
    assert ev.value(listen) == pytest.approx(-20.0, rel=1e-12)
    assert ev.value(blind) == pytest.approx(-900.0, rel=1e-12)


def test_matches_reference_file():
    _assert_same_model(tiger(), read_pomdp(shared_file("Tiger.pomdp")), atol=1e-16)


def test_pomdp_format_round_trip():
    m = tiger()
    _assert_same_model(m, parse_pomdp(format_pomdp(m), filename="tiger.pomdp"))


def test_builtin_env_name():
    assert "tiger" in ENV_NAMES
    _assert_same_model(load_env("tiger"), tiger())


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_bad_listen_accuracy(bad):
    with pytest.raises(ValueError, match="listen_accuracy"):
        tiger(listen_accuracy=bad)
