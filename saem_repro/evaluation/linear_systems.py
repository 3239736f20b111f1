"""The linear systems ``(I - gamma K) x = b`` of the infinite-horizon evaluators: the
automatic solver choice (dense LAPACK, SuperLU or Jacobi-preconditioned BiCGSTAB) and the
sparse machinery shared by :mod:`saem_repro.evaluation.memoryless_value` and
:mod:`saem_repro.evaluation.memoryless_sparse`.

The choice depends only on the model's size and sparsity, never on timings, so every value
is a pure function of its inputs.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
import scipy.sparse.linalg

__all__ = [
    "DENSE_MAX_UNKNOWNS",
    "DENSE_MIN_DENSITY",
    "DIRECT_MAX_FILL",
    "ITERATIVE_RTOL",
    "SOLVERS",
    "envelope",
    "choose_solver",
]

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
#: Corrections BiCGSTAB may add (solving ``A dx = b - A x``) when its final true residual
#: misses the tolerance its recursive residual reached; a solve that meets it on the first
#: pass is unchanged.
REFINEMENTS = 2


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
    :class:`~saem_repro.evaluation.memoryless_sparse.SparseMemorylessEvaluator`, whose
    sparse solves beat LAPACK already at a few hundred sparse unknowns and whose results
    no committed dense result pins).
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
    ``w`` (policy-dependent: ``pi_S`` or ``M`` of
    :class:`~saem_repro.evaluation.memoryless_sparse.SparseMemorylessEvaluator`) change, so each
    policy costs one gather, one multiply and one ``bincount`` over the nonzeros -- no sorting.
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
        for _ in range(REFINEMENTS):
            if info != 0 or res <= 10 * ITERATIVE_RTOL * max(bnorm, 1e-300):
                break
            # BiCGSTAB's recursive residual drifted from the true one: solve for the correction.
            dx, info = scipy.sparse.linalg.bicgstab(
                A, b - A @ x, rtol=ITERATIVE_RTOL * bnorm / res, atol=0.0, maxiter=5000, M=prec
            )
            x = x + dx
            res = float(np.linalg.norm(b - A @ x))
    if info != 0 or res > 10 * ITERATIVE_RTOL * max(bnorm, 1e-300):
        raise RuntimeError(
            f"BiCGSTAB did not reach the residual tolerance {ITERATIVE_RTOL:g} "
            f"(relative residual {res / max(bnorm, 1e-300):.3g}, info={info}); use solver='direct'"
        )
    return x
