"""SAEM for stochastic finite-state controllers (footnote 2 of the paper).

The trajectory of an ``N``-node controller includes its node sequence, which the agent
samples itself, so the complete-data log-likelihood of every prefix is a sum of counts
times log-probabilities of the three laws (eq. 36 with one count table per law,
:mod:`saem_repro.sampling.fsc_kernels`). Each iteration ``k``

1. samples ``m`` trajectories with the controller ``(pi, eta, iota)_{k-1}`` and computes
   the three weighted count tables ``S^pi_k, S^eta_k, S^iota_k`` (eq. 38's last term);
2. smooths each, ``Q^L_k = (1 - alpha_k) Q^L_{k-1} + alpha_k S^L_k`` (eq. 38);
3. maximises ``F_k = sum Q^pi log pi + sum Q^eta log eta + sum Q^iota log iota``
   (eq. 39), which separates into one Lagrangian per row: every law is its own ``Q``
   normalised row by row (eq. 40), ``pi_k(u|n,o) ∝ Q^pi_k(n,o,u)``, and likewise
   ``eta_k(n'|n,o') ∝ Q^eta_k(n,o',n')`` and ``iota_k(n|o) ∝ Q^iota_k(o,n)``.

Initialisation and symmetry. A controller whose nodes are interchangeable (e.g. all laws
uniform) has a node-permutation symmetric expected update; only sampling noise separates
the nodes. ``init`` chooses how to break the symmetry:

* ``"uniform"`` -- all laws uniform (the memoryless start of the paper when ``N = 1``);
* ``"dirichlet:c"`` -- ``pi`` uniform, every row of ``eta`` and ``iota`` drawn from a
  symmetric Dirichlet(``c``) (random node dynamics, unbiased actions);
* ``"dirichlet-all:c"`` -- all three laws drawn from Dirichlet(``c``);
* ``"split:c"`` -- node splitting: start with one node (the memoryless learner) and
  double the number of nodes ``L = ceil(log2 N)`` times, at iterations
  ``round(j * iterations / (L + 1))``, ``j = 1..L`` (the last split only splits as many
  nodes as ``N`` needs). A split copies node ``n`` into ``n`` and ``n + N_cur`` with the
  same action law and divides every transition *into* ``n`` between the two copies by a
  fraction ``p ~ Beta(c, c)`` drawn per row entry (and the ``Q`` tables likewise, halved
  for the copied source rows, so they stay on the scale of the statistic). The split
  controller behaves exactly as before the split (its value is unchanged); the random
  fractions make the copy a node reaches depend on the history, which is what lets the
  copies' action laws specialise.

MAP M-step (``prior``). With ``pi ∝ Q`` and a constant step size, an action (or node
transition) that is not sampled in an iteration loses a fraction ``alpha`` of its weight, so
most rows turn deterministic within a few dozen iterations, long before the node laws
have settled (87-99 % of rows above 0.99 on Hallway). ``prior = c > 0`` replaces eq. 40 by
the MAP estimate under a symmetric Dirichlet(``1 + c``) prior on every row, ``pi ∝ Q + c``
(``eta`` and ``iota`` likewise): the maximiser of ``F_k + c sum log pi + ...``, i.e. EM for
the posterior mode instead of the likelihood. ``Q`` is a per-trajectory weighted count
(Hallway's row masses are about 1e-4 .. 3e-2), so ``c`` is on that scale. ``prior_until =
K`` anneals ``c`` linearly to 0 at iteration ``K + 1``, after which the M-step is eq. 40 again
and the controller can become deterministic. (``q0`` is different: it only sets ``Q_0``, whose
weight decays like ``(1 - alpha)^k``.)

Restarts (``restarts = R``). ``R`` independent runs to iteration ``select_at``; each is then
scored by a Monte-Carlo return on fresh trajectories (sampled rewards only -- the learner
never calls the exact evaluator to choose) and only the best continues.

Random initial laws are drawn from ``numpy.random.default_rng([seed, 0xF5C, N])``, a
stream disjoint from the sampling keys. With ``N = 1`` and ``init="uniform"`` the run is
the memoryless :func:`saem_repro.learners.saem.run_saem` bit for bit (same keys, same
trajectories, same statistic, same M-step, same evaluator).
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from saem_repro.errors import check_int, check_real
from saem_repro.evaluation.finite_horizon import FiniteHorizonEvaluator
from saem_repro.evaluation.fsc import FscEvaluator
from saem_repro.evaluation.memoryless_value import make_value_function
from saem_repro.learners.base import FunctionLearner, LearningResult
from saem_repro.learners.saem import (
    DEFAULT_SCHEDULE,
    check_run_options,
    learning_table,
    policy_from_q,
    run_parameters,
    saem_update_q,
)
from saem_repro.models.tabular import TabularModel
from saem_repro.policies.fsc import ControllerError, FiniteStateController
from saem_repro.sampling.fsc_sampler import FscSampler
from saem_repro.sampling.sampler import iteration_key

__all__ = [
    "split_schedule",
    "split_nodes",
    "INIT_KINDS",
    "parse_init",
    "initial_controller",
    "normalise_rows",
    "SaemFscResult",
    "candidate_key",
    "selection_key",
    "run_saem_fsc",
]

INIT_KINDS = ("uniform", "dirichlet", "dirichlet-all", "split")
_INIT = re.compile(r"^(?P<kind>uniform|dirichlet|dirichlet-all|split)(?::(?P<c>[0-9.eE+-]+))?$")


def parse_init(spec: str) -> tuple[str, float]:
    """``(kind, concentration)`` of an init spec (module docstring); ``ValueError`` names it."""
    match = _INIT.match(str(spec).strip())
    if not match:
        raise ValueError(f"init {spec!r}: expected 'uniform', 'dirichlet:c', 'dirichlet-all:c' or 'split:c'")
    kind = match["kind"]
    if kind == "uniform":
        if match["c"] is not None:
            raise ValueError(f"init {spec!r}: 'uniform' takes no concentration")
        return kind, 0.0
    try:
        c = float(match["c"]) if match["c"] is not None else 1.0
    except ValueError:
        raise ValueError(f"init {spec!r}: {match['c']!r} is not a number") from None
    if not (np.isfinite(c) and c > 0):
        raise ValueError(f"init {spec!r}: concentration must be a positive finite number")
    return kind, c


def initial_controller(
    model: TabularModel, n_nodes: int, init: str, seed: int, restart: int = 0
) -> FiniteStateController:
    """The starting controller for ``init`` (module docstring); ``restart = j >= 1`` draws
    from its own stream ``[seed, 0xF5C, N, j]``."""
    kind, c = parse_init(init)
    O, A = model.n_policy_inputs, model.n_actions
    if kind == "split":
        n_nodes = 1  # grown by split_nodes during the run
    if kind in ("uniform", "split") or n_nodes == 1 and kind == "dirichlet":
        return FiniteStateController.uniform(n_nodes, O, A)
    rng = np.random.default_rng([int(seed), 0xF5C, int(n_nodes)] + ([int(restart)] if restart else []))
    rand = FiniteStateController.dirichlet(rng, n_nodes, O, A, c)
    if kind == "dirichlet-all":
        return rand
    return FiniteStateController(np.full((n_nodes, O, A), 1.0 / A), rand.node, rand.initial)


def split_schedule(n_nodes: int, iterations: int) -> dict[int, int]:
    """``{iteration: node count after the split}`` of ``init="split:c"`` (module docstring)."""
    counts, n = [], 1
    while n < n_nodes:
        n = min(2 * n, n_nodes)
        counts.append(n)
    L = len(counts)
    return {round(j * iterations / (L + 1)): counts[j - 1] for j in range(1, L + 1)}


def split_nodes(fsc: FiniteStateController, q, target: int, rng: np.random.Generator, c: float):
    """Split nodes ``0 .. target - N - 1`` into copies ``N .. target - 1`` (module docstring).

    Returns the new controller and ``Q`` tables. ``P(node pair)`` and the action law are
    unchanged, so the value is unchanged.
    """
    N = fsc.n_nodes
    k = target - N
    if not 0 < k <= N:
        raise ValueError(f"split: cannot go from {N} to {target} nodes")
    src = np.concatenate([np.arange(N), np.arange(k)])  # new node -> the node it copies
    new = []
    for table, qq in ((fsc, None), (None, q)):
        pi = table.action if table is not None else qq[0]
        eta = table.node if table is not None else qq[1]
        iota = table.initial if table is not None else qq[2]
        new.append((pi, eta, iota))
    # One fraction per (row, destination) entry, shared by the law and its Q table.
    p_eta = rng.beta(c, c, size=(N, fsc.n_inputs, k))
    p_iota = rng.beta(c, c, size=(fsc.n_inputs, k))
    out = []
    for j, (pi, eta, iota) in enumerate(new):
        is_q = j == 1
        pi2 = pi[src].copy()
        eta2 = np.zeros((target, fsc.n_inputs, target))
        eta2[:, :, :N] = eta[src]
        eta2[:, :, N:] = eta[src][:, :, :k] * (1.0 - np.concatenate([p_eta, p_eta[:k]]))
        eta2[:, :, :k] *= np.concatenate([p_eta, p_eta[:k]])
        iota2 = np.zeros((fsc.n_inputs, target))
        iota2[:, :N] = iota
        iota2[:, N:] = iota[:, :k] * (1.0 - p_iota)
        iota2[:, :k] *= p_iota
        if is_q:
            # Copied source rows share the visits of the original: halve both.
            pi2[:k] *= 0.5
            pi2[N:] *= 0.5
            eta2[:k] *= 0.5
            eta2[N:] *= 0.5
        out.append((pi2, eta2, iota2))
    fsc2 = FiniteStateController(*(normalise_rows(t, t) for t in out[0]))
    return fsc2, out[1]


def normalise_rows(q: np.ndarray, previous: np.ndarray, statistic: np.ndarray | None = None) -> np.ndarray:
    """Eq. 40 for a table of any rank: rows (last axis) of ``q`` normalised; a row with no
    mass, or (given ``statistic``) with a zero statistic row, keeps its ``previous`` law
    (:func:`saem_repro.learners.saem.policy_from_q`)."""
    shape = q.shape
    flat = None if statistic is None else statistic.reshape(-1, shape[-1])
    return policy_from_q(q.reshape(-1, shape[-1]), previous.reshape(-1, shape[-1]), flat).reshape(shape)


@dataclass
class SaemFscResult:
    """Outcome of :func:`run_saem_fsc`: the table (one row per iteration, 0 = the initial
    controller; columns as :class:`saem_repro.learners.saem.SaemResult` plus ``n_nodes``
    and ``init``), the final controller and the three ``Q`` tables."""

    table: pd.DataFrame
    controller: FiniteStateController
    q: tuple[np.ndarray, np.ndarray, np.ndarray]


def candidate_key(seed: int, iteration: int, restart: int) -> int:
    """The sampling key of iteration ``iteration`` of restart ``restart``: restart 0 is the
    plain run (:func:`~saem_repro.sampling.sampler.iteration_key`), restart ``j >= 1`` the
    :class:`numpy.random.SeedSequence` spawn key ``(iteration, j)`` (a disjoint stream)."""
    if restart == 0:
        return iteration_key(seed, iteration)
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(int(iteration), int(restart)))
    return int(ss.generate_state(1, dtype=np.uint64)[0])


def selection_key(seed: int, restart: int) -> int:
    """The key of the trajectories that score restart ``restart`` (spawn key ``(0, j, 1)``;
    iteration keys never use iteration 0)."""
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(0, int(restart), 1))
    return int(ss.generate_state(1, dtype=np.uint64)[0])


class _Path:
    """One SAEM-FSC trajectory of iterates (one restart): controller, ``Q`` tables, steps,
    and the controllers of its checkpoints (evaluated exactly only if the path is kept)."""

    def __init__(self, fsc, q0, n_nodes, seed, restart, splits, conc):
        self.fsc = fsc
        self.q = tuple(np.full_like(t, q0) for t in (fsc.action, fsc.node, fsc.initial))
        self.restart = restart
        self.env_steps = 0
        self.splits, self.conc = splits, conc
        tag = [int(seed), 0x5B1, n_nodes] + ([restart] if restart else [])
        self.split_rng = np.random.default_rng(tag)
        self.checkpoints = []

    def step(self, sampler, m, seed, k, alpha, prior):
        stat = sampler.fsc_statistic(self.fsc, m, candidate_key(seed, k, self.restart))
        q = tuple(
            saem_update_q(qq, s, alpha) for qq, s in zip(self.q, (stat.action, stat.node, stat.initial))
        )
        prev = self.fsc
        # MAP M-step under a symmetric Dirichlet(1 + prior) on every row (prior = 0: eq. 40).
        # Without a prior, a row with a zero statistic keeps its law exactly (Q is only
        # rescaled there; saem_repro.learners.saem.policy_from_q), as the memoryless M-step.
        laws = (q[0], q[1], q[2]) if prior == 0 else (q[0] + prior, q[1] + prior, q[2] + prior)
        stats = (stat.action, stat.node, stat.initial) if prior == 0 else (None, None, None)
        self.fsc = FiniteStateController(
            normalise_rows(laws[0], prev.action, stats[0]),
            normalise_rows(laws[1], prev.node, stats[1]),
            normalise_rows(laws[2], prev.initial, stats[2]),
        )
        self.q = q
        if k in self.splits:
            self.fsc, self.q = split_nodes(self.fsc, self.q, self.splits[k], self.split_rng, self.conc)
        self.env_steps += stat.env_steps


def run_saem_fsc(
    model: TabularModel,
    n_nodes: int,
    m: int,
    iterations: int,
    seed: int,
    *,
    init: str = "uniform",
    schedule: str = DEFAULT_SCHEDULE,
    delta: float | None = None,
    variant: str = "infinite",
    horizon: int | None = None,
    q0: float = 0.0,
    prior: float = 0.0,
    prior_until: int | None = None,
    restarts: int = 1,
    select_at: int | None = None,
    select_m: int | None = None,
    eval_every: int = 1,
    env_name: str | None = None,
    progress: Callable[[int], None] | None = None,
) -> SaemFscResult:
    """Run SAEM for an ``n_nodes``-node controller (module docstring).

    Iteration ``k`` samples from ``iteration_key(seed, k)``, as the memoryless learner.
    ``eval_every = K`` evaluates (and gives a row to) only the iterates with ``k % K == 0``
    and the last one, as :func:`saem_repro.learners.saem.run_saem` (exact evaluation is not
    part of the algorithm, and at large ``N`` costs more than a small-``m`` iteration).
    Values are discounted values (eq. 1); the finite variant's own objective (eq. 32) is
    evaluated for ``N = 1`` only, so ``variant="finite"`` with ``N > 1`` is refused.

    ``prior > 0`` makes the M-step the MAP estimate under a symmetric Dirichlet(``1 + prior``)
    on every row of every law: ``pi ∝ Q + prior`` (and ``eta``, ``iota`` likewise), a floor
    that keeps every entry positive (``q0`` instead sets ``Q_0``, which decays).
    ``prior_until = K`` anneals it linearly, ``prior * (1 - (k - 1) / K)``, to 0 at ``k = K + 1``.

    ``restarts = R > 1``: ``R`` independent runs (restart ``j`` starts from its own initial
    controller, :func:`initial_controller` with ``restart=j``, and samples from
    :func:`candidate_key`) run to iteration ``select_at`` (default ``iterations // 4``); each
    is then scored by :meth:`~saem_repro.sampling.fsc_sampler.FscSampler.sampled_return` on
    ``select_m`` (default ``m``) fresh trajectories -- a model-free Monte-Carlo estimate from
    sampled rewards only -- and only the best-scoring one continues. The table follows the
    kept run; its ``env_steps`` count every restart's samples and the scoring trajectories.
    """
    options = _check_options(
        n_nodes, m, iterations, eval_every, q0, schedule, prior, restarts, select_at, select_m
    )
    iterations, eval_every, q0, steps, prior, restarts, select_at, select_m = options
    n_nodes = int(n_nodes)
    sampler = FscSampler(model, variant=variant, delta=delta, horizon=horizon)
    if sampler.variant == "finite" and (n_nodes > 1 or parse_init(init)[0] == "split"):
        raise ValueError("variant 'finite': the FSC evaluator computes discounted values; use N = 1")
    if restarts > 1 and sampler.variant != "infinite":
        raise ValueError("restarts: the sampled score needs the infinite variant")
    current_value = _Values(model, sampler, n_nodes)

    kind, conc = parse_init(init)
    splits = split_schedule(n_nodes, iterations) if kind == "split" else {}
    paths = [
        _Path(initial_controller(model, n_nodes, init, seed, restart=j), q0, n_nodes, seed, j, splits, conc)
        for j in range(restarts)
    ]
    run = (m, seed, iterations, eval_every, steps)
    kept = _iterate(sampler, paths, run, prior, prior_until, select_at, select_m, progress)
    rows = [(k, current_value(f), e, t, a, nn) for k, f, e, t, a, nn in kept.checkpoints]
    params = run_parameters(model, sampler, env_name, m, seed, steps.spec, q0, iterations)
    extra = {"n_nodes": n_nodes, "init": str(init)}
    if prior > 0 or restarts > 1:
        extra.update(prior=float(prior), restarts=restarts, restart_kept=kept.restart)
    table = learning_table(rows, {**params, **extra}, ("active_nodes",))
    return SaemFscResult(table=table, controller=kept.fsc, q=kept.q)


def _check_options(n_nodes, m, iterations, eval_every, q0, schedule, prior, restarts, select_at, select_m):
    """The checked options of :func:`run_saem_fsc`, in the order they are checked:
    ``(iterations, eval_every, q0, steps, prior, restarts, select_at, select_m)``."""
    if isinstance(n_nodes, bool) or not isinstance(n_nodes, (int, np.integer)) or n_nodes <= 0:
        raise ControllerError(f"n_nodes: expected a positive integer, got {n_nodes!r}")
    iterations, eval_every, q0, steps = check_run_options(iterations, eval_every, q0, schedule)
    prior = check_real("prior", prior, low=0.0)
    restarts = check_int("restarts", restarts, low=1)
    if select_at is None:
        select_at = max(1, iterations // 4)
    select_at = check_int("select_at", select_at, low=1)
    select_m = check_int("select_m", m if select_m is None else select_m, low=2)
    return iterations, eval_every, q0, steps, prior, restarts, select_at, select_m


class _Values:
    """The exact value of a controller of any node count (splitting changes it during a
    run): the memoryless evaluator for one node (the finite variant's eq. 32 when the run
    samples it, else eq. 1), :class:`~saem_repro.evaluation.fsc.FscEvaluator` otherwise,
    each built once."""

    def __init__(self, model: TabularModel, sampler, n_nodes: int):
        self.model = model
        if sampler.variant == "finite":
            memoryless = FiniteHorizonEvaluator(model, sampler.horizon).value

            def value_of(f):
                return memoryless(f.action[0])
        elif n_nodes == 1:
            memoryless = make_value_function(model)

            def value_of(f):
                return memoryless(f.action[0])
        else:
            value_of = FscEvaluator(model, n_nodes).value
        self.evaluators = {n_nodes: value_of}

    def __call__(self, f: FiniteStateController) -> float:
        if f.n_nodes not in self.evaluators:
            if f.n_nodes == 1:
                one = make_value_function(self.model)
                self.evaluators[1] = lambda g: one(g.action[0])
            else:
                self.evaluators[f.n_nodes] = FscEvaluator(self.model, f.n_nodes).value
        return self.evaluators[f.n_nodes](f)


def _iterate(sampler, paths, run, prior, prior_until, select_at, select_m, progress) -> _Path:
    """Iterations ``1 .. K`` of :func:`run_saem_fsc` on every restart's path; at
    ``select_at`` only the best-scoring path continues (module docstring). ``run`` is
    ``(m, seed, iterations, eval_every, steps)``. Returns the kept path, whose checkpoints
    hold ``(iteration, controller, env_steps, wall_time_s, alpha, active_nodes)`` per
    evaluated iterate (``env_steps`` counting every restart and the scoring trajectories)."""
    m, seed, iterations, eval_every, steps = run
    spent = 0  # env steps of dropped restarts and of the scoring trajectories
    learn_time = 0.0

    def record(k: int, alpha: float) -> None:
        if k % eval_every == 0 or k == iterations:
            total = spent + sum(p.env_steps for p in paths)
            for p in paths:
                p.checkpoints.append((k, p.fsc, total, learn_time, alpha, p.fsc.n_nodes))

    record(0, np.nan)
    for k in range(1, iterations + 1):
        t0 = time.perf_counter()
        alpha = steps(k)
        prior_k = prior if prior_until is None else prior * max(0.0, 1.0 - (k - 1) / prior_until)
        for p in paths:
            p.step(sampler, m, seed, k, alpha, prior_k)
        if len(paths) > 1 and k == select_at:
            scores = [sampler.sampled_return(p.fsc, select_m, selection_key(seed, p.restart)) for p in paths]
            best = int(np.argmax([s.mean for s in scores]))
            spent += sum(s.env_steps for s in scores) + sum(
                p.env_steps for j, p in enumerate(paths) if j != best
            )
            paths = [paths[best]]
        learn_time += time.perf_counter() - t0
        record(k, alpha)
        if progress is not None:
            progress(k)
    return paths[0]


def _run(
    model: TabularModel, *, m: int, iterations: int, seed: int, progress=None, nodes: int = 1, **options
):
    result = run_saem_fsc(model, nodes, m, iterations, seed, progress=progress, **options)
    return LearningResult(table=result.table, policy=result.controller)


#: SAEM for FSCs behind the learner interface (:mod:`saem_repro.learners.base`):
#: ``--algo saem-fsc`` or ``--nodes N``; the result's ``policy`` is the controller.
LEARNER = FunctionLearner(
    name="saem-fsc",
    description="SAEM for N-node finite-state controllers (footnote 2)",
    fn=_run,
    options=(
        "nodes",
        "init",
        "schedule",
        "delta",
        "variant",
        "horizon",
        "q0",
        "prior",
        "prior_until",
        "restarts",
        "select_at",
        "select_m",
        "env_name",
        "eval_every",
    ),
)
