"""The Perseus driver: stages with policy iteration, then the upper bound at the start."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from saem_repro.errors import ArgumentError, check_int, check_real
from saem_repro.models.tabular import TabularModel, require_discounted
from saem_repro.planners.perseus.backup import _backup_many, _perseus_stage, _values
from saem_repro.planners.perseus.beliefs import collect_beliefs, start_beliefs
from saem_repro.planners.perseus.bounds import (
    _sawtooth_run,
    fast_informed_bound,
    run_in_pieces,
    sawtooth_at,
    sawtooth_upper_bound,
)
from saem_repro.planners.perseus.graph import _evaluate_graph, _graph_successors, blind_policy_vectors
from saem_repro.planners.perseus.simulate import simulate_greedy
from saem_repro.planners.perseus.sparse import (
    SparseModel,
    _belief_supports,
    _check_beliefs,
    _graph_args,
    _kernel_args_no_ao,
    sparse_model,
)

#: How the gamma = 1 refusal names the solver (``require_discounted`` adds "needs gamma < 1",
#: the model's name and the finite-horizon alternative).
#: Share of ``seconds`` the fast informed bound may take before the stages.
FIB_SHARE = 0.25
#: Most Gauss-Seidel sweeps of one policy-graph evaluation.
GRAPH_SWEEPS = 100_000

SOLVER_NAME = "Perseus (an infinite-horizon point-based solver: its values and bounds are sums of gamma^t)"


@dataclass
class PerseusResult:
    """Output of :func:`perseus`.

    ``alphas`` (n, S) and ``actions`` (n,): the lower bound ``max_i b . alphas[i]``, each
    vector a guaranteed lower bound. ``lower_bound`` / ``upper_bound`` map each convention
    (``"o0"``, ``"b0"``) to the bound at the start. ``Q_upper`` (S, A): the fast informed
    bound. ``trace``: one row per stage (stage, seconds, lower bounds, n_alpha, backups).
    ``seconds``: solve time (JIT compilation excluded: kernels are compiled, or loaded from
    Numba's cache, before the clock starts).
    """

    alphas: np.ndarray
    actions: np.ndarray
    lower_bound: dict
    upper_bound: dict
    Q_upper: np.ndarray
    trace: pd.DataFrame
    n_beliefs: int
    stages: int
    seconds: float


def bounds_at_start(model: TabularModel, alphas: np.ndarray, Q: np.ndarray | None = None) -> dict:
    """Value of the vector set ``alphas`` (or ``Q``'s columns) at the start, per convention."""
    vecs = alphas if Q is None else Q.T
    starts, w = start_beliefs(model)
    return {
        "o0": float(w @ np.max(starts @ vecs.T, axis=1)),
        "b0": float(np.max(vecs @ np.asarray(model.start))),
    }


def _prune(B, supports, vecs, acts, wits, extra_beliefs):
    """Keep the vectors that are best at some belief of ``B`` (read over ``supports``,
    :func:`~.sparse._belief_supports`) or of ``extra_beliefs``."""
    _, arg = _values(B, *supports, vecs, vecs.shape[0])
    keep = set(arg.tolist())
    keep.update(np.argmax(extra_beliefs @ vecs.T, axis=1).tolist())
    idx = np.array(sorted(keep), dtype=np.int64)
    return vecs[idx], acts[idx], wits[idx]


def perseus(
    model: TabularModel,
    seconds: float | None = None,
    stages: int | None = None,
    n_beliefs: int = 1500,
    seed: int = 0,
    policy_iteration: bool = True,
    beliefs: np.ndarray | None = None,
    progress=None,
    upper_points: int = 200,
    upper_sweeps: int = 100,
) -> PerseusResult:
    """Run Perseus stages (with point-based policy iteration) until ``stages`` stages are
    done or the next would start after ``seconds`` (at least one of the two is required).

    Parameters
    ----------
    model : TabularModel
        Any POMDP (an MDP is solved as a POMDP that observes its state).
    seconds, stages : float, int
        Budget. Time includes belief collection and the upper bound.
    n_beliefs : int
        Size of the belief set (:func:`collect_beliefs`), unless ``beliefs`` (n, S) is given.
    seed : int
        Seeds belief collection and the stage orders.
    upper_points, upper_sweeps : int
        The upper bound: the fast informed bound, tightened by sawtooth backups
        (:func:`sawtooth_upper_bound`) at the start beliefs and the first ``upper_points``
        beliefs of the set, for ``upper_sweeps`` sweeps; with a ``seconds`` budget the
        stages stop at 85 % of it and the sweeps run while time remains (at least one).
    policy_iteration : bool
        Evaluate each stage's policy graph exactly and add its values (module docstring).
    progress : callable, optional
        Called with each trace row (a dict).
    """
    if seconds is None and stages is None:
        raise ArgumentError("perseus: give seconds, stages or both")
    require_discounted(model, SOLVER_NAME)
    if seconds is not None:
        seconds = check_real("seconds", seconds, low=0.0, low_open=True)
    if stages is not None:
        stages = check_int("stages", stages, low=1)
    n_beliefs = check_int("n_beliefs", n_beliefs, low=1)
    upper_points = check_int("upper_points", upper_points, low=0)
    upper_sweeps = check_int("upper_sweeps", upper_sweeps, low=0)
    warm_perseus_kernels()
    t0 = time.perf_counter()
    c0 = time.process_time()
    sm = sparse_model(model)
    # the fast informed bound is an upper bound after every sweep: on large models it gets
    # a share of the budget (the paper's models converge in milliseconds)
    Q = fast_informed_bound(sm, deadline=None if seconds is None else t0 + FIB_SHARE * seconds)
    B = (
        collect_beliefs(model, n_beliefs, seed=seed, Q=Q)
        if beliefs is None
        else _check_beliefs(beliefs, sm.S)
    )
    run = _StageRun(sm, B, model, policy_iteration)
    deadline = None if seconds is None else t0 + seconds
    run.deadline = deadline
    trace = _run_stages(run, model, np.random.default_rng([seed, 1]), stages, seconds, (t0, c0), progress)
    upper = _upper_at_start(model, sm, Q, np.vstack([run.extra, B[:upper_points]]), upper_sweeps, deadline)
    return PerseusResult(
        alphas=run.vecs,
        actions=run.acts,
        lower_bound=bounds_at_start(model, run.vecs),
        upper_bound=upper,
        Q_upper=Q,
        trace=pd.DataFrame(trace),
        n_beliefs=int(B.shape[0]),
        stages=len(trace),
        seconds=time.perf_counter() - t0,
    )


def _run_stages(run, model: TabularModel, rng, stages, seconds, clocks, progress) -> list[dict]:
    """Stages of ``run`` (a :class:`_StageRun`) until ``stages`` are done or the next one
    (assumed as long as the last) would end after 85 % of ``seconds``; one trace row per
    stage. ``clocks`` is ``(perf_counter, process_time)`` at the start of the solve."""
    t0, c0 = clocks
    trace = []
    last_stage_time = 0.0
    while stages is None or len(trace) < stages:
        elapsed = time.perf_counter() - t0
        if seconds is not None and trace and elapsed + last_stage_time > 0.85 * seconds:
            break
        ts = time.perf_counter()
        n_backups, graph_err = run.stage(rng.permutation(run.B.shape[0]).astype(np.int64))
        last_stage_time = time.perf_counter() - ts
        lb = bounds_at_start(model, run.vecs)
        row = {
            "stage": len(trace) + 1,
            "seconds": time.perf_counter() - t0,
            "cpu_seconds": time.process_time() - c0,
            "lower_bound_o0": lb["o0"],
            "lower_bound_b0": lb["b0"],
            "n_alpha": int(run.vecs.shape[0]),
            "n_backups": int(n_backups),
            "graph_error_bound": graph_err,
        }
        trace.append(row)
        if progress is not None:
            progress(row)
    return trace


class _StageRun:
    """The state Perseus stages carry: the belief set ``B`` (n, S) with the states each
    row is read over (:func:`~.sparse._belief_supports`), the current vectors ``vecs``
    (k, S), their actions and witness beliefs, starting from the blind policies;
    ``extra`` are the start beliefs (both conventions), where pruning keeps the best
    vector too."""

    def __init__(self, sm: SparseModel, B: np.ndarray, model: TabularModel, policy_iteration: bool):
        self.sm = sm
        self.B = B
        self.supports = _belief_supports(B)
        starts, _ = start_beliefs(model)
        self.extra = np.vstack([starts, np.asarray(model.start)[None, :]])
        self.vecs, self.acts = blind_policy_vectors(model)
        self.wits = np.zeros(self.acts.size, dtype=np.int64)
        self.ka = _kernel_args_no_ao(sm)
        self.policy_iteration = policy_iteration
        self.deadline = None  # the policy-graph evaluation stops at it (time.perf_counter)

    def stage(self, order: np.ndarray) -> tuple[int, float]:
        """One Perseus stage over ``B`` in ``order``, then (with policy iteration) the union
        with the stage's policy-graph values ``W - err`` (each a lower bound), pruned.
        Returns ``(backups, graph error bound)`` (NaN without policy iteration)."""
        new, new_act, new_wit, n_backups = _perseus_stage(
            self.B, *self.supports, self.vecs, self.acts, order, self.ka
        )
        graph_err = np.nan
        if self.policy_iteration:
            succ = _graph_successors(self.B, new_wit, new_act, new, *self.ka)
            W = new.copy()
            tol, ga = 1e-9 * max(1.0, float(np.abs(new).max())), _graph_args(self.sm)
            if self.deadline is None:
                err, _ = _evaluate_graph(W, new_act, succ, tol, GRAPH_SWEEPS, *ga)
            else:
                # Gauss-Seidel resumes from W: pieces give the same numbers until the
                # deadline; err bounds the distance to the graph's values at any sweep
                out = [np.inf]

                def sweep(n):
                    out[0], _ = _evaluate_graph(W, new_act, succ, tol, n, *ga)
                    return out[0] <= tol

                run_in_pieces(sweep, GRAPH_SWEEPS, self.deadline)
                err = out[0]
            W -= err
            graph_err = err
            vecs, self.acts, self.wits = _prune(
                self.B,
                self.supports,
                np.vstack([new, W]),
                np.concatenate([new_act, new_act]),
                np.concatenate([new_wit, new_wit]),
                self.extra,
            )
        else:
            vecs, self.acts = new, new_act
        self.vecs = np.ascontiguousarray(vecs)
        return n_backups, graph_err


def _upper_at_start(model: TabularModel, sm: SparseModel, Q, points, sweeps: int, deadline) -> dict:
    """The sawtooth upper bound at the start, per convention: sweeps over the corners
    ``e_s`` and ``points`` (k, S) (start beliefs first), from the fast informed bound ``Q``.

    After the sweeps every corner lies on the corner plane (gap 0), so the corners need
    not be points of the interpolation; small models keep them as explicit rows of an
    ``(S + k, S)`` array, the arithmetic of the dense formulation (bit for bit)."""
    ub_vals, corner = _sawtooth_run(sm, points, Q, sweeps, deadline)
    if sm.has_dense_view:
        points = np.vstack([np.eye(sm.S), points])
    else:
        ub_vals = ub_vals[sm.S :]
    starts, w0 = start_beliefs(model)
    ub_start = sawtooth_at(starts, points, ub_vals, corner, Q)
    return {
        "o0": float(w0 @ ub_start),
        "b0": float(sawtooth_at(np.asarray(model.start), points, ub_vals, corner, Q)[0]),
    }


_WARM = False


def warm_perseus_kernels() -> None:
    """Compile (or load from Numba's cache) every kernel on a 2-state problem."""
    global _WARM
    if _WARM:
        return
    from saem_repro.models.tiger import tiger

    m = tiger()
    sm = sparse_model(m)
    ka = _kernel_args_no_ao(sm)
    B = np.array([[0.5, 0.5], [0.85, 0.15]])
    vecs, acts = blind_policy_vectors(m)
    order = np.arange(2, dtype=np.int64)
    new, new_act, new_wit, _ = _perseus_stage(B, *_belief_supports(B), vecs, acts, order, ka)
    succ = _graph_successors(B, new_wit, new_act, new, *ka)
    _evaluate_graph(new.copy(), new_act, succ, 1e-6, 10, *_graph_args(sm))
    _backup_many(B, vecs, *ka)
    fast_informed_bound(sm, max_sweeps=2)
    sawtooth_upper_bound(sm, B, max_sweeps=1)
    sawtooth_at(B, B, np.zeros(2), np.zeros(2), np.zeros((2, 3)))
    simulate_greedy(m, vecs, acts, n_episodes=2, horizon=2)
    collect_beliefs(m, 4, seed=0, dense=False)  # the large models' kernels
    _WARM = True
