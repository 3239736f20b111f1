"""The one learner interface and the registry of learners.

A learner improves a policy from sampled trajectories of a model. Every learner is an
object with a ``name``, a one-line ``description``, the names of the keyword ``options``
it accepts, and

    run(model, *, m, iterations, seed, progress=None, **options) -> LearningResult

where ``m`` is the number of trajectories per iteration, ``iterations`` the number of
iterations after the initial policy, ``seed`` a non-negative integer of which the result
is a pure function, and ``progress`` an optional callable called with ``k`` after
iteration ``k``. The result's ``table`` has one row per evaluated iterate with at least the
columns :data:`TABLE_COLUMNS` (``value`` is the exact value of the iterate in the model's
original reward units, ``env_steps`` and ``wall_time_s`` are cumulative), followed by any
run parameters the learner records; ``policy`` is the final policy.

Adding a learner takes one module and one line: the module defines an object satisfying
:class:`Learner` (usually a :class:`FunctionLearner` around its run function), and
:data:`_BUILTIN` maps its name to ``"module:attribute"``, imported only when that learner
is asked for. :func:`register_learner` adds one at run time (e.g. from a notebook).
``saem-repro run --algo NAME`` selects a learner by name; ``saem`` is the default.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
import pandas as pd

from saem_repro.errors import ArgumentError
from saem_repro.models.tabular import TabularModel

__all__ = [
    "TABLE_COLUMNS",
    "DEFAULT_LEARNER",
    "LearningResult",
    "Learner",
    "FunctionLearner",
    "available_learners",
    "get_learner",
    "register_learner",
    "final_value",
]

#: Columns every learner's table has, in this order after the run parameters.
TABLE_COLUMNS = ("iteration", "env_steps", "value", "wall_time_s")

#: The learner ``saem-repro run`` uses without ``--algo``.
DEFAULT_LEARNER = "saem"


@dataclass
class LearningResult:
    """The outcome of a learner's ``run``.

    Attributes
    ----------
    table : pandas.DataFrame, one row per evaluated iterate
        At least the columns :data:`TABLE_COLUMNS`; ``iteration`` 0 is the initial policy.
    policy : numpy.ndarray, shape (model.n_policy_inputs, model.n_actions), or object
        The final policy: a tabular table for memoryless learners, a controller object
        for learners of finite-state controllers.
    """

    table: pd.DataFrame
    policy: Any

    def check(self) -> LearningResult:
        """Raise ``AssertionError`` unless the table has the interface's columns; returns self."""
        missing = [c for c in TABLE_COLUMNS if c not in self.table.columns]
        if missing:
            raise AssertionError(f"learner table lacks the columns {missing}")
        return self


@runtime_checkable
class Learner(Protocol):
    """What the command line and the workflow need from a learner (module docstring)."""

    name: str
    description: str
    options: tuple[str, ...]

    def run(
        self,
        model: TabularModel,
        *,
        m: int,
        iterations: int,
        seed: int,
        progress: Callable[[int], None] | None = None,
        **options: Any,
    ) -> LearningResult: ...


@dataclass(frozen=True)
class FunctionLearner:
    """A :class:`Learner` around a function ``fn(model, *, m, iterations, seed, progress, **options)``.

    Attributes
    ----------
    name : str
    description : str
    fn : callable
        Returns a :class:`LearningResult` (or a subclass).
    options : tuple of str
        Keyword options ``fn`` accepts besides the interface's; any other is refused with
        an :class:`~saem_repro.errors.ArgumentError` naming the learner.
    """

    name: str
    description: str
    fn: Callable[..., LearningResult]
    options: tuple[str, ...] = field(default=())

    def run(self, model: TabularModel, **kwargs: Any) -> LearningResult:
        """:meth:`Learner.run`: ``fn(model, **kwargs)`` after refusing unknown options."""
        unknown = sorted(set(kwargs) - set(_INTERFACE) - set(self.options))
        if unknown:
            accepted = ", ".join(self.options) or "none"
            raise ArgumentError(
                f"{unknown[0]}: not an option of learner {self.name!r} (accepted: {accepted})"
            )
        return self.fn(model, **kwargs)


#: Keyword arguments of :meth:`Learner.run` that every learner takes.
_INTERFACE = ("m", "iterations", "seed", "progress")


#: Built-in learners: name -> "module:attribute", imported on first use.
_BUILTIN: dict[str, str] = {
    "saem": "saem_repro.learners.saem:LEARNER",
    "saem-fsc": "saem_repro.learners.saem_fsc:LEARNER",
    "mc_egreedy": "saem_repro.learners.baselines.runner:MC_EGREEDY",
    "mc_softmax": "saem_repro.learners.baselines.runner:MC_SOFTMAX",
    "qlearning": "saem_repro.learners.baselines.runner:QLEARNING",
    "sarsa_lambda": "saem_repro.learners.baselines.runner:SARSA_LAMBDA",
    "reinforce": "saem_repro.learners.baselines.runner:REINFORCE_LEARNER",
}
_LOADED: dict[str, Learner] = {}


def register_learner(learner: Learner) -> Learner:
    """Make ``learner`` selectable by its name (replacing a learner of the same name).

    Parameters
    ----------
    learner : Learner

    Returns
    -------
    Learner
        ``learner`` itself, so the call can decorate a module-level assignment.
    """
    if not isinstance(learner, Learner):
        raise TypeError(f"learner: {learner!r} lacks name, description, options or run")
    _LOADED[learner.name] = learner
    return learner


def available_learners() -> tuple[str, ...]:
    """Names of every selectable learner, built-in ones first."""
    return tuple(dict.fromkeys([*_BUILTIN, *_LOADED]))


def get_learner(name: str) -> Learner:
    """The learner called ``name``.

    Raises
    ------
    ArgumentError
        ``"unknown learner ...: expected one of ..."``.
    """
    if name not in _LOADED:
        if name not in _BUILTIN:
            raise ArgumentError(
                f"unknown learner {name!r}: expected one of {', '.join(available_learners())}"
            )
        module, attr = _BUILTIN[name].split(":")
        _LOADED[name] = getattr(importlib.import_module(module), attr)
    return _LOADED[name]


def final_value(result: LearningResult) -> float:
    """The ``value`` of the last row of a result's table, as a float."""
    return float(np.asarray(result.table["value"])[-1])
