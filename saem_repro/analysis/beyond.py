"""Where SAEM stands: model-free baselines on the same axes, and the paper's
untested statements as ablations.

Everything here is a pure function of its arguments (model, configuration, seeds). The
workflow (``workflow/rules/beyond.smk``) calls these functions from
``workflow/scripts/beyond_*.py`` and :func:`write_report` assembles ``results/beyond.md``.

Conventions:

* The x-axis is environment steps (transitions sampled). A method's value *at a budget*
  ``B`` is the exact value of its policy after the last update that used at most ``B``
  steps (:func:`value_at`): the last SAEM iterate with ``env_steps <= B``, the baseline
  checkpoint at ``B`` (episodes are whole; :func:`saem_repro.learners.baselines.run_baseline`).
* Values are exact (model-based) values in original reward units; ``value`` is the policy
  each method outputs (see :mod:`saem_repro.learners.baselines.runner`), SAEM's ``pi_k``.
* Hyper-parameters are chosen per (problem, method) on a stated grid, on tuning seeds
  disjoint from the reported ones, by the mean over tuning seeds and ``score_steps`` of
  the value at those budgets (ties: first in grid order).
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from numba import njit

from saem_repro.evaluation.expected_statistic import expected_statistic
from saem_repro.evaluation.mdp_value import mdp_policy_q
from saem_repro.evaluation.memoryless_value import make_value_function
from saem_repro.learners import saem as saem_mod
from saem_repro.learners.baselines import METHODS, log_checkpoints, run_baseline
from saem_repro.models.tabular import TabularModel
from saem_repro.sampling import kernels as sampling_kernels
from saem_repro.sampling.sampler import SaemSampler

#: Every algorithm of the comparison, in table order.
ALGOS = ("saem", "mc_egreedy", "mc_softmax", "qlearning", "sarsa_lambda", "reinforce")

CURVE_COLUMNS = ["seed", "iteration", "env_steps", "value", "value_behaviour", "wall_time_s"]


# --------------------------------------------------------------------------------------
# One run of any algorithm, on the env-step axis
# --------------------------------------------------------------------------------------
def eval_steps(budget: int, extra: Sequence[int] = ()) -> np.ndarray:
    """The env-step counts at which runs are evaluated: :func:`log_grid` from 100 to
    ``budget`` at 40 per decade (the finest grid any summary reads: the steps-to-90 % of
    :func:`terminal_summary`; the figures read 10 per decade from 1000) plus ``extra``
    (the configured score and report steps) up to ``budget``."""
    budget = int(budget)
    grid = log_grid(100, budget, per_decade=40) if budget > 100 else np.array([budget], dtype=np.int64)
    extra = np.asarray([int(s) for s in extra if 0 < int(s) <= budget], dtype=np.int64)
    return np.unique(np.concatenate((grid, extra)))


@njit(cache=True)
def _iteration_steps(seed, m, var, budget):
    """``steps[k]``: env steps sampled by SAEM iteration ``k = 1, 2, ...`` of a run with
    ``seed`` (``sum_i (T_i + 1)`` over the lengths drawn from the streams of
    ``iteration_key(seed, k)``, the first word of each trajectory: the policy does not
    enter), for every iteration whose cumulative count stays ``<= budget`` and the first
    one beyond it; ``steps[0] = 0``."""
    out = [np.int64(0)]
    total = np.int64(0)
    k = np.uint64(1)
    while total <= budget:
        n = np.int64(0)
        for t in sampling_kernels.lengths(sampling_kernels.seed_sequence_key(seed, k), m, var):
            n += t + 1
        out.append(n)
        total += n
        k += np.uint64(1)
    return np.array(out)


def saem_curve(
    model: TabularModel,
    *,
    m: int,
    budget: int,
    seed: int,
    delta: float | None,
    steps: Sequence[int],
    schedule: str | None = None,
    variant: str = "infinite",
    horizon: int | None = None,
    objective_steps: Sequence[int] = (),
) -> pd.DataFrame:
    """SAEM up to ``budget`` env steps, evaluated only where a summary reads it.

    The run is :func:`saem_repro.learners.saem.run_saem` with exactly the iterations
    ``k = 1..K`` whose cumulative env steps stay within ``budget`` (an iteration's steps
    are known before it runs: they are its trajectory lengths, each stream's first word,
    :func:`_iteration_steps`; checked against the run's own count). Of its iterates
    ``pi_0..pi_K`` only ``pi_0``, ``pi_K`` and those that :func:`value_at` returns for
    some ``s`` in ``steps`` (the last iterate with ``env_steps <= s``) are evaluated, so
    :func:`value_at` on ``steps`` equals that of a run evaluating every iterate; the
    learning is unchanged. ``value`` is the discounted value (also for the finite
    variant, whose own H-step objective, eq. 32, goes to ``value_horizon`` at the
    iterates read at ``objective_steps``, NaN elsewhere). ``wall_time_s`` is the run's
    learning time, on its last row only (NaN before).
    """
    from saem_repro.evaluation.finite_horizon import FiniteHorizonEvaluator
    from saem_repro.models.registry import default_delta

    m, budget = int(m), int(budget)
    if variant == "infinite" and delta is None and model.discount < 1.0:
        delta = default_delta(model.discount)  # run_saem's default
    run_delta = delta if variant == "infinite" else None
    sampler = SaemSampler(model, variant=variant, delta=run_delta, horizon=horizon)
    cum = np.cumsum(_iteration_steps(np.uint64(seed), m, sampler.variant_params, budget))
    K = int(np.searchsorted(cum, budget, side="right") - 1)  # the last iterate within budget
    res = saem_mod.run_saem(
        model,
        m,
        K,
        seed,
        schedule=schedule or saem_mod.DEFAULT_SCHEDULE,
        delta=run_delta,
        variant=variant,
        horizon=horizon,
        eval_every=max(K, 1),
        keep_policies=True,
    )
    sampled = int(res.table.env_steps.iloc[-1])
    if sampled != int(cum[K]):
        raise RuntimeError(
            f"saem_curve: predicted {int(cum[K])} env steps for {K} iterations, run_saem sampled "
            f"{sampled} (did the kernels' streams change?)"
        )
    cum = cum[: K + 1]

    def read_at(s):
        return np.searchsorted(cum, np.asarray(s, dtype=np.int64), side="right") - 1

    ks = np.unique(np.concatenate(([0, K], read_at(steps)))).astype(np.int64)
    value_of = make_value_function(model)
    values = [value_of(res.policies[k]) for k in ks]
    table = pd.DataFrame(
        {
            "seed": int(seed),
            "iteration": ks,
            "env_steps": cum[ks].astype(np.int64),
            "value": values,
            "value_behaviour": values,
            "wall_time_s": np.where(ks == K, float(res.table.wall_time_s.iloc[-1]), np.nan),
        }
    )
    if variant == "finite":
        objective = FiniteHorizonEvaluator(model, sampler.horizon).value
        wanted = set(read_at(objective_steps).tolist()) if len(objective_steps) else set()
        table["value_horizon"] = [objective(res.policies[k]) if k in wanted else np.nan for k in ks]
    return table


def run_algo(
    model: TabularModel,
    algo: str,
    *,
    seed: int,
    budget: int,
    delta: float | None,
    hp: Mapping,
    variant: str = "infinite",
    horizon: int | None = None,
    extra_steps: Sequence[int] = (),
    objective_steps: Sequence[int] = (),
) -> pd.DataFrame:
    """One run of ``algo`` (``"saem"`` or a baseline) up to ``budget`` env steps;
    columns :data:`CURVE_COLUMNS` (and ``value_horizon`` for the finite variant). SAEM
    uses ``hp["m"]`` and the project's default step sizes
    (:data:`saem_repro.learners.saem.DEFAULT_SCHEDULE`) unless ``hp["schedule"]`` says
    otherwise, and is evaluated on :func:`eval_steps` (:func:`saem_curve`); the baselines
    at their log checkpoints and ``extra_steps`` (the steps a summary reads exactly)."""
    steps = eval_steps(budget, extra_steps)
    if algo == "saem":
        table = saem_curve(
            model,
            m=int(hp["m"]),
            budget=budget,
            seed=seed,
            delta=delta,
            steps=steps,
            schedule=hp.get("schedule"),
            variant=variant,
            horizon=horizon,
            objective_steps=objective_steps,
        )
    else:
        # The baselines' log checkpoints (10 per decade, what the figures read) and the
        # configured steps; two exact evaluations each (learned and behaviour policy).
        extra = [int(x) for x in extra_steps if 0 < int(x) <= budget]
        checkpoints = np.union1d(log_checkpoints(int(budget)), np.asarray(extra, dtype=np.int64))
        table = run_baseline(
            model, algo, seed=seed, max_env_steps=int(budget), delta=delta, checkpoints=checkpoints, **hp
        ).table
    table["seed"] = int(seed)
    extra = ["value_horizon"] if "value_horizon" in table else []
    return table[CURVE_COLUMNS + extra].reset_index(drop=True)


def value_at(curve: pd.DataFrame, steps: Sequence[int], column: str = "value") -> np.ndarray:
    """Value of the last row with ``env_steps <= s`` for each ``s`` (one run's curve)."""
    es = curve["env_steps"].to_numpy()
    idx = np.searchsorted(es, np.asarray(steps), side="right") - 1
    return curve[column].to_numpy()[np.maximum(idx, 0)]


def values_on_grid(curves: pd.DataFrame, steps: Sequence[int], column: str = "value") -> pd.DataFrame:
    """``seed x steps`` matrix of :func:`value_at` (index seed, columns the steps)."""
    return pd.DataFrame(
        {seed: value_at(c.sort_values("env_steps"), steps, column) for seed, c in curves.groupby("seed")},
        index=list(steps),
    ).T


# --------------------------------------------------------------------------------------
# Hyper-parameter choice on tuning seeds
# --------------------------------------------------------------------------------------
def grid_points(grid: Mapping[str, Sequence]) -> list[dict]:
    """Cartesian product of a ``{name: [values]}`` grid, in the order given."""
    names = list(grid)
    return [dict(zip(names, combo)) for combo in itertools.product(*(grid[n] for n in names))]


def tune(
    model: TabularModel,
    algo: str,
    grid: Mapping[str, Sequence],
    *,
    seeds: Sequence[int],
    budget: int,
    score_steps: Sequence[int],
    delta: float | None,
) -> pd.DataFrame:
    """One row per grid point: ``hp`` (JSON), the mean value at each score step and
    ``score`` (their mean), over the tuning ``seeds``."""
    rows = []
    for order, hp in enumerate(grid_points(grid)):
        runs = pd.concat(
            [
                run_algo(model, algo, seed=s, budget=budget, delta=delta, hp=hp, extra_steps=score_steps)
                for s in seeds
            ],
            ignore_index=True,
        )
        vals = values_on_grid(runs, score_steps)
        row = {"algo": algo, "order": order, "hp": json.dumps(hp, sort_keys=True)}
        row.update({f"value_at_{s}": float(vals[s].mean()) for s in score_steps})
        row["score"] = float(vals.to_numpy().mean())
        rows.append(row)
    return pd.DataFrame(rows)


def choose(tuned: pd.DataFrame) -> dict:
    """The grid point with the highest score (the first in grid order on ties)."""
    best = tuned.sort_values(["score", "order"], ascending=[False, True]).iloc[0]
    return json.loads(best["hp"])


# --------------------------------------------------------------------------------------
# Summaries
# --------------------------------------------------------------------------------------
def budget_table(
    curves: pd.DataFrame, steps: Sequence[int], keys: Sequence[str], column: str = "value"
) -> pd.DataFrame:
    """Mean, std and n over seeds of ``column`` at each budget, per group of ``keys``."""
    rows = []
    for key, grp in curves.groupby(list(keys), sort=False):
        vals = values_on_grid(grp, steps, column)
        for s in steps:
            v = vals[s]
            row = dict(zip(keys, key if isinstance(key, tuple) else (key,)))
            row.update({"env_steps": int(s), "mean": v.mean(), "std": v.std(ddof=1), "n": int(v.size)})
            rows.append(row)
    return pd.DataFrame(rows)


def steps_to_fraction(curves: pd.DataFrame, target: float, steps: Sequence[int]) -> tuple[float, list]:
    """First grid step at which the mean curve over seeds reaches ``target`` (NaN if never),
    and the same per seed (NaN where a seed never reaches it within the grid)."""
    vals = values_on_grid(curves, steps)
    mean = vals.mean(axis=0).to_numpy()
    hit = np.flatnonzero(mean >= target)
    first = float(steps[hit[0]]) if hit.size else math.nan
    per_seed = []
    for _, row in vals.iterrows():
        h = np.flatnonzero(row.to_numpy() >= target)
        per_seed.append(float(steps[h[0]]) if h.size else math.nan)
    return first, per_seed


def log_grid(lo: int, hi: int, per_decade: int = 20) -> np.ndarray:
    """Integer step counts, log-spaced from ``lo`` to ``hi`` (both included)."""
    g = np.round(10.0 ** np.arange(math.log10(lo), math.log10(hi) + 1e-9, 1.0 / per_decade)).astype(np.int64)
    return np.unique(np.concatenate((g, [hi])))


# --------------------------------------------------------------------------------------
# Exact EM (m -> infinity) and the footnote's update in expectation
# --------------------------------------------------------------------------------------
def exact_em(
    model: TabularModel,
    iterations: int,
    *,
    delta: float | None,
    variant: str = "infinite",
    schedule: str | None = None,
    tol: float = 1e-6,
) -> tuple[pd.DataFrame, np.ndarray]:
    """SAEM with the sampled statistic replaced by its expectation (the m -> infinity
    limit): ``Q_k = (1 - alpha_k) Q_{k-1} + alpha_k E[S; pi_{k-1}]``, ``pi_k ∝ Q_k``.

    Returns the table ``iteration, value`` (exact value of ``pi_k``) and the policies
    (``(iterations + 1, X, A)``). ``E[S]`` is truncated with entry error ``<= tol``
    (:func:`saem_repro.evaluation.expected_statistic.expected_statistic`).
    """
    steps = saem_mod.parse_schedule(schedule or saem_mod.DEFAULT_SCHEDULE)
    value_of = make_value_function(model)
    pi = model.uniform_policy()
    q = np.zeros_like(pi)
    rows = [(0, value_of(pi))]
    history = [pi]
    for k in range(1, iterations + 1):
        es = expected_statistic(model, pi, variant=variant, delta=delta, tol=tol).S
        q = saem_mod.saem_update_q(q, es, steps(k))
        pi = saem_mod.policy_from_q(q, pi)
        rows.append((k, value_of(pi)))
        history.append(pi)
    return pd.DataFrame(rows, columns=["iteration", "value"]), np.stack(history)


def discounted_occupancy(model: TabularModel, policy: np.ndarray) -> np.ndarray:
    """``d(x) = sum_t gamma^t P(x_t = x; pi)`` of an MDP policy: ``d = (I - gamma P_pi^T)^-1 start``."""
    P_pi = np.einsum("sa,ast->st", policy, model.P)
    return np.linalg.solve(np.eye(model.n_states) - model.discount * P_pi.T, model.start)


def footnote_check(model: TabularModel, policy: np.ndarray, *, variant: str, delta: float | None) -> dict:
    """Compare one expected EM update with the footnote's ``pi ∝ pi_{k-1} Q^{pi_{k-1}}`` (MDP).

    ``ratio[x, u] = E[S][x, u] / (pi(u|x) Q^pi(x, u))`` is the visit-count factor; the
    footnote holds exactly when it does not depend on ``u``. For ``"terminal"`` (eq. 16)
    it is exactly ``(1 - gamma) d(x)`` (:func:`discounted_occupancy`; reported for that variant only). Returns the largest
    deviation of the updated policy from the normalised ``pi Q``, the largest relative
    spread of the ratio across actions, and the largest deviation of the ratio from
    ``(1 - gamma) d(x)``. Scaled rewards (the statistic's units) throughout.
    """
    if model.is_pomdp:
        raise ValueError("footnote_check: Q^pi of a memoryless POMDP policy is not an action-value function")
    es = expected_statistic(model, policy, variant=variant, delta=delta, tol=1e-12).S
    q = mdp_policy_q(model, policy, rewards=model.scaled_rewards())
    target = policy * q
    target = target / target.sum(axis=1, keepdims=True)
    update = es / es.sum(axis=1, keepdims=True)
    ratio = es / (policy * q)
    spread = (ratio.max(axis=1) - ratio.min(axis=1)) / ratio.mean(axis=1)
    factor = (1.0 - model.discount) * discounted_occupancy(model, policy)
    occupancy_dev = float(np.abs(ratio / factor[:, None] - 1.0).max()) if variant == "terminal" else math.nan
    return {
        "variant": variant,
        "delta": float(delta) if delta is not None else float(model.discount),
        "max_policy_deviation": float(np.abs(update - target).max()),
        "max_ratio_spread": float(spread.max()),
        "max_rel_dev_from_occupancy": occupancy_dev,
    }


# --------------------------------------------------------------------------------------
# Formatting
# --------------------------------------------------------------------------------------
def fmt_mean_std(mean: float, std: float, digits: int) -> str:
    if not np.isfinite(mean):
        return "–"
    s = f"{mean:.{digits}f}"
    return s + (f" ± {std:.{digits}f}" if np.isfinite(std) else "")


def fmt_steps(x: float) -> str:
    return "not within the budget" if not np.isfinite(x) else f"{x:.3g}"


def known_algos() -> tuple[str, ...]:
    """Algorithms with a runner: SAEM and :data:`saem_repro.learners.baselines.METHODS`."""
    return ("saem", *METHODS)


# --------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------
def problem(env: str, cfg: Mapping) -> tuple[TabularModel, float | None]:
    """The model of ``env`` and its SAEM length parameter ``delta`` (None: ``delta = gamma``)."""
    from saem_repro.models import load_env

    if env not in cfg["envs"]:
        raise ValueError(f"beyond.envs: no entry for env {env!r}")
    delta = cfg["envs"][env]["delta"]
    return load_env(env), (None if delta == "gamma" else float(delta))


def reported_seeds(cfg: Mapping) -> list[int]:
    """Seeds ``0 .. beyond.seeds - 1``; the tuning seeds must not overlap them."""
    seeds = list(range(int(cfg["seeds"])))
    overlap = sorted(set(seeds) & set(int(s) for s in cfg["tune_seeds"]))
    if overlap:
        raise ValueError(f"beyond.tune_seeds: seed {overlap[0]} is also a reported seed (0..{seeds[-1]})")
    return seeds


# --------------------------------------------------------------------------------------
# Summaries of the ablations
# --------------------------------------------------------------------------------------
def terminal_summary(runs: pd.DataFrame, budget: int, fraction: float = 0.9) -> pd.DataFrame:
    """Per env and variant: env steps for the mean curve over seeds to reach ``fraction`` of
    the all-rewards (``infinite``) mean value at ``budget``, the per-seed median and count
    of seeds reaching it, the final mean ± std, and the ratio to the all-rewards steps."""
    grid = log_grid(100, budget, per_decade=40)
    rows = []
    for env, g in runs.groupby("env", sort=False):
        ref = values_on_grid(g[g.variant_name == "infinite"], [budget])[budget].mean()
        target = fraction * ref
        for variant, gv in g.groupby("variant_name", sort=False):
            first, per_seed = steps_to_fraction(gv, target, grid)
            final = values_on_grid(gv, [budget])[budget]
            per = np.array(per_seed)
            rows.append(
                {
                    "env": env,
                    "variant": variant,
                    "target": target,
                    "steps_mean_curve": first,
                    # Seeds that never reach the target count as infinitely late.
                    "steps_median_seed": float(np.median(np.where(np.isfinite(per), per, np.inf))),
                    "seeds_reaching": int(np.isfinite(per).sum()),
                    "n_seeds": int(per.size),
                    "final_mean": float(final.mean()),
                    "final_std": float(final.std(ddof=1)),
                }
            )
    out = pd.DataFrame(rows)
    base = out[out.variant == "infinite"].set_index("env")["steps_mean_curve"]
    out["ratio_to_all_rewards"] = out["steps_mean_curve"] / out["env"].map(base)
    return out


# --------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------
LABELS = {
    "saem": "SAEM",
    "mc_egreedy": "MC control, ε-greedy",
    "mc_softmax": "MC control, softmax",
    "qlearning": "Q-learning, ε-greedy",
    "sarsa_lambda": "Sarsa(λ), memoryless",
    "reinforce": "REINFORCE + baseline",
}


def plot_learners(
    curves: pd.DataFrame,
    references: Mapping[str, Sequence[tuple[str, float]]],
    budget: int,
    deep: pd.DataFrame | None = None,
):
    """Value against env steps, mean ± std over seeds, every algorithm, one panel per env;
    ``references[env]`` = ``[(label, value), ...]`` drawn as horizontal lines; ``deep`` (the
    ``results/deep.csv`` table, optional) adds the PPO and RecurrentPPO means."""
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    from saem_repro.analysis.deep_report import draw_anchors
    from saem_repro.analysis.plotting import STYLE_PATH

    envs = list(dict.fromkeys(curves["env"]))
    grid = log_grid(1000, budget, per_decade=10)
    with plt.style.context(STYLE_PATH, after_reset=True):
        fig = Figure(figsize=(5.2 * len(envs), 3.9), layout="constrained")
        axes = fig.subplots(1, len(envs), squeeze=False)[0]
        for ax, env in zip(axes, envs):
            ge = curves[curves.env == env]
            for i, algo in enumerate(a for a in ALGOS if a in set(ge.algo)):
                vals = values_on_grid(ge[ge.algo == algo], grid)
                mean, std = vals.mean(axis=0).to_numpy(), vals.std(axis=0, ddof=1).to_numpy()
                color = f"C{i}"
                ax.plot(
                    grid,
                    mean,
                    color=color,
                    label=LABELS.get(algo, algo),
                    linewidth=1.6 if algo == "saem" else 1.1,
                )
                ax.fill_between(grid, mean - std, mean + std, color=color, alpha=0.12, linewidth=0)
            draw_anchors(ax, deep, env)
            for j, (label, value) in enumerate(references.get(env, [])):
                ax.axhline(
                    value,
                    color="black",
                    linestyle=("--", ":", "-.")[j % 3],
                    linewidth=0.9,
                    label=f"{label} = {value:.3g}",
                )
            ax.set_xscale("log")
            ax.set_xlim(grid[0], grid[-1])
            ax.set_xlabel("environment steps")
            ax.set_ylabel("value of the learned policy")
            ax.set_title(env)
            ax.legend(fontsize=6.5, loc="best")
    return fig


def plot_ablations(
    terminal: pd.DataFrame, deltas: pd.DataFrame, horizons: pd.DataFrame, exact: pd.DataFrame, budget: int
):
    """Four panels: single- vs all-rewards SAEM (per env), delta on Hallway, H on the chain,
    exact EM beside SAEM by iteration (the first env of ``exact``)."""
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    from saem_repro.analysis.plotting import STYLE_PATH

    grid = log_grid(1000, budget, per_decade=10)

    def band(ax, g, label, color):
        vals = values_on_grid(g, grid)
        mean, std = vals.mean(axis=0).to_numpy(), vals.std(axis=0, ddof=1).to_numpy()
        ax.plot(grid, mean, color=color, label=label, linewidth=1.1)
        ax.fill_between(grid, mean - std, mean + std, color=color, alpha=0.12, linewidth=0)

    panels = [("terminal", e) for e in dict.fromkeys(terminal.env)] + [("delta", None), ("horizon", None)]
    panels += [("exact", e) for e in dict.fromkeys(exact.env)]
    with plt.style.context(STYLE_PATH, after_reset=True):
        ncol = 3
        nrow = int(math.ceil(len(panels) / ncol))
        fig = Figure(figsize=(4.2 * ncol, 3.3 * nrow), layout="constrained")
        axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
        for ax, (kind, env) in zip(axes, panels):
            if kind == "terminal":
                g = terminal[terminal.env == env]
                for i, (v, gv) in enumerate(g.groupby("variant_name", sort=False)):
                    band(
                        ax,
                        gv,
                        {"infinite": "all rewards (eq. 38)", "terminal": "single reward (eq. 16)"}[v],
                        f"C{i}",
                    )
                ax.set_title(f"{env}: single vs all rewards")
            elif kind == "delta":
                for i, (d, gd) in enumerate(deltas.groupby("delta_value")):
                    band(ax, gd, f"δ = {d:g}", f"C{i}")
                ax.set_title(f"{deltas.env.iloc[0]}: length prior δ")
            elif kind == "horizon":
                for i, (h, gh) in enumerate(horizons.groupby("horizon_value")):
                    band(ax, gh, f"H = {h}", f"C{i}")
                ax.set_title(f"{horizons.env.iloc[0]}: finite horizon H")
            else:
                g = exact[exact.env == env]
                for i, (mm, gm) in enumerate(g.groupby("m", sort=False)):
                    stats = gm.groupby("iteration")["value"].agg(["mean", "std"])
                    k = stats.index.to_numpy()
                    if mm == "exact":
                        ax.plot(k, stats["mean"], color="black", linewidth=1.6, label="exact EM (m → ∞)")
                    else:
                        ax.plot(k, stats["mean"], color=f"C{i}", linewidth=1.0, label=f"SAEM m = {mm}")
                        ax.fill_between(
                            k,
                            stats["mean"] - stats["std"],
                            stats["mean"] + stats["std"],
                            color=f"C{i}",
                            alpha=0.12,
                            linewidth=0,
                        )
                ax.set_xlabel("SAEM iteration k")
                ax.set_ylabel("value")
                ax.set_title(f"{env}: exact EM vs SAEM")
                ax.legend(fontsize=6.5, loc="lower right")
                continue
            ax.set_xscale("log")
            ax.set_xlabel("environment steps")
            ax.set_ylabel("value")
            ax.legend(fontsize=6.5, loc="lower right")
        for ax in axes[len(panels) :]:
            ax.set_visible(False)
    return fig
