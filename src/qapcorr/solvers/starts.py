"""Starting points shared by the heuristics: interior points of the polytope and assignments.

Frank--Wolfe, local search, the LP rounding and the exact solvers' incumbents all start from
these; keeping them here (rather than in ``frank_wolfe``) lets ``local_search`` use them without
importing the solver that imports it.
"""

from __future__ import annotations

import numpy as np

from ..core.problem import QAPProblem

__all__ = ["sinkhorn", "random_start", "linear_start", "cheap_start", "random_assignment"]


def sinkhorn(K: np.ndarray, row: np.ndarray, col: np.ndarray, *, tol: float = 1e-12,
             maxiter: int = 10_000) -> np.ndarray:
    """Scale a positive matrix to row sums ``row`` and column sums ``col`` (Sinkhorn--Knopp).

    Iterates on the scaling vectors (``P = diag(u) K diag(v)``: two matrix-vector products per
    iteration, no temporary matrices) and ends with the row scaling, so the row sums are exact
    and the column sums within ``tol``.
    """
    K = np.asarray(K, dtype=float)
    Kt = np.ascontiguousarray(K.T)
    u = np.ones(K.shape[0])
    for it in range(maxiter):
        v = col / (Kt @ u)
        u = row / (K @ v)
        # checking costs a third of an iteration: every 8th is enough
        if it % 8 == 7 and np.abs(v * (Kt @ u) - col).max() <= tol:
            break
    return u[:, None] * K * v[None, :]


def random_start(problem: QAPProblem, rng: np.random.Generator, *,
                 max_spread: float = 4.0) -> np.ndarray:
    """A random interior point of the constraint set's polytope.

    A random positive matrix ``K = exp(τ Z)``, Z standard normal and the spread τ uniform in
    ``[0, max_spread]`` (τ near 0: close to the barycenter; large τ: close to a random
    vertex), brought into the polytope: bijective -- Sinkhorn scaling to a doubly-stochastic
    matrix; injective -- Sinkhorn scaling to column sums ``n_x / n_y``; many-to-one -- rows
    normalised to 1 (a row softmax). Mixing the spreads matters: starts that are all near the
    barycenter lead Frank--Wolfe to the same few local minima.
    """
    n_x, n_y = problem.shape
    K = np.exp(rng.uniform(0.0, max_spread) * rng.standard_normal((n_x, n_y)))
    rule = problem.constraints.column_rule
    if rule is None:
        return K / K.sum(axis=1, keepdims=True)
    col = np.full(n_y, 1.0 if rule == "eq" else n_x / n_y)
    return sinkhorn(K, np.ones(n_x), col, tol=1e-9)


def linear_start(problem: QAPProblem, temperature: float = 0.1) -> np.ndarray:
    """The entropic solution of the linear part: ``exp(-b / τ)`` brought into the polytope.

    ``τ = temperature * (max b - min b)``; the kernel is row-normalised (many-to-one) or
    Sinkhorn-scaled (bijective, injective), so this is the entropy-regularised minimiser of
    ``<b, P>`` over the polytope. It puts the mass where the descriptors agree; with a constant
    ``b`` (QAPLIB) it is exactly the barycenter, FAQ's start.

    Why it matters: from the barycenter the first Frank--Wolfe step follows the linearised
    *quadratic* term alone, which on many-to-one metric problems sends most points to the few
    "central" labels, a stationary point far from the descriptor-consistent optimum.
    """
    n_x, n_y = problem.shape
    spread = float(np.ptp(problem.b))
    cons = problem.constraints
    if spread == 0.0:
        return cons.barycenter(n_x, n_y)
    K = np.exp(-(problem.b - problem.b.min()) / (temperature * spread))
    if cons.column_rule is None:
        return K / K.sum(axis=1, keepdims=True)
    col = np.full(n_y, 1.0 if cons.column_rule == "eq" else n_x / n_y)
    return sinkhorn(K, np.ones(n_x), col, tol=1e-9)


def cheap_start(problem: QAPProblem) -> np.ndarray:
    """The vertex of the linearisation at the linear start: ``lmo(∇f(P_lin))``, as assignment.

    ``P_lin`` is :func:`linear_start` (the entropic minimiser of
    the linear part; the barycenter when b is constant). One gradient and one linear
    assignment: a deterministic start that sees both the descriptors and the pairwise costs.
    """
    cons = problem.constraints
    G = problem.gradient(linear_start(problem))
    return cons.round(cons.lmo(G))


def random_assignment(problem: QAPProblem, rng: np.random.Generator) -> np.ndarray:
    """A uniformly random feasible assignment."""
    n_x, n_y = problem.shape
    if problem.constraints.column_rule is None:
        return rng.integers(0, n_y, n_x).astype(np.int64)
    return rng.permutation(n_y)[:n_x].astype(np.int64)
