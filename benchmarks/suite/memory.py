"""``memory``: bytes of the packed alias tables per non-zero of the model, against a
fixed-width format, on the benchmark environments and generated sparse POMDPs."""

from __future__ import annotations

import numpy as np

from saem_repro.sampling.sampler import SaemSampler

from .common import ENV_DELTAS, Config, Rows


def _sparse_model(n_states: int, seed: int = 0):
    """A generated sparse POMDP: 4 actions, 3 successors per transition row except 1 %
    of the rows (a reset) with 100, 8 observations with 2 per state, action-independent."""
    from saem_repro.models.tabular import TabularModel

    rng = np.random.default_rng(seed)
    A, O = 4, 8
    P = np.zeros((A, n_states, n_states))
    for a in range(A):
        for s in range(n_states):
            k = 100 if rng.random() < 0.01 else 3
            idx = rng.choice(n_states, size=min(k, n_states), replace=False)
            P[a, s, idx] = rng.dirichlet(np.ones(idx.size))
    Z = np.zeros((n_states, O))
    for s in range(n_states):
        idx = rng.choice(O, size=2, replace=False)
        Z[s, idx] = rng.dirichlet(np.ones(2))
    R = rng.random((A, n_states, n_states)) * (P > 0)
    start = rng.dirichlet(np.ones(n_states))
    return TabularModel(
        P=P, R=R, start=start, discount=0.95, O=np.broadcast_to(Z, (A, n_states, O)), name=f"sparse{n_states}"
    )


def bench_memory(rows: Rows, cfg: Config, models: dict) -> None:
    """Bytes of the packed alias tables against the non-zeros they represent, and a
    fixed-width format (16 bytes per column, every row as wide as the widest)."""

    def fixed_width_bytes(model) -> int:
        # The fixed-width format, the plain alternative to packing: per table
        # (start, P, and for a POMDP O and Z0) n_rows * widest support columns of a float64
        # threshold, an int32 outcome and an int32 alternative.
        S, A = model.n_states, model.n_actions
        tables = [model.start[None, :], model.P.reshape(A * S, S)]
        if model.is_pomdp:
            tables += [model.O.reshape(A * S, model.n_observations), model.initial_observation]
        return sum(16 * t.shape[0] * int((t > 0).sum(axis=1).max()) for t in tables)

    cases = dict(models)
    for n in (100, 300) if cfg.quick else (100, 300, 1000):
        cases[f"sparse{n}"] = _sparse_model(n)
    for env, model in cases.items():
        sampler = SaemSampler(model, delta=ENV_DELTAS.get(env, 0.99))
        mem = sampler.table_bytes()
        old = fixed_width_bytes(model)
        rows.add(
            "memory",
            env,
            0,
            "packed",
            1,
            "model_table_bytes",
            mem["model"],
            "B",
            note=f"{mem['model_nnz']} non-zeros (start, P, O, Z0)",
        )
        rows.add("memory", env, 0, "packed", 1, "bytes_per_nonzero", mem["model"] / mem["model_nnz"], "B")
        rows.add(
            "memory",
            env,
            0,
            "packed",
            1,
            "policy_table_bytes",
            mem["policy"],
            "B",
            note="uniform policy (with the joint (o, u) rows when O is action-independent)",
        )
        rows.add(
            "memory",
            env,
            0,
            "fixed-width",
            1,
            "model_table_bytes",
            old,
            "B",
            note="previous format: 8+4+4 bytes per column, rows padded to the widest",
        )
        rows.add("memory", env, 0, "fixed-width", 1, "bytes_per_nonzero", old / mem["model_nnz"], "B")
