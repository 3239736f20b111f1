"""Exact, model-based policy evaluation (no sampling).

Learning curves in the paper report the value of each policy computed with the model:
"standard MDP policy evaluation" for the chain (Section 6) and "model-based policy
evaluation of finite state controllers (Hansen, 1998)" for the memoryless Hallway
policies. This module implements both, plus the
forward propagation of ``E[r_t; pi]`` used by the Theorem 1 checks.

Value (eq. 1): ``V(pi) = E[sum_t gamma^t r_t; pi]`` with ``r_t = r(x_t, u_t)``, the
expected immediate reward ``r[s, a] = sum_s2 P[a, s, s2] R[a, s, s2]``.

The evaluators take an optional ``rewards`` array of the shape of ``model.R`` that
replaces ``model.R`` (e.g. ``model.scaled_rewards()`` for the likelihood in [0, 1]).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from saem_repro.models.tabular import TabularModel, check_rewards, require_discounted
from saem_repro.policies.tabular import (
    PolicyError,
    check_memoryless_policy,
    check_policy,
    check_state_policy,
)

__all__ = [
    "PolicyError",
    "check_policy",
    "expected_reward_table",
    "mdp_policy_value",
    "mdp_policy_q",
    "mdp_solve",
    "MemorylessEvaluator",
    "PairEvaluator",
    "memoryless_policy_value",
    "memoryless_policy_value_pairs",
    "policy_value",
    "make_value_function",
    "expected_rewards",
    "FiniteHorizonEvaluator",
    "SparseMemorylessEvaluator",
    "choose_solver",
    "finite_horizon_value",
]


def expected_reward_table(model: TabularModel, rewards=None) -> np.ndarray:
    """``r[s, a] = sum_s2 P[a, s, s2] R[a, s, s2]`` for ``rewards`` (default ``model.R``)."""
    if rewards is None:
        return np.array(model.r)
    return np.einsum("ast,ast->sa", model.P, check_rewards(model, rewards))


def _action_independent_O(model: TabularModel) -> bool:
    """True when ``O[a, s', :]`` is exactly the same array for every action (as in Hallway)."""
    O = model.O
    return O is not None and bool(np.all(O == O[:1]))


# -- MDP evaluation ------------------------------------------------------------------------


def mdp_solve(P: np.ndarray, r: np.ndarray, gamma: float, policy: np.ndarray) -> np.ndarray:
    """Solve ``(I - gamma P_pi) V = r_pi`` (dense).

    Parameters
    ----------
    P : numpy.ndarray, shape (A, S, S)
    r : numpy.ndarray, shape (S, A)
        Expected immediate rewards ``r[s, a]``.
    gamma : float
    policy : numpy.ndarray, shape (S, A)
        A validated state-conditioned policy.

    Returns
    -------
    numpy.ndarray, shape (S,)
    """
    # P_pi[s, s2] = sum_a pi(a|s) P[a, s, s2];  r_pi[s] = sum_a pi(a|s) r[s, a]
    P_pi = np.einsum("sa,ast->st", policy, P)
    r_pi = np.einsum("sa,sa->s", policy, r)
    n = P_pi.shape[0]
    return np.linalg.solve(np.eye(n) - gamma * P_pi, r_pi)


def mdp_policy_value(model: TabularModel, policy, rewards=None) -> np.ndarray:
    """``V^pi`` (shape (S,)) of a state-conditioned policy by solving
    ``(I - gamma P_pi) V = r_pi`` (the Bellman equation of eq. 1).

    For a POMDP model this evaluates the underlying fully observable MDP (the policy
    sees the state), which gives e.g. an upper bound for memoryless policies.
    """
    require_discounted(model, "infinite-horizon MDP policy evaluation")
    pi = check_state_policy(model, policy)
    return mdp_solve(model.P, expected_reward_table(model, rewards), model.discount, pi)


def mdp_policy_q(model: TabularModel, policy, rewards=None) -> np.ndarray:
    """``Q^pi[s, a] = r[s, a] + gamma sum_s2 P[a, s, s2] V^pi[s2]``, shape (S, A)."""
    r = expected_reward_table(model, rewards)
    V = mdp_policy_value(model, policy, rewards)
    return r + model.discount * np.einsum("ast,t->sa", model.P, V)


# -- sparse linear systems -------------------------------------------------------------------

#: Automatic solver choice for the evaluators' linear systems ``(I - gamma K) x = b`` with
#: ``n`` unknowns and ``nnz`` nonzeros (see :func:`choose_solver`; measurements in
#: benchmarks/README.md).
DENSE_MAX_UNKNOWNS = 500
DENSE_MIN_DENSITY = 0.1
#: SuperLU is chosen when the fill estimated from the RCM envelope of the state graph is at
#: most this (local structure; TagAvoid: 8.4e4, LU in ~15 ms). Random sparse POMDPs of 870
#: and 1000 states estimate 7e6 - 9e6, and SuperLU takes 15 - 22 s there.
DIRECT_MAX_FILL = 1_000_000
#: BiCGSTAB stops when ``||b - A x||_2 <= ITERATIVE_RTOL ||b||_2``. Since
#: ``||A^-1||_inf <= 1 / (1 - gamma)`` for ``A = I - gamma K`` with ``K`` stochastic, the
#: relative error of ``x`` is below ``ITERATIVE_RTOL * sqrt(n) / (1 - gamma)`` in the worst
#: case and far below it in practice (checked against SuperLU in the tests).
ITERATIVE_RTOL = 1e-13
SOLVERS = ("auto", "dense", "direct", "iterative")


def envelope(pattern: scipy.sparse.spmatrix) -> int:
    """Envelope ``sum_i (i - min{j : B_ij != 0})`` of ``B = pattern + pattern^T`` after
    reverse Cuthill-McKee ordering: an upper bound on the fill of an LU factorisation in
    that ordering, computed in O(nnz)."""
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    B = abs(scipy.sparse.csr_matrix(pattern))
    B = (B + B.T).tocsr()
    perm = reverse_cuthill_mckee(B, symmetric_mode=True)
    B = B[perm][:, perm].tocsr()
    n = B.shape[0]
    rows = np.repeat(np.arange(n), np.diff(B.indptr))
    low = np.arange(n)
    np.minimum.at(low, rows, B.indices)
    return int(np.sum(np.arange(n) - low))


def choose_solver(
    n: int,
    nnz: int,
    pattern: scipy.sparse.spmatrix | None = None,
    lift: float = 1.0,
    small_dense: bool = True,
) -> str:
    """``"dense"``, ``"direct"`` or ``"iterative"`` for a system of ``n`` unknowns.

    Dense LAPACK for at most :data:`DENSE_MAX_UNKNOWNS` unknowns, or up to four times that
    when at least :data:`DENSE_MIN_DENSITY` of the entries are nonzero (a few ms; the
    paper's problems keep their dense results bit for bit). Otherwise the sparsity
    ``pattern`` decides, since the cost of a sparse LU is its fill: the RCM
    :func:`envelope` of ``pattern`` (the state graph), times ``lift**2`` when each state
    carries ``lift`` unknowns on average, estimates it; SuperLU when the estimate is at most
    :data:`DIRECT_MAX_FILL` (local structure such as grid worlds), Jacobi-preconditioned
    BiCGSTAB otherwise (expander-like random structure, where SuperLU's fill makes a
    4000-unknown solve take 10 s while BiCGSTAB converges in ~17 iterations). The choice
    depends only on the model, never on timings, so results are a pure function of the
    inputs. ``small_dense=False`` drops the small-size rule (for
    :class:`SparseMemorylessEvaluator`, whose sparse solves beat LAPACK already at a few
    hundred sparse unknowns and which has no earlier dense results to keep).
    """
    if (small_dense and n <= DENSE_MAX_UNKNOWNS) or (
        nnz >= DENSE_MIN_DENSITY * n * n and n <= 4 * DENSE_MAX_UNKNOWNS
    ):
        return "dense"
    if pattern is None:
        return "direct"
    return "direct" if envelope(pattern) * lift**2 <= DIRECT_MAX_FILL else "iterative"


class _WeightedSparse:
    """``I - gamma K(w)`` with ``K = sum_e coef_e w[widx_e] e_{row_e} e_{col_e}^T`` in CSR.

    The sparsity pattern (with the diagonal) is fixed by the model; only the weights
    ``w`` (policy-dependent: ``pi_S`` or ``M`` below) change, so each policy costs one
    gather, one multiply and one ``bincount`` over the nonzeros -- no sorting.
    """

    def __init__(self, n: int, rows, cols, coef, widx, gamma: float) -> None:
        rows = np.concatenate([np.asarray(rows, np.int64), np.arange(n)])
        cols = np.concatenate([np.asarray(cols, np.int64), np.arange(n)])
        coef = np.concatenate([np.asarray(coef, np.float64), np.zeros(n)])
        widx = np.concatenate([np.asarray(widx, np.int64), np.zeros(n, np.int64)])
        key = rows * n + cols
        order = np.argsort(key, kind="stable")
        key = key[order]
        first = np.ones(key.size, dtype=bool)
        first[1:] = key[1:] != key[:-1]
        self._group = np.cumsum(first) - 1
        ukey = key[first]
        self._indices = (ukey % n).astype(np.int32)
        self._indptr = np.searchsorted(ukey // n, np.arange(n + 1)).astype(np.int32)
        self._diag = np.searchsorted(ukey, np.arange(n) * (n + 1))
        self._coef = -gamma * coef[order]
        self._widx = widx[order]
        self.n, self.nnz = n, int(ukey.size)

    def matrix(self, w: np.ndarray) -> scipy.sparse.csr_matrix:
        data = np.bincount(self._group, weights=self._coef * w[self._widx], minlength=self.nnz)
        data[self._diag] += 1.0
        return scipy.sparse.csr_matrix((data, self._indices, self._indptr), shape=(self.n, self.n))


_BLAS = None


def _one_blas_thread():
    """A context with every loaded BLAS limited to one thread (threadpoolctl).

    The Krylov solver spends its time in vector BLAS calls on n-sized arrays, where threads gain
    nothing; on the loaded shared machine OpenBLAS threads made a 40 000-unknown solve
    40 times slower (10 s instead of 0.25 s), and a threaded dot product may sum in an
    order that depends on the thread count. One thread keeps the result a pure function
    of the inputs.
    """
    global _BLAS
    if _BLAS is None:
        from threadpoolctl import ThreadpoolController

        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


def _sparse_solve(A, b: np.ndarray, solver: str) -> np.ndarray:
    """Solve ``A x = b`` by SuperLU (``"direct"``, ``A`` a sparse matrix) or
    Jacobi-preconditioned BiCGSTAB (``A`` a matrix or a ``LinearOperator`` with a ``diag``
    attribute), stopped at ``||b - A x||_2 <= ITERATIVE_RTOL ||b||_2`` and checked again.

    BiCGSTAB rather than GMRES: both need ~17 iterations on the benchmark's random POMDPs,
    but GMRES's Gram-Schmidt over its stored basis took half of a 10^5-state evaluation.
    """
    with _one_blas_thread():
        if solver == "direct":
            return scipy.sparse.linalg.splu(A.tocsc(), permc_spec="COLAMD").solve(b)
        diag = A.diag if isinstance(A, scipy.sparse.linalg.LinearOperator) else A.diagonal()
        inv_diag = 1.0 / diag
        prec = scipy.sparse.linalg.LinearOperator(
            A.shape, matvec=lambda v: inv_diag * np.ravel(v), dtype=np.float64
        )
        x, info = scipy.sparse.linalg.bicgstab(A, b, rtol=ITERATIVE_RTOL, atol=0.0, maxiter=5000, M=prec)
        bnorm = float(np.linalg.norm(b))
        res = float(np.linalg.norm(b - A @ x))
    if info != 0 or res > 10 * ITERATIVE_RTOL * max(bnorm, 1e-300):
        raise RuntimeError(
            f"BiCGSTAB did not reach the residual tolerance {ITERATIVE_RTOL:g} "
            f"(relative residual {res / max(bnorm, 1e-300):.3g}, info={info}); use solver='direct'"
        )
    return x


class SparseMemorylessEvaluator:
    """:class:`MemorylessEvaluator`'s value on ``scipy.sparse`` arrays, with the smallest
    exact system.

    The same exact value (eq. 1) of a memoryless policy, for models given as sparse
    arrays -- so models too large for :class:`TabularModel`'s dense ``(A, S, S)`` arrays
    (10^5 states) can be evaluated. The unknowns are the arrival values
    ``X(u,s) = sum_o O[u,s,o] V(s,o)`` (see :class:`MemorylessEvaluator`), which depend on
    ``u`` only through the row ``O[u,s,:]``: actions with the same observation row at ``s``
    share one unknown ``X(s,k)``, ``k = kappa(u,s)`` indexing the distinct rows at ``s``.
    With ``M_k(s,u') = sum_o O_k[s,o] pi(u'|o)``,

        X(s,k) - gamma sum_{u',s''} M_k(s,u') P[u'][s,s''] X(s'', kappa(u',s''))
            = sum_{u'} M_k(s,u') r[s,u'],

    ``sum_s #rows(s)`` unknowns: ``S`` when O ignores the action (Hallway), ``A S`` when
    every action observes differently, 899 instead of 4350 for TagAvoid, whose actions
    differ at 29 states. For an MDP (``O is None``) the unknowns are ``V(s)`` and the
    weights ``pi(u'|s)``. Then ``W[s,u] = r[s,u] + gamma (P[u] X(., kappa(u, .)))[s]`` and
    ``V = sum_s start(s) sum_u (Z0 pi)(s,u) W(s,u)``.

    Parameters
    ----------
    P : sequence of A sparse (S, S) matrices
        ``P[u][s, s']``.
    O : sequence of A sparse or dense (S, N) matrices, or None
        ``O[u][s', o]``; ``None`` for an MDP (the policy then sees the state).
    r : array (S, A)
        Expected immediate reward ``r[s, u]``.
    start : array (S,)
    gamma : float
        Discount in [0, 1).
    solver : {"auto", "dense", "direct", "iterative"}
        ``"auto"`` applies :func:`choose_solver` to the system's size and nonzeros.
    """

    def __init__(self, P, O, r, start, gamma: float, solver: str = "auto") -> None:
        if solver not in SOLVERS:
            raise ValueError(f"solver: expected one of {', '.join(SOLVERS)}, got {solver!r}")
        if not 0.0 <= gamma < 1.0:
            raise ValueError(f"gamma: the infinite-horizon evaluator needs 0 <= gamma < 1, got {gamma!r}")
        self._P = [scipy.sparse.csr_matrix(p, dtype=np.float64) for p in P]
        A = len(self._P)
        S = self._P[0].shape[0]
        self._r = np.asarray(r, dtype=np.float64)
        self._start = np.asarray(start, dtype=np.float64)
        self.gamma = float(gamma)
        self.n_states, self.n_actions = S, A
        if O is None:
            self.n_inputs = S
            group = np.zeros((A, S), dtype=np.int64)  # one unknown V(s) per state
            rep = None
        else:
            O = [scipy.sparse.csr_matrix(o, dtype=np.float64) for o in O]
            self.n_inputs = O[0].shape[1]
            self._Z0 = sum(O[1:], O[0]) / A  # the first observation: O averaged over actions
            self._O_flat = scipy.sparse.vstack(O, format="csr")  # rows (u, s)
            # kappa(u, s): the first action u' <= u whose observation row at s equals O[u][s].
            group = np.zeros((A, S), dtype=np.int64)
            first = np.zeros((A, S), dtype=np.int64)  # representative action of (u, s)
            n_rows = np.ones(S, dtype=np.int64)
            for u in range(1, A):
                found = np.zeros(S, dtype=bool)
                for u2 in range(u):
                    same = ~found & (first[u2] == u2) & (np.diff((O[u] != O[u2]).tocsr().indptr) == 0)
                    group[u, same] = group[u2, same]
                    first[u, same] = u2
                    found |= same
                group[u, ~found] = n_rows[~found]
                first[u, ~found] = u
                n_rows[~found] += 1
            rep = first
        n_rows = group.max(axis=0) + 1
        base = np.concatenate(([0], np.cumsum(n_rows)[:-1]))
        self._col = base[None, :] + group  # unknown index of X(u, s), shape (A, S)
        n = int(n_rows.sum())
        # Unknown j = (s, k): its state and the row of M (or pi) that weights it.
        j_state = np.repeat(np.arange(S), n_rows)
        j_rep = np.zeros(n, dtype=np.int64)
        if rep is None:
            j_rep[:] = j_state  # weights pi[s, u']
        else:
            for u in range(A):
                own = rep[u] == u
                j_rep[self._col[u, own]] = u * S + np.flatnonzero(own)  # weights M[(u, s), u']
        self._j_state, self._j_rep = j_state, j_rep
        self.n_unknowns = n
        # K has sum_s #rows(s) * sum_u nnz(P[u][s, :]) entries.
        nnz = int(n_rows @ sum(np.diff(p.indptr) for p in self._P))
        if solver == "auto":
            # Fill is estimated on the state graph: the unknowns of a state are numbered together.
            solver = choose_solver(n, nnz, sum(abs(p) for p in self._P), lift=n / S, small_dense=False)
        self.solver = solver
        if solver == "iterative":
            # Matrix-free: (K x)_j = sum_u' w[j, u'] (P[u'] x[col[u']])[state(j)], O(A nnz(P) + A n).
            self._pdiag = np.stack([p.diagonal() for p in self._P])  # (A, S)
            self._self_loop = self._col[:, j_state] == np.arange(n)[None, :]  # (A, n)
            # P_big[(u, s), col(u, s'')] = P[u][s, s'']: one sparse product gives every P[u] X_u.
            coo = [p.tocoo() for p in self._P]
            self._P_big = scipy.sparse.csr_matrix(
                (
                    np.concatenate([c.data for c in coo]),
                    (
                        np.concatenate([u * S + c.row for u, c in enumerate(coo)]),
                        np.concatenate([self._col[u, c.col] for u, c in enumerate(coo)]),
                    ),
                ),
                shape=(A * S, n),
            )
            return
        rows, cols, coef, widx = [], [], [], []
        for u2, c in enumerate(p.tocoo() for p in self._P):
            # every unknown (s, k) at the source state s of an entry P[u2][s, s'']
            k_count = n_rows[c.row]
            e = np.repeat(np.arange(c.nnz), k_count)
            j = np.repeat(base[c.row], k_count) + (
                np.arange(e.size) - np.repeat(np.cumsum(k_count) - k_count, k_count)
            )
            rows.append(j)
            cols.append(self._col[u2, c.col[e]])
            coef.append(c.data[e])
            widx.append(j_rep[j] * A + u2)
        rows, cols, coef, widx = (np.concatenate(x) for x in (rows, cols, coef, widx))
        if solver == "dense":
            self._dense = (rows * n + cols, coef, widx)
        else:
            self._system = _WeightedSparse(n, rows, cols, coef, widx, self.gamma)

    def _operator(self, w: np.ndarray) -> scipy.sparse.linalg.LinearOperator:
        """``I - gamma K`` as a matrix-free operator for weights ``w[j, u']`` (n, A)."""
        n, A, S, js = self.n_unknowns, self.n_actions, self.n_states, self._j_state
        gw = -self.gamma * np.ascontiguousarray(w.T)  # (A, n)
        P_big = self._P_big

        def matvec(x):
            y = (P_big @ np.ravel(x)).reshape(A, S)  # y[u, s] = (P[u] X_u)[s]
            return np.ravel(x) + np.einsum("uj,uj->j", gw, y[:, js])

        op = scipy.sparse.linalg.LinearOperator((n, n), matvec=matvec, dtype=np.float64)
        op.diag = 1.0 + np.einsum("uj,uj->j", gw, self._pdiag[:, js] * self._self_loop)
        return op

    def _solve(self, w: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Solve the system for weights ``w`` (rows indexed by ``_j_rep``) and right side ``b``."""
        if self.solver == "dense":
            flat, coef, widx = self._dense
            n = self.n_unknowns
            A = np.bincount(flat, weights=-self.gamma * coef * w.ravel()[widx], minlength=n * n).reshape(n, n)
            A[np.diag_indices_from(A)] += 1.0
            return scipy.linalg.solve(A, b, check_finite=False)
        if self.solver == "iterative":
            return _sparse_solve(self._operator(w[self._j_rep]), b, "iterative")
        return _sparse_solve(self._system.matrix(w.ravel()), b, "direct")

    def action_values(self, pi: np.ndarray) -> np.ndarray:
        """``W[s, u]`` (S, A) for a checked policy table ``pi`` (n_inputs, A)."""
        r, gamma = self._r, self.gamma
        if hasattr(self, "_O_flat"):
            M = np.asarray(self._O_flat @ pi)  # M[(u, s), u'], rows indexed by j_rep
        else:
            M = pi
        b = np.einsum("ju,ju->j", M[self._j_rep], r[self._j_state])
        x = self._solve(M, b)
        return r + gamma * np.stack([self._P[u] @ x[self._col[u]] for u in range(self.n_actions)], axis=1)

    def value(self, policy) -> float:
        """``V(pi)`` for a policy table (n_inputs, A), checked here."""
        pi = check_policy(policy, self.n_inputs, self.n_actions, input_kind="input")
        W = self.action_values(pi)
        pi0 = np.asarray(self._Z0 @ pi) if hasattr(self, "_O_flat") else pi
        return float(self._start @ np.einsum("su,su->s", pi0, W))


# -- memoryless (finite-state-controller) evaluation ----------------------------------------


class MemorylessEvaluator:
    """Exact value of stochastic memoryless policies ``pi(u|o)`` in a POMDP.

    A memoryless policy is a finite state controller with one node per observation
    (Section 6; Hansen 1998). Its value function on (state, observation) pairs solves

        V(s,o) = sum_u pi(u|o) [ r(s,u) + gamma sum_s' P[u,s,s'] sum_o' O[u,s',o'] V(s',o') ],

    and ``V(pi) = sum_s start(s) sum_o Z0(s,o) V(s,o)``. This class solves an exactly
    equivalent smaller system. With ``X(u,s') = sum_o' O[u,s',o'] V(s',o')`` (value on
    arrival in ``s'`` via ``u``, before the observation) and
    ``M[u,s',u'] = sum_o' O[u,s',o'] pi(u'|o')``,

        X(u,s) = sum_u' M[u,s,u'] [ r(s,u') + gamma sum_s'' P[u',s,s''] X(u',s'') ],

    an (A*S)-dimensional system (``reduction="state_action"``). When ``O`` does not
    depend on the action (Hallway), ``X`` does not either and, with the state-level
    policy ``pi_S = O @ pi``, ``X`` is the MDP value of ``pi_S`` (an S-dimensional
    system, ``reduction="state"``). In both cases ``W(s,u) = r(s,u) + gamma sum_s'
    P[u,s,s'] X(u,s')`` and ``V(s,o) = sum_u pi(u|o) W(s,u)`` in closed form.

    The policy-independent arrays are prepared once, so evaluating many policies along a
    learning curve costs one solve each. ``solver="auto"`` picks it by the system's size
    and density (:func:`choose_solver`): a dense LAPACK solve for small systems (the
    paper's problems), SuperLU on ``scipy.sparse`` arrays (:class:`SparseMemorylessEvaluator`)
    for larger sparse ones with local structure, Jacobi-preconditioned BiCGSTAB to a relative
    residual of :data:`ITERATIVE_RTOL` for expander-like ones. For an MDP model
    the policy is state-conditioned and this is plain MDP policy evaluation.
    """

    def __init__(self, model: TabularModel, rewards=None, reduction: str = "auto", solver: str = "auto"):
        if reduction not in ("auto", "state", "state_action"):
            raise ValueError(f"reduction: expected 'auto', 'state' or 'state_action', got {reduction!r}")
        if solver not in SOLVERS:
            raise ValueError(f"solver: expected one of {', '.join(SOLVERS)}, got {solver!r}")
        require_discounted(model, "the infinite-horizon memoryless evaluator")
        self.model = model
        self.gamma = model.discount
        self._r = expected_reward_table(model, rewards)  # (S, A)
        self._P = np.array(model.P)  # (A, S, S)
        self._start = np.array(model.start)
        S, A = model.n_states, model.n_actions
        if not model.is_pomdp:
            self.reduction = "mdp"
        elif reduction == "state" and not _action_independent_O(model):
            raise ValueError(
                "reduction='state' needs an observation model O that does not depend on the action"
            )
        elif reduction == "auto":
            self.reduction = "state" if _action_independent_O(model) else "state_action"
        else:
            self.reduction = reduction
        nnz_P = int(np.count_nonzero(model.P))
        n, nnz = (A * S, A * nnz_P) if self.reduction == "state_action" else (S, nnz_P)
        self.solver = choose_solver(n, nnz) if solver == "auto" else solver
        if self.reduction == "state":
            self._O0 = np.array(model.O[0])  # (S, Obs)
        elif self.reduction == "state_action":
            self._Z0 = np.array(model.initial_observation)
        self._sparse = None
        if self.solver != "dense":
            # Same equations on scipy.sparse arrays, with actions that observe alike merged;
            # no dense (n, n) array.
            self._sparse = SparseMemorylessEvaluator(
                list(model.P),
                None if model.O is None else list(model.O),
                self._r,
                self._start,
                self.gamma,
                solver=solver,
            )
            self.solver = self._sparse.solver
            return
        self._eye_S = np.eye(S)
        if self.reduction == "state_action":
            self._O_flat = np.array(model.O).reshape(A * S, model.n_observations)
            self._Pt = np.ascontiguousarray(self._P.transpose(1, 0, 2))  # (S, A', S'')
            self._eye_AS = np.eye(A * S)

    def _check(self, policy) -> np.ndarray:
        return check_memoryless_policy(self.model, policy)

    def _solve_W(self, pi: np.ndarray) -> np.ndarray:
        """``W(s,u)``: value of taking ``u`` in ``s`` (before the next observation)."""
        if self._sparse is not None:
            return self._sparse.action_values(pi)
        S, A = self.model.n_states, self.model.n_actions
        gamma, P, r = self.gamma, self._P, self._r
        if self.reduction in ("mdp", "state"):
            pi_s = pi if self.reduction == "mdp" else self._O0 @ pi  # (S, A)
            P_pi = np.einsum("sa,ast->st", pi_s, P)
            r_pi = np.einsum("sa,sa->s", pi_s, r)
            X = scipy.linalg.solve(self._eye_S - gamma * P_pi, r_pi, check_finite=False)
            return r + gamma * (P @ X).T  # (S, A)
        M = (self._O_flat @ pi).reshape(A, S, A)  # M[u, s, u']
        # K[(u,s), (u',s'')] = M[u,s,u'] P[u',s,s'']
        K = (M[:, :, :, None] * self._Pt[None, :, :, :]).reshape(A * S, A * S)
        c = np.einsum("asb,sb->as", M, r).reshape(A * S)
        X = scipy.linalg.solve(self._eye_AS - gamma * K, c, check_finite=False).reshape(A, S)
        return r + gamma * np.einsum("ast,at->sa", P, X)

    def action_values(self, policy) -> np.ndarray:
        """``W[s, u]`` (S, A) as defined above (``Q^pi`` for an MDP)."""
        return self._solve_W(self._check(policy))

    def state_observation_values(self, policy) -> np.ndarray:
        """``V[s, o]`` (S, n_policy_inputs); for an MDP only the diagonal is meaningful."""
        pi = self._check(policy)
        return self._solve_W(pi) @ pi.T

    def value(self, policy) -> float:
        """``V(pi) = sum_s start(s) sum_o Z0(s,o) V(s,o)``."""
        pi = self._check(policy)
        W = self._solve_W(pi)
        if self.reduction == "mdp":
            pi0 = pi
        elif self.reduction == "state":
            pi0 = self._O0 @ pi  # Z0 = O[0] when O ignores the action
        else:
            pi0 = self._Z0 @ pi
        # sum_o Z0(s,o) V(s,o) = sum_u (Z0 pi)(s,u) W(s,u)
        return float(self._start @ np.einsum("su,su->s", pi0, W))


class PairEvaluator:
    """Direct sparse solve of the (state, observation)-pair equations (Hansen 1998).

    Unknowns are ``V(s,o)`` for the pairs reachable from the start distribution under
    *some* action sequence (a set closed under transitions, so the restricted system is
    exact): the initial pairs with ``start(s) Z0(s,o) > 0`` and every pair ``(s',o')``
    with ``P[u,s,s'] O[u,s',o'] > 0`` for a reachable state ``s``. The system is

        V(s,o) - gamma sum_u pi(u|o) sum_{s',o'} P[u,s,s'] O[u,s',o'] V(s',o')
            = sum_u pi(u|o) r(s,u),

    assembled in ``scipy.sparse`` from policy-independent index arrays prepared once.
    Slower than :class:`MemorylessEvaluator`; kept as the literal formulation to check it.
    """

    def __init__(self, model: TabularModel, rewards=None):
        if not model.is_pomdp:
            raise ValueError("PairEvaluator: model has no observation model O (use mdp_policy_value)")
        require_discounted(model, "PairEvaluator")
        self.model = model
        P, O = model.P, model.O
        S, _A, n_obs = model.n_states, model.n_actions, model.n_observations
        self._r = expected_reward_table(model, rewards)
        Z0 = model.initial_observation

        # States reachable from the start support under any actions.
        any_step = (P > 0).any(axis=0)  # (S, S)
        reach = model.start > 0
        while True:
            nxt = reach | any_step[reach].any(axis=0)
            if np.array_equal(nxt, reach):
                break
            reach = nxt
        # Pairs: initial ones, plus arrivals (s', o') from reachable states.
        from_reach = ((P > 0) & reach[None, :, None]).astype(np.float64)
        arrive = np.einsum("ast,ato->to", from_reach, (O > 0).astype(np.float64)) > 0
        pair_mask = arrive | ((model.start[:, None] > 0) & (Z0 > 0))
        ps, po = np.nonzero(pair_mask)
        n_pairs = ps.size
        index = -np.ones((S, n_obs), dtype=np.int64)
        index[ps, po] = np.arange(n_pairs)

        # Policy-independent transition entries e = (u, s, s', o') with P*O > 0, by s.
        T = P[:, :, :, None] * O[:, None, :, :]  # (A, S, S', O')
        eu, es, es2, eo2 = np.nonzero(T)
        coef = T[eu, es, es2, eo2]
        order = np.argsort(es, kind="stable")
        eu, es, es2, eo2, coef = eu[order], es[order], es2[order], eo2[order], coef[order]
        counts = np.bincount(es, minlength=S)
        offsets = np.concatenate(([0], np.cumsum(counts)[:-1]))
        n_e = counts[ps]
        rows = np.repeat(np.arange(n_pairs), n_e)
        first = np.repeat(np.cumsum(n_e) - n_e, n_e)
        idx = np.arange(rows.size) - first + np.repeat(offsets[ps], n_e)
        cols = index[es2[idx], eo2[idx]]
        if np.any(cols < 0):  # cannot happen: arrivals from reachable states are pairs
            raise AssertionError("PairEvaluator: successor pair outside the reachable set")
        self._rows, self._cols = rows, cols
        self._coef = model.discount * coef[idx]
        self._pol_o, self._pol_u = po[rows], eu[idx]
        self._ps, self._po = ps, po
        self._init_weight = model.start[ps] * Z0[ps, po]
        self.n_pairs = n_pairs
        self._eye = scipy.sparse.identity(n_pairs, format="csr")

    def pair_values(self, policy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(states, observations, V)`` for every reachable pair."""
        pi = check_memoryless_policy(self.model, policy)
        data = self._coef * pi[self._pol_o, self._pol_u]
        K = scipy.sparse.csr_matrix((data, (self._rows, self._cols)), shape=(self.n_pairs,) * 2)
        b = np.einsum("iu,iu->i", pi[self._po], self._r[self._ps])
        V = scipy.sparse.linalg.spsolve((self._eye - K).tocsc(), b)
        return self._ps, self._po, np.atleast_1d(V)

    def value(self, policy) -> float:
        _, _, V = self.pair_values(policy)
        return float(self._init_weight @ V)


def memoryless_policy_value(model: TabularModel, policy, rewards=None) -> float:
    """Exact value of a memoryless policy (see :class:`MemorylessEvaluator`).

    Builds the evaluator each call; for many policies on one model keep a
    :class:`MemorylessEvaluator` and call ``.value``.
    """
    return MemorylessEvaluator(model, rewards).value(policy)


def memoryless_policy_value_pairs(model: TabularModel, policy, rewards=None) -> float:
    """Same value from the direct (state, observation)-pair sparse solve."""
    return PairEvaluator(model, rewards).value(policy)


def policy_value(model: TabularModel, policy, rewards=None) -> float:
    """Scalar value of the start distribution, in the units of ``rewards`` (default:
    the original rewards): ``sum_s start(s) V^pi(s)`` for an MDP, the memoryless value
    for a POMDP. This is what learning curves report.

    Parameters
    ----------
    model : TabularModel
    policy : array_like, shape (model.n_policy_inputs, model.n_actions)
        A memoryless policy (rows: observations of a POMDP, states of an MDP).
    rewards : array_like, shape (A, S, S), optional
        Replaces ``model.R`` (e.g. ``model.scaled_rewards()``).

    Returns
    -------
    float
        ``V(pi)`` of eq. 1.
    """
    if model.is_pomdp:
        return memoryless_policy_value(model, policy, rewards)
    return float(model.start @ mdp_policy_value(model, policy, rewards))


def make_value_function(model: TabularModel, rewards=None):
    """A callable ``policy -> policy_value(model, policy, rewards)`` that prepares the
    policy-independent arrays once (a :class:`MemorylessEvaluator`), for evaluating
    every iterate of a learning curve.

    Parameters
    ----------
    model : TabularModel
    rewards : array_like, shape (A, S, S), optional
        Replaces ``model.R``.

    Returns
    -------
    callable
        ``policy (n_policy_inputs, n_actions) -> float``.
    """
    return MemorylessEvaluator(model, rewards).value


# -- finite-horizon reward expectations ------------------------------------------------------


def expected_rewards(model: TabularModel, policy, horizon: int, rewards=None) -> np.ndarray:
    """``E[r_t; pi]`` for ``t = 0..horizon`` (shape ``(horizon + 1,)``).

    Forward propagation of the state distribution ``d_t(s)`` (MDP, policy on states) or
    of the joint ``d_t(s, o)`` (POMDP, memoryless policy on observations), starting from
    ``d_0(s, o) = start(s) Z0(s, o)``:

        E[r_t] = sum_{s,o} d_t(s,o) sum_u pi(u|o) r(s,u),
        d_{t+1}(s',o') = sum_{s,o,u} d_t(s,o) pi(u|o) P[u,s,s'] O[u,s',o'].

    These are the terms ``E[r_t; pi]`` of eqs. (8) and (22). Independent of the linear
    solves above, which makes it a check on them.
    """
    horizon = int(horizon)
    if horizon < 0:
        raise ValueError(f"horizon: must be >= 0, got {horizon}")
    r = expected_reward_table(model, rewards)
    P = model.P
    out = np.empty(horizon + 1)
    if not model.is_pomdp:
        pi = check_state_policy(model, policy)
        P_pi = np.einsum("sa,ast->st", pi, P)
        r_pi = np.einsum("sa,sa->s", pi, r)
        d = np.array(model.start)
        for t in range(horizon + 1):
            out[t] = d @ r_pi
            d = d @ P_pi
        return out
    pi = check_memoryless_policy(model, policy)
    O = model.O
    d = model.start[:, None] * model.initial_observation  # (S, Obs)
    for t in range(horizon + 1):
        q = d @ pi  # q(s,u) = P(x_t = s, u_t = u)
        out[t] = np.einsum("su,su->", q, r)
        arrive = np.einsum("su,ust->ut", q, P)  # P(u_t = u, x_{t+1} = s')
        d = np.einsum("ut,uto->to", arrive, O)
    return out


class FiniteHorizonEvaluator:
    """Exact finite-horizon value ``V_H(pi) = sum_{t=0}^{H} E[r_t; pi]`` (eq. 32).

    This is the objective of the finite-horizon SAEM variant (Section 5.1): its kernel
    weights ``w_t = r_t`` carry no discount, so ``V_H`` does not use ``model.discount``
    and is defined for any discount in [0, 1], including undiscounted (``gamma = 1``)
    models. ``E[r_t; pi]`` is computed by the forward propagation of
    :func:`expected_rewards` (``d_{t+1}(s',o') = sum_{s,u} (d_t pi)(s,u) P[u,s,s']
    O[u,s',o']``) with ``P[u]`` as ``scipy.sparse`` CSR matrices prepared once, so one
    evaluation costs ``O(H (A nnz(P) + A S N))``.

    Parameters
    ----------
    model : TabularModel
    horizon : int
        ``H >= 0``; ``H + 1`` rewards ``r_0 .. r_H`` are summed.
    rewards : array (A, S, S), optional
        Replaces ``model.R`` (default: original units).
    """

    def __init__(self, model: TabularModel, horizon: int, rewards=None) -> None:
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 0:
            raise ValueError(f"horizon: expected an integer >= 0, got {horizon!r}")
        self.model = model
        self.horizon = int(horizon)
        self._r = expected_reward_table(model, rewards)  # (S, A)
        self._P = [scipy.sparse.csr_matrix(model.P[a]) for a in range(model.n_actions)]
        self._O = None if model.O is None else np.array(model.O)

    def expected_rewards(self, policy) -> np.ndarray:
        """``E[r_t; pi]`` for ``t = 0..H``, shape ``(H + 1,)``."""
        model, r, H = self.model, self._r, self.horizon
        out = np.empty(H + 1)
        if self._O is None:
            pi = check_state_policy(model, policy)
            d = np.array(model.start)
            for t in range(H + 1):
                q = d[:, None] * pi  # q(s,u) = P(x_t = s, u_t = u)
                out[t] = np.einsum("su,su->", q, r)
                d = sum(self._P[u].T @ q[:, u] for u in range(model.n_actions))
            return out
        pi = check_memoryless_policy(model, policy)
        d = model.start[:, None] * model.initial_observation  # (S, N)
        for t in range(H + 1):
            q = d @ pi
            out[t] = np.einsum("su,su->", q, r)
            # d(s',o') = sum_u (q[:, u] P[u])(s') O[u, s', o']
            d = sum((self._P[u].T @ q[:, u])[:, None] * self._O[u] for u in range(model.n_actions))
        return out

    def value(self, policy) -> float:
        """``V_H(pi) = sum_{t=0}^{H} E[r_t; pi]``."""
        return float(self.expected_rewards(policy).sum())


def finite_horizon_value(model: TabularModel, policy, horizon: int, rewards=None) -> float:
    """``sum_{t=0}^{H} E[r_t; pi]`` (see :class:`FiniteHorizonEvaluator`)."""
    return FiniteHorizonEvaluator(model, horizon, rewards).value(policy)
