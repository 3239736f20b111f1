"""Exact value of a memoryless policy for models given as ``scipy.sparse`` arrays
(:class:`SparseMemorylessEvaluator`), with the smallest exact linear system: actions that
observe alike at a state share one unknown.
:class:`saem_repro.evaluation.memoryless_value.MemorylessEvaluator` delegates to it for
systems too large for a dense solve.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from saem_repro.evaluation.linear_systems import (
    SOLVERS,
    _one_blas_thread,
    _sparse_solve,
    _WeightedSparse,
    choose_solver,
)
from saem_repro.policies.tabular import check_policy

__all__ = ["SparseMemorylessEvaluator"]


def _observation_rows(O, A: int, S: int) -> tuple[np.ndarray, np.ndarray]:
    """``kappa(u, s)``: which of the distinct observation rows at ``s`` action ``u`` has.

    Actions whose rows ``O[u][s, :]`` are equal share the unknown ``X(s, k)``; ``k`` counts
    the distinct rows at ``s`` in the order of their first action.

    Parameters
    ----------
    O : sequence of A CSR matrices (S, N)
        ``O[u][s', o]``.
    A, S : int
        Actions and states.

    Returns
    -------
    group : numpy.ndarray, shape (A, S)
        ``kappa(u, s)``.
    first : numpy.ndarray, shape (A, S)
        The representative action of ``(u, s)``: the first ``u' <= u`` with the same row.
    """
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
    return group, first


class SparseMemorylessEvaluator:
    """:class:`~saem_repro.evaluation.memoryless_value.MemorylessEvaluator`'s value on
    ``scipy.sparse`` arrays, with the smallest exact system.

    The same exact value (eq. 1) of a memoryless policy, for models given as sparse
    arrays -- so models too large for :class:`~saem_repro.models.tabular.TabularModel`'s
    dense ``(A, S, S)`` arrays (10^5 states) can be evaluated. The unknowns are the arrival values
    ``X(u,s) = sum_o O[u,s,o] V(s,o)`` (see ``MemorylessEvaluator``), which depend on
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

    @classmethod
    def from_model(cls, model, r, solver: str = "auto") -> SparseMemorylessEvaluator:
        """The evaluator of ``model`` (a :class:`~saem_repro.models.tabular.TabularModel`)
        straight from its sparse blocks, with the ``(S, A)`` expected rewards ``r``: no
        dense view is read."""
        return cls(
            model.transition_blocks(), model.observation_blocks(), r, model.start, model.discount, solver
        )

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
            group, rep = _observation_rows(O, A, S)
        n_rows, base = self._number_unknowns(group, rep)
        n = self.n_unknowns
        # K has sum_s #rows(s) * sum_u nnz(P[u][s, :]) entries.
        nnz = int(n_rows @ sum(np.diff(p.indptr) for p in self._P))
        if solver == "auto":
            # Fill is estimated on the state graph: the unknowns of a state are numbered together.
            solver = choose_solver(n, nnz, sum(abs(p) for p in self._P), lift=n / S, small_dense=False)
        self.solver = solver
        self._numbering = (n_rows, base)
        if solver == "iterative":
            self._prepare_operator()
        else:
            self._prepare_matrix(n_rows, base)

    def _number_unknowns(self, group: np.ndarray, rep: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Number the unknowns ``X(s, k)`` state by state.

        Sets ``_col[u, s]`` (A, S), the unknown of ``X(u, s)``; ``_j_state`` and ``_j_rep``
        (n,), the state of unknown ``j = (s, k)`` and the row of ``M`` (or ``pi``) that
        weights it; and ``n_unknowns = n = sum_s #rows(s)``.

        Parameters
        ----------
        group : numpy.ndarray, shape (A, S)
            ``kappa(u, s)``, the index of ``O[u][s, :]`` among the distinct rows at ``s``.
        rep : numpy.ndarray, shape (A, S), or None
            The representative action of ``(u, s)``; ``None`` for an MDP.

        Returns
        -------
        n_rows, base : numpy.ndarray, shape (S,)
            ``#rows(s)`` and the index of the first unknown of ``s``.
        """
        A, S = self.n_actions, self.n_states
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
        return n_rows, base

    def _prepare_operator(self) -> None:
        """The policy-independent arrays of the matrix-free operator (``solver="iterative"``).

        ``(K x)_j = sum_u' w[j, u'] (P[u'] x[col[u']])[state(j)]``, ``O(A nnz(P) + A n)`` per
        product: ``_P_big`` (A S, n) stacks the ``P[u]`` with their columns mapped to unknowns,
        ``_pdiag`` (A, S) and ``_self_loop`` (A, n) give the operator's diagonal.
        """
        A, S, n = self.n_actions, self.n_states, self.n_unknowns
        self._pdiag = np.stack([p.diagonal() for p in self._P])  # (A, S)
        self._self_loop = self._col[:, self._j_state] == np.arange(n)[None, :]  # (A, n)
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

    def _prepare_matrix(self, n_rows: np.ndarray, base: np.ndarray) -> None:
        """The policy-independent entries of ``K`` (``solver="dense"`` or ``"direct"``).

        One entry ``(j, col(u', s''), P[u'][s, s''], widx)`` per unknown ``j = (s, k)`` and
        nonzero ``P[u'][s, s'']``, its weight ``w.ravel()[widx] = w[j_rep(j), u']``; kept as
        flat indices for the dense solve, as a :class:`_WeightedSparse` for SuperLU.

        Parameters
        ----------
        n_rows, base : numpy.ndarray, shape (S,)
            As returned by :meth:`_number_unknowns`.
        """
        A, n, j_rep = self.n_actions, self.n_unknowns, self._j_rep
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
        if self.solver == "dense":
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
            try:
                return _sparse_solve(self._operator(w[self._j_rep]), b, "iterative")
            except RuntimeError:  # BiCGSTAB missed its tolerance: the exact LU instead
                pass
        return _sparse_solve(self._direct_system().matrix(w.ravel()), b, "direct")

    def _direct_system(self):
        """The SuperLU system of ``solver="direct"``, built on first use when the iterative
        solver falls back to it (a deterministic choice: BiCGSTAB's residual depends only on
        the inputs, with one BLAS thread)."""
        if not hasattr(self, "_system"):
            self._prepare_matrix(*self._numbering)
        return self._system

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

    def value_and_gradient(self, policy) -> tuple[float, np.ndarray]:
        """``(V(pi), dV/dpi[o, u])`` for a policy table (n_inputs, A), checked here."""
        pi = check_policy(policy, self.n_inputs, self.n_actions, input_kind="input")
        return self.table_value_and_gradient(pi)

    def table_value_and_gradient(self, pi: np.ndarray) -> tuple[float, np.ndarray]:
        """``(V, dV/dpi)`` of any table ``pi`` (n_inputs, A), unchecked: ``V`` is a rational
        function of the table, defined off the simplex too (finite-difference checks).

        One factorisation of ``I - gamma K``, a forward and an adjoint solve. Writing the
        system row ``j = (s, k)`` as ``x_j = sum_u' w[j, u'] W[s, u']`` with
        ``w[j, u'] = M[rep(j), u']`` and ``V = sum_s start(s) sum_u pi0(s, u) W(s, u)``,

            dV/dpi[o, a] = sum_s start(s) Z0[s, o] W(s, a) + sum_j y_j O[rep(j), o] W(s(j), a),

        with the adjoint ``y = (I - gamma K)^{-T} g``,
        ``g = gamma sum_u scatter_{col(u, .)}(P[u]^T (start * pi0[:, u]))`` (for an MDP
        ``O[rep(j), o]`` and ``Z0`` are the identity on states).

        Returns
        -------
        value : float
        gradient : numpy.ndarray, shape (n_inputs, A)
        """
        r, gamma, A, n, js = self._r, self.gamma, self.n_actions, self.n_unknowns, self._j_state
        pomdp = hasattr(self, "_O_flat")
        M = np.asarray(self._O_flat @ pi) if pomdp else np.asarray(pi, dtype=np.float64)
        solve, solve_t = self._factor(M)
        x = solve(np.einsum("ju,ju->j", M[self._j_rep], r[js]))
        W = r + gamma * np.stack([self._P[u] @ x[self._col[u]] for u in range(A)], axis=1)
        pi0 = np.asarray(self._Z0 @ pi) if pomdp else M
        q = self._start[:, None] * pi0  # (S, A)
        g = sum(np.bincount(self._col[u], weights=self._P[u].T @ q[:, u], minlength=n) for u in range(A))
        y = solve_t(gamma * g)
        through = y[:, None] * W[js]  # (n, A), row j weighted by O[rep(j), :]
        if pomdp:
            rows = self._O_flat[self._j_rep]
            grad = np.asarray(self._Z0.T @ (self._start[:, None] * W)) + np.asarray(rows.T @ through)
        else:
            grad = self._start[:, None] * W + through  # n = S, j = s
        return float(np.sum(q * W)), grad

    def _factor(self, M: np.ndarray):
        """``(solve, solve_transposed)`` for ``I - gamma K`` with weights ``M`` (as ``_solve``)."""
        if self.solver == "dense":
            flat, coef, widx = self._dense
            n = self.n_unknowns
            mat = np.bincount(flat, weights=-self.gamma * coef * M.ravel()[widx], minlength=n * n)
            mat = mat.reshape(n, n)
            mat[np.diag_indices_from(mat)] += 1.0
            lu = scipy.linalg.lu_factor(mat, check_finite=False)
            return (
                lambda b: scipy.linalg.lu_solve(lu, b, check_finite=False),
                lambda b: scipy.linalg.lu_solve(lu, b, trans=1, check_finite=False),
            )
        if self.solver == "iterative":
            return self._iterative_factor(M)
        lu = self._lu(M)
        return lu.solve, lambda b: lu.solve(b, trans="T")

    def _lu(self, M: np.ndarray):
        """SuperLU factors of ``I - gamma K`` with weights ``M``."""
        with _one_blas_thread():
            return scipy.sparse.linalg.splu(
                self._direct_system().matrix(M.ravel()).tocsc(), permc_spec="COLAMD"
            )

    def _iterative_factor(self, M: np.ndarray):
        """``(solve, solve_transposed)`` by BiCGSTAB; a solve that misses its tolerance is
        redone with the SuperLU factors (built once, shared by both directions)."""
        w = M[self._j_rep]
        lu = []

        def with_fallback(operator, trans):
            def solve(b):
                try:
                    return _sparse_solve(operator(w), b, "iterative")
                except RuntimeError:  # BiCGSTAB missed its tolerance: the exact LU instead
                    if not lu:
                        lu.append(self._lu(M))
                    return lu[0].solve(b, trans=trans)

            return solve

        return with_fallback(self._operator, "N"), with_fallback(self._operator_transposed, "T")

    def _operator_transposed(self, w: np.ndarray) -> scipy.sparse.linalg.LinearOperator:
        """``(I - gamma K)^T`` for weights ``w[j, u']`` (n, A): the adjoint of :meth:`_operator`."""
        n, A, S, js = self.n_unknowns, self.n_actions, self.n_states, self._j_state
        gw = -self.gamma * np.ascontiguousarray(w.T)  # (A, n)
        P_big_t = self._P_big.T.tocsr()

        def matvec(z):
            z = np.ravel(z)
            # K^T z = P_big^T (scatter of gw[u', j] z_j onto (u', state(j)))
            Y = np.stack([np.bincount(js, weights=gw[u] * z, minlength=S) for u in range(A)])
            return z + P_big_t @ Y.ravel()

        op = scipy.sparse.linalg.LinearOperator((n, n), matvec=matvec, dtype=np.float64)
        op.diag = 1.0 + np.einsum("uj,uj->j", gw, self._pdiag[:, js] * self._self_loop)
        return op
