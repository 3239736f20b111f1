"""Build ``tests/data/reference_runs.csv``, the small runs table behind the figure tests.

Usage (from the repository root)::

    # from a real runs table written by the workflow (csv or parquet), e.g. the quick config
    python tests/make_reference_data.py --runs results/runs.parquet
    # PLACEHOLDER: synthesise a realistic-looking table with numpy (no SAEM involved)
    python tests/make_reference_data.py --placeholder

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
from saem_repro.evaluation.exact import policy_value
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


# -- exact values (used by the placeholder and by the tests) --------------------------------


def chain_optimal_value() -> tuple[float, tuple[int, ...]]:
    """``V*(1)`` of the chain (original units) and the optimal action in each state."""
    model = chain()
    V, pi = optimal_mdp(model)
    return float(model.start @ V), tuple(int(a) for a in pi.argmax(axis=1))


def uniform_values() -> dict[str, float]:
    """Exact value of the uniform initial policy (iteration 0) of every environment."""
    values = {}
    for env in ENVS:
        model = MODELS[env]()
        values[env] = policy_value(model, model.uniform_policy())
    return values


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


# -- PLACEHOLDER data -------------------------------------------------------------------------


def placeholder_runs(n_iterations: int = 30, n_seeds: int = 5, seed: int = 20090614) -> pd.DataFrame:
    """PLACEHOLDER runs table synthesised with numpy -- NOT produced by SAEM.

    It only has to look like real output so that the figure code is exercised on
    realistic shapes until the lead regenerates the file from the quick workflow:
    every run starts at the exact value of the uniform policy; chain values rise towards
    the exact ``V*(1)`` (never above it), a few small-m runs settle near the value of the
    always-'b' policy (a local maximum, as the paper describes); Hallway curves are
    made-up saturating curves below 1.
    """
    rng = np.random.default_rng(seed)
    model = chain()
    v_star, _ = chain_optimal_value()
    v0 = uniform_values()
    v_all_b = policy_value(model, np.tile([0.0, 1.0], (model.n_states, 1)))
    # Made-up Hallway plateaus (good memoryless policies; model-based solvers reach ~1).
    settings = {
        ("chain", 10): dict(v0=v0["chain"], top=v_star, low=v_all_b, p_low=0.4, tau=6.0, noise=0.04),
        ("chain", 50): dict(v0=v0["chain"], top=v_star, low=v_all_b, p_low=0.0, tau=4.0, noise=0.02),
        ("hallway", 100): dict(v0=v0["hallway"], top=0.80, low=0.45, p_low=0.4, tau=8.0, noise=0.06),
        ("hallway", 1000): dict(v0=v0["hallway"], top=0.90, low=0.90, p_low=0.0, tau=5.0, noise=0.02),
    }
    gammas = {env: MODELS[env]().discount for env in ENVS}
    rows = []
    k = np.arange(n_iterations + 1)
    for (env, m), s in settings.items():
        for sd in range(n_seeds):
            level = s["low"] if rng.random() < s["p_low"] else s["top"]
            level = level * (1.0 - abs(rng.normal(0.0, s["noise"])))
            tau = s["tau"] * rng.uniform(0.7, 1.4)
            curve = s["v0"] + (level - s["v0"]) * (1.0 - np.exp(-k / tau))
            wiggle = rng.normal(0.0, s["noise"] * abs(level - s["v0"]), size=k.size)
            wiggle[0] = 0.0  # iteration 0 is the same uniform policy for every run
            value = np.minimum(curve + wiggle, s["top"] if env == "chain" else 1.0)
            value[0] = s["v0"]
            # Trajectory lengths ~ Geometric(1 - delta): about m / (1 - delta) steps per iteration.
            per_iter = rng.negative_binomial(m, 0.01, size=n_iterations) + m
            steps = np.concatenate([[0], np.cumsum(per_iter)])
            wall = np.concatenate(
                [[0.0], np.cumsum(per_iter * rng.uniform(1.5e-7, 2.5e-7, size=n_iterations))]
            )
            for i in k:
                rows.append(
                    (
                        env,
                        m,
                        sd,
                        int(i),
                        float(value[i]),
                        int(steps[i]),
                        float(wall[i]),
                        "constant",
                        0.99,
                        gammas[env],
                        "placeholder",
                    )
                )
    return pd.DataFrame(rows, columns=COLUMNS)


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
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--runs", type=Path, help="runs table from the workflow (.csv or .parquet)")
    src.add_argument(
        "--placeholder", action="store_true", help="synthesise a PLACEHOLDER table with numpy instead"
    )
    parser.add_argument(
        "--max-iteration",
        type=int,
        default=None,
        help="keep iterations 0..N only (keeps the committed file small)",
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    runs = placeholder_runs() if args.placeholder else read_runs(args.runs)
    reduced = reduce_runs(runs, args.max_iteration)
    write_reference(reduced, args.out)
    print(f"wrote {args.out} ({len(reduced)} rows)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
