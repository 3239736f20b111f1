"""The SAEM loop of Section 5.2: optimistic policy iteration by mixture learning.

Each iteration ``k = 1, 2, ...``

1. samples ``m`` trajectories from the MDP/POMDP with the previous policy ``pi_{k-1}`` and
   computes the importance-weighted count statistic ``S_k`` (the last term of eq. 38,
   weights of eq. 30; :class:`saem_repro.sampling.sampler.SaemSampler`);
2. smooths it into the action-value table (eq. 38, :func:`saem_update_q`)::

       Q_k = (1 - alpha_k) Q_{k-1} + alpha_k S_k

3. maximises ``F_k(pi) = sum_xu Q_k(x, u) log pi_ux`` (eq. 39), i.e. normalises each row
   (eq. 40, :func:`policy_from_q`)::

       pi_k(u | x) ∝ Q_k(x, u)

The paper leaves open the step sizes ``alpha_k``, the initial table ``Q_0`` and the number
of iterations; all three are parameters here (see ``paper_notes.md`` for the sweep that
chose the defaults).
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from saem_repro.errors import ArgumentError, check_int, check_real
from saem_repro.evaluation.finite_horizon import FiniteHorizonEvaluator
from saem_repro.evaluation.memoryless_value import make_value_function
from saem_repro.learners.base import FunctionLearner, LearningResult
from saem_repro.learners.saem_kernels import saem_iterations
from saem_repro.models.registry import resolve_delta
from saem_repro.models.tabular import TabularModel
from saem_repro.sampling.sampler import SaemSampler, iteration_key

#: Default step-size schedule, chosen by the sweep recorded in paper_notes.md.
DEFAULT_SCHEDULE = "constant:0.7"


# --------------------------------------------------------------------------------------
# Step sizes
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StepSizes:
    """A step-size schedule ``alpha_k``, ``k >= 1``, parsed from a short text spec.

    Specs:

    * ``constant:c`` -- ``alpha_k = c`` for ``c`` in (0, 1]; ``constant:1`` is plain
      (non-smoothed) Monte Carlo EM: ``Q_k = S_k``.
    * ``power:p`` -- ``alpha_k = k**-p`` for ``p`` in (0, 1]. For ``p`` in (1/2, 1] this meets
      the stochastic-approximation conditions ``sum alpha = inf``, ``sum alpha^2 < inf``
      that the SAEM convergence theorem (Delyon et al., 1999) assumes.
    * ``burnin:K,power:p`` -- ``alpha_k = 1`` for ``k <= K``, then ``(k - K + 1)**-p``: a
      burn-in of plain EM steps followed by a decaying, convergent schedule.
    * ``offset:K,power:p`` -- ``alpha_k = ((k + K) / (1 + K))**-p``, i.e. ``(k + K)**-p``
      rescaled so that ``alpha_1 = 1``: close to 1 for ``k << K``, then decaying like
      ``k**-p`` (the SA conditions hold for ``p`` in (1/2, 1]); ``0 < alpha_k < 1`` for
      every ``k >= 2``.
    """

    spec: str
    kind: str
    value: float
    burnin: int = 0
    offset: int = 0

    def __call__(self, k: int) -> float:
        if k < 1:
            raise ValueError(f"step sizes are defined for k >= 1, got k={k}")
        if self.kind == "constant":
            return self.value
        if self.offset:
            return float(((k + self.offset) / (1.0 + self.offset)) ** -self.value)
        if k <= self.burnin:
            return 1.0
        return float((k - self.burnin + (1 if self.burnin else 0)) ** -self.value)

    @property
    def satisfies_sa_conditions(self) -> bool:
        """True when ``sum alpha_k = inf`` and ``sum alpha_k^2 < inf``."""
        return self.kind == "power" and 0.5 < self.value <= 1.0

    @property
    def smooths(self) -> bool:
        """True when ``0 < alpha_k < 1`` for every ``k >= 2`` (Section 3's condition on SAEM;
        ``alpha_1`` may be 1 because ``Q_0`` carries no information)."""
        if self.kind == "constant":
            return self.value < 1.0
        return self.burnin <= 1


_SPEC = re.compile(r"^(?:(?P<prefix>burnin|offset):(?P<K>\d+),)?(?P<kind>constant|power):(?P<v>[0-9.eE+-]+)$")


def parse_schedule(spec: str) -> StepSizes:
    """Parse a step-size spec (see :class:`StepSizes`); raises :class:`~saem_repro.errors.ArgumentError` naming it."""
    match = _SPEC.match(spec.strip())
    if not match:
        raise ArgumentError(
            f"schedule {spec!r}: expected 'constant:c', 'power:p', 'burnin:K,power:p' or 'offset:K,power:p'"
        )
    kind = match["kind"]
    try:
        value = float(match["v"])
    except ValueError:
        raise ArgumentError(f"schedule {spec!r}: {match['v']!r} is not a number") from None
    burnin = int(match["K"] or 0) if match["prefix"] == "burnin" else 0
    offset = int(match["K"] or 0) if match["prefix"] == "offset" else 0
    if kind == "constant" and not 0.0 < value <= 1.0:
        raise ArgumentError(f"schedule {spec!r}: constant step size must be in (0, 1]")
    if kind == "power" and not 0.0 < value <= 1.0:
        raise ArgumentError(f"schedule {spec!r}: power exponent must be in (0, 1]")
    if match["prefix"] and kind != "power":
        raise ArgumentError(f"schedule {spec!r}: a {match['prefix']} is followed by a power schedule")
    return StepSizes(spec=spec.strip(), kind=kind, value=value, burnin=burnin, offset=offset)


# --------------------------------------------------------------------------------------
# Eq. (38) and eq. (40)
# --------------------------------------------------------------------------------------
def saem_update_q(q_prev: np.ndarray, statistic: np.ndarray, alpha: float) -> np.ndarray:
    """Eq. (38): ``Q_k = (1 - alpha_k) Q_{k-1} + alpha_k S_k``.

    Parameters
    ----------
    q_prev, statistic : numpy.ndarray, shape (n_inputs, n_actions)
        ``Q_{k-1}`` and ``S_k``.
    alpha : float
        ``alpha_k`` in (0, 1].

    Returns
    -------
    numpy.ndarray, shape (n_inputs, n_actions)
        ``Q_k`` (a new array).
    """
    return (1.0 - alpha) * q_prev + alpha * statistic


def policy_from_q(
    q: np.ndarray, previous_policy: np.ndarray, statistic: np.ndarray | None = None
) -> np.ndarray:
    """Eq. (40): ``pi_k(u | x) ∝ Q_k(x, u)``, the M-step maximiser of eq. (39).

    A row of ``Q_k`` with no mass (an input never reached with a reward so far) carries
    no information; it keeps its previous policy instead of becoming undefined. Given the
    ``statistic`` ``S_k``, a row whose ``S_k`` row is zero keeps its previous policy too:
    there ``Q_k = (1 - alpha_k) Q_{k-1}`` (eq. 38), and eq. (40) is scale-invariant, so
    ``pi_k = pi_{k-1}`` exactly; recomputing it would only add rounding (and, in the
    compiled loop, a rebuild of the sampling tables).

    Parameters
    ----------
    q : numpy.ndarray, shape (n_inputs, n_actions)
        ``Q_k`` (non-negative).
    previous_policy : numpy.ndarray, shape (n_inputs, n_actions)
        ``pi_{k-1}``.
    statistic : numpy.ndarray, shape (n_inputs, n_actions), optional
        ``S_k``; omitted, every row with mass is renormalised.

    Returns
    -------
    numpy.ndarray, shape (n_inputs, n_actions)
        ``pi_k``.
    """
    totals = q.sum(axis=1, keepdims=True)
    update = totals[:, 0] > 0.0
    if statistic is not None:
        update &= np.any(statistic != 0.0, axis=1)
    policy = previous_policy.copy()
    policy[update] = q[update] / totals[update]
    return policy


# --------------------------------------------------------------------------------------
# The loop
# --------------------------------------------------------------------------------------
@dataclass
class SaemResult(LearningResult):
    """Outcome of :func:`run_saem` (a :class:`~saem_repro.learners.base.LearningResult`).

    ``table`` has one row per iteration (0 = the initial policy): ``iteration``, ``value``
    (exact value of ``pi_k`` in original reward units: the discounted value, eq. 1, or for
    ``variant="finite"`` the H-step sum of eq. 32), ``env_steps`` (cumulative
    transitions sampled), ``wall_time_s`` (cumulative sampling + update time, excluding
    the exact evaluation, which is not part of the algorithm) and the run parameters.
    ``policy`` is ``pi_K`` (shape ``(n_policy_inputs, n_actions)``), ``q`` is ``Q_K`` (same
    shape) and ``policies`` (with ``keep_policies``) stacks ``pi_0 .. pi_K``.
    """

    q: np.ndarray | None = None
    policies: np.ndarray | None = None


def run_parameters(model, sampler, env_name, m, seed, schedule: str, q0, iterations) -> dict:
    """The run-parameter columns that lead every SAEM table, in their order."""
    return {
        "env": env_name or model.name,
        "m": int(m),
        "seed": int(seed),
        "schedule": schedule,
        "delta": float(sampler.delta),
        "gamma": float(model.discount),
        "variant": sampler.variant,
        "horizon": int(sampler.horizon) if sampler.horizon is not None else -1,
        "q0": float(q0),
        "iterations": int(iterations),
    }


def check_run_options(iterations, eval_every, q0, schedule: str) -> tuple[int, int, float, StepSizes]:
    """The checked options every SAEM learner shares, in the order they are checked:
    ``iterations >= 0``, ``eval_every >= 1``, ``q0 >= 0`` (``Q`` is a weighted count) and
    the parsed ``schedule``."""
    return (
        check_int("iterations", iterations, low=0),
        check_int("eval_every", eval_every, low=1),
        check_real("q0", q0, low=0.0),
        parse_schedule(schedule),
    )


def prepend_columns(table: pd.DataFrame, params: dict) -> None:
    """Insert one constant column per ``params`` item at the front of ``table``, in order."""
    for i, (key, val) in enumerate(params.items()):
        table.insert(i, key, val)


def run_saem(
    model: TabularModel,
    m: int,
    iterations: int,
    seed: int,
    *,
    schedule: str = DEFAULT_SCHEDULE,
    delta: float | None = None,
    variant: str = "infinite",
    horizon: int | None = None,
    q0: float = 0.0,
    env_name: str | None = None,
    keep_policies: bool = False,
    progress: Callable[[int], None] | None = None,
    eval_every: int = 1,
) -> SaemResult:
    """Run SAEM (Section 5.2) from the uniform policy for ``iterations`` iterations.

    ``q0`` is the constant initial table ``Q_0``; with ``alpha_1 = 1`` it has no effect.
    ``delta`` None means the registry's default for a model given directly,
    :func:`saem_repro.models.registry.resolve_delta` (0.99 for ``gamma <= 0.99``, as the
    CLI and the workflow) for the ``"infinite"`` variant; the other variants ignore it.
    The run is a pure function of its arguments: iteration ``k`` draws its trajectories
    from the stream ``iteration_key(seed, k)``. ``eval_every = K`` evaluates (and gives a
    row of ``table`` to) only the iterates ``k`` with ``k % K == 0`` and the last one; the
    learning itself is unchanged, so those rows equal the rows of a ``K = 1`` run.

    Parameters
    ----------
    model : TabularModel
        The MDP or POMDP; its rewards are scaled into [0, 1] for sampling (eq. 5).
    m : int
        Trajectories per iteration (> 0).
    iterations : int
        Iterations ``K`` after the initial policy (>= 0).
    seed : int
        Non-negative seed of the run's random streams.
    schedule : str
        Step sizes ``alpha_k`` (:class:`StepSizes`).
    delta : float, optional
        Length-prior parameter of ``variant="infinite"``, ``gamma <= delta < 1``
        (default: :func:`saem_repro.models.registry.resolve_delta`).
    variant : {"infinite", "finite", "terminal"}
        The mixture model (:class:`~saem_repro.sampling.sampler.SaemSampler`).
    horizon : int, optional
        ``H`` of ``variant="finite"`` (required there).
    q0 : float
        Constant initial table ``Q_0`` (>= 0).
    env_name : str, optional
        The ``env`` column (default ``model.name``).
    keep_policies : bool
        Also return every iterate ``pi_0 .. pi_K``.
    progress : callable, optional
        Called with ``k`` after iteration ``k``.
    eval_every : int
        Evaluate every ``eval_every``-th iterate (and the last).

    Returns
    -------
    SaemResult
        ``table`` (one row per evaluated iterate: run parameters, ``iteration``, ``value``,
        ``env_steps``, ``wall_time_s``, ``alpha``), ``policy`` and ``q`` of shape
        ``(model.n_policy_inputs, model.n_actions)``, ``policies`` of shape
        ``(K + 1, n_policy_inputs, n_actions)`` with ``keep_policies``.
    """
    iterations, eval_every, q0, steps = check_run_options(iterations, eval_every, q0, schedule)
    if delta is None and variant == "infinite" and model.discount < 1.0:
        delta = resolve_delta(None, gamma=model.discount)
    sampler = SaemSampler(model, variant=variant, delta=delta, horizon=horizon)
    policy = np.ascontiguousarray(model.uniform_policy(), dtype=np.float64)
    q = np.full_like(policy, q0)
    run = (m, seed, iterations, eval_every, steps)
    rows, history = _iterate(sampler, value_function(model, sampler), run, q, policy, keep_policies, progress)
    params = run_parameters(model, sampler, env_name, m, seed, steps.spec, q0, iterations)
    return SaemResult(
        table=learning_table(rows, params),
        policy=policy,
        q=q,
        policies=np.stack(history) if history is not None else None,
    )


def value_function(model: TabularModel, sampler) -> Callable[[np.ndarray], float]:
    """The exact value of a policy under the objective of ``sampler``'s variant: the H-step
    sum of eq. 32 for ``"finite"`` (any ``gamma`` in [0, 1]), else the discounted value (eq. 1)."""
    if sampler.variant == "finite":
        return FiniteHorizonEvaluator(model, sampler.horizon).value
    return make_value_function(model)


def learning_table(rows: list[tuple], params: dict, columns: tuple[str, ...] = ()) -> pd.DataFrame:
    """The result table of a SAEM run: one row per evaluated iterate.

    Parameters
    ----------
    rows : list of tuple
        ``(iteration, value, env_steps, wall_time_s, alpha, *columns)`` per evaluated iterate.
    params : dict
        The run-parameter columns (:func:`run_parameters` and any extra), put first.
    columns : tuple of str
        Names of further integer columns after ``alpha`` (e.g. the FSC's ``active_nodes``).

    Returns
    -------
    pandas.DataFrame
        The ``params`` columns, then ``iteration``, ``value``, ``env_steps``,
        ``wall_time_s``, ``alpha`` and ``columns``.
    """
    table = pd.DataFrame(rows, columns=["iteration", "value", "env_steps", "wall_time_s", "alpha", *columns])
    table = table.astype({"iteration": "int64", "env_steps": "int64", **{c: "int64" for c in columns}})
    prepend_columns(table, params)
    return table


def _threaded_iterations(sampler, m, seed, k, alphas, q, policy, kept, step_counts) -> None:
    """Iterations ``k .. k + len(alphas) - 1`` as Python steps around the threaded driver:
    the statistic (eq. 38's last term), eq. 38 and eq. 40, updating ``q`` and ``policy``
    in place, each iteration's sampled steps into ``step_counts`` and (if ``kept`` has
    rows) each iterate into ``kept`` -- bit for bit what ``saem_iterations`` computes."""
    for j, alpha in enumerate(alphas):
        res = sampler.statistic(policy, m, iteration_key(seed, k + j), parallel=True)
        q[:] = saem_update_q(q, res.S, alpha)
        policy[:] = policy_from_q(q, policy, res.S)
        step_counts[j] = res.env_steps
        if kept.shape[0]:
            kept[j] = policy


def _iterate(sampler, value_of, run, q, policy, keep_policies, progress):
    """Iterations ``1 .. K`` of :func:`run_saem`, updating ``q`` and ``policy`` in place.

    ``run`` is ``(m, seed, iterations, eval_every, steps)``; ``value_of`` evaluates an
    iterate exactly (outside the timed learning). Returns ``(rows, history)``: one
    ``(iteration, value, env_steps, wall_time_s, alpha)`` row per evaluated iterate and,
    with ``keep_policies``, the list ``pi_0 .. pi_K`` (else None).
    """
    m, seed, iterations, eval_every, steps = run
    rows = []
    env_steps = 0
    learn_time = 0.0
    history = [policy.copy()] if keep_policies else None

    def record(k: int, alpha: float) -> None:
        if k % eval_every == 0 or k == iterations:
            rows.append((k, value_of(policy), env_steps, learn_time, alpha))

    record(0, np.nan)
    # Iterations run compiled (saem_kernels.saem_iterations: sampling, eq. 38, eq. 40 and
    # the policy tables), one call per stretch between two recorded iterates, so
    # wall_time_s at every row is measured exactly. An iteration large enough for threads
    # (as SaemSampler.statistic decides) runs instead as the same steps in Python around
    # the threaded driver, bit-identically: the threaded driver called from the compiled
    # loop crashed Numba (segmentation fault), and at such sizes a Python call per
    # iteration costs nothing.
    threaded = sampler.threads_pay(m)
    step_counts = np.zeros(iterations, dtype=np.int64)
    k = 1
    while k <= iterations:
        last = min(iterations, -(-k // eval_every) * eval_every)  # the next recorded iterate
        alphas = np.array([steps(j) for j in range(k, last + 1)])
        kept = np.empty((alphas.size if history is not None else 0, *policy.shape))
        t0 = time.perf_counter()
        if threaded:
            _threaded_iterations(sampler, m, seed, k, alphas, q, policy, kept, step_counts[k - 1 : last])
        else:
            saem_iterations(
                sampler.model_tables,
                sampler.variant_params,
                sampler.obs_kind,
                sampler.joint_observations,
                sampler.action_shift,
                np.uint64(seed),
                k,
                alphas,
                m,
                q,
                policy,
                kept,
                step_counts[k - 1 : last],
            )
        learn_time += time.perf_counter() - t0
        env_steps += int(step_counts[k - 1 : last].sum())
        if history is not None:
            history.extend(p.copy() for p in kept)
        record(last, float(alphas[-1]))
        if progress is not None:
            for j in range(k, last + 1):
                progress(j)
        k = last + 1
    return rows, history


def _run(model: TabularModel, *, m: int, iterations: int, seed: int, progress=None, **options) -> SaemResult:
    return run_saem(model, m, iterations, seed, progress=progress, **options)


#: SAEM behind the learner interface (:mod:`saem_repro.learners.base`): ``--algo saem``.
LEARNER = FunctionLearner(
    name="saem",
    description="SAEM for memoryless policies (Section 5.2, eqs. 38-40)",
    fn=_run,
    options=("schedule", "delta", "variant", "horizon", "q0", "env_name", "keep_policies", "eval_every"),
)
