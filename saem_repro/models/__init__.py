"""Models: the tabular model type, the chain MDP, the Hallway and Tiger POMDPs, ``.pomdp`` files."""

from __future__ import annotations

from pathlib import Path

from saem_repro.errors import ArgumentError, ModelError
from saem_repro.models.chain import chain
from saem_repro.models.hallway import hallway
from saem_repro.models.tabular import TabularModel
from saem_repro.models.tiger import tiger

__all__ = ["TabularModel", "ModelError", "chain", "hallway", "tiger", "load_env", "ENV_NAMES"]

#: Built-in environments selectable by name (``--env``); anything else is a file path.
ENV_NAMES = ("chain", "hallway", "tiger")


def load_env(env: str | Path) -> TabularModel:
    """A built-in environment by name, or a model read from a Cassandra ``.pomdp`` file."""
    if str(env) == "chain":
        return chain()
    if str(env) == "hallway":
        return hallway()
    if str(env) == "tiger":
        return tiger()
    path = Path(env)
    if path.suffix != ".pomdp":
        raise ArgumentError(
            f"unknown env {str(env)!r}: expected one of {', '.join(ENV_NAMES)} or a .pomdp file"
        )
    from saem_repro.models.pomdp_format import read_pomdp

    return read_pomdp(path)
