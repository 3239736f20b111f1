"""Build ``tests/data/reference_runs.csv``, the small runs table behind the figure tests.

Usage (from the repository root)::

    # from a real runs table written by the workflow (csv or parquet), e.g. the quick config
    python tests/make_reference_data.py --runs results/runs.parquet

then regenerate the baselines (see the docstring of ``tests/test_figures.py``).

The file keeps only the columns plotting reads plus the parameter columns, for the
``chain`` and ``hallway`` environments and iterations ``0..--max-iteration``; floats are
written with 10 significant digits so the committed file is stable and small. Before
writing, the table is checked against the runs-table contract (:func:`check_runs`) and
aggregated with :func:`saem_repro.analysis.aggregate.learning_curves` so a table the figures cannot
use is rejected here rather than in the tests.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from saem_repro.analysis.aggregate import learning_curves
from saem_repro.io import atomic_path
from saem_repro.models import chain
from saem_repro.models.hallway import hallway
from saem_repro.planners.mdp import optimal_mdp

MODELS = {"chain": chain, "hallway": hallway}

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "data" / "reference_runs.csv"

KEY = ["env", "m", "seed", "iteration"]
COLUMNS = KEY + ["value", "env_steps", "wall_time_s", "schedule", "delta", "gamma", "variant"]
ENVS = ("chain", "hallway")


# -- exact values (used by the tests) ---------------------------------------------------------


def chain_optimal_value() -> tuple[float, tuple[int, ...]]:
    """``V*(1)`` of the chain (original units) and the optimal action in each state."""
    model = chain()
    V, pi = optimal_mdp(model)
    return float(model.start @ V), tuple(int(a) for a in pi.argmax(axis=1))


# -- contract check ---------------------------------------------------------------------------


def check_runs(runs: pd.DataFrame) -> None:
    """Raise ValueError when ``runs`` breaks the runs-table contract the figures rely on."""
    missing = [c for c in COLUMNS if c not in runs.columns]
    if missing:
        raise ValueError(f"runs: missing column(s) {', '.join(missing)}")
    if runs.duplicated(KEY).any():
        row = runs.loc[runs.duplicated(KEY), KEY].iloc[0].to_dict()
        raise ValueError(f"runs: duplicate row {row}")
    if not np.isfinite(runs["value"].to_numpy(dtype=float)).all():
        raise ValueError("runs: column 'value' has non-finite entries")
    for (env, m, seed), run in runs.groupby(["env", "m", "seed"]):
        its = np.sort(run["iteration"].to_numpy())
        if its[0] != 0 or not np.array_equal(its, np.arange(len(its))):
            raise ValueError(
                f"runs: env={env!r}, m={m}, seed={seed}: iterations are not 0, 1, ..., {len(its) - 1}"
            )
        run = run.sort_values("iteration")
        for col in ("env_steps", "wall_time_s"):
            if (np.diff(run[col].to_numpy(dtype=float)) < 0).any():
                raise ValueError(f"runs: env={env!r}, m={m}, seed={seed}: {col} is not cumulative")


def reduce_runs(runs: pd.DataFrame, max_iteration: int | None = None) -> pd.DataFrame:
    """The subset of a workflow runs table that is committed as reference data."""
    check_runs(runs)
    out = runs[runs["env"].isin(ENVS)]
    if max_iteration is not None:
        out = out[out["iteration"] <= max_iteration]
    if out.empty:
        raise ValueError(f"runs: no rows for envs {ENVS}")
    out = out[COLUMNS].sort_values(KEY, kind="stable").reset_index(drop=True)
    curves = learning_curves(out)
    if not np.isfinite(curves[["mean", "min", "max"]].to_numpy(dtype=float)).all():
        raise ValueError("runs: aggregated curves are not finite")
    return out


def read_runs(path: Path) -> pd.DataFrame:
    if path.suffix == ".parquet":
        return pd.read_parquet(path)
    if path.suffix == ".csv":
        return pd.read_csv(path)
    raise ValueError(f"--runs: {str(path)!r} is neither .csv nor .parquet")


def write_reference(runs: pd.DataFrame, out: Path) -> None:
    with atomic_path(out) as tmp:
        runs.to_csv(tmp, index=False, float_format="%.10g", lineterminator="\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--runs", type=Path, required=True, help="runs table from the workflow (.csv or .parquet)"
    )
    parser.add_argument(
        "--max-iteration",
        type=int,
        default=None,
        help="keep iterations 0..N only (keeps the committed file small)",
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    runs = read_runs(args.runs)
    reduced = reduce_runs(runs, args.max_iteration)
    write_reference(reduced, args.out)
    print(f"wrote {args.out} ({len(reduced)} rows)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
