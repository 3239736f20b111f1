"""The finite-state-controller experiments: SAEM-FSC runs, the exact-gradient
reference per ``N``, the summary table and the figure.

Their command line (the workflow's fsc rules) is :mod:`saem_repro.cli.fsc`.
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

__all__ = ["run_cell", "gradient_cell", "summarise", "markdown", "plot_fsc"]


def _model(env: str):
    from saem_repro.models import load_env

    return load_env(env)


def run_cell(
    env: str,
    label: str,
    n_nodes: int,
    m: int,
    seeds: list[int],
    iterations: int,
    schedule: str,
    delta: float,
    init: str,
    checkpoints: int = 25,
    prior: float = 0.0,
    prior_until: float | None = None,
    restarts: int = 1,
    select_at: float = 0.25,
) -> pd.DataFrame:
    """SAEM-FSC runs for every seed; only the evaluated iterations (about ``checkpoints``
    per run, and the last) are kept. Columns of
    :class:`saem_repro.learners.saem_fsc.SaemFscResult` tables (``env`` = ``label``).

    ``prior_until`` and ``select_at`` are fractions of ``iterations`` (the same shape of run
    for every ``m``); ``prior``, ``restarts`` as in :func:`~saem_repro.learners.saem_fsc.run_saem_fsc`."""
    from saem_repro.learners.saem_fsc import run_saem_fsc

    model = _model(env)
    every = max(1, iterations // checkpoints)
    tables = []
    for seed in seeds:
        options = dict(schedule=schedule, delta=delta, init=init, env_name=label, eval_every=every)
        res = run_saem_fsc(
            model,
            n_nodes,
            m,
            iterations,
            seed,
            prior=prior,
            prior_until=None if prior_until is None else max(1, round(prior_until * iterations)),
            restarts=restarts,
            select_at=max(1, round(select_at * iterations)),
            **options,
        )
        t = res.table.copy()
        for col, val in (("prior", prior), ("restarts", restarts), ("restart_kept", 0)):
            if col not in t:
                t[col] = val
        t["prior_until"] = np.nan if prior_until is None else float(prior_until)
        # How deterministic the final laws are: what freezes pi ∝ Q (paper_notes.md).
        c = res.controller
        t["pi_rows_deterministic"] = float(np.mean(c.action.max(axis=-1) > 0.99))
        t["eta_rows_deterministic"] = float(np.mean(c.node.max(axis=-1) > 0.99)) if c.n_nodes > 1 else 1.0
        tables.append(t)
    return pd.concat(tables, ignore_index=True)


def gradient_cell(
    env: str,
    label: str,
    n_nodes: int,
    restarts: int,
    steps: int,
    lr: float,
    seed: int = 0,
    polish_steps: int = 0,
) -> pd.DataFrame:
    """Exact-gradient reference: one row per restart (``env, n_nodes, restart, value,
    steps, lr, eta_rows_deterministic, wall_time_s, adam_value, polish_steps``).

    Restart ``j`` is Adam from the logits of ``default_rng([seed, N, j])``
    (:func:`~saem_repro.planners.fsc_gradient.ascend`); ``polish_steps > 0`` continues from
    its best controller with L-BFGS-B (:func:`~saem_repro.planners.fsc_gradient.polish`).
    ``value`` is the final one, ``adam_value`` Adam's alone."""
    from saem_repro.evaluation.fsc import FscEvaluator
    from saem_repro.planners.fsc_gradient import ascend, polish

    if isinstance(polish_steps, bool) or not isinstance(polish_steps, (int, np.integer)) or polish_steps < 0:
        raise ValueError(f"polish_steps: expected a non-negative integer, got {polish_steps!r}")
    model = _model(env)
    ev = FscEvaluator(model, n_nodes)
    rows = []
    for j in range(restarts):
        t0 = time.perf_counter()
        res = ascend(ev, np.random.default_rng([seed, n_nodes, j]), steps=steps, lr=lr)
        adam = res.value
        if polish_steps:
            res = polish(ev, res.controller, steps=int(polish_steps))
        # Near-determinism of the optimum: share of eta rows with one entry above 0.99.
        det = float(np.mean(res.controller.node.max(axis=-1) > 0.99)) if n_nodes > 1 else 1.0
        wall = time.perf_counter() - t0
        rows.append((label, n_nodes, j, res.value, steps, lr, det, wall, adam, int(polish_steps)))
    cols = ["env", "n_nodes", "restart", "value", "steps", "lr", "eta_rows_deterministic", "wall_time_s"]
    return pd.DataFrame(rows, columns=cols + ["adam_value", "polish_steps"])


def summarise(runs: pd.DataFrame, gradient: pd.DataFrame) -> pd.DataFrame:
    """One row per ``(env, init, n_nodes, m)``: final value over seeds (mean, std, min,
    median, max, n), env steps, the best run (seed), the best value at any checkpoint, and
    the exact-gradient reference for the same ``N`` (best and median over restarts)."""
    keys = ["env", "init", "n_nodes", "m", "iterations"]
    keys += [k for k in ("schedule", "delta", "prior", "prior_until", "restarts") if k in runs]
    runs = runs.copy()
    if "prior_until" in runs:  # NaN (no annealing) as a group key
        runs["prior_until"] = runs["prior_until"].fillna(-1.0)
    last = runs.sort_values("iteration").groupby(keys + ["seed"]).tail(1)
    best_any = runs.groupby(keys)["value"].max().rename("best_checkpoint")
    g = last.groupby(keys)
    table = (
        g["value"]
        .agg(["mean", "std", "min", "median", "max", "count"])
        .rename(
            columns={
                "count": "n_runs",
                "mean": "final_mean",
                "std": "final_std",
                "min": "final_min",
                "median": "final_median",
                "max": "final_max",
            }
        )
    )
    table["best_seed"] = g.apply(lambda d: int(d.loc[d["value"].idxmax(), "seed"]), include_groups=False)
    table["env_steps_mean"] = g["env_steps"].mean()
    for col in ("pi_rows_deterministic", "eta_rows_deterministic"):
        if col in last:
            table[col] = g[col].mean()
    table = table.join(best_any)
    ref = gradient.groupby(["env", "n_nodes"])["value"].agg(gradient_best="max", gradient_median="median")
    table = table.reset_index().merge(ref.reset_index(), on=["env", "n_nodes"], how="left")
    # 95 % interval of the mean final value (Student t, n - 1 degrees of freedom).
    from scipy import stats

    n = table["n_runs"].to_numpy()
    half = stats.t.ppf(0.975, np.maximum(n - 1, 1)) * table["final_std"].to_numpy() / np.sqrt(n)
    table.insert(table.columns.get_loc("final_std") + 1, "final_mean_ci95", np.where(n > 1, half, np.nan))
    return table


def markdown(table: pd.DataFrame, gradient: pd.DataFrame) -> str:
    """``results/fsc.md``: the summary and the restarts of the reference."""
    cols = [
        "env",
        "init",
        "n_nodes",
        "m",
        "iterations",
        "n_runs",
        "prior",
        "prior_until",
        "restarts",
        "final_mean",
        "final_mean_ci95",
        "final_min",
        "final_max",
        "best_seed",
        "pi_rows_deterministic",
        "eta_rows_deterministic",
        "gradient_best",
    ]
    cols = [c for c in cols if c in table]
    shown = table[cols].copy()
    if "prior" in shown:  # pseudo-counts are small: not in the .3f of the other columns
        shown["prior"] = [f"{p:g}" for p in shown["prior"]]
    if "prior_until" in shown:
        shown["prior_until"] = [f"{u:g}" if u > 0 else "-" for u in shown["prior_until"]]
    lines = [
        "# Finite-state controllers: SAEM (model-free) vs exact-gradient ascent (model-based)",
        "",
        "Final exact value of SAEM-FSC over seeds (schedule and delta in results/fsc.csv) with the 95 % "
        "interval of the mean (t), the share of "
        "action / node-transition rows of the final controllers with one entry above 0.99, and the best "
        "of the exact-gradient restarts for the same N.",
        "",
        # tabulate would parse "1e-05" back into a number and print it as 0.000.
        shown.to_markdown(
            index=False,
            floatfmt=".3f",
            disable_numparse=[i for i, c in enumerate(shown.columns) if c in ("prior", "prior_until")],
        ),
        "",
        "## Exact-gradient restarts",
        "",
        gradient.to_markdown(index=False, floatfmt=".4f"),
        "",
    ]
    return "\n".join(lines)


def plot_fsc(
    runs: pd.DataFrame,
    gradient: pd.DataFrame,
    env: str,
    init: str | None = None,
    iterations: dict | None = None,
    deep: pd.DataFrame | None = None,
):
    """Value against environment steps: one panel per ``m``, one colour per ``N`` (mean over
    seeds, band = min..max), the exact-gradient best for the same ``N`` dashed. ``init``
    and ``iterations`` (``{m: iterations}``) select the main grid's runs; ``deep`` (the
    ``results/deep.csv`` table, optional) adds the PPO and RecurrentPPO means on every panel."""
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    from saem_repro.analysis.deep_report import draw_anchors
    from saem_repro.analysis.plotting import STYLE_PATH

    sel = runs[runs["env"] == env]
    if init is not None:
        sel = sel[sel["init"] == init]
    if iterations is not None:
        sel = sel[sel["m"].map(iterations) == sel["iterations"]]
    ms = sorted(sel["m"].unique())
    nodes = sorted(sel["n_nodes"].unique())
    colours = ["#000000", "#0072B2", "#009E73", "#D55E00", "#CC79A7", "#E69F00", "#56B4E9"]
    with plt.style.context(STYLE_PATH, after_reset=True):
        fig = Figure(figsize=(2.6 * max(1, len(ms)), 3.0), layout="constrained")
        axes = fig.subplots(1, max(1, len(ms)), sharey=True, squeeze=False)[0]
        for ax, m in zip(axes, ms):
            for c, n in zip(colours, nodes):
                d = sel[(sel["m"] == m) & (sel["n_nodes"] == n)]
                curve = d.groupby("iteration").agg(
                    steps=("env_steps", "mean"),
                    mean=("value", "mean"),
                    lo=("value", "min"),
                    hi=("value", "max"),
                )
                ax.plot(curve["steps"], curve["mean"], color=c, label=f"N={n}")
                ax.fill_between(curve["steps"], curve["lo"], curve["hi"], color=c, alpha=0.12, linewidth=0)
                ref = gradient[(gradient["env"] == env) & (gradient["n_nodes"] == n)]["value"]
                if len(ref):
                    ax.axhline(ref.max(), color=c, linestyle="--", linewidth=0.8)
            draw_anchors(ax, deep, env)
            ax.set_xscale("log")
            ax.set_title(f"m = {m}")
            ax.set_xlabel("environment steps")
        axes[0].set_ylabel(r"value $V$ (exact)")
        axes[-1].legend(loc="lower right", fontsize="small")
    return fig
