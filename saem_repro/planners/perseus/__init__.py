"""Perseus (Spaan & Vlassis 2005) with point-based policy iteration, for any tabular POMDP.

A model-based reference for the memoryless policies SAEM learns: the value a planner with
the model and full belief tracking reaches on the same problem, in the same units.

Value convention (the project's, eq. 1)
---------------------------------------
``V = E[sum_{t>=0} gamma^t R[u_t, x_t, x_{t+1}]]`` in the model's *original* reward units
(:class:`~saem_repro.models.tabular.TabularModel` scales rewards into [0, 1] only for the
SAEM likelihood; values are reported unscaled everywhere), ``x_0 ~ start``. Two starts:

* ``"o0"`` -- the project's: a first observation ``o_0 ~ Z0[x_0, :]``
  (``model.initial_observation``) arrives *before* the first action, so the agent starts
  from ``b_0^{o}(s) ∝ start(s) Z0(s, o)`` and ``V = sum_o P(o_0 = o) V(b_0^{o})``. This is
  the value :class:`~saem_repro.evaluation.exact.MemorylessEvaluator` gives a memoryless
  policy, so the two are directly comparable (a memoryless policy is one particular
  belief-free policy, hence ``V_memoryless <= V*``).
* ``"b0"`` -- the literature's (Cassandra's solvers, SARSOP, the Perseus paper): the first
  action is taken at ``b_0 = start`` with no observation; ``V = V(b_0)``.

For Hallway ``Z0`` is the ordinary wall reading, so the ``o0`` value is somewhat higher.
For Tiger ``Z0`` averages the listen and open observation rows (a hint that is right with
probability 0.617), so the literature's optimum 19.37 is the ``b0`` value.

Algorithm
---------
Alpha vectors ``alpha_i`` (shape ``(S,)``) with actions ``a_i`` represent the lower bound
``V(b) = max_i b . alpha_i``. The point-based backup at belief ``b`` (shape ``(S,)``) is

    p_a(s')            = sum_s b(s) P[a, s, s']                      (sparse over supp b)
    i*(a, o)           = argmax_i sum_s' p_a(s') O[a, s', o] alpha_i(s')
    backup(b)          = alpha^{a*},  a* = argmax_a b . alpha^a,
    alpha^a(s)         = r(s, a) + gamma sum_s' P[a, s, s'] sum_o O[a, s', o] alpha_{i*(a,o)}(s'),

costing ``n_alpha * sum_{s' in supp p_a} |supp O[a, s', :]|`` per action, the sparsity
the Numba kernels exploit (observations with ``P(o | b, a) = 0`` take the vector that is
best on ``O[a, :, o]``, which keeps the new vector good away from ``b``). One Perseus stage
backs up randomly chosen beliefs of the fixed set ``B`` until every ``b in B`` has
``V_new(b) >= V_old(b)`` (Spaan & Vlassis 2005, Section 4).

Point-based policy iteration (Ji et al. 2007): the stage's vectors define a policy graph
(node ``n``: do ``a_n``; on ``o`` go to the node best at ``tau(b_n, a_n, o)``, ``b_n`` the
node's witness belief). Its exact value solves

    W(n, s) = r(s, a_n) + gamma sum_s' P[a_n, s, s'] sum_o O[a_n, s', o] W(succ(n, o), s'),

computed by Gauss-Seidel sweeps to ``gamma/(1-gamma) ||W_k - W_{k-1}|| <= tol`` and then
lowered by that error bound, so each ``W(n, :)`` is a guaranteed lower bound of what node
``n``'s controller earns. Backed-up vectors and ``W`` are both valid lower bounds; the new
set is their union, pruned to the vectors best at some belief of ``B``.

Upper bound: the fast informed bound (Hauskrecht 2000),
``Q(s,a) = r(s,a) + gamma sum_o max_a' sum_s' P[a,s,s'] O[a,s',o] Q(s',a')``, iterated
downwards from ``max r / (1 - gamma)`` (every iterate is an upper bound), and
``V_up(b) = max_a b . Q[:, a]``.

Large models: every step reads the model's sparse matrices (:mod:`.sparse`), so memory
is the CSR model (about 24 bytes per transition) plus the dense belief set and vectors,
``8 S (n_beliefs + n_alpha)`` bytes, and 8 bytes per positive belief entry for the
supports of a sparse belief set (none when more than a quarter of the entries are
positive: rows are then read over all states) -- no ``(A, S, S)`` or ``(S, S)`` array. A model small
enough for dense views (:attr:`~saem_repro.models.tabular.TabularModel.has_dense_view`)
keeps the dense arithmetic where BLAS or LAPACK round differently (belief updates, blind
policies, the corner rows of the sawtooth bound), so its results do not depend on how the
model was built.

Determinism: everything is serial and a pure function of ``(model, options, seed)``
except the number of stages a ``seconds`` budget allows; ``stages=`` fixes it.

Layout
-------
:mod:`.sparse` (CSR model, checks), :mod:`.backup` (backups, one stage), :mod:`.graph`
(policy graphs, blind policies), :mod:`.bounds` (fast informed and sawtooth upper
bounds), :mod:`.beliefs` (belief set), :mod:`.simulate` (greedy-policy simulation),
:mod:`.driver` (:func:`perseus`, the kernel warm-up), :mod:`.output` (``solve`` files).
"""

from saem_repro.planners.perseus.backup import O_entry, point_backup
from saem_repro.planners.perseus.beliefs import collect_beliefs, start_beliefs
from saem_repro.planners.perseus.bounds import fast_informed_bound, sawtooth_at, sawtooth_upper_bound
from saem_repro.planners.perseus.driver import PerseusResult, bounds_at_start, perseus, warm_perseus_kernels
from saem_repro.planners.perseus.graph import (
    blind_policy_vectors,
    evaluate_policy_graph,
    policy_graph_successors,
)
from saem_repro.planners.perseus.output import SOLVE_COLUMNS, alpha_table, solve_table, write_solution
from saem_repro.planners.perseus.simulate import SIM_BLOCKS, default_horizon, simulate_greedy, start_val_dense
from saem_repro.planners.perseus.sparse import CONVENTIONS, NEG_INF, SparseModel, sparse_model

__all__ = [
    "SparseModel",
    "PerseusResult",
    "sparse_model",
    "collect_beliefs",
    "start_beliefs",
    "point_backup",
    "fast_informed_bound",
    "blind_policy_vectors",
    "evaluate_policy_graph",
    "policy_graph_successors",
    "perseus",
    "simulate_greedy",
    "CONVENTIONS",
    "NEG_INF",
    "O_entry",
    "SIM_BLOCKS",
    "SOLVE_COLUMNS",
    "alpha_table",
    "bounds_at_start",
    "default_horizon",
    "sawtooth_at",
    "sawtooth_upper_bound",
    "solve_table",
    "start_val_dense",
    "warm_perseus_kernels",
    "write_solution",
]
