"""``cvxpy``: the IQP made convex by a diagonal shift, solved by a mixed-integer solver via cvxpy.

cvxpy rejects an indefinite ``quad_form``. On binaries ``x² = x``, so
``xᵀQx = xᵀ(Q + μI)x - μ·Σx`` for any μ, and ``μ ≥ -λ_min(Q_sym)`` makes the form convex
without changing any feasible value. The shift μ is reported in ``extra["shift"]``.

cvxpy reports SCIP's time / gap / node limits as ``OPTIMAL_INACCURATE``; the raw status, bound
and node count are read from ``problem.solver_stats.extra_stats`` (SCIP's model) instead, and
:func:`qapcorr.solve` grants ``optimal`` only on a closed gap.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from ..core.problem import DEFAULT_MAX_MEMORY, QAPProblem
from ..core.result import GAP_TOL, SolverOutput
from ._backends import SCIP_STATUS


def convexified_q(problem: QAPProblem, max_memory=DEFAULT_MAX_MEMORY):
    """``(Q_sym, μ)``: the symmetrised dense Q and the smallest shift making it PSD.

    The entries ``i == m, j != n`` (zero on every feasible assignment) are removed first: they
    only make Q more indefinite.
    """
    n_x, n_y = problem.shape
    Q = problem.dense_q(max_memory)
    Q = 0.5 * (Q + Q.T)
    blocks = Q.reshape(n_x, n_y, n_x, n_y)
    for i in range(n_x):
        d = np.diag(blocks[i, :, i, :]).copy()
        blocks[i, :, i, :] = np.diag(d)
    lam_min = float(np.linalg.eigvalsh(Q)[0]) if Q.size else 0.0
    scale = max(1.0, float(np.abs(Q).max(initial=0.0)))
    mu = max(0.0, -lam_min) + 1e-7 * scale
    return Q, mu


def solve_cvxpy(problem: QAPProblem, *, time_limit=None, seed=None, mi_solver: str = "SCIP",
                gap: float = GAP_TOL, verbose: bool = False, max_memory=DEFAULT_MAX_MEMORY,
                solver_options: dict | None = None) -> SolverOutput:
    """Solve the convexified MIQP through cvxpy.

    Parameters
    ----------
    mi_solver : str
        Any installed cvxpy solver that takes mixed-integer conic/quadratic problems
        (default ``"SCIP"``; limits and bound are read back for SCIP).
    max_memory : int
        Budget in bytes for the dense Q (this path needs it).
    solver_options : dict, optional
        Passed to ``problem.solve``.
    """
    import cvxpy as cp

    if mi_solver not in cp.installed_solvers():
        raise ValueError(
            f"cvxpy solver {mi_solver!r} is not installed (installed: "
            f"{', '.join(cp.installed_solvers())})"
        )
    start = time.perf_counter()
    n_x, n_y = problem.shape
    N = n_x * n_y
    Q, mu = convexified_q(problem, max_memory)
    x = cp.Variable(N, boolean=True)
    lin = problem.constraints.linear_rows(n_x, n_y)
    cons = [lin.A_eq @ x == lin.b_eq]
    if lin.A_ub.shape[0]:
        cons.append(lin.A_ub @ x <= lin.b_ub)
    lam = problem.lam
    P = lam * (Q + mu * np.eye(N))
    obj = problem.b.ravel() @ x - lam * mu * cp.sum(x)
    if lam > 0:
        obj = obj + cp.quad_form(x, cp.psd_wrap(P))
    prob = cp.Problem(cp.Minimize(obj), cons)
    opts = dict(solver_options or {})
    backend = _scip_keeping_model() if mi_solver == "SCIP" else mi_solver
    if mi_solver == "SCIP":
        # The quadratic objective reaches SCIP as an epigraph constraint, whose feasibility
        # tolerance becomes objective error: at SCIP's default 1e-6 it left gaps of ~1e-5
        # behind a reported "optimal" (a 3 x 3 Lawler instance); 1e-8 closes them.
        params = {"limits/gap": float(gap), "numerics/feastol": 1e-8}
        if time_limit is not None:
            # The eigen-decomposition above counts against the limit; cvxpy's own compile
            # (inside solve) cannot be timed apart and is the remaining overhead.
            params["limits/time"] = max(0.01, time_limit - (time.perf_counter() - start))
        if seed is not None:
            params["randomization/randomseedshift"] = int(seed) % 2**31
        opts["scip_params"] = {**params, **opts.get("scip_params", {})}  # the caller's win
    try:
        with warnings.catch_warnings():
            # "Solution may be inaccurate" is cvxpy's reading of a hit limit; the real status
            # is read from SCIP below.
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            prob.solve(solver=backend, verbose=verbose, **opts)
    except cp.error.SolverError as exc:
        model = getattr(backend, "model", None)
        if model is not None and model.getStatus() == "userinterrupt":
            # Ctrl-C: SCIP stopped with an incumbent and a bound, which cvxpy drops
            return _interrupted(model, backend.variables, problem.shape, mu, mi_solver)
        # cvxpy reports "time limit, no solution yet" as a solver failure: that is a status.
        if time_limit is not None and time.perf_counter() - start >= 0.9 * time_limit:
            return SolverOutput(None, None, "time_limit", None,
                                {"shift": mu, "mi_solver": mi_solver, "cvxpy_error": str(exc)})
        raise RuntimeError(f"cvxpy/{mi_solver} failed: {exc}") from exc
    extra = {"shift": mu, "mi_solver": mi_solver, "cvxpy_status": prob.status}
    a = None
    if x.value is not None:
        a = np.argmax(np.asarray(x.value).reshape(n_x, n_y), axis=1)
    stats = prob.solver_stats.extra_stats if prob.solver_stats is not None else None
    if mi_solver == "SCIP" and isinstance(stats, dict) and "model" in stats:
        model = stats["model"]
        raw = model.getStatus()
        status = SCIP_STATUS.get(raw, "feasible")
        bound = model.getDualbound()
        bound = float(bound) if np.isfinite(bound) and abs(bound) < 1e19 else None
        extra["raw_status"] = raw
        return SolverOutput(a, bound, status, int(model.getNNodes()), extra)
    # Other backends: no bound we can trust; a solution is only "feasible".
    status = "infeasible" if prob.status in ("infeasible", "infeasible_inaccurate") else "feasible"
    return SolverOutput(a, None, status, None, extra)


def _scip_keeping_model():
    """cvxpy's SCIP interface, keeping the SCIP model of the last solve.

    cvxpy maps SCIP's ``userinterrupt`` (Ctrl-C) to a solver error and drops the model, and with
    it the incumbent and the bound; this subclass keeps them. Custom cvxpy solvers need a name
    of their own.
    """
    from cvxpy.reductions.solvers.conic_solvers.scip_conif import SCIP

    class KeepModelSCIP(SCIP):
        model = None
        variables = None

        def name(self):
            return "QAPCORR_SCIP"

        def _solve(self, model, variables, constraints, data, dims):
            self.model, self.variables = model, variables
            return super()._solve(model, variables, constraints, data, dims)

    return KeepModelSCIP()


def _interrupted(model, variables, shape, mu, mi_solver) -> SolverOutput:
    """The interrupted SCIP model's incumbent (cvxpy's ``x`` is its first columns) and bound."""
    n_x, n_y = shape
    a = None
    if model.getNSols() > 0:
        sol = model.getBestSol()
        z = np.array([sol[v] for v in variables[: n_x * n_y]])
        a = np.argmax(z.reshape(n_x, n_y), axis=1)
    bound = model.getDualbound()
    bound = float(bound) if np.isfinite(bound) and abs(bound) < 1e19 else None
    return SolverOutput(a, bound, "interrupted", int(model.getNNodes()),
                        {"shift": mu, "mi_solver": mi_solver, "raw_status": "userinterrupt"})
