"""Benchmark of the Perseus solver against its anytime targets.

Targets (this 2-core machine): Hallway lower bound >= 1.00 within 15 s and >= 1.01 within
60 s with a consistent simulated value; Tiger (gamma = 0.95) within 0.1 % of 19.37.

For each case this runs ``saem_repro.planners.perseus.perseus`` with a wall-clock budget
(JIT compilation excluded: the kernels are compiled or loaded from Numba's cache first),
simulates the greedy policy (10^4 episodes per start convention), and reports both
conventions (``o0``: the project's, a first observation before the first action; ``b0``:
the literature's) with the wall and CPU time at which each threshold was first reached
(from the per-stage trace). The machine is shared: the load average before and after each
case is recorded, and the CPU time of the solving process is the figure that does not
depend on other users of the machine. Best of ``--rounds`` (by the final b0 lower bound).

Usage: ``python benchmarks/bench_solver.py [--rounds 1] [--out results/bench_solver.csv]``
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import pandas as pd

from saem_repro.io import write_csv
from saem_repro.models import hallway, tiger
from saem_repro.planners import perseus as ps

TIGER_OPTIMUM = 19.37


def _load() -> float:
    return os.getloadavg()[0]


def _first(trace: pd.DataFrame, column: str, threshold: float, time_col: str) -> float:
    hit = trace[trace[column] >= threshold]
    return float(hit[time_col].iloc[0]) if len(hit) else float("nan")


def run_case(name, model, seconds, n_beliefs, thresholds, episodes, seed):
    load_before = _load()
    t0 = time.perf_counter()
    res = ps.perseus(model, seconds=seconds, n_beliefs=n_beliefs, seed=seed)
    table = ps.solve_table(model, res, n_episodes=episodes, seed=seed)
    sim_seconds = time.perf_counter() - t0 - res.seconds
    rows = []
    for row in table.itertuples():
        conv = row.convention
        out = {
            "case": name,
            "convention": conv,
            "budget_s": seconds,
            "lower_bound": row.lower_bound,
            "upper_bound": row.upper_bound,
            "simulated_mean": row.simulated_mean,
            "simulated_ci95": row.simulated_ci95,
            "seconds": res.seconds,
            "cpu_seconds": float(res.trace["cpu_seconds"].iloc[-1]),
            "stages": res.stages,
            "n_alpha": row.n_alpha,
            "n_beliefs": row.n_beliefs,
            "simulation_seconds": sim_seconds,
            "load_before": load_before,
            "load_after": _load(),
        }
        for thr in thresholds:
            out[f"wall_s_to_{thr:g}"] = _first(res.trace, f"lower_bound_{conv}", thr, "seconds")
            out[f"cpu_s_to_{thr:g}"] = _first(res.trace, f"lower_bound_{conv}", thr, "cpu_seconds")
        rows.append(out)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--episodes", type=int, default=10_000)
    parser.add_argument("--out", default="results/bench_solver.csv")
    args = parser.parse_args(argv)
    ps.warm_perseus_kernels()
    rows = []
    tiger_thr = (TIGER_OPTIMUM * (1 - 1e-3),)
    cases = [
        ("tiger", tiger(), 5.0, 1500, tiger_thr),
        ("hallway-15s", hallway(), 15.0, 1500, (1.00, 1.01)),
        ("hallway-60s", hallway(), 60.0, 1500, (1.00, 1.01)),
    ]
    for name, model, seconds, n_beliefs, thr in cases:
        best = None
        for r in range(args.rounds):
            case_rows = run_case(name, model, seconds, n_beliefs, thr, args.episodes, seed=r)
            b0 = next(x for x in case_rows if x["convention"] == "b0")["lower_bound"]
            if best is None or b0 > best[0]:
                best = (b0, case_rows)
        rows += best[1]
    frame = pd.DataFrame(rows)
    write_csv(frame, args.out)
    with pd.option_context("display.width", 250, "display.max_columns", 40):
        print(frame.to_string(index=False, float_format=lambda v: f"{v:.5g}" if np.isfinite(v) else "nan"))
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
