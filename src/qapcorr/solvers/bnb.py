"""``bnb``: a dedicated branch-and-bound for Koopmans--Beckmann problems with Gilmore--Lawler
bounds (bijective), for QAPLIB-like instances whose RLT-1 LP is too big or too weak.

Objective: ``Σ_i b[i, a_i] + λ Σ_{i,m} A[i,m] B[a_i, a_m]`` over permutations a.

At a node, the points F are fixed (``i -> p_i``) and the points I are free over the free labels
J. For a free point i on free label j everything involving F is exact,

    L[i, j] = b[i,j] + λ A[i,i] B[j,j] + λ Σ_{m∈F} (A[i,m] B[j,p_m] + A[m,i] B[p_m,j]),

and the free-free pairs of row i, ``Σ_{m∈I, m≠i} A[i,m] B[j,a_m]``, are at least the minimal
scalar product of the row ``A[i, I∖i]`` with the row ``B[j, J∖j]`` (rearrangement inequality:
one sorted ascending, the other descending). Every ordered free pair belongs to exactly one
row, so ``const(F) + min_perm Σ_i (L + λ·G)[i, a_i]`` -- one linear assignment problem -- is a
lower bound on every completion (Gilmore 1962, Lawler 1963).

Search is depth-first, branching on the free point with the largest flow, children in order of
their bound; the incumbent comes from ``frank-wolfe`` (+ local search), so most subtrees are cut
at once.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..core.pairwise import KoopmansBeckmann
from ..core.problem import QAPProblem
from ..core.result import GAP_TOL, SolverOutput


def _gl_matrix(A, B, b, lam, fixed_i, fixed_j, free_i, free_j):
    """``(const, M)``: the node's constant and the GL cost matrix over free points x labels."""
    const = 0.0
    if fixed_i.size:
        const = float(b[fixed_i, fixed_j].sum()
                      + lam * (A[np.ix_(fixed_i, fixed_i)] * B[np.ix_(fixed_j, fixed_j)]).sum())
    M = b[np.ix_(free_i, free_j)] + lam * np.outer(A[free_i, free_i], B[free_j, free_j])
    if fixed_i.size:
        M += lam * (A[np.ix_(free_i, fixed_i)] @ B[np.ix_(free_j, fixed_j)].T
                    + A[np.ix_(fixed_i, free_i)].T @ B[np.ix_(fixed_j, free_j)])
    k = free_i.size
    if k > 1:
        off = ~np.eye(k, dtype=bool)
        Ar = np.sort(A[np.ix_(free_i, free_i)][off].reshape(k, k - 1), axis=1)
        Br = -np.sort(-B[np.ix_(free_j, free_j)][off].reshape(k, k - 1), axis=1)
        M += lam * (Ar @ Br.T)
    return const, M


def solve_bnb(problem: QAPProblem, *, time_limit=None, seed=None, incumbent=None,
              incumbent_solver: str = "frank-wolfe", incumbent_options: dict | None = None,
              node_limit: int | None = None) -> SolverOutput:
    """Depth-first branch-and-bound with Gilmore--Lawler bounds.

    Parameters
    ----------
    incumbent : array_like, optional
        A starting feasible permutation (else ``incumbent_solver`` computes one).
    incumbent_solver : str
        Registered heuristic for the starting incumbent.
    incumbent_options : dict, optional
        Its options (default: 10 random restarts for ``frank-wolfe``).
    node_limit : int, optional
        Stop after this many nodes (status ``node_limit``).
    """
    if not isinstance(problem.pairwise, KoopmansBeckmann):
        raise ValueError("bnb needs the Koopmans-Beckmann form (A, B)")
    start = time.perf_counter()
    A, B, b, lam = problem.pairwise.A, problem.pairwise.B, problem.b, problem.lam
    n = problem.n_x
    if incumbent is None:
        from .base import find_incumbent

        opts = incumbent_options if incumbent_options is not None else (
            {"restarts": 10} if incumbent_solver == "frank-wolfe" else {})
        budget = None if time_limit is None else 0.2 * time_limit
        best = find_incumbent(problem, solver=incumbent_solver, seed=seed, time_limit=budget,
                              options=opts)
    else:
        best = problem.check_assignment(incumbent)
    upper = problem.objective(best)
    tol = GAP_TOL * max(1.0, abs(upper))
    order = np.argsort(-(np.abs(A).sum(axis=0) + np.abs(A).sum(axis=1)), kind="stable")
    nodes = 0
    root_bound = None
    status = "optimal"
    # stack of (bound, depth, assignment of order[:depth])
    stack: list[tuple[float, np.ndarray]] = [(-np.inf, np.zeros(0, dtype=np.int64))]
    open_bounds: list[float] = []
    while stack:
        parent_bound, labels = stack.pop()
        if parent_bound >= upper - tol:
            continue
        if time_limit is not None and time.perf_counter() - start > time_limit:
            status = "time_limit"
            open_bounds = [parent_bound] + [s[0] for s in stack]
            break
        if node_limit is not None and nodes >= node_limit:
            status = "node_limit"
            open_bounds = [parent_bound] + [s[0] for s in stack]
            break
        nodes += 1
        depth = labels.size
        fixed_i = order[:depth]
        free_i = order[depth:]
        used = np.zeros(n, bool)
        used[labels] = True
        free_j = np.flatnonzero(~used)
        const, M = _gl_matrix(A, B, b, lam, fixed_i, labels, free_i, free_j)
        r, c = linear_sum_assignment(M)
        bound = const + float(M[r, c].sum())
        if root_bound is None:
            root_bound = bound
        if bound >= upper - tol:
            continue
        if free_i.size <= 1 or depth == n:
            a = np.empty(n, dtype=np.int64)
            a[fixed_i] = labels
            if free_i.size:
                a[free_i] = free_j[c[np.argsort(r)]]
            v = problem.objective(a)
            if v < upper:
                best, upper = a, v
                tol = GAP_TOL * max(1.0, abs(upper))
            continue
        # Branch on the next point in `order` (row 0 of M): child bound >= this bound, and the
        # LAP row gives a cheap order -- the cheapest labels first (pushed last).
        row = M[0]
        for jj in np.argsort(-row, kind="stable"):
            stack.append((bound, np.append(labels, free_j[jj])))
    bound = upper if status == "optimal" else min([upper, *open_bounds]) if open_bounds else None
    if bound is not None and not np.isfinite(bound):
        bound = root_bound
    extra = {"root_bound": root_bound, "order": order.tolist()}
    return SolverOutput(best, bound, status, nodes, extra)
