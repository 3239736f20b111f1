"""Aggregation of per-run learning curves over seeds (pandas).

Input: the tidy per-run tables written by ``saem-repro run`` (one row per iteration).
Outputs: learning curves per (env, m, iteration) and a final-value table per (env, m).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import pandas as pd

#: A run "finds" the best known value when its final value is within this relative gap.
WITHIN = 0.01

CURVE_COLUMNS = ["env", "m", "iteration", "mean", "std", "min", "max", "n"]


def load_runs(paths: Iterable[str | Path]) -> pd.DataFrame:
    """Concatenate run tables, sorted by (env, m, seed, iteration)."""
    frames = [pd.read_parquet(p) for p in paths]
    if not frames:
        raise ValueError("load_runs: no run tables given")
    runs = pd.concat(frames, ignore_index=True)
    return runs.sort_values(["env", "m", "seed", "iteration"], kind="stable").reset_index(drop=True)


def learning_curves(runs: pd.DataFrame) -> pd.DataFrame:
    """Mean, sample std (ddof=1; NaN for a single run), min, max and count over seeds."""
    grouped = runs.groupby(["env", "m", "iteration"], sort=True)["value"]
    curves = grouped.agg(["mean", "std", "min", "max", "count"]).rename(columns={"count": "n"}).reset_index()
    return curves[CURVE_COLUMNS]


def final_values(runs: pd.DataFrame, best_known: Mapping[str, tuple[float, str]]) -> pd.DataFrame:
    """Per (env, m): final value mean ± std over seeds and how many runs reach the best value.

    ``best_known[env] = (value, source)``; a run counts as reaching it when its final value
    is within ``WITHIN`` (1 %) of it, relative to ``|value|``.
    """
    last = runs.loc[runs.groupby(["env", "m", "seed"])["iteration"].idxmax()]
    rows = []
    for (env, m), grp in last.groupby(["env", "m"], sort=True):
        best, source = best_known[env]
        within = (grp["value"] >= best - WITHIN * abs(best)).sum()
        rows.append(
            {
                "env": env,
                "m": int(m),
                "iterations": int(grp["iteration"].max()),
                "final_mean": grp["value"].mean(),
                "final_std": grp["value"].std(),
                "final_min": grp["value"].min(),
                "final_max": grp["value"].max(),
                "n": len(grp),
                "n_within_1pct": int(within),
                "best_known": best,
                "best_known_source": source,
            }
        )
    return pd.DataFrame(rows)


def best_found(runs: pd.DataFrame, env: str) -> float:
    """The best final value over all runs of ``env`` (the reference when no optimum is known)."""
    sub = runs[runs["env"] == env]
    last = sub.loc[sub.groupby(["m", "seed"])["iteration"].idxmax()]
    return float(last["value"].max())


def final_markdown(final: pd.DataFrame, references: pd.DataFrame | None = None) -> str:
    """One markdown table per env: final value mean ± std, min, max, runs within 1 % of the
    reference, and the env's reference values (with the reward map into [0, 1])."""
    lines = ["# Final values", ""]
    for env, grp in final.groupby("env", sort=False):
        ref = grp["best_known"].iloc[0]
        lines += [
            f"## {env}",
            "",
            f"Reference: {ref:.6g} ({grp['best_known_source'].iloc[0]}).",
            "",
            "| m | iterations | final value (mean ± std) | min | max | runs within 1 % |",
            "| ---: | ---: | --- | ---: | ---: | ---: |",
        ]
        for r in grp.itertuples(index=False):
            lines.append(
                f"| {r.m} | {r.iterations} | {r.final_mean:.6g} ± {r.final_std:.2g} | {r.final_min:.6g} | "
                f"{r.final_max:.6g} | {r.n_within_1pct}/{r.n} |"
            )
        if references is not None:
            sub = references[references["env"] == env]
            lines += ["", "| reference | value | method |", "| --- | ---: | --- |"]
            lines += [f"| {r.reference} | {r.value:.6g} | {r.method} |" for r in sub.itertuples(index=False)]
        lines.append("")
    return "\n".join(lines)
