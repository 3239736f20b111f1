"""The ``saem-repro solve`` outputs: ``solve.csv``, ``alpha.csv`` and their writer."""

from __future__ import annotations

import numpy as np
import pandas as pd

from saem_repro.errors import ArgumentError
from saem_repro.models.tabular import TabularModel
from saem_repro.planners.perseus.driver import PerseusResult
from saem_repro.planners.perseus.simulate import _simulate_returns, _summary, default_horizon
from saem_repro.planners.perseus.sparse import CONVENTIONS

#: Columns of ``solve.csv`` (one row per start convention, the project's ``o0`` first).
SOLVE_COLUMNS = (
    "convention",
    "lower_bound",
    "upper_bound",
    "simulated_mean",
    "simulated_ci95",
    "seconds",
    "n_alpha",
    "n_beliefs",
    "stages",
    "episodes",
    "horizon",
    "truncation_bound",
    "seed",
)


def solve_table(
    model: TabularModel,
    result: PerseusResult,
    n_episodes: int = 10_000,
    seed: int = 0,
    seconds: float | None = None,
) -> pd.DataFrame:
    """``solve.csv``: bounds at the start and the greedy policy simulated, per convention.

    ``seconds`` bounds the simulation (shared equally by the conventions): a row then
    simulates the first ``episodes <= n_episodes`` episodes that fit, at least 30, and
    its ``simulated_ci95`` is the half-width those episodes achieve. Without it (or when it
    is not binding) every row simulates ``n_episodes``.
    """
    import time

    rows = []
    H = default_horizon(model)
    t0 = time.perf_counter()
    for i, conv in enumerate(CONVENTIONS):
        deadline = None if seconds is None else t0 + seconds * (i + 1) / len(CONVENTIONS)
        ret, _ = _simulate_returns(model, result.alphas, result.actions, n_episodes, seed, conv, H, deadline)
        mean, ci, trunc = _summary(model, ret, H)
        rows.append(
            {
                "convention": conv,
                "lower_bound": result.lower_bound[conv],
                "upper_bound": result.upper_bound[conv],
                "simulated_mean": mean,
                "simulated_ci95": ci,
                "seconds": result.seconds,
                "n_alpha": int(result.alphas.shape[0]),
                "n_beliefs": result.n_beliefs,
                "stages": result.stages,
                "episodes": int(ret.size),
                "horizon": H,
                "truncation_bound": trunc,
                "seed": int(seed),
            }
        )
    return pd.DataFrame(rows, columns=list(SOLVE_COLUMNS))


def alpha_table(model: TabularModel, result: PerseusResult) -> pd.DataFrame:
    """``alpha.csv``: one row per vector, its action (index and name), one column per state."""
    frame = pd.DataFrame(result.alphas, columns=[f"s:{name}" for name in model.state_names])
    frame.insert(0, "action_name", [model.action_names[a] for a in result.actions])
    frame.insert(0, "action", result.actions.astype(np.int64))
    return frame


def write_solution(out_dir, tables: dict) -> None:
    """Write each ``name -> DataFrame`` as ``out_dir/name`` atomically (after all are built)."""
    from pathlib import Path

    from saem_repro.io import write_csv

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ArgumentError(f"--out {str(out_dir)!r}: exists and is not a directory")
    for name, frame in tables.items():
        write_csv(frame, out / name)
