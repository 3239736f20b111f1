"""Models: the tabular model type, the chain MDP, the Hallway and Tiger POMDPs, ``.pomdp``
files, and the registry of built-in experiments (:mod:`saem_repro.models.registry`)."""

from __future__ import annotations

from saem_repro.errors import ModelError
from saem_repro.models.chain import chain
from saem_repro.models.hallway import hallway
from saem_repro.models.registry import ENV_NAMES, EXPERIMENTS, load_env
from saem_repro.models.tabular import TabularModel
from saem_repro.models.tiger import tiger

__all__ = ["TabularModel", "ModelError", "chain", "hallway", "tiger", "load_env", "ENV_NAMES", "EXPERIMENTS"]
