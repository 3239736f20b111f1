"""The report of the ``beyond`` target: its tables (``results/beyond/*.csv``), the markdown
report (``results/beyond.md``) and the figures (``figures/beyond/``).

:func:`write_beyond_report` is the whole report, called by
``workflow/scripts/beyond_report.py``; the other functions are its parts: the reference
lines (:func:`reference_lines`), the tables of the baselines (:func:`baselines_tables`)
and of the ablations (:func:`ablation_tables`), and the markdown sections
(:func:`report_markdown`). Optional reference files (the memoryless optimum, the
point-based solver's value) are used when they exist and named as missing in the report
otherwise.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from saem_repro.analysis import beyond
from saem_repro.analysis.plotting import save_figure
from saem_repro.io import write_csv, write_text_atomic
from saem_repro.models import load_env
from saem_repro.planners.mdp import optimal_mdp

__all__ = [
    "MAKE",
    "ablation_tables",
    "baselines_tables",
    "grids_text",
    "made_by",
    "pivot_steps",
    "reference_lines",
    "report_markdown",
    "write_beyond_report",
]

#: The command that makes the report (named in every section).
MAKE = "snakemake --cores 2 beyond"


def made_by(rule: str, script: str) -> str:
    """The line naming the rule(s) and script that made a section."""
    return f"Made by `{MAKE}` (rule `{rule}`, `python workflow/scripts/{script}`)."


def _md_table(frame: pd.DataFrame) -> str:
    return frame.to_markdown(index=False)


# --------------------------------------------------------------------------------------
# Reference lines
# --------------------------------------------------------------------------------------
def reference_lines(
    envs: Sequence[str], reference_values: str | None, solver: str | None
) -> tuple[dict[str, list[tuple[str, float]]], list[str]]:
    """The reference lines of the learners' figure, per env, and the notes on their sources.

    Every env gets ``V*`` (of the underlying MDP for a POMDP); the best memoryless value
    when ``reference_values`` (:mod:`saem_repro.analysis.references`' table) exists, and
    Hallway the Perseus lower bound of the project's ``o0`` convention when the ``solver``
    table (``saem-repro solve``'s ``solve.csv``) exists."""
    refs, notes = {}, []
    for env in envs:
        model = load_env(env)
        v_star = float(model.start @ optimal_mdp(model)[0])
        label = "V*" if not model.is_pomdp else "V* of the underlying MDP"
        refs[env] = [(label, v_star)]
    path = Path(reference_values) if reference_values else None
    if path and path.is_file():
        table = pd.read_csv(path)  # saem_repro.analysis.references: env, reference, value, method
        for env in envs:
            rows = table[(table.env == env) & (table.reference == "best_stochastic_memoryless")]
            if len(rows):
                refs[env].append(("best memoryless policy", float(rows["value"].iloc[0])))
        notes.append(f"memoryless optimum read from `{path}`")
    else:
        notes.append(f"memoryless optimum: `{path}` not available when this report was made")
    spath = Path(solver) if solver else None
    if spath and spath.is_file() and "hallway" in envs:
        s = pd.read_csv(spath)
        # The project's convention (first observation before the first action) is row o0.
        conv = next((c for c in s.columns if s[c].astype(str).eq("o0").any()), None)
        row = s[s[conv].astype(str) == "o0"].iloc[0] if conv else s.iloc[-1]
        refs["hallway"].append(("Perseus lower bound (o0)", float(row["lower_bound"])))
        notes.append(f"point-based solver value read from `{spath}`")
    else:
        notes.append(f"point-based solver value: `{spath}` not available when this report was made")
    return refs, notes


# --------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------
def baselines_tables(curves: pd.DataFrame, report_steps: Sequence[int]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(baselines, wide)``: the value of every ``(env, algo)`` at each reported budget
    (:func:`saem_repro.analysis.beyond.budget_table`, with the chosen ``hp``), and the same
    as the report's table: one row per method, ``mean ± std`` per budget, methods in the
    order of :data:`saem_repro.analysis.beyond.ALGOS`."""
    table = beyond.budget_table(curves, report_steps, ["env", "algo"])
    hp = curves.groupby(["env", "algo"])["hp"].first()
    table["hp"] = [hp.loc[(e, a)] for e, a in zip(table.env, table.algo)]
    wide_rows = []
    for (env, algo), g in table.groupby(["env", "algo"], sort=False):
        digits = 1 if env == "chain" else 3
        row = {"env": env, "method": beyond.LABELS.get(algo, algo)}
        for _, r in g.iterrows():
            row[f"{r.env_steps:.0e} steps"] = beyond.fmt_mean_std(r["mean"], r["std"], digits)
        # Every row of the group carries the same chosen hyper-parameters.
        row["chosen hyper-parameters"] = ", ".join(f"{k} = {v:g}" for k, v in json.loads(r.hp).items())
        wide_rows.append(row)
    order = {a: i for i, a in enumerate(beyond.ALGOS)}
    wide = pd.DataFrame(wide_rows)
    wide["_o"] = [order.get(next(k for k, v in beyond.LABELS.items() if v == m), 99) for m in wide.method]
    wide = wide.sort_values(["env", "_o"]).drop(columns="_o")
    return table, wide


def grids_text(grids: Mapping[str, Mapping[str, Sequence[float]]]) -> str:
    """The tuning grids as one line: ``label: k ∈ {x, y}, ...; label: ...``."""
    return "; ".join(
        f"{beyond.LABELS.get(a, a)}: "
        + ", ".join(f"{k} ∈ {{{', '.join(f'{x:g}' for x in v)}}}" for k, v in g.items())
        for a, g in grids.items()
    )


def ablation_tables(
    term_runs: pd.DataFrame,
    deltas: pd.DataFrame,
    horizons: pd.DataFrame,
    exact: pd.DataFrame,
    footnotes: Sequence[pd.DataFrame],
    report_steps: Sequence[int],
    budget: int,
) -> dict[str, pd.DataFrame]:
    """The ablations' tables by file stem: ``terminal`` (steps to 90 %,
    :func:`saem_repro.analysis.beyond.terminal_summary`), ``deltas`` and ``horizons`` (value
    at each reported budget; ``horizons`` also the variant's own H-step objective as
    ``mean_horizon``, ``std_horizon``), ``exact_em`` (mean, std and count of the exact-EM
    value per ``(env, m, iteration)``) and ``footnote`` (the footnote checks, concatenated)."""
    term = beyond.terminal_summary(term_runs, budget)
    dtab = beyond.budget_table(deltas, report_steps, ["env", "delta_value"])
    htab = beyond.budget_table(horizons, report_steps, ["env", "horizon_value"])
    hobj = beyond.budget_table(horizons, report_steps, ["env", "horizon_value"], column="value_horizon")
    htab = htab.merge(
        hobj.rename(columns={"mean": "mean_horizon", "std": "std_horizon"})[
            ["env", "horizon_value", "env_steps", "mean_horizon", "std_horizon"]
        ],
        on=["env", "horizon_value", "env_steps"],
    )
    etab = (
        exact.groupby(["env", "m", "iteration"], sort=False)["value"]
        .agg(["mean", "std", "count"])
        .reset_index()
    )
    foot = pd.concat(footnotes, ignore_index=True) if footnotes else pd.DataFrame()
    return {"terminal": term, "deltas": dtab, "horizons": htab, "exact_em": etab, "footnote": foot}


# --------------------------------------------------------------------------------------
# Markdown
# --------------------------------------------------------------------------------------
def pivot_steps(t: pd.DataFrame, key: str, label: str, digits: int) -> pd.DataFrame:
    """One row per value of ``key`` (column ``label``), ``mean ± std`` per budget."""
    rows = []
    for k, g in t.groupby(key, sort=True):
        row = {label: k}
        for _, r in g.iterrows():
            row[f"{r.env_steps:.0e} steps"] = beyond.fmt_mean_std(r["mean"], r["std"], digits)
        rows.append(row)
    return pd.DataFrame(rows)


def _terminal_md(term: pd.DataFrame, budget: int) -> pd.DataFrame:
    """The single-reward ablation's table as the report shows it."""
    term_md = term.assign(
        steps=[beyond.fmt_steps(x) for x in term.steps_mean_curve],
        median=[beyond.fmt_steps(x) for x in term.steps_median_seed],
        final=[beyond.fmt_mean_std(m, s, 3) for m, s in zip(term.final_mean, term.final_std)],
        ratio=[f"{x:.3g}" if np.isfinite(x) else "–" for x in term.ratio_to_all_rewards],
        reached=[f"{a}/{b}" for a, b in zip(term.seeds_reaching, term.n_seeds)],
    )[["env", "variant", "target", "steps", "median", "reached", "final", "ratio"]]
    term_md.columns = [
        "env",
        "variant",
        "90 % target",
        "steps (mean curve)",
        "steps (median seed)",
        "seeds reaching",
        f"value at {budget:.0e}",
        "ratio to all rewards",
    ]
    return term_md


def _exact_em_md(etab: pd.DataFrame) -> pd.DataFrame:
    """The last exact-EM iteration of each ``(env, m)``, ``mean ± std``."""
    em_last = etab.sort_values("iteration").groupby(["env", "m"], sort=False).tail(1)
    return em_last.assign(
        value=[beyond.fmt_mean_std(m, s, 3) for m, s in zip(em_last["mean"], em_last["std"])]
    )[["env", "m", "iteration", "value"]]


def _footnote_md(foot: pd.DataFrame) -> str:
    """The footnote checks' largest deviations per variant (or why there are none)."""
    if not len(foot):
        return "(no MDP among the exact-EM envs)"
    return _md_table(
        foot.groupby("variant")[["max_policy_deviation", "max_ratio_spread", "max_rel_dev_from_occupancy"]]
        .max()
        .reset_index()
        .rename(columns=lambda c: c.replace("_", " "))
    )


def _intro_lines(cfg: Mapping, ref_notes: Sequence[str]) -> list[str]:
    n_seeds = int(cfg["seeds"])
    return [
        "# Where SAEM stands: baselines and ablations",
        "",
        f"Configuration `{cfg.get('profile', 'beyond')}`: {n_seeds} reported seeds (0..{n_seeds - 1}), "
        f"hyper-parameters chosen on tuning seeds {cfg['tune_seeds']} with budget {int(cfg['tune_budget']):.0e} steps "
        f"by the mean value at {', '.join(f'{s:.0e}' for s in cfg['score_steps'])} steps. "
        "Values are exact (model-based) values of the policy each method outputs, mean ± std over seeds: "
        "SAEM's π_k and REINFORCE's softmax policy; the greedy policy of Q for the value-based methods. "
        "Episodes start from the start distribution with SAEM's geometric length law (δ per env). "
        + "; ".join(ref_notes)
        + ".",
        "",
    ]


def _baselines_lines(cfg: Mapping, wide: pd.DataFrame, fig_rel: str) -> list[str]:
    return [
        "## Model-free baselines: value at a budget of environment steps",
        "",
        made_by("beyond_learners, beyond_report", "beyond_learners.py --env E --algo A ..."),
        f"Grids: {grids_text(cfg['grids'])}. (MC α = 0 means the sample-mean step 1/N.)",
        "",
        _md_table(wide),
        "",
        f"![value vs steps]({fig_rel}/learners.png)",
        "",
    ]


def _ablation_lines(cfg: Mapping, tables: Mapping[str, pd.DataFrame], fig_rel: str) -> list[str]:
    n_seeds, budget = int(cfg["seeds"]), int(cfg["ablations"]["budget"])
    report_steps = [int(s) for s in cfg["report_steps"]]
    dtab, htab = tables["deltas"], tables["horizons"]
    best_delta = dtab[dtab.env_steps == max(report_steps)].sort_values("mean", ascending=False).iloc[0]
    return [
        "## Single reward (Section 3) vs all rewards (eq. 38)",
        "",
        made_by("beyond_ablation (terminal), beyond_report", "beyond_ablations.py terminal --env E ..."),
        f"SAEM with m = {cfg['ablations']['m']}, the default step sizes, {n_seeds} seeds, budget {budget:.0e} steps. "
        "Target: 90 % of the all-rewards mean value at the budget; steps read on a 40-per-decade grid.",
        "",
        _md_table(_terminal_md(tables["terminal"], budget)),
        "",
        "## Length prior δ on Hallway",
        "",
        made_by("beyond_ablation (delta), beyond_report", "beyond_ablations.py delta --env hallway ..."),
        f"Best δ at {max(report_steps):.0e} steps: **{best_delta.delta_value:g}** "
        f"({beyond.fmt_mean_std(best_delta['mean'], best_delta['std'], 3)}).",
        "",
        _md_table(pivot_steps(dtab, "delta_value", "δ", 3)),
        "",
        "## Finite-horizon variant (Section 5.1) on the chain",
        "",
        made_by("beyond_ablation (horizon), beyond_report", "beyond_ablations.py horizon --env chain ..."),
        "Trajectories of fixed length H + 1. First table: the chain's discounted value (γ = 0.99) of the "
        "learned policy, comparable across H and with V*; second: the variant's own objective, the H-step sum "
        "of eq. 32.",
        "",
        _md_table(pivot_steps(htab, "horizon_value", "H", 1)),
        "",
        _md_table(
            pivot_steps(
                htab.assign(mean=htab.mean_horizon, std=htab.std_horizon),
                "horizon_value",
                "H (H-step sum)",
                2,
            )
        ),
        "",
        "## Exact EM (m → ∞) beside SAEM, by iteration",
        "",
        made_by("beyond_ablation (exact_em), beyond_report", "beyond_ablations.py exact_em --env E ..."),
        "",
        _md_table(_exact_em_md(tables["exact_em"])),
        "",
        f"![ablations]({fig_rel}/ablations.png)",
        "",
    ]


def _footnote_lines(foot: pd.DataFrame) -> list[str]:
    return [
        "## Footnote: π_k ∝ π_{k−1} · Q^{π_{k−1}} in expectation",
        "",
        made_by("beyond_ablation (exact_em)", "beyond_ablations.py exact_em --env chain --footnote-out ..."),
        "For the exact-EM iterates on the chain: largest |E-step update − normalised π·Q| over (x, u), the largest "
        "relative spread across actions of the visit factor E[S]/(π·Q) (0 means the footnote holds exactly), and for "
        "the single-reward model its deviation from (1 − γ)·d_γ(x), the discounted occupancy.",
        "",
        _footnote_md(foot),
        "",
    ]


def report_markdown(
    cfg: Mapping,
    wide: pd.DataFrame,
    tables: Mapping[str, pd.DataFrame],
    ref_notes: Sequence[str],
    fig_rel: str,
) -> str:
    """``results/beyond.md``: the configuration, the baselines' table, each ablation and the
    footnote check, each section naming the rule that made it; figures linked from
    ``fig_rel`` (relative to the report)."""
    lines = (
        _intro_lines(cfg, ref_notes)
        + _baselines_lines(cfg, wide, fig_rel)
        + _ablation_lines(cfg, tables, fig_rel)
        + _footnote_lines(tables["footnote"])
    )
    return "\n".join(lines)


# --------------------------------------------------------------------------------------
# The whole report
# --------------------------------------------------------------------------------------
def write_beyond_report(
    cfg: Mapping,
    *,
    learners: Sequence[str],
    tuning: Sequence[str],
    terminal: Sequence[str],
    delta: str,
    horizon: str,
    exact: Sequence[str],
    footnote: Sequence[str],
    results: str,
    md: str,
    figures: str,
    reference_values: str | None = None,
    solver: str | None = None,
    deep: str | None = None,
) -> None:
    """Read the ``beyond`` rules' outputs and write the report (module docstring).

    ``cfg`` is the ``beyond:`` section of the configuration; ``learners``, ``terminal``,
    ``delta``, ``horizon``, ``exact`` are runs tables (parquet), ``tuning`` and
    ``footnote`` csv files (an empty footnote file is skipped). Writes
    ``results/{baselines,tuning,terminal,deltas,horizons,exact_em,footnote}.csv``, ``md``
    and ``figures/{learners,ablations}.{pdf,png}``, each atomically; ``deep`` (optional,
    ``results/deep.csv``) adds the PPO and RecurrentPPO anchors to the learners figure."""
    report_steps = [int(s) for s in cfg["report_steps"]]
    abl_budget = int(cfg["ablations"]["budget"])
    out = Path(results)
    curves = pd.concat([pd.read_parquet(f) for f in learners], ignore_index=True)
    tuned = pd.concat([pd.read_csv(f) for f in tuning], ignore_index=True)
    refs, ref_notes = reference_lines(list(dict.fromkeys(curves.env)), reference_values, solver)
    table, wide = baselines_tables(curves, report_steps)
    write_csv(table, out / "baselines.csv")
    write_csv(tuned, out / "tuning.csv")
    term_runs = pd.concat([pd.read_parquet(f) for f in terminal], ignore_index=True)
    deltas, horizons = pd.read_parquet(delta), pd.read_parquet(horizon)
    exact_runs = pd.concat([pd.read_parquet(f) for f in exact], ignore_index=True)
    footnotes = [pd.read_csv(f) for f in footnote if Path(f).stat().st_size > 1]
    tables = ablation_tables(term_runs, deltas, horizons, exact_runs, footnotes, report_steps, abl_budget)
    for name, frame in tables.items():
        write_csv(frame, out / f"{name}.csv")
    fig_dir = Path(figures)
    fig_rel = os.path.relpath(fig_dir, Path(md).parent)
    anchors = None if deep is None else pd.read_csv(deep)
    save_figure(beyond.plot_learners(curves, refs, int(cfg["budget"]), anchors), fig_dir / "learners")
    save_figure(
        beyond.plot_ablations(term_runs, deltas, horizons, exact_runs, abl_budget), fig_dir / "ablations"
    )
    write_text_atomic(md, report_markdown(cfg, wide, tables, ref_notes, fig_rel))
