"""``spectral``: Leordeanu & Hebert's spectral matching (ICCV 2005), then rounding.

Spectral matching maximises ``xᵀ K x`` over unit vectors for a nonnegative affinity K and reads
the assignment off the leading eigenvector. The problem here *minimises* costs, so the affinity
is built from them by flipping signs and shifting to nonnegative values::

    K = λ (c_max · J - (Q + Qᵀ) / 2) + diag(b_max - b)

with J the all-ones matrix, ``c_max = max |C|`` (``pairwise.max_abs()``) and ``b_max = max b``.
Off the diagonal ``K[ij, mn] = λ (c_max - (C[i,j,m,n] + C[m,n,i,j]) / 2) >= 0``: a cheap pair of
matches has a large affinity; on it the linear costs enter as ``b_max - b[i, j]`` (plus the
diagonal of the quadratic term). For an assignment matrix P (n_x ones),
``vec(P)ᵀ K vec(P) = λ c_max n_x² + n_x b_max - f(P)`` exactly, so maximising the affinity over
assignments is minimising the objective; the eigenvector relaxes the assignments to the unit
sphere. K is symmetric and nonnegative, so its leading eigenvector
is nonnegative (Perron--Frobenius); it is reshaped to (n_x, n_y) and rounded with
``constraints.round`` (the feasible assignment with the largest total entry), then optionally
refined by local search.

The entries of pairs no assignment uses (``i == m, j != n``) are kept: they never change
``vec(P)ᵀ K vec(P)`` for an assignment, and zeroing them, as Leordeanu & Hebert do for
conflicting matches, moved the QAPLIB (n <= 20) median gap by under one point. With dense costs
the shift ``c_max · J`` dominates K, so the eigenvector is nearly uniform and its deviations
follow the gradient at the barycenter: on QAPLIB and metric-distortion problems spectral
matching is a fast but weak start (``benchmarks/relaxations.py``), useful mainly before local
search.

K is never formed for big problems: ``K x`` is ``λ (c_max · sum(x) - (QX + QᵀX) / 2) + (b_max -
b) ∘ x`` with the blockwise ``problem.quadratic_product``, so a metric problem never builds Q.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigsh

from ..core.problem import QAPProblem
from ..core.result import SolverOutput
from .local_search import local_search_info

__all__ = ["solve_spectral", "affinity_operator", "leading_eigenvector"]

METHODS = ("auto", "dense", "eigsh", "power")

#: Default memory budget of the dense affinity (bytes); above it the operator is used.
DENSE_MEMORY = 256 * 2**20


def _shifts(problem: QAPProblem) -> tuple[float, np.ndarray]:
    c_max = problem.lam * problem.pairwise.max_abs()
    return c_max, float(problem.b.max(initial=0.0)) - problem.b


def affinity_operator(problem: QAPProblem) -> LinearOperator:
    """K as a :class:`~scipy.sparse.linalg.LinearOperator` on ``vec(P)`` (row-major)."""
    n_x, n_y = problem.shape
    N = n_x * n_y
    c_max, lin = _shifts(problem)
    pw, lam = problem.pairwise, problem.lam
    symmetric = pw.symmetric  # an allclose on the data: once, not per product

    def matvec(x):
        X = np.asarray(x, dtype=float).reshape(n_x, n_y)
        QX = problem.quadratic_product(X)
        sym = QX if symmetric else 0.5 * (QX + pw.rmatvec(X))
        return (c_max * X.sum() - lam * sym + lin * X).ravel()

    return LinearOperator((N, N), matvec=matvec, rmatvec=matvec, dtype=float)


def _dense_affinity(problem: QAPProblem, max_memory: int) -> np.ndarray:
    Q = problem.dense_q(max_memory)
    c_max, lin = _shifts(problem)
    K = c_max - problem.lam * 0.5 * (Q + Q.T)
    K[np.diag_indices_from(K)] += lin.ravel()
    return K


def leading_eigenvector(problem: QAPProblem, *, method: str = "auto", tol: float = 1e-10,
                        maxiter: int = 1000, max_memory: int = DENSE_MEMORY,
                        deadline: float | None = None) -> tuple[np.ndarray, dict]:
    """The leading eigenvector of K as an (n_x, n_y) matrix with nonnegative sum.

    Parameters
    ----------
    method : {"auto", "dense", "eigsh", "power"}
        ``dense``: form K (within ``max_memory``) and use LAPACK (N <= 256) or
        ARPACK on the matrix; ``eigsh``: ARPACK Lanczos on
        the operator; ``power``: power iteration on the operator (checks ``deadline`` every
        iteration). ``auto`` is ``dense`` when K fits in ``max_memory``, else ``power``.
    tol : float
        Convergence tolerance (eigsh) / change of the unit vector between iterations (power).
    maxiter : int
        Iteration cap of ``eigsh`` and ``power``.

    Returns
    -------
    (ndarray, dict)
        The eigenvector and facts (method, iterations, eigenvalue, whether it converged).
    """
    n_x, n_y = problem.shape
    N = n_x * n_y
    info: dict = {}
    if method == "auto":
        method = "dense" if 8 * N * N <= max_memory else "power"
    info["method"] = method
    if problem.lam == 0.0 or problem.pairwise.max_abs() == 0.0:
        # K is diagonal: its eigenvectors are unit vectors, which carry no ranking; the diagonal
        # itself (b_max - b) is the limit of the leading eigenvector as the coupling vanishes.
        info.update(method="diagonal", converged=True)
        return _shifts(problem)[1].copy(), info
    if method == "dense":
        K = _dense_affinity(problem, max_memory)
        if N <= 256:
            w, V = np.linalg.eigh(K)
            w, V = w[-1:], V[:, -1:]
        else:
            # Lanczos needs a few dozen products with K; LAPACK's subset drivers still
            # tridiagonalise all of K (measured 50-100x slower at N = 800).
            v0 = np.full(N, 1.0 / np.sqrt(N))
            w, V = eigsh(K, k=1, which="LA", tol=tol, maxiter=maxiter, v0=v0)
        v, info["eigenvalue"], info["converged"] = V[:, 0], float(w[0]), True
    elif method == "eigsh":
        op = affinity_operator(problem)
        v0 = np.full(N, 1.0 / np.sqrt(N))
        try:
            w, V = eigsh(op, k=1, which="LA", tol=tol, maxiter=maxiter, v0=v0)
            v, info["eigenvalue"], info["converged"] = V[:, 0], float(w[0]), True
        except ArpackNoConvergence as exc:  # keep ARPACK's best Ritz vector
            if exc.eigenvectors.shape[1] == 0:
                v, info["converged"] = v0, False
            else:
                v, info["converged"] = exc.eigenvectors[:, 0], False
    elif method == "power":
        op = affinity_operator(problem)
        # K >= 0 elementwise and its constant shift c_max·J dominates, so the Perron root is
        # well separated and the positive start converges in few iterations.
        v = np.full(N, 1.0 / np.sqrt(N))
        converged = False
        it = 0
        for it in range(1, maxiter + 1):  # noqa: B007 - reported below
            if deadline is not None and time.perf_counter() >= deadline:
                break
            w = op.matvec(v)
            norm = float(np.linalg.norm(w))
            if norm == 0.0:
                break
            w /= norm
            change = float(np.linalg.norm(w - v))
            v = w
            if change <= tol:
                converged = True
                break
        info.update(iterations=it, converged=converged)
    else:
        raise ValueError(f"spectral method must be one of {METHODS}, got {method!r}")
    if v.sum() < 0:
        v = -v
    return v.reshape(n_x, n_y), info


def solve_spectral(problem: QAPProblem, *, time_limit=None, seed=None, method: str = "auto",
                   tol: float = 1e-10, maxiter: int = 1000, max_memory: int = DENSE_MEMORY,
                   local_search: bool = True) -> SolverOutput:
    """Spectral matching: leading eigenvector of the affinity, rounded, then local search.

    Parameters
    ----------
    method, tol, maxiter, max_memory
        See :func:`leading_eigenvector`.
    local_search : bool
        Refine the rounded assignment with :func:`~qapcorr.solvers.local_search.local_search`.

    Returns
    -------
    SolverOutput
        ``feasible`` (no bound is proven) or ``time_limit``.
    """
    if method not in METHODS:
        raise ValueError(f"spectral method must be one of {METHODS}, got {method!r}")
    if isinstance(maxiter, bool) or not isinstance(maxiter, int | np.integer) or maxiter < 1:
        raise ValueError(f"maxiter must be an integer >= 1, got {maxiter!r}")
    if isinstance(tol, bool) or not isinstance(tol, int | float) or not tol >= 0:
        raise ValueError(f"tol must be a number >= 0, got {tol!r}")
    if not isinstance(local_search, bool):
        raise TypeError(f"local_search must be True or False, got {local_search!r}")
    deadline = None if time_limit is None else time.perf_counter() + float(time_limit)
    V, info = leading_eigenvector(problem, method=method, tol=float(tol), maxiter=int(maxiter),
                                  max_memory=int(max_memory), deadline=deadline)
    a = problem.constraints.round(V)
    timed_out = deadline is not None and time.perf_counter() >= deadline
    if local_search and not timed_out:
        ls = local_search_info(problem, a, deadline=deadline)
        a, timed_out = ls.assignment, ls.timed_out
        info["local_search_moves"] = ls.moves
    return SolverOutput(a, None, "time_limit" if timed_out else "feasible", None, info)
