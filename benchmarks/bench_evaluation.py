"""Exact policy evaluation at scale: ``python benchmarks/bench_evaluation.py [--quick] [--out CSV]``.

Measures one exact evaluation of a memoryless policy (eq. 1) with
:class:`saem_repro.evaluation.exact.SparseMemorylessEvaluator`, the solver chosen
automatically (:func:`saem_repro.evaluation.exact.choose_solver`), and with each solver
forced where it is feasible:

* ``tag870`` -- an 870-state, 5-action, 30-observation POMDP whose observations depend on
  the action: TagAvoid (APPL/SARSOP's ``examples/POMDP/TagAvoid.pomdp``, read from
  ``$SAEM_REPRO_POMDP_FILES`` when it is there) and a generated model of the same size in
  which *every* action observes differently (the worst case: ``A S = 4350`` unknowns).
* ``scaling`` -- generated sparse POMDPs with 10^2 .. 10^5 states (4 actions, 4
  successors per transition row, 30 observations with 2 per row, action-dependent), i.e.
  ``4 S`` unknowns.

Each policy evaluation is timed ``--rounds`` times on random policies after one warm-up
call (garbage collector off); the table gives the best and the median round, the number
of unknowns and nonzeros, and the relative difference from the direct (SuperLU) solve,
which is the reference where it is feasible. Evaluator construction (the policy-independent
index arrays, done once per model) is reported separately. ``uptime``'s load average is
printed with the table: the machine is shared.
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.sparse

from saem_repro.evaluation.exact import SparseMemorylessEvaluator


def sparse_pomdp(S: int, A: int = 4, N: int = 30, branching: int = 4, obs_support: int = 2, seed: int = 0):
    """Random sparse POMDP arrays ``(P, O, r, start, gamma)``.

    ``P[u]`` (S, S) CSR with ``branching`` successors per row (Dirichlet(1) weights),
    ``O[u]`` (S, N) CSR with ``obs_support`` observations per row, different for every
    action; ``r[s, u]`` uniform in [0, 1]; uniform start; ``gamma = 0.95``.
    """
    rng = np.random.default_rng(seed)

    def rows(n_cols: int, k: int) -> scipy.sparse.csr_matrix:
        cols = np.stack([rng.choice(n_cols, size=k, replace=False) for _ in range(S)]) if S <= 2000 else None
        if cols is None:  # large S: k distinct columns per row without a Python loop per row
            cols = (rng.integers(0, n_cols, size=(S, 1)) + np.arange(k)[None, :] * (n_cols // k + 1)) % n_cols
        vals = rng.dirichlet(np.ones(k), size=S)
        return scipy.sparse.csr_matrix(
            (vals.ravel(), cols.ravel(), np.arange(0, S * k + 1, k)), shape=(S, n_cols)
        )

    P = [rows(S, min(branching, S)) for _ in range(A)]
    O = [rows(N, obs_support) for _ in range(A)]
    r = rng.uniform(size=(S, A))
    return P, O, r, np.full(S, 1.0 / S), 0.95


def tabular_arrays(model):
    """The same arrays from a :class:`TabularModel` (dense arrays converted to CSR)."""
    P = [scipy.sparse.csr_matrix(p) for p in model.P]
    O = [scipy.sparse.csr_matrix(o) for o in model.O]
    return P, O, np.array(model.r), np.array(model.start), model.discount


def _time(fn, rounds: int) -> tuple[list[float], list[float]]:
    """Wall and CPU (process) seconds of ``rounds`` calls after a warm-up call. On the
    shared machine wall time is CPU time times the inverse of the share of a core we got."""
    fn()  # warm-up
    wall, cpu = [], []
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(rounds):
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
    finally:
        if enabled:
            gc.enable()
    return wall, cpu


def measure(name: str, arrays, solvers, rounds: int, seed: int = 1) -> list[dict]:
    P, O, r, start, gamma = arrays
    S, A, N = P[0].shape[0], len(P), O[0].shape[1]
    rng = np.random.default_rng(seed)
    policies = [rng.dirichlet(np.ones(A), size=N) for _ in range(rounds + 1)]
    rows, reference = [], {}
    for solver in solvers:
        t0 = time.perf_counter()
        ev = SparseMemorylessEvaluator(P, O, r, start, gamma, solver=solver)
        build = time.perf_counter() - t0
        it = iter(policies * 2)
        t0, c0 = time.perf_counter(), time.process_time()
        ev.value(policies[-1])
        first = (time.perf_counter() - t0, time.process_time() - c0)
        if first[0] > 5.0:  # e.g. SuperLU on random structure: that one call is the measurement
            times, cpu = [first[0]], [first[1]]
        else:
            times, cpu = _time(lambda: ev.value(next(it)), rounds)
        values = np.array([ev.value(p) for p in policies[:3]])
        if ev.solver == "direct" and "direct" not in reference:
            reference["direct"] = values
        rows.append(
            dict(
                problem=name,
                states=S,
                actions=A,
                observations=N,
                unknowns=ev.n_unknowns,
                nnz=ev._system.nnz
                if hasattr(ev, "_system")
                else (ev._P_big.nnz if hasattr(ev, "_P_big") else ev.n_unknowns**2),
                requested=solver,
                solver=ev.solver,
                build_s=build,
                best_s=min(times),
                median_s=statistics.median(times),
                best_cpu_s=min(cpu),
                rounds=len(times),
                values=values,
            )
        )
    ref = reference.get("direct")
    for row in rows:
        vals = row.pop("values")
        row["max_rel_diff_vs_direct"] = (
            float(np.max(np.abs(vals - ref) / np.abs(ref))) if ref is not None else np.nan
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only 10^2 and 10^3 states, 3 rounds")
    parser.add_argument("--rounds", type=int, default=None, help="timed rounds per case (default 7, quick 3)")
    parser.add_argument("--out", type=Path, default=None, help="also write the table as csv")
    args = parser.parse_args(argv)
    rounds = args.rounds or (3 if args.quick else 7)

    rows = []
    files = os.environ.get("SAEM_REPRO_POMDP_FILES")
    tag = next(Path(files).rglob("TagAvoid.pomdp"), None) if files else None
    if tag is not None:
        from saem_repro.models.pomdp_format import read_pomdp

        rows += measure(
            "TagAvoid (870 states)", tabular_arrays(read_pomdp(tag)), ["auto", "iterative", "dense"], rounds
        )
    else:
        print("TagAvoid.pomdp not found under $SAEM_REPRO_POMDP_FILES; generated model only", file=sys.stderr)
    gen870 = sparse_pomdp(870, A=5, N=30, seed=870)
    rows += measure(
        "generated 870 states, A=5, every action observes differently",
        gen870,
        ["direct", "auto", "iterative"],
        rounds,
    )
    sizes = [100, 1000] if args.quick else [100, 1000, 10_000, 100_000]
    for S in sizes:
        # SuperLU is the reference up to 10^3 states (10 s there: random structure fills in).
        solvers = ["direct", "auto", "iterative"] if S <= 1000 else ["auto", "iterative"]
        rows += measure(f"generated {S} states", sparse_pomdp(S, seed=S), solvers, rounds)
    table = pd.DataFrame(rows)
    load = os.getloadavg()
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(table.to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs")
    if args.out is not None:
        from saem_repro.io import write_csv

        table["load1"] = load[0]
        write_csv(table, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
