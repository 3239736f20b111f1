"""The belief set: start beliefs of both conventions and reachable beliefs by simulation."""

from __future__ import annotations

import numpy as np

from saem_repro.errors import check_int
from saem_repro.models.tabular import TabularModel
from saem_repro.planners.perseus.bounds import fast_informed_bound


def start_beliefs(model: TabularModel) -> tuple[np.ndarray, np.ndarray]:
    """``(beliefs (k, S), weights (k,))``: ``b_0^{o}`` and ``P(o_0 = o)`` over possible ``o``."""
    joint = np.asarray(model.start)[:, None] * np.asarray(model.initial_observation)  # (S, n_obs)
    p_o = joint.sum(axis=0)
    keep = np.flatnonzero(p_o > 0)
    return np.ascontiguousarray((joint[:, keep] / p_o[keep]).T), p_o[keep]


def _draw(rng: np.random.Generator, p: np.ndarray) -> int:
    """One index drawn from the row ``p`` (n,) normalised by its own total (the rule of
    the sampling kernels' alias tables), by one uniform ``u = rng.random()``:
    ``min {k : u < c_k}`` with ``c = cumsum(p) / sum(p)``.

    This is ``Generator.choice(n, p=p)``'s algorithm (same uniform, same normalised
    cumulative sums, same index), without its check that ``p`` sums to 1 within 1.5e-8,
    which rejects rows a ``.pomdp`` file prints to six decimals. Only indices with
    ``p_k > 0`` can come out: ``c`` is flat across a zero entry and the last positive
    entry's ``c`` is exactly 1 > u.
    """
    cdf = np.cumsum(p)
    cdf /= cdf[-1]
    return int(cdf.searchsorted(rng.random(), side="right"))


def _belief_key(b: np.ndarray) -> bytes:
    return np.round(b, 9).tobytes()


def collect_beliefs(
    model: TabularModel, n_beliefs: int, seed: int = 0, episode_length: int = 50, explore: float = 0.5, Q=None
) -> np.ndarray:
    """A set of ``n_beliefs`` distinct reachable beliefs (n, S) by simulation.

    Starts with ``start`` and every ``b_0^{o}``; then runs episodes of ``episode_length``
    steps from a start drawn with either convention, taking a uniformly random action with
    probability ``explore`` and otherwise the action greedy for ``Q`` (default: the fast
    informed bound), so that both the neighbourhood of good behaviour and the rest of the
    reachable space are covered. NumPy ``Generator(seed)``: a pure function of the arguments.
    Draws go through :func:`_draw`, so any row the model reader accepts can be sampled.
    """
    n_beliefs = check_int("n_beliefs", n_beliefs, low=1)
    rng = np.random.default_rng(seed)
    S, A = model.n_states, model.n_actions
    P = np.asarray(model.P)
    O = np.asarray(model.O) if model.is_pomdp else np.broadcast_to(np.eye(S), (A, S, S))
    Z0 = np.asarray(model.initial_observation)
    Q = fast_informed_bound(model) if Q is None else Q
    b0 = np.asarray(model.start, dtype=np.float64)
    starts, _ = start_beliefs(model)
    out: list[np.ndarray] = []
    seen: set[bytes] = set()

    def add(b):
        k = _belief_key(b)
        if k not in seen:
            seen.add(k)
            out.append(b)

    add(b0.copy())
    for b in starts:
        add(b.copy())
    stall = 0
    while len(out) < n_beliefs and stall < 20 * episode_length:
        s = _draw(rng, b0)
        if rng.random() < 0.5:
            o = _draw(rng, Z0[s])
            b = b0 * Z0[:, o]
            b /= b.sum()
        else:
            b = b0.copy()
        for _ in range(episode_length):
            a = int(rng.integers(A)) if rng.random() < explore else int(np.argmax(b @ Q))
            s = _draw(rng, P[a, s])
            o = _draw(rng, O[a, s])
            b = (b @ P[a]) * O[a, :, o]
            b /= b.sum()
            before = len(out)
            add(b)
            stall = 0 if len(out) > before else stall + 1
            if len(out) >= n_beliefs:
                break
    return np.array(out)
