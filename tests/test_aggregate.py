"""Aggregation over seeds on a hand-built table, checked value by value."""

import numpy as np
import pandas as pd
import pytest

from saem_repro.analysis.aggregate import best_found, final_values, learning_curves


def hand_runs():
    rows = []
    # chain m=10: three seeds, two iterations; hallway m=5: one seed
    values = {0: [1.0, 2.0, 9.0], 1: [1.0, 4.0, 10.0], 2: [1.0, 6.0, 5.0]}
    for seed, vals in values.items():
        for it, v in enumerate(vals):
            rows.append(dict(env="chain", m=10, seed=seed, iteration=it, value=v, env_steps=it * 10))
    for it, v in enumerate([0.1, 0.3]):
        rows.append(dict(env="hallway", m=5, seed=0, iteration=it, value=v, env_steps=it))
    return pd.DataFrame(rows).sample(frac=1.0, random_state=1)  # order must not matter


def test_learning_curves():
    curves = learning_curves(hand_runs())
    assert list(curves.columns) == ["env", "m", "iteration", "mean", "std", "min", "max", "n"]
    row = curves[(curves.env == "chain") & (curves.iteration == 1)].iloc[0]
    assert row["mean"] == 4.0 and row["min"] == 2.0 and row["max"] == 6.0 and row["n"] == 3
    assert row["std"] == pytest.approx(2.0)  # sample std of 2, 4, 6
    single = curves[(curves.env == "hallway") & (curves.iteration == 1)].iloc[0]
    assert single["n"] == 1 and np.isnan(single["std"])


def test_final_values_and_within():
    runs = hand_runs()
    final = final_values(runs, {"chain": (10.0, "exact"), "hallway": (best_found(runs, "hallway"), "best")})
    chain = final[final.env == "chain"].iloc[0]
    assert chain["final_mean"] == pytest.approx(8.0)
    assert chain["n_within_1pct"] == 1  # 10 and 9.0 < 9.9, 5
    assert chain["iterations"] == 2 and chain["n"] == 3
    hall = final[final.env == "hallway"].iloc[0]
    assert hall["best_known"] == 0.3 and hall["n_within_1pct"] == 1
