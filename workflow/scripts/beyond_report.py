"""Tables (results/beyond/*.csv, results/beyond.md) and figures (figures/beyond/) of issue 11.

    python workflow/scripts/beyond_report.py --config-json J --learners R1.parquet ... \
        --tuning T1.csv ... --terminal A.parquet ... --delta D.parquet --horizon H.parquet \
        --exact E.parquet ... --footnote F.csv ... --results results/beyond --md results/beyond.md \
        --figures figures/beyond [--reference-values results/reference_values.csv] [--solver S.csv]

Optional reference files (the memoryless optimum, the point-based solver's value) are used
when they exist and named as missing in the report otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from saem_repro.analysis import beyond
from saem_repro.analysis.plotting import save_figure
from saem_repro.io import write_csv, write_text_atomic
from saem_repro.models import load_env
from saem_repro.planners.mdp import optimal_mdp

MAKE = "snakemake --cores 2 beyond"


def _cmd(rule: str, script: str) -> str:
    return f"Made by `{MAKE}` (rule `{rule}`, `python workflow/scripts/{script}`)."


def _references(envs, args) -> tuple[dict, list[str]]:
    refs, notes = {}, []
    for env in envs:
        model = load_env(env)
        v_star = float(model.start @ optimal_mdp(model)[0])
        label = "V*" if not model.is_pomdp else "V* of the underlying MDP"
        refs[env] = [(label, v_star)]
    path = Path(args.reference_values) if args.reference_values else None
    if path and path.is_file():
        table = pd.read_csv(path)  # saem_repro.analysis.references: env, reference, value, method
        for env in envs:
            rows = table[(table.env == env) & (table.reference == "best_stochastic_memoryless")]
            if len(rows):
                refs[env].append(("best memoryless policy", float(rows["value"].iloc[0])))
        notes.append(f"memoryless optimum read from `{path}`")
    else:
        notes.append(f"memoryless optimum: `{path}` not available when this report was made")
    spath = Path(args.solver) if args.solver else None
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


def _md_table(frame: pd.DataFrame) -> str:
    return frame.to_markdown(index=False)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config-json", required=True)
    for name in ("learners", "tuning", "terminal", "exact", "footnote"):
        p.add_argument(f"--{name}", nargs="+", required=True)
    p.add_argument("--delta", required=True)
    p.add_argument("--horizon", required=True)
    p.add_argument("--results", required=True)
    p.add_argument("--md", required=True)
    p.add_argument("--figures", required=True)
    p.add_argument("--reference-values")
    p.add_argument("--solver")
    args = p.parse_args(argv)
    cfg = json.loads(args.config_json)
    budget = int(cfg["budget"])
    report_steps = [int(s) for s in cfg["report_steps"]]
    out = Path(args.results)

    curves = pd.concat([pd.read_parquet(f) for f in args.learners], ignore_index=True)
    tuning = pd.concat([pd.read_csv(f) for f in args.tuning], ignore_index=True)
    envs = list(dict.fromkeys(curves.env))
    refs, ref_notes = _references(envs, args)

    # -- baselines table ---------------------------------------------------------------
    table = beyond.budget_table(curves, report_steps, ["env", "algo"])
    hp = curves.groupby(["env", "algo"])["hp"].first()
    table["hp"] = [hp.loc[(e, a)] for e, a in zip(table.env, table.algo)]
    write_csv(table, out / "baselines.csv")
    write_csv(tuning, out / "tuning.csv")
    wide_rows = []
    for (env, algo), g in table.groupby(["env", "algo"], sort=False):
        digits = 1 if env == "chain" else 3
        row = {"env": env, "method": beyond.LABELS.get(algo, algo)}
        for _, r in g.iterrows():
            row[f"{r.env_steps:.0e} steps"] = beyond.fmt_mean_std(r["mean"], r["std"], digits)
        row["chosen hyper-parameters"] = ", ".join(f"{k} = {v:g}" for k, v in json.loads(r.hp).items())
        wide_rows.append(row)
    order = {a: i for i, a in enumerate(beyond.ALGOS)}
    wide = pd.DataFrame(wide_rows)
    wide["_o"] = [order.get(next(k for k, v in beyond.LABELS.items() if v == m), 99) for m in wide.method]
    wide = wide.sort_values(["env", "_o"]).drop(columns="_o")

    grids = "; ".join(
        f"{beyond.LABELS.get(a, a)}: "
        + ", ".join(f"{k} ∈ {{{', '.join(f'{x:g}' for x in v)}}}" for k, v in g.items())
        for a, g in cfg["grids"].items()
    )

    # -- ablations ---------------------------------------------------------------------
    term_runs = pd.concat([pd.read_parquet(f) for f in args.terminal], ignore_index=True)
    abl_budget = int(cfg["ablations"]["budget"])
    term = beyond.terminal_summary(term_runs, abl_budget)
    write_csv(term, out / "terminal.csv")
    deltas = pd.read_parquet(args.delta)
    dtab = beyond.budget_table(deltas, report_steps, ["env", "delta_value"])
    write_csv(dtab, out / "deltas.csv")
    horizons = pd.read_parquet(args.horizon)
    htab = beyond.budget_table(horizons, report_steps, ["env", "horizon_value"])
    hobj = beyond.budget_table(horizons, report_steps, ["env", "horizon_value"], column="value_horizon")
    htab = htab.merge(
        hobj.rename(columns={"mean": "mean_horizon", "std": "std_horizon"})[
            ["env", "horizon_value", "env_steps", "mean_horizon", "std_horizon"]
        ],
        on=["env", "horizon_value", "env_steps"],
    )
    write_csv(htab, out / "horizons.csv")
    exact = pd.concat([pd.read_parquet(f) for f in args.exact], ignore_index=True)
    etab = (
        exact.groupby(["env", "m", "iteration"], sort=False)["value"]
        .agg(["mean", "std", "count"])
        .reset_index()
    )
    write_csv(etab, out / "exact_em.csv")
    foot = [pd.read_csv(f) for f in args.footnote if Path(f).stat().st_size > 1]
    foot = pd.concat(foot, ignore_index=True) if foot else pd.DataFrame()
    write_csv(foot, out / "footnote.csv")

    # -- figures -----------------------------------------------------------------------
    fig_dir = Path(args.figures)
    fig_rel = os.path.relpath(fig_dir, Path(args.md).parent)
    save_figure(beyond.plot_learners(curves, refs, budget), fig_dir / "learners")
    save_figure(beyond.plot_ablations(term_runs, deltas, horizons, exact, abl_budget), fig_dir / "ablations")

    # -- markdown ----------------------------------------------------------------------
    def pivot(t, key, label, digits):
        rows = []
        for k, g in t.groupby(key, sort=True):
            row = {label: k}
            for _, r in g.iterrows():
                row[f"{r.env_steps:.0e} steps"] = beyond.fmt_mean_std(r["mean"], r["std"], digits)
            rows.append(row)
        return pd.DataFrame(rows)

    best_delta = dtab[dtab.env_steps == max(report_steps)].sort_values("mean", ascending=False).iloc[0]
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
        f"value at {abl_budget:.0e}",
        "ratio to all rewards",
    ]
    em_last = etab.sort_values("iteration").groupby(["env", "m"], sort=False).tail(1)
    em_md = em_last.assign(
        value=[beyond.fmt_mean_std(m, s, 3) for m, s in zip(em_last["mean"], em_last["std"])]
    )[["env", "m", "iteration", "value"]]
    n_seeds = int(cfg["seeds"])
    lines = [
        "# Where SAEM stands: baselines and ablations (issue 11)",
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
        "## Model-free baselines: value at a budget of environment steps",
        "",
        _cmd("beyond_learners, beyond_report", "beyond_learners.py --env E --algo A ..."),
        f"Grids: {grids}. (MC α = 0 means the sample-mean step 1/N.)",
        "",
        _md_table(wide),
        "",
        f"![value vs steps]({fig_rel}/learners.png)",
        "",
        "## Single reward (Section 3) vs all rewards (eq. 38)",
        "",
        _cmd("beyond_ablation (terminal), beyond_report", "beyond_ablations.py terminal --env E ..."),
        f"SAEM with m = {cfg['ablations']['m']}, the default step sizes, {n_seeds} seeds, budget {abl_budget:.0e} steps. "
        "Target: 90 % of the all-rewards mean value at the budget; steps read on a 40-per-decade grid.",
        "",
        _md_table(term_md),
        "",
        "## Length prior δ on Hallway",
        "",
        _cmd("beyond_ablation (delta), beyond_report", "beyond_ablations.py delta --env hallway ..."),
        f"Best δ at {max(report_steps):.0e} steps: **{best_delta.delta_value:g}** "
        f"({beyond.fmt_mean_std(best_delta['mean'], best_delta['std'], 3)}).",
        "",
        _md_table(pivot(dtab, "delta_value", "δ", 3)),
        "",
        "## Finite-horizon variant (Section 5.1) on the chain",
        "",
        _cmd("beyond_ablation (horizon), beyond_report", "beyond_ablations.py horizon --env chain ..."),
        "Trajectories of fixed length H + 1. First table: the chain's discounted value (γ = 0.99) of the "
        "learned policy, comparable across H and with V*; second: the variant's own objective, the H-step sum "
        "of eq. 32.",
        "",
        _md_table(pivot(htab, "horizon_value", "H", 1)),
        "",
        _md_table(
            pivot(
                htab.assign(mean=htab.mean_horizon, std=htab.std_horizon),
                "horizon_value",
                "H (H-step sum)",
                2,
            )
        ),
        "",
        "## Exact EM (m → ∞) beside SAEM, by iteration",
        "",
        _cmd("beyond_ablation (exact_em), beyond_report", "beyond_ablations.py exact_em --env E ..."),
        "",
        _md_table(em_md),
        "",
        f"![ablations]({fig_rel}/ablations.png)",
        "",
        "## Footnote: π_k ∝ π_{k−1} · Q^{π_{k−1}} in expectation",
        "",
        _cmd("beyond_ablation (exact_em)", "beyond_ablations.py exact_em --env chain --footnote-out ..."),
        "For the exact-EM iterates on the chain: largest |E-step update − normalised π·Q| over (x, u), the largest "
        "relative spread across actions of the visit factor E[S]/(π·Q) (0 means the footnote holds exactly), and for "
        "the single-reward model its deviation from (1 − γ)·d_γ(x), the discounted occupancy.",
        "",
        _md_table(
            foot.groupby("variant")[
                ["max_policy_deviation", "max_ratio_spread", "max_rel_dev_from_occupancy"]
            ]
            .max()
            .reset_index()
            .rename(columns=lambda c: c.replace("_", " "))
        )
        if len(foot)
        else "(no MDP among the exact-EM envs)",
        "",
    ]
    write_text_atomic(args.md, "\n".join(lines))
    print(f"wrote {args.md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
