"""Model-free baselines on SAEM's axes: run a method for a budget of environment steps and
evaluate its policy exactly at log-spaced checkpoints.

Methods (kernels and equations in :mod:`saem_repro.learners.baselines.kernels`):

========================  =====================================================  ==================
name                      learner                                                hyper-parameters
========================  =====================================================  ==================
``mc_egreedy``            every-visit Monte Carlo control, epsilon-greedy        ``eps``, ``alpha``
``mc_softmax``            every-visit Monte Carlo control, softmax               ``tau``, ``alpha``
``qlearning``             Q-learning, epsilon-greedy                             ``eps``, ``alpha``
``sarsa_lambda``          memoryless Sarsa(lambda), replacing traces             ``eps``, ``alpha``, ``lam``
``reinforce``             REINFORCE, softmax memoryless policy, baseline         ``alpha``, ``beta``
========================  =====================================================  ==================

``alpha = 0`` for the MC methods selects the sample-mean step ``1/N(x, u)``.

Which policy is evaluated. ``value`` is the policy the method outputs: the greedy policy
of ``Q`` for the value-based methods (ties share the probability; this is the policy
Q-learning and Sarsa(lambda) converge to, and the one Loch & Singh report), the softmax
policy itself for REINFORCE. ``value_behaviour`` is the policy that generated the data
(epsilon-greedy/softmax of ``Q``; equal to ``value`` for REINFORCE). SAEM's ``pi_k`` is both
at once. Both are exact values (:func:`saem_repro.evaluation.exact.make_value_function`)
in the model's original reward units; the learners see the scaled rewards in [0, 1].

Randomness: one key per run, ``iteration_key(seed, 0)`` (SAEM's iterations use keys
``k >= 1``), episode ``i`` drawn from the xoshiro256** stream ``i`` of that key with the
model's packed alias tables (:mod:`saem_repro.sampling.kernels`): a pure function of
``(model, method, hyper-parameters, seed, budget)``, single-threaded.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from saem_repro.errors import check_int, check_real
from saem_repro.evaluation.memoryless_value import make_value_function
from saem_repro.learners.baselines import kernels
from saem_repro.learners.saem import prepend_columns
from saem_repro.models.tabular import TabularModel
from saem_repro.sampling.sampler import SaemSampler, iteration_key

_NO_EPISODE_LIMIT = np.iinfo(np.int64).max


@dataclass(frozen=True)
class Method:
    """A baseline: kernel code, behaviour kind, hyper-parameter names and defaults."""

    name: str
    code: int
    kind: int
    defaults: dict


METHODS = {
    "mc_egreedy": Method("mc_egreedy", kernels.MC, kernels.KIND_EPSILON, {"eps": 0.1, "alpha": 0.0}),
    "mc_softmax": Method("mc_softmax", kernels.MC, kernels.KIND_SOFTMAX, {"tau": 0.1, "alpha": 0.0}),
    "qlearning": Method("qlearning", kernels.QLEARNING, kernels.KIND_EPSILON, {"eps": 0.1, "alpha": 0.1}),
    "sarsa_lambda": Method(
        "sarsa_lambda", kernels.SARSA, kernels.KIND_EPSILON, {"eps": 0.1, "alpha": 0.1, "lam": 0.9}
    ),
    "reinforce": Method("reinforce", kernels.REINFORCE, kernels.KIND_SOFTMAX, {"alpha": 0.1, "beta": 0.1}),
}


def _hyper(method: Method, hyper: dict) -> tuple[dict, np.ndarray]:
    """Validated hyper-parameters (defaults filled in) and the kernel's ``hp`` vector."""
    unknown = set(hyper) - set(method.defaults)
    if unknown:
        raise ValueError(
            f"{method.name}: unknown hyper-parameter {sorted(unknown)[0]!r} "
            f"(expected {', '.join(method.defaults)})"
        )
    h = {**method.defaults, **hyper}
    for k, v in h.items():
        h[k] = check_real(f"{method.name}: {k}", v)
    if "eps" in h and not 0.0 <= h["eps"] <= 1.0:
        raise ValueError(f"{method.name}: eps must be in [0, 1], got {h['eps']!r}")
    if "tau" in h and not h["tau"] > 0.0:
        raise ValueError(f"{method.name}: tau must be > 0, got {h['tau']!r}")
    if not h["alpha"] >= 0.0 or (method.code != kernels.MC and h["alpha"] == 0.0):
        raise ValueError(f"{method.name}: alpha must be > 0 (>= 0 for MC), got {h['alpha']!r}")
    if "lam" in h and not 0.0 <= h["lam"] <= 1.0:
        raise ValueError(f"{method.name}: lam must be in [0, 1], got {h['lam']!r}")
    if "beta" in h and not 0.0 <= h["beta"] <= 1.0:
        raise ValueError(f"{method.name}: beta must be in [0, 1], got {h['beta']!r}")
    hp = np.zeros(kernels.N_HP)
    hp[0] = method.kind
    hp[1] = h.get("eps", h.get("tau", 1.0))
    hp[2] = h["alpha"]
    hp[3] = h.get("lam", 0.0)
    hp[4] = h.get("beta", 0.0)
    return h, hp


def greedy_policy(q: np.ndarray) -> np.ndarray:
    """``pi(u|x) = 1[u in argmax_v q(x, v)] / |argmax|`` (shape of ``q``, ``(X, A)``)."""
    best = q == q.max(axis=1, keepdims=True)
    return best / best.sum(axis=1, keepdims=True)


def behaviour_policy(kind: int, param: float, q: np.ndarray) -> np.ndarray:
    """The kernel's behaviour distribution for every row of ``q`` (``(X, A)``)."""
    if kind == kernels.KIND_EPSILON:
        return param / q.shape[1] + (1.0 - param) * greedy_policy(q)
    z = np.exp((q - q.max(axis=1, keepdims=True)) / param)
    return z / z.sum(axis=1, keepdims=True)


def log_checkpoints(max_env_steps: int, per_decade: int = 10, first: int = 1000) -> np.ndarray:
    """``0`` and ``round(10^(j / per_decade))`` from ``first`` up to ``max_env_steps`` (included)."""
    if max_env_steps <= first:
        return np.array([0, int(max_env_steps)], dtype=np.int64)
    lo, hi = math.log10(first), math.log10(max_env_steps)
    grid = np.round(10.0 ** np.arange(lo, hi + 1e-9, 1.0 / per_decade)).astype(np.int64)
    return np.unique(np.concatenate(([0], grid, [max_env_steps])))


@dataclass
class BaselineResult:
    """``table``: one row per checkpoint (``iteration`` = checkpoint index, ``env_steps``,
    ``episodes``, ``value``, ``value_behaviour``, ``wall_time_s`` = cumulative learning time
    without the exact evaluation, then the run parameters). ``q``: final ``(X, A)`` table
    (``theta`` for REINFORCE); ``visits``: ``(X, A)`` visit counts."""

    table: pd.DataFrame
    q: np.ndarray
    visits: np.ndarray
    policy: np.ndarray


class _Learning:
    """One baseline run's state between calls of the episode kernel: the flat ``(X*A,)``
    table ``q`` (``theta`` for REINFORCE), the ``(X*A,)`` visit counts, the kernel's
    scratch ``aux``, the episode and step counts and the cumulative kernel time. Both
    public runners drive it, so their episodes (and hence learning) are the same."""

    def __init__(self, model: TabularModel, meth, hp, sampler: SaemSampler, q0: float, seed: int):
        self.model, self.meth, self.hp, self.sampler = model, meth, hp, sampler
        X, A = model.n_policy_inputs, model.n_actions
        self.shape = (X, A)
        self.q = np.full(X * A, 0.0 if meth.code == kernels.REINFORCE else float(q0))
        self.visits = np.zeros(X * A, dtype=np.int64)
        self.aux = np.zeros(X if meth.code == kernels.REINFORCE else X * A)
        self.key = np.uint64(iteration_key(seed, 0))
        #: The method's episode kernel (one per method, :data:`kernels.EPISODE_KERNELS`).
        self.kernel = kernels.EPISODE_KERNELS[meth.code]
        self.episode, self.steps, self.learn = 0, 0, 0.0

    def advance(self, episode_limit: int, step_limit: int) -> None:
        """Run whole episodes until ``episode_limit`` episodes or ``step_limit`` steps."""
        model, sampler = self.model, self.sampler
        gamma, d = float(model.discount), float(sampler.delta)
        t0 = time.perf_counter()
        self.episode, self.steps = self.kernel(
            self.hp, self.key, self.episode, episode_limit, self.steps, step_limit,
            math.log(d), gamma / d, gamma, sampler.model_tables, self.q, self.visits, self.aux,
        )  # fmt: skip
        self.learn += time.perf_counter() - t0

    def policies(self) -> tuple[np.ndarray, np.ndarray]:
        """``(learned, behaviour)`` ``(X, A)`` policies of the current table."""
        qt = self.q.reshape(self.shape)
        if self.meth.code == kernels.REINFORCE:
            pi = behaviour_policy(kernels.KIND_SOFTMAX, 1.0, qt)
            return pi, pi
        return greedy_policy(qt), behaviour_policy(self.meth.kind, self.hp[1], qt)


def _insert_params(table: pd.DataFrame, params: dict, h: dict) -> None:
    """Prepend the run parameters and ``hp_<name>`` hyper-parameters as constant columns."""
    prepend_columns(table, {**params, **{f"hp_{k}": v for k, v in h.items()}})


def run_baseline(
    model: TabularModel,
    method: str,
    *,
    seed: int,
    max_env_steps: int,
    delta: float | None = None,
    checkpoints=None,
    q0: float = 0.0,
    env_name: str | None = None,
    **hyper,
) -> BaselineResult:
    """Run ``method`` from ``Q = q0`` (uniform behaviour for REINFORCE, ``theta = 0``) for at
    most ``max_env_steps`` environment steps; episodes have SAEM's length law with
    ``delta`` (default ``model.discount``). Evaluates at ``checkpoints`` (increasing env-step
    counts, default :func:`log_checkpoints`); a checkpoint's row holds the policy after the
    last whole episode that fits in it, at that episode's ``env_steps``."""
    if method not in METHODS:
        raise ValueError(f"method: {method!r} is not one of {', '.join(METHODS)}")
    meth = METHODS[method]
    h, hp = _hyper(meth, hyper)
    max_env_steps = check_int("max_env_steps", max_env_steps, low=1)
    q0 = check_real("q0", q0)
    sampler = SaemSampler(model, variant="infinite", delta=delta)
    gamma, d = float(model.discount), float(sampler.delta)
    X, A = model.n_policy_inputs, model.n_actions
    if checkpoints is None:
        checkpoints = log_checkpoints(int(max_env_steps))
    checkpoints = np.asarray(checkpoints, dtype=np.int64)
    if checkpoints.ndim != 1 or np.any(np.diff(checkpoints) <= 0) or checkpoints[0] < 0:
        raise ValueError("checkpoints: expected a strictly increasing 1-d array of step counts >= 0")
    value_of = make_value_function(model)
    run = _Learning(model, meth, hp, sampler, q0, seed)
    rows = []
    for j, stop in enumerate(checkpoints):
        run.advance(_NO_EPISODE_LIMIT, int(stop))
        learned, behave = run.policies()
        v = value_of(learned)
        vb = v if meth.code == kernels.REINFORCE else value_of(behave)
        rows.append((j, int(run.steps), int(run.episode), v, vb, run.learn))
    table = pd.DataFrame(
        rows, columns=["iteration", "env_steps", "episodes", "value", "value_behaviour", "wall_time_s"]
    )
    _insert_params(
        table,
        {"env": env_name or model.name, "algo": method, "seed": int(seed), "delta": d, "gamma": gamma},
        h,
    )
    return BaselineResult(
        table=table, q=run.q.reshape(X, A), visits=run.visits.reshape(X, A), policy=run.policies()[0]
    )


# --------------------------------------------------------------------------------------
# The learner interface (saem_repro.learners.base): iteration k = k * m whole episodes
# --------------------------------------------------------------------------------------
def run_baseline_iterations(
    model: TabularModel,
    method: str,
    *,
    m: int,
    iterations: int,
    seed: int,
    progress=None,
    delta: float | None = None,
    q0: float = 0.0,
    env_name: str | None = None,
    **hyper,
):
    """:func:`run_baseline` on the learner interface's axis: iteration ``k`` ends after
    episode ``k * m`` (the same episodes, hence the same learning, as any other split);
    one table row per iteration (0 = the initial policy)."""
    from saem_repro.errors import check_int
    from saem_repro.learners.base import LearningResult

    m = check_int("m", m, low=1)
    iterations = check_int("iterations", iterations, low=0)
    if method not in METHODS:
        raise ValueError(f"method: {method!r} is not one of {', '.join(METHODS)}")
    meth = METHODS[method]
    h, hp = _hyper(meth, hyper)
    sampler = SaemSampler(model, variant="infinite", delta=delta)
    gamma, d = float(model.discount), float(sampler.delta)
    value_of = make_value_function(model)
    run = _Learning(model, meth, hp, sampler, q0, seed)
    rows = []
    for k in range(iterations + 1):
        if k:
            run.advance(k * m, _NO_EPISODE_LIMIT)
        learned, behave = run.policies()
        rows.append((k, int(run.steps), value_of(learned), value_of(behave), run.learn))
        if progress is not None and k:
            progress(k)
    table = pd.DataFrame(rows, columns=["iteration", "env_steps", "value", "value_behaviour", "wall_time_s"])
    params = {
        "env": env_name or model.name,
        "algo": method,
        "m": m,
        "seed": int(seed),
        "delta": d,
        "gamma": gamma,
    }
    _insert_params(table, params, h)
    return LearningResult(table=table, policy=run.policies()[0])


def _learner(method: str):
    from functools import partial

    from saem_repro.learners.base import FunctionLearner

    return FunctionLearner(
        name=method,
        description=f"model-free baseline {method} (saem_repro.learners.baselines)",
        fn=partial(run_baseline_iterations, method=method),
        options=("delta", "q0", "env_name", *METHODS[method].defaults),
    )


MC_EGREEDY = _learner("mc_egreedy")
MC_SOFTMAX = _learner("mc_softmax")
QLEARNING = _learner("qlearning")
SARSA_LAMBDA = _learner("sarsa_lambda")
REINFORCE_LEARNER = _learner("reinforce")
