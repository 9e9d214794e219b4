"""``milp``: the exact RLT-1 / Adams--Johnson linearisation solved as a MILP.

With good descriptors the LP relaxation of this model is tight (the root LP already gives the
integral optimum), so the cost is the size of the LP, not the search; see
:mod:`qapcorr.solvers._rlt` for the model.

With ``prune=True`` an incumbent (Frank--Wolfe + local search by default) and the
Gilmore--Lawler-type label bounds of :mod:`qapcorr.solvers.pruning` first remove every label
that no optimal assignment can use; the MILP then runs on the surviving labels only, warm-started
from the incumbent. The proof is unchanged: the optimum of the reduced model is the optimum of
the full one, and the bound reported is ``min(reduced bound, smallest bound of a dropped label)``.
"""

from __future__ import annotations

import time

import numpy as np

from ..core.problem import QAPProblem
from ..core.result import GAP_TOL, SolverOutput
from ._backends import run_highs, run_scip_linear
from ._rlt import build_rlt
from .base import find_incumbent, time_left
from .dual_bounds import MinSumDiffusion
from .pruning import diffusion_prune, label_lower_bounds, pair_tensor, prune_labels

BACKENDS = ("highs", "scip")

#: Largest reduced model (columns) built after pruning; beyond it the run stops with the
#: incumbent and the label bound instead of a model the time limit cannot cover.
MAX_COLUMNS = 3_000_000


def rlt_columns(problem: QAPProblem, allowed: np.ndarray) -> int:
    """Columns of the RLT model restricted to ``allowed`` (without building it)."""
    k = allowed.sum(axis=1).astype(np.int64)
    pairs = (int(k.sum()) ** 2 - int((k * k).sum())) // 2
    if problem.constraints.column_rule is not None:
        shared = allowed.sum(axis=0).astype(np.int64)  # pairs of points on one label
        pairs -= int(((shared * shared - shared) // 2).sum())
    return problem.n_x * problem.n_y + pairs


def _run_model(problem, allowed, a0, time_limit, *, backend, gap, seed, verbose, threads,
               backend_options):
    """Build the (restricted) RLT model, solve it, return (assignment, MIPOutcome, model)."""
    model = build_rlt(problem, allowed)
    if backend == "highs":
        z0 = None if a0 is None else model.vector(a0, problem.n_y)
        out = run_highs(model, integral=True, time_limit=time_limit, gap=gap, seed=seed,
                        verbose=verbose, options=backend_options, threads=threads, start=z0)
    else:
        out = run_scip_linear(model, integral=True, time_limit=time_limit, gap=gap, seed=seed,
                              verbose=verbose, options=backend_options)
    a = None if out.z is None else model.assignment(out.z, problem.n_x, problem.n_y)
    if a0 is not None and (a is None or problem.objective(a0) < problem.objective(a)):
        a = a0  # the backend stopped before matching the warm start
    return a, out, model


def solve_milp(problem: QAPProblem, *, time_limit=None, seed=None, backend: str = "highs",
               gap: float = GAP_TOL, verbose: bool = False, threads: int | None = None,
               backend_options: dict | None = None, allowed=None, prune: bool = False,
               restrict_k: int = 3, incumbent=None, incumbent_solver: str = "frank-wolfe",
               incumbent_options: dict | None = None, max_columns: int = MAX_COLUMNS,
               bounds: str = "diffusion", max_sweeps: int = 500,
               prune_rounds: int = 3) -> SolverOutput:
    """Solve the RLT-1 MILP of ``problem``.

    Parameters
    ----------
    backend : {"highs", "scip"}
        HiGHS through highspy (default) or SCIP through pyscipopt.
    gap : float
        Relative gap at which the backend may stop (closed gaps only count as optimal).
    verbose : bool
        Show the backend's log.
    threads : int, optional
        HiGHS threads.
    backend_options : dict, optional
        Raw backend options (HiGHS option names or SCIP parameter paths).
    allowed : ndarray of bool, shape (n_x, n_y), optional
        Restrict the model to these labels. The result is then optimal for the restricted
        problem only, and no bound for the full problem is claimed.
    prune : bool
        Remove labels proven out by an incumbent and the label bounds (keeps exactness).
    restrict_k : int
        With ``prune``: first solve the MILP on the ``restrict_k`` labels of lowest bound per
        point (plus the incumbent's) for a better incumbent; if pruning then keeps nothing
        outside that set, the restricted optimum is already proven. 0 skips the step.
    incumbent : array_like, optional
        A feasible assignment to prune against and warm-start from (else one is computed).
    incumbent_solver : str
        Registered heuristic that computes the incumbent when none is given.
    incumbent_options : dict, optional
        Options for that heuristic.
    max_columns : int
        With ``prune``: the largest reduced model to build (see :data:`MAX_COLUMNS`).
    bounds : {"diffusion", "gl"}
        With ``prune``: label bounds from min-sum diffusion on the RLT-1 dual
        (:mod:`.dual_bounds`, default) or Gilmore--Lawler (:mod:`.pruning`).
    max_sweeps : int
        Diffusion sweeps per bound computation.
    prune_rounds : int
        Rounds of "restrict to survivors, tighten, prune again" with diffusion bounds.
    """
    if backend not in BACKENDS:
        raise ValueError(f"milp backend must be one of {BACKENDS}, got {backend!r}")
    if prune and allowed is not None:
        raise ValueError("give either allowed= or prune=True, not both")
    start = time.perf_counter()
    run = {"backend": backend, "gap": gap, "seed": seed, "verbose": verbose, "threads": threads,
           "backend_options": backend_options}
    extra: dict = {"backend": backend}
    a0 = None
    if prune or incumbent is not None:
        if incumbent is not None:
            a0 = problem.check_assignment(incumbent)
        else:
            budget = None if time_limit is None else 0.1 * time_limit
            a0 = find_incumbent(problem, solver=incumbent_solver, seed=seed, time_limit=budget,
                                options=incumbent_options)
        extra["incumbent_objective"] = problem.objective(a0)
        extra["incumbent_s"] = time.perf_counter() - start
    if not prune:
        a, out, model = _run_model(problem, allowed, a0, time_left(time_limit, start), **run)
        bound = None if allowed is not None else out.bound
        extra.update(columns=model.num_col, rows=model.num_row, raw_status=out.raw_status)
        status = "feasible" if out.status == "infeasible" and a is not None else out.status
        return SolverOutput(a, bound, status, out.nodes, extra)

    t = time.perf_counter()
    U = problem.objective(a0)
    tol = GAP_TOL * max(1.0, abs(U))
    if bounds == "diffusion":
        dual = MinSumDiffusion(problem)
        left = time_left(time_limit, start)
        dual.run(max_sweeps, time_limit=None if left is None else 0.3 * left, target=U - tol)
        LB0 = dual.label_bounds()
    elif bounds == "gl":
        S = pair_tensor(problem)
        LB0 = label_lower_bounds(problem, None, S)
    else:
        raise ValueError(f"bounds must be 'diffusion' or 'gl', got {bounds!r}")
    extra["bounds_s"] = time.perf_counter() - t
    cand, out_c = None, None
    if restrict_k > 0:
        k = min(restrict_k, problem.n_y)
        cand = np.zeros(problem.shape, bool)
        np.put_along_axis(cand, np.argsort(LB0, axis=1)[:, :k], True, axis=1)
        cand[np.arange(problem.n_x), a0] = True
        a_c, out_c, _ = _run_model(problem, cand, a0, time_left(time_limit, start), **run)
        if a_c is not None and problem.objective(a_c) < U:
            a0, U = a_c, problem.objective(a_c)
        extra.update(restricted_status=out_c.status, restricted_labels=int(cand.sum()),
                     restricted_objective=U)
    t = time.perf_counter()
    if bounds == "diffusion":
        allowed, info = diffusion_prune(dual, LB0, U, a0, tol, prune_rounds, max_sweeps,
                                        time_limit, start)
        extra["dual_bound"] = info["bound"]
    else:
        allowed, info = prune_labels(problem, U, a0, S=S)
    extra.update(prune_s=time.perf_counter() - t, labels_kept=info["kept_total"],
                 labels_total=problem.n_x * problem.n_y, prune_rounds=info["rounds"])
    if info["bound"] >= U - tol:
        extra.update(columns=0, proof="dual bound meets the incumbent")
        return SolverOutput(a0, min(info["bound"], U), "optimal", 0, extra)
    if cand is not None and out_c.status == "optimal" and not (allowed & ~cand).any():
        # Every optimum lies inside cand, whose optimum is proven: done.
        extra.update(columns=0, proof="restricted optimum, all other labels pruned")
        bound = min(out_c.bound if out_c.bound is not None else -np.inf,
                    info["min_pruned_bound"])
        return SolverOutput(a0, bound, "optimal", out_c.nodes, extra)
    cols = rlt_columns(problem, allowed)
    if cols > max_columns:
        extra.update(columns=cols, proof=f"reduced model too large ({cols} > max_columns)")
        return SolverOutput(a0, info["bound"], "feasible", None, extra)
    a, out, model = _run_model(problem, allowed, a0, time_left(time_limit, start), **run)
    # The reduced model's bound covers the kept labels, the pruned ones are above
    # min_pruned_bound; the dual bound covers everything, and stays when the MILP stops early.
    milp_bound = -np.inf if out.bound is None else min(out.bound, info["min_pruned_bound"])
    bound = max(info["bound"], milp_bound)
    extra.update(columns=model.num_col, rows=model.num_row, raw_status=out.raw_status)
    status = "feasible" if out.status == "infeasible" and a is not None else out.status
    return SolverOutput(a, bound, status, out.nodes, extra)

