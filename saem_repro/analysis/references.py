"""Reference values each environment's SAEM runs are judged against (``reference_values.csv``).

One row per (env, reference): ``env, reference, value, method``, values in the original
reward units.

* every env: ``uniform`` (the initial policy of every run) and the reward map
  ``reward_offset`` / ``reward_scale`` (``r01 = (r - offset) / scale``, eq. 5);
* an MDP: ``optimal`` = ``V*`` of the start distribution (exact policy iteration), which
  is also the best memoryless value since a memoryless policy of an MDP sees the state;
* a POMDP: ``best_deterministic_memoryless`` (local search), ``best_stochastic_memoryless``
  (exact-gradient ascent, the reference of every "within 1 %") with the median, minimum
  and maximum over restarts, and ``mdp_optimum`` (the fully observable MDP from the same
  start, an upper bound for any policy).

:func:`best_reference` picks the value a run's "within 1 % of the reference" uses.
"""

from __future__ import annotations

import pandas as pd

from saem_repro.evaluation.memoryless_value import policy_value
from saem_repro.models.tabular import TabularModel
from saem_repro.planners.mdp import optimal_mdp
from saem_repro.planners.memoryless import best_deterministic_memoryless, best_stochastic_memoryless

__all__ = ["REFERENCE_COLUMNS", "reference_values", "best_reference"]

REFERENCE_COLUMNS = ["env", "reference", "value", "method"]
#: The reference "within 1 %" is measured against, by kind of model.
BEST = {"mdp": "optimal", "pomdp": "best_stochastic_memoryless"}


def reference_values(
    model: TabularModel, env: str, restarts: int = 40, det_starts: int = 30, seed: int = 0
) -> pd.DataFrame:
    """The rows of ``reference_values.csv`` for one environment (see the module docstring)."""
    offset, scale = model.reward_scaling()
    rows = [
        (env, "uniform", policy_value(model, model.uniform_policy()), "exact value of the uniform policy"),
        (env, "reward_offset", offset, "rewards mapped into [0, 1] as r01 = (r - offset) / scale (eq. 5)"),
        (env, "reward_scale", scale, "rewards mapped into [0, 1] as r01 = (r - offset) / scale (eq. 5)"),
    ]
    v_mdp = float(model.start @ optimal_mdp(model)[0])
    if not model.is_pomdp:
        rows.append((env, "optimal", v_mdp, "V* of the start distribution, exact policy iteration"))
        return pd.DataFrame(rows, columns=REFERENCE_COLUMNS)
    det = best_deterministic_memoryless(model, n_starts=det_starts, seed=seed)
    stoch = best_stochastic_memoryless(model, n_restarts=restarts, seed=seed)
    lbfgs = f"exact-gradient L-BFGS on softmax logits, {restarts} random restarts (seed {seed})"
    rows += [
        (
            env,
            "best_deterministic_memoryless",
            det.best,
            f"best of {det_starts} local searches over one-observation action changes (seed {seed}); "
            f"{int((det.values >= det.best - 1e-9).sum())}/{det_starts} reach it",
        ),
        (
            env,
            "best_stochastic_memoryless",
            max(stoch.best, det.best),
            f"{lbfgs}: best"
            + (
                ""
                if stoch.best >= det.best
                else " (below the deterministic optimum, which is reported instead)"
            ),
        ),
        (env, "stochastic_restarts_median", stoch.median, f"{lbfgs}: median over restarts"),
        (env, "stochastic_restarts_min", float(stoch.values.min()), f"{lbfgs}: worst restart"),
        (
            env,
            "stochastic_restarts_at_best",
            float((stoch.values >= stoch.best - 1e-6 * abs(stoch.best)).sum()),
            f"{lbfgs}: restarts within 1e-6 (relative) of the best",
        ),
        (env, "mdp_optimum", v_mdp, "fully observable MDP optimum from the same start (an upper bound)"),
    ]
    return pd.DataFrame(rows, columns=REFERENCE_COLUMNS)


def best_reference(references: pd.DataFrame, env: str) -> tuple[float, str]:
    """``(value, name)`` of the reference a run of ``env`` is judged against."""
    sub = references[references["env"] == env].set_index("reference")["value"]
    for name in (BEST["mdp"], BEST["pomdp"]):
        if name in sub.index:
            return float(sub[name]), name
    raise KeyError(f"reference_values: no optimum for env {env!r}")
