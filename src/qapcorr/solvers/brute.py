"""Exhaustive enumeration: the oracle the conformance suite checks every solver against."""

from __future__ import annotations

import time

import numpy as np

from ..core.problem import QAPProblem
from ..core.result import SolverOutput

#: Refuse instances with more feasible assignments than this.
MAX_ASSIGNMENTS = 5_000_000
_CHUNK = 20_000


def solve_brute(problem: QAPProblem, *, time_limit=None, seed=None,
                max_assignments: int = MAX_ASSIGNMENTS) -> SolverOutput:
    """Enumerate every feasible assignment and keep the best.

    Parameters
    ----------
    max_assignments : int
        Refuse (``ValueError``) instances with more feasible assignments than this.

    Notes
    -----
    Assignments are scored in chunks, vectorised over the chunk: ``Dis_q`` of assignment ``a`` is
    ``sum_{i,m} C[i, a_i, m, a_m]``, gathered from per-pair blocks computed once. The bound of a
    complete enumeration is its optimum; an enumeration cut short by ``time_limit`` proves
    nothing and reports no bound.
    """
    n_x, n_y = problem.shape
    cons = problem.constraints
    total = cons.count(n_x, n_y)
    if total > max_assignments:
        raise ValueError(
            f"brute force would enumerate {total} assignments (> max_assignments="
            f"{max_assignments}); use an exact solver such as 'milp'"
        )
    ii, mm = np.meshgrid(np.arange(n_x), np.arange(n_x), indexing="ij")
    blocks = problem.pairwise.pair_blocks(ii.ravel(), mm.ravel())  # (n_x*n_x, n_y, n_y)
    pair_idx = np.arange(n_x * n_x)
    start = time.perf_counter()
    best_val, best = np.inf, None
    it = cons.enumerate(n_x, n_y)
    done = 0
    while True:
        # islice-like: take the next _CHUNK assignments, flattened
        flat = (v for _, a in zip(range(_CHUNK), it, strict=False) for v in a)
        chunk = np.fromiter(flat, dtype=np.int64)
        if chunk.size == 0:
            break
        A = chunk.reshape(-1, n_x)  # (k, n_x)
        lin = problem.b[np.arange(n_x)[None, :], A].sum(axis=1)
        ja = A[:, ii.ravel()]  # (k, n_x*n_x): a_i for each pair
        na = A[:, mm.ravel()]
        quad = blocks[pair_idx[None, :], ja, na].sum(axis=1)
        vals = lin + problem.lam * quad
        k = int(np.argmin(vals))
        if vals[k] < best_val:
            best_val, best = float(vals[k]), A[k].copy()
        done += A.shape[0]
        if time_limit is not None and time.perf_counter() - start > time_limit and done < total:
            return SolverOutput(best, None, "time_limit", None, {"enumerated": done})
    if best is None:
        return SolverOutput(None, None, "infeasible")
    return SolverOutput(best, best_val, "optimal", None, {"enumerated": done})
