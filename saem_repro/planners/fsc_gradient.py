"""Model-based reference for FSCs: exact-gradient ascent on softmax parameters (Adam).

Each of the three laws of a :class:`~saem_repro.policies.fsc.FiniteStateController` is a
row-wise softmax of free logits: ``pi(u|n,o) = softmax(theta_pi[n,o,:])_u`` and likewise
``eta`` and ``iota``. The exact partial derivatives ``g = dV/dp`` of
:meth:`saem_repro.evaluation.fsc.FscEvaluator.gradient` give the logit gradient by the
softmax Jacobian, row by row::

    dV/dtheta[k] = p[k] (g[k] - sum_j p[j] g[j]).

Adam (Kingma & Ba 2015; ``beta1 = 0.9``, ``beta2 = 0.999``, ``eps = 1e-8``) ascends ``V``
from random normal logits (standard deviation ``init_scale``; they also break the node
symmetry of a uniform controller, which is a stationary point). Every restart is a pure
function of ``(seed, restart)``. This is the reference line of the FSC experiments: the
best controller the model itself can find for the same ``N`` (a local optimum, not a
certified global one; the restarts measure the spread).

:func:`polish` is a second optimiser on the same objective: L-BFGS-B (scipy) on the logits
``theta = log max(p, floor)`` of a controller (e.g. Adam's best), with the exact value and
logit gradient at every evaluation. Adam's step is bounded by ``lr`` per logit; the
quasi-Newton step is not, so it closes the last gap to a nearby optimum in a few dozen
evaluations. It never returns a worse controller than its start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from saem_repro.evaluation.fsc import FscEvaluator
from saem_repro.models.tabular import TabularModel
from saem_repro.policies.fsc import FiniteStateController

__all__ = [
    "softmax_rows",
    "logit_gradient",
    "GradientResult",
    "ascend",
    "polish",
    "fsc_gradient_reference",
]


def softmax_rows(theta: np.ndarray) -> np.ndarray:
    """Softmax over the last axis (max-shifted, exact rows summing to one within rounding)."""
    z = np.exp(theta - theta.max(axis=-1, keepdims=True))
    return z / z.sum(axis=-1, keepdims=True)


def logit_gradient(p: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``p * (g - sum_j p_j g_j)`` over the last axis: the chain rule through the softmax."""
    return p * (g - np.sum(p * g, axis=-1, keepdims=True))


def controller_from_logits(theta) -> FiniteStateController:
    """The controller of logits ``(theta_pi, theta_eta, theta_iota)``."""
    return FiniteStateController(*(softmax_rows(t) for t in theta))


@dataclass
class GradientResult:
    """One ascent: final controller, its exact value and the value trace (per recorded step)."""

    controller: FiniteStateController
    value: float
    trace: pd.DataFrame


def ascend(
    evaluator: FscEvaluator,
    rng: np.random.Generator,
    *,
    steps: int = 2000,
    lr: float = 0.05,
    init_scale: float = 1.0,
    record_every: int = 50,
) -> GradientResult:
    """Adam ascent of ``V`` from random normal logits; returns the best controller seen.

    ``steps`` gradient evaluations (one LU factorisation each); the trace records
    ``(step, value)`` every ``record_every`` steps and at the last one.
    """
    if steps < 0 or lr <= 0 or init_scale < 0 or record_every <= 0:
        raise ValueError(f"ascend: bad settings steps={steps}, lr={lr}, init_scale={init_scale}")
    N, O, A = evaluator.n_nodes, evaluator.n_inputs, evaluator.model.n_actions
    theta = [rng.normal(0.0, init_scale, size=s) for s in ((N, O, A), (N, O, N), (O, N))]
    m1 = [np.zeros_like(t) for t in theta]
    m2 = [np.zeros_like(t) for t in theta]
    b1, b2, eps = 0.9, 0.999, 1e-8
    best_value, best = -np.inf, None
    rows = []
    for k in range(steps + 1):
        fsc = controller_from_logits(theta)
        g = evaluator.gradient(fsc)
        if g.value > best_value:
            best_value, best = g.value, fsc
        if k % record_every == 0 or k == steps:
            rows.append((k, g.value))
        if k == steps:
            break
        grads = [
            logit_gradient(fsc.action, g.action),
            logit_gradient(fsc.node, g.node),
            logit_gradient(fsc.initial, g.initial),
        ]
        for i, gr in enumerate(grads):
            m1[i] = b1 * m1[i] + (1 - b1) * gr
            m2[i] = b2 * m2[i] + (1 - b2) * gr * gr
            mhat = m1[i] / (1 - b1 ** (k + 1))
            vhat = m2[i] / (1 - b2 ** (k + 1))
            theta[i] = theta[i] + lr * mhat / (np.sqrt(vhat) + eps)  # ascent
    return GradientResult(best, float(best_value), pd.DataFrame(rows, columns=["step", "value"]))


def polish(
    evaluator: FscEvaluator, controller: FiniteStateController, *, steps: int = 200, floor: float = 1e-12
) -> GradientResult:
    """L-BFGS-B ascent of ``V`` from ``controller`` (module docstring); the best controller seen.

    Minimises ``-V(softmax(theta))`` over the flat logits of the three laws, starting at
    ``theta = log max(p, floor)``, with at most ``steps`` iterations (and ``1.25 steps``
    evaluations, one LU factorisation each). The trace holds ``(step, value)``: the count of
    evaluations so far and the value, at the start and at every improvement.
    """
    from scipy.optimize import minimize

    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"polish: steps must be a positive integer, got {steps!r}")
    if not (np.isfinite(floor) and 0 < floor < 1):
        raise ValueError(f"polish: floor must be in (0, 1), got {floor!r}")
    laws = (controller.action, controller.node, controller.initial)
    shapes = [law.shape for law in laws]
    cuts = np.cumsum([law.size for law in laws])[:-1]
    best = {"value": -np.inf, "fsc": None, "rows": [], "evaluations": 0}

    def objective(x):
        fsc = controller_from_logits([t.reshape(s) for t, s in zip(np.split(x, cuts), shapes)])
        g = evaluator.gradient(fsc)
        best["evaluations"] += 1
        if g.value > best["value"]:
            best.update(value=g.value, fsc=fsc)
            best["rows"].append((best["evaluations"], g.value))
        grads = (
            logit_gradient(p, d)
            for p, d in zip((fsc.action, fsc.node, fsc.initial), (g.action, g.node, g.initial))
        )
        return -g.value, -np.concatenate([d.ravel() for d in grads])

    x0 = np.concatenate([np.log(np.maximum(law, floor)).ravel() for law in laws])
    options = {"maxiter": int(steps), "maxfun": int(1.25 * steps), "gtol": 1e-10, "ftol": 1e-14}
    minimize(objective, x0, jac=True, method="L-BFGS-B", options=options)
    start = evaluator.value(controller)
    if start >= best["value"]:  # the floor can cost a little: never return worse than the start
        best.update(value=start, fsc=controller)
    trace = pd.DataFrame(best["rows"], columns=["step", "value"])
    return GradientResult(best["fsc"], float(best["value"]), trace)


def fsc_gradient_reference(
    model: TabularModel,
    n_nodes: int,
    *,
    restarts: int = 4,
    seed: int = 0,
    steps: int = 2000,
    lr: float = 0.05,
    init_scale: float = 1.0,
) -> tuple[pd.DataFrame, FiniteStateController]:
    """Best of ``restarts`` ascents: a table (one row per restart: ``n_nodes, restart,
    value, steps``) and the best controller. Restart ``j`` uses
    ``numpy.random.default_rng([seed, n_nodes, j])``."""
    if restarts <= 0:
        raise ValueError(f"restarts: must be > 0, got {restarts}")
    ev = FscEvaluator(model, n_nodes)
    rows, best = [], None
    for j in range(restarts):
        res = ascend(ev, np.random.default_rng([seed, n_nodes, j]), steps=steps, lr=lr, init_scale=init_scale)
        rows.append((int(n_nodes), j, res.value, steps))
        if best is None or res.value > best.value:
            best = res
    table = pd.DataFrame(rows, columns=["n_nodes", "restart", "value", "steps"])
    return table, best.controller
