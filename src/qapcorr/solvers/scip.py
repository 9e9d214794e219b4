"""``scip``: the IQP as a nonconvex MIQP in SCIP (the paper's approach; the baseline).

Binary ``x[i, j]``, the constraint set's rows, and the quadratic objective through pyscipopt's
epigraph recipe (``setObjective`` rejects quadratic expressions). SCIP linearises products of
binaries itself. Each unordered product is written once with the summed coefficient
``C[i,j,m,n] + C[m,n,i,j]``; the diagonal joins the linear part (``x² = x``) and the terms
``i == m, j != n`` are left out because they vanish on every feasible assignment.
"""

from __future__ import annotations

import time

import numpy as np

from ..core.problem import QAPProblem
from ..core.result import GAP_TOL, SolverOutput
from ._backends import scip_outcome, scip_params
from .base import time_left


def solve_scip(problem: QAPProblem, *, time_limit=None, seed=None, gap: float = GAP_TOL,
               verbose: bool = False, scip_options: dict | None = None) -> SolverOutput:
    """Solve the MIQP with SCIP.

    Parameters
    ----------
    gap : float
        SCIP's ``limits/gap``.
    verbose : bool
        Show SCIP's log.
    scip_options : dict, optional
        Raw SCIP parameters, e.g. ``{"limits/nodes": 1000}``.
    """
    from pyscipopt import Model, quicksum
    from pyscipopt.recipes.nonlinear import set_nonlinear_objective

    start = time.perf_counter()
    n_x, n_y = problem.shape
    m = Model()
    scip_params(m, time_limit=time_limit, gap=gap, seed=seed, verbose=verbose,
                options=scip_options)
    x = [[m.addVar(vtype="B", name=f"x_{i}_{j}") for j in range(n_y)] for i in range(n_x)]
    flat = [v for row in x for v in row]
    lin = problem.constraints.linear_rows(n_x, n_y)
    for M, rhs, eq in ((lin.A_eq, lin.b_eq, True), (lin.A_ub, lin.b_ub, False)):
        M = M.tocsr()
        for r in range(M.shape[0]):
            cols = M.indices[M.indptr[r]:M.indptr[r + 1]]
            expr = quicksum(flat[c] for c in cols)
            m.addCons(expr == rhs[r] if eq else expr <= rhs[r])

    lam = problem.lam
    diag = problem.pairwise.pair_blocks(np.arange(n_x), np.arange(n_x))
    c_lin = problem.b + lam * np.diagonal(diag, axis1=1, axis2=2)
    terms = [float(c_lin[i, j]) * x[i][j] for i in range(n_x) for j in range(n_y)
             if c_lin[i, j] != 0]
    if lam != 0:
        pi, pm = np.triu_indices(n_x, k=1)
        if pi.size:
            blk = problem.pairwise.pair_blocks(pi, pm)
            blk = blk + problem.pairwise.pair_blocks(pm, pi).transpose(0, 2, 1)
            if problem.constraints.column_rule is not None:
                blk[:, np.arange(n_y), np.arange(n_y)] = 0.0  # infeasible products
            p, j, n = np.nonzero(blk)
            coef = lam * blk[p, j, n]
            terms += [float(c) * x[i][jj] * x[mm][nn]
                      for c, i, jj, mm, nn in zip(coef, pi[p], j, pm[p], n, strict=True)]
    expr = quicksum(terms)
    if expr.degree() > 1:
        set_nonlinear_objective(m, expr, "minimize")
    else:
        m.setObjective(expr, "minimize")
    if time_limit is not None:
        # Building 300k product terms takes seconds: the limit covers the whole call.
        m.setParam("limits/time", time_left(time_limit, start))
    m.optimize()
    out = scip_outcome(m, flat)
    a = None if out.z is None else np.argmax(out.z.reshape(n_x, n_y), axis=1)
    return SolverOutput(a, out.bound, out.status, out.nodes, {"raw_status": out.raw_status})
