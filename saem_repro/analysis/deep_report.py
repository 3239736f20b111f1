"""Tables and figure overlays of the deep-RL anchors (:mod:`saem_repro.deep_rl`).

The runs table (one row per env, algo, setting, seed, checkpoint; written by
``python -m saem_repro.cli.deep runs``) becomes ``results/deep.csv``: per (env, algo,
setting, checkpoint) the mean over seeds of the value with the 95 % t-interval over seeds
(``t_{0.975, n-1} s / sqrt(n)``), the mean within-run simulation interval (RecurrentPPO),
the environment steps and the training time per environment step. The FSC and beyond
figures draw the same means (:func:`draw_anchors`) when that table is given.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["summarise_deep", "deep_markdown", "draw_anchors", "ANCHOR_STYLE"]

KEYS = ["env", "algo", "setting", "checkpoint"]
#: (algo, setting) -> (colour, line style, marker) of its curve in the FSC and beyond figures.
ANCHOR_STYLE = {
    ("ppo", "default"): ("#7F7F7F", ":", "o"),
    ("ppo", "tuned"): ("#7F7F7F", "-.", "s"),
    ("recurrent_ppo", "default"): ("#8C564B", ":", "^"),
    ("recurrent_ppo", "tuned"): ("#8C564B", "-.", "D"),
}
LABELS = {"ppo": "PPO", "recurrent_ppo": "RecurrentPPO"}


def _t_half_width(values: pd.Series) -> float:
    from scipy import stats

    x = values.to_numpy(dtype=np.float64)
    if x.size < 2:
        return float("nan")
    return float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size))


def summarise_deep(runs: pd.DataFrame) -> pd.DataFrame:
    """Per (env, algo, setting, checkpoint): ``seeds, steps, mean, ci95, sim_interval,
    greedy_mean, estimate, s_per_step, cpu_s_per_step`` (``ci95``: half-width over seeds;
    ``sim_interval``: mean half-width of the runs' own simulation intervals; times per
    environment step of training, mean over seeds)."""
    g = runs.groupby(KEYS, sort=True)
    out = g.agg(
        seeds=("seed", "nunique"),
        steps=("steps", "mean"),
        mean=("value", "mean"),
        sim_interval=("interval", "mean"),
        greedy_mean=("greedy_value", "mean"),
        estimate=("estimate", "first"),
        wall_s=("wall_s", "mean"),
        cpu_s=("cpu_s", "mean"),
    ).reset_index()
    out.insert(out.columns.get_loc("mean") + 1, "ci95", g["value"].apply(_t_half_width).to_numpy())
    out["s_per_step"] = out.pop("wall_s") / out["steps"]
    out["cpu_s_per_step"] = out.pop("cpu_s") / out["steps"]
    return out


def deep_markdown(table: pd.DataFrame) -> str:
    """``results/deep.md``: one table per env (mean ± 95 % interval over seeds)."""
    lines = [
        "# Deep-RL anchors: PPO (memoryless) and RecurrentPPO (LSTM)",
        "",
        "Made by `snakemake deep` (the `deep:` section of the configuration). PPO: the exact value",
        "of the policy read out per observation (comparable with the memoryless optimum), and of",
        "its greedy table; RecurrentPPO: the simulated discounted return (± its own 95 % interval",
        "in `sim ±`). `± seeds`: 95 % t-interval over seeds. Time: training wall time and",
        "process CPU time per environment step (one torch thread; scoring excluded).",
        "",
    ]
    for env, d in table.groupby("env", sort=False):
        view = pd.DataFrame(
            {
                "algo": d["algo"].map(LABELS).fillna(d["algo"]),
                "setting": d["setting"],
                "env steps": d["steps"].round().astype(int),
                "seeds": d["seeds"],
                "value": [f"{m:.3f} ± {c:.3f}" for m, c in zip(d["mean"], d["ci95"])],
                "sim ±": [
                    f"{s:.3f}" if e == "simulated" else "exact"
                    for s, e in zip(d["sim_interval"], d["estimate"])
                ],
                "greedy": [f"{v:.3f}" if np.isfinite(v) else "" for v in d["greedy_mean"]],
                "µs / step": (1e6 * d["s_per_step"]).round().astype(int),
                "CPU µs / step": (1e6 * d["cpu_s_per_step"]).round().astype(int),
            }
        )
        lines += [f"## {env}", "", view.to_markdown(index=False), ""]
    return "\n".join(lines)


def draw_anchors(ax, table: pd.DataFrame | None, env: str) -> None:
    """Draw the mean value against environment steps of every (algo, setting) of ``env``
    in ``table`` (a :func:`summarise_deep` table) on ``ax``; nothing when ``table`` is None
    or has no row for ``env``."""
    if table is None:
        return
    sel = table[table["env"] == env]
    for (algo, setting), d in sel.groupby(["algo", "setting"], sort=True):
        colour, style, marker = ANCHOR_STYLE.get((algo, setting), ("#444444", "--", "x"))
        d = d.sort_values("steps")
        ax.plot(
            d["steps"],
            d["mean"],
            color=colour,
            linestyle=style,
            marker=marker,
            markersize=3,
            linewidth=1.0,
            label=f"{LABELS.get(algo, algo)} ({setting})",
        )
