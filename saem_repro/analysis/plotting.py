"""Figures of the replication: the paper's Fig. 1 and Fig. 2, sample-size panels, policy maps.

All figures are drawn from two tables produced by the workflow:

* the **runs** table, one row per ``(env, m, seed, iteration)`` with the exact value
  ``value`` of the policy ``pi_k`` (original reward units; iteration 0 is the initial
  uniform policy), cumulative ``env_steps`` and ``wall_time_s`` (other columns ignored);
* the **curves** table, the runs aggregated over seeds: ``env, m, iteration, mean, std,
  min, max, n`` (:func:`saem_repro.analysis.aggregate.learning_curves` computes it; ``std`` is
  the sample standard deviation, NaN for a single run, drawn as no band/error bar).

Design rules:

* every function returns a new :class:`matplotlib.figure.Figure` built without pyplot, so
  nothing global (the pyplot figure registry, the current figure) is touched and the
  caller owns the figure;
* every figure is drawn and saved inside ``plt.style.context(STYLE_PATH, after_reset=True)``:
  matplotlib's defaults plus the one style file ``saem.mplstyle`` (bundled DejaVu Sans, no
  hinting, fixed sizes and dpi), so a user's matplotlibrc cannot change the output;
* :func:`save_figure` writes ``stem.pdf`` and ``stem.png`` atomically through
  :func:`saem_repro.io.atomic_path`, with a fixed dpi and the volatile metadata (creation
  date, software version) removed, so the same figure gives byte-identical files.

Axis labels are "SAEM iteration k" and "value V(pi_k)"; titles only name what a caption
would not (the environment of a sample-size figure, the m of a panel).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from saem_repro.io import atomic_path

__all__ = [
    "STYLE_PATH",
    "DPI",
    "PNG_METADATA",
    "PDF_METADATA",
    "XLABEL",
    "YLABEL",
    "RUNS_COLUMNS",
    "CURVES_COLUMNS",
    "plot_fig1_chain",
    "plot_fig2_hallway",
    "plot_sample_size",
    "plot_policy_heatmap",
    "save_figure",
]

#: The single style file used by every figure (shipped as package data).
STYLE_PATH = str(Path(__file__).with_name("saem.mplstyle"))
#: Raster resolution of saved PNGs (also ``savefig.dpi`` in the style file).
DPI = 150
#: Metadata that would make files differ between runs or matplotlib versions, removed.
PNG_METADATA = {"Software": None}
PDF_METADATA = {"Creator": None, "Producer": None, "CreationDate": None}

XLABEL = "SAEM iteration k"
YLABEL = r"value $V(\pi_k)$"

RUNS_COLUMNS = ("env", "m", "seed", "iteration", "value")
CURVES_COLUMNS = ("env", "m", "iteration", "mean", "std", "min", "max", "n")

# Okabe-Ito colours, named so that figures keep their meaning whatever the cycle does.
_BLUE, _VERMILLION, _GREY = "#0072B2", "#D55E00", "#555555"

_PANEL_WIDTH_IN = 2.3
_PANEL_HEIGHT_IN = 3.0


# -- table checks ------------------------------------------------------------------------


def _require_columns(table: pd.DataFrame, columns: Sequence[str], name: str) -> None:
    if not isinstance(table, pd.DataFrame):
        raise TypeError(f"{name}: expected a pandas DataFrame, got {type(table).__name__}")
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise ValueError(
            f"{name}: missing column(s) {', '.join(missing)} (has {', '.join(map(str, table.columns))})"
        )


def _select(table: pd.DataFrame, name: str, env: str, m: int | None = None) -> pd.DataFrame:
    """Rows of ``env`` (and ``m``), sorted by iteration; a clear error when there are none."""
    rows = table[table["env"] == env]
    if rows.empty:
        envs = sorted(map(str, table["env"].unique()))
        raise ValueError(f"{name}: no rows for env={env!r} (envs present: {envs})")
    if m is not None:
        available = sorted(int(x) for x in rows["m"].unique())
        rows = rows[rows["m"] == m]
        if rows.empty:
            raise ValueError(f"{name}: no rows for env={env!r}, m={m} (m present: {available})")
    return rows.sort_values("iteration", kind="stable")


def _curve(curves: pd.DataFrame, env: str, m: int) -> pd.DataFrame:
    rows = _select(curves, "curves", env, m)
    dup = rows["iteration"].duplicated()
    if dup.any():
        it = int(rows.loc[dup, "iteration"].iloc[0])
        raise ValueError(f"curves: iteration {it} appears twice for env={env!r}, m={m}")
    for col in ("mean", "std", "min", "max"):
        vals = rows[col].to_numpy(dtype=float)
        # A single run has no sample std (NaN): drawn as no band, so NaN is allowed there.
        bad = np.isinf(vals) if col == "std" else ~np.isfinite(vals)
        if bad.any():
            it = int(rows["iteration"].to_numpy()[bad][0])
            raise ValueError(f"curves: column {col!r} is not finite at env={env!r}, m={m}, iteration={it}")
    return rows


# -- drawing helpers -------------------------------------------------------------------------


def _new_figure(width: float | None = None, height: float | None = None) -> Figure:
    """A figure outside pyplot's registry, sized from the style unless given."""
    w, h = matplotlib.rcParams["figure.figsize"]
    return Figure(figsize=(width or w, height or h))


def _label_axes(ax, xlabel: bool = True, ylabel: bool = True) -> None:
    if xlabel:
        ax.set_xlabel(XLABEL)
    if ylabel:
        ax.set_ylabel(YLABEL)


def _n_runs(rows: pd.DataFrame) -> int:
    return int(rows["n"].max())


def _runs_word(n: int) -> str:
    return "run" if n == 1 else "runs"


# -- the paper's figures -------------------------------------------------------------------


def plot_fig1_chain(
    curves: pd.DataFrame, v_star: float, m: int = 50, *, env: str = "chain", note: str = ""
) -> Figure:
    """Fig. 1 (Section 6): the SAEM learning curve on the chain MDP, ``m`` trajectories per iteration.

    Mean of ``V(pi_k)`` over the runs as a line, mean +- one standard deviation as a shaded
    band, and the optimal value ``V*(1)`` (``v_star``, the start state's value under the
    optimal policy, same units as ``value``) as a dashed horizontal line. ``note`` is
    appended to the curve's legend label (e.g. which seeds the curves average).
    """
    _require_columns(curves, CURVES_COLUMNS, "curves")
    v_star = float(v_star)
    if not np.isfinite(v_star):
        raise ValueError(f"v_star: {v_star!r} is not finite")
    rows = _curve(curves, env, m)
    k = rows["iteration"].to_numpy(dtype=float)
    mean = rows["mean"].to_numpy(dtype=float)
    std = np.nan_to_num(rows["std"].to_numpy(dtype=float))
    n = _n_runs(rows)
    with plt.style.context(STYLE_PATH, after_reset=True):
        fig = _new_figure()
        ax = fig.add_subplot()
        band = ax.fill_between(
            k, mean - std, mean + std, color=_BLUE, alpha=0.25, linewidth=0, label="± 1 std"
        )
        (line,) = ax.plot(
            k,
            mean,
            color=_BLUE,
            marker="o",
            markersize=2.5,
            markevery=max(1, len(k) // 50),
            label=f"SAEM, m = {m} (mean of {n} {_runs_word(n)}{note})",
        )
        optimum = ax.axhline(
            v_star,
            color="black",
            linestyle="--",
            linewidth=1.0,
            label=f"optimal value $V^*(1)$ = {v_star:.2f}",
        )
        ax.set_xlim(k.min(), k.max())
        _label_axes(ax)
        ax.legend(handles=[line, band, optimum], loc="lower right")
    return fig


def plot_fig2_hallway(
    curves: pd.DataFrame,
    runs: pd.DataFrame,
    m_thick: int = 1000,
    m_runs: int = 100,
    reference: float | None = None,
    *,
    env: str = "hallway",
    reference_label: str = "reference",
    note: str = "",
) -> Figure:
    """Fig. 2 (Section 6): SAEM learning curves on the Hallway POMDP for two sample sizes.

    For ``m_thick`` trajectories per iteration: the mean of ``V(pi_k)`` over the runs as a
    thick line with error bars of one standard deviation (from ``curves``). For ``m_runs``:
    every run (seed) of ``runs`` as its own dashed line. ``reference`` (e.g. the value of
    best memoryless policy) adds a
    horizontal line labelled ``reference_label`` (dashed black; the runs are dashed in
    colour). ``note`` is appended to both sample sizes' legend labels.
    """
    _require_columns(curves, CURVES_COLUMNS, "curves")
    _require_columns(runs, RUNS_COLUMNS, "runs")
    thick = _curve(curves, env, m_thick)
    single = _select(runs, "runs", env, m_runs)
    seeds = sorted(int(s) for s in single["seed"].unique())
    n = _n_runs(thick)
    with plt.style.context(STYLE_PATH, after_reset=True):
        fig = _new_figure()
        ax = fig.add_subplot()
        handles = [
            ax.errorbar(
                thick["iteration"].to_numpy(dtype=float),
                thick["mean"].to_numpy(dtype=float),
                yerr=np.nan_to_num(thick["std"].to_numpy(dtype=float)),
                color=_BLUE,
                linewidth=2.5,
                elinewidth=1.0,
                zorder=3,
                label=f"m = {m_thick}: mean ± std of {n} {_runs_word(n)}{note}",
            )
        ]
        for i, seed in enumerate(seeds):
            run = single[single["seed"] == seed]
            if run["iteration"].duplicated().any():
                raise ValueError(f"runs: duplicate iterations for env={env!r}, m={m_runs}, seed={seed}")
            if not np.isfinite(run["value"].to_numpy(dtype=float)).all():
                raise ValueError(
                    f"runs: column 'value' is not finite for env={env!r}, m={m_runs}, seed={seed}"
                )
            label = f"m = {m_runs}: each of {len(seeds)} {_runs_word(len(seeds))}{note}" if i == 0 else None
            (line,) = ax.plot(
                run["iteration"].to_numpy(dtype=float),
                run["value"].to_numpy(dtype=float),
                color=_VERMILLION,
                linestyle="--",
                linewidth=1.0,
                label=label,
            )
            if i == 0:
                handles.append(line)
        if reference is not None:
            handles.append(
                ax.axhline(
                    float(reference), color="black", linestyle="--", linewidth=1.2, label=reference_label
                )
            )
        _label_axes(ax)
        ax.legend(handles=handles, loc="lower right")
    return fig


def plot_sample_size(
    curves: pd.DataFrame,
    env: str,
    reference: float | None = None,
    ms: Sequence[int] | None = None,
    *,
    reference_label: str = "reference",
) -> Figure:
    """Learning curves of ``env`` for every sample size ``m``, one panel per ``m``.

    Panels share the y axis. Each shows the mean over runs, a band of mean +- one
    standard deviation and the per-iteration minimum and maximum over runs as thin lines;
    ``reference`` (e.g. ``V*(1)`` for the chain) is a dashed line in every panel. ``ms``
    selects and orders the panels (default: all m present, increasing).
    """
    _require_columns(curves, CURVES_COLUMNS, "curves")
    env_rows = _select(curves, "curves", env)
    if ms is None:
        ms = sorted(int(x) for x in env_rows["m"].unique())
    ms = [int(x) for x in ms]
    if not ms:
        raise ValueError("ms: empty list of sample sizes")
    panels = [(m_, _curve(curves, env, m_)) for m_ in ms]
    with plt.style.context(STYLE_PATH, after_reset=True):
        height = matplotlib.rcParams["figure.figsize"][1]
        fig = _new_figure(width=0.8 + _PANEL_WIDTH_IN * len(ms), height=max(height, _PANEL_HEIGHT_IN))
        axes = fig.subplots(1, len(ms), sharey=True, squeeze=False)[0]
        for j, (ax, (m_, rows)) in enumerate(zip(axes, panels)):
            k = rows["iteration"].to_numpy(dtype=float)
            mean = rows["mean"].to_numpy(dtype=float)
            std = np.nan_to_num(rows["std"].to_numpy(dtype=float))
            ax.fill_between(
                k, mean - std, mean + std, color=_BLUE, alpha=0.25, linewidth=0, label="mean ± std"
            )
            ax.plot(k, mean, color=_BLUE, label="mean")
            ax.plot(k, rows["min"].to_numpy(dtype=float), color=_GREY, linewidth=0.6, label="min / max")
            ax.plot(k, rows["max"].to_numpy(dtype=float), color=_GREY, linewidth=0.6)
            if reference is not None:
                ax.axhline(
                    float(reference), color="black", linestyle="--", linewidth=1.0, label=reference_label
                )
            n = _n_runs(rows)
            ax.set_title(f"m = {m_} ({n} {_runs_word(n)})")
            ax.set_xlim(k.min(), k.max())
            _label_axes(ax, xlabel=False, ylabel=(j == 0))
            if j == 0:
                ax.legend(loc="lower right")
        fig.supxlabel(XLABEL, fontsize=matplotlib.rcParams["axes.labelsize"])
        fig.suptitle(env)
    return fig


def plot_policy_heatmap(
    policies, input_names: Sequence[str], action_names: Sequence[str], *, input_label: str = "input x"
) -> Figure:
    """The policy tables ``pi_k(a | x)`` over iterations: one heat map per action.

    ``policies`` has shape ``(K, n_inputs, A)`` (iteration, state or observation, action)
    and every ``policies[k, x, :]`` must be a distribution. Panel ``a`` shows
    ``pi_k(a | x)`` with the iteration on the x axis and the input on the y axis, on a
    common 0..1 colour scale.
    """
    pol = np.asarray(policies, dtype=float)
    if pol.ndim != 3 or 0 in pol.shape:
        raise ValueError(
            f"policies: expected a non-empty array of shape (K, n_inputs, A), got shape {pol.shape}"
        )
    K, n_inputs, n_actions = pol.shape
    input_names = [str(x) for x in input_names]
    action_names = [str(x) for x in action_names]
    if len(input_names) != n_inputs:
        raise ValueError(f"input_names: expected {n_inputs} names, got {len(input_names)}")
    if len(action_names) != n_actions:
        raise ValueError(f"action_names: expected {n_actions} names, got {len(action_names)}")
    if not np.isfinite(pol).all() or (pol < 0).any() or (pol > 1).any():
        idx = tuple(int(i) for i in np.argwhere(~(np.isfinite(pol) & (pol >= 0) & (pol <= 1)))[0])
        raise ValueError(f"policies{list(idx)} = {float(pol[idx])!r} is not a probability")
    sums = pol.sum(axis=2)
    bad = np.argwhere(np.abs(sums - 1.0) > 1e-6)
    if bad.size:
        k, x = (int(i) for i in bad[0])
        raise ValueError(f"policies[{k}, {x}, :] sums to {sums[k, x]:.8g}, not 1")
    with plt.style.context(STYLE_PATH, after_reset=True):
        height = max(matplotlib.rcParams["figure.figsize"][1], 0.8 + 0.14 * n_inputs)
        fig = _new_figure(width=1.0 + 2.0 * n_actions, height=height)
        axes = fig.subplots(1, n_actions, sharey=True, squeeze=False)[0]
        image = None
        for a, ax in enumerate(axes):
            image = ax.imshow(
                pol[:, :, a].T,
                aspect="auto",
                origin="upper",
                vmin=0.0,
                vmax=1.0,
                extent=(-0.5, K - 0.5, n_inputs - 0.5, -0.5),
            )
            ax.grid(False)
            ax.set_title(f"action {action_names[a]}")
            ax.set_yticks(np.arange(n_inputs), labels=input_names)
            if a == 0:
                ax.set_ylabel(input_label)
        fig.supxlabel(XLABEL, fontsize=matplotlib.rcParams["axes.labelsize"])
        fig.colorbar(image, ax=list(axes), label=r"$\pi_k(a \mid x)$")
    return fig


# -- output ------------------------------------------------------------------------------------


def save_figure(fig: Figure, stem: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``stem.pdf`` and ``stem.png`` atomically and return their paths.

    Both are rendered inside the project style (hinting and font embedding are read at
    save time), at :data:`DPI`, with creation date and software versions stripped, so
    saving the same figure twice produces byte-identical files.
    """
    stem = Path(stem)
    if stem.suffix in (".pdf", ".png"):
        raise ValueError(
            f"stem: {str(stem)!r} should not carry a suffix; save_figure writes both .pdf and .png"
        )
    paths = (stem.with_name(stem.name + ".pdf"), stem.with_name(stem.name + ".png"))
    with plt.style.context(STYLE_PATH, after_reset=True):
        for path, metadata in zip(paths, (PDF_METADATA, PNG_METADATA)):
            with atomic_path(path) as tmp:
                fig.savefig(tmp, format=path.suffix[1:], dpi=DPI, metadata=dict(metadata))
    return paths
