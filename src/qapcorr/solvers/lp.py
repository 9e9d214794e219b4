"""``lp``: the LP relaxation of the RLT-1 model of ``milp``, rounded, then local search.

The model is :func:`~qapcorr.solvers._rlt.build_rlt` with x relaxed to [0, 1]; its optimal
value is a proven lower bound on the IQP optimum (the RLT rows are valid for every binary
solution, so the LP's feasible set contains every assignment's lifted point) and is reported as
``bound``. The x part of the LP solution is rounded with ``constraints.round`` and refined by
local search. When the LP is tight (integral x, often the case with good descriptors), the
rounding is the optimum and :func:`qapcorr.solve` reports ``optimal``.
"""

from __future__ import annotations

import time

import numpy as np

from ..core.problem import QAPProblem
from ..core.result import GAP_TOL, SolverOutput
from ._backends import run_highs
from ._rlt import build_rlt
from .local_search import local_search_info
from .starts import cheap_start

__all__ = ["solve_lp"]

#: HiGHS LP algorithms (its ``solver`` option).
ALGORITHMS = ("auto", "simplex", "ipm", "choose")


def solve_lp(problem: QAPProblem, *, time_limit=None, seed=None, algorithm: str = "auto",
             local_search: bool = True, threads: int | None = None, verbose: bool = False,
             backend_options: dict | None = None) -> SolverOutput:
    """Solve the RLT-1 LP relaxation with HiGHS; bound = its value, assignment = rounded x.

    Parameters
    ----------
    algorithm : {"auto", "simplex", "ipm", "choose"}
        HiGHS's LP algorithm (``choose``: HiGHS decides). ``auto`` takes interior point (then
        HiGHS's crossover to a basic solution) when the model has the Adams--Johnson column
        rows (bijective, injective) and dual simplex for many-to-one. Measured here: the
        bijective/injective RLT LPs are highly degenerate and simplex stalls (QAPLIB chr12a
        14.8 s simplex vs 2.0 s ipm, rou12 > 5 min vs 2.3 s, random KB injective 9x12 19.8 s vs
        0.9 s), while on the many-to-one local polytope IPX's normal equations are expensive
        (shape-like 20x40: 2.3 s simplex vs 62 s ipm).
    local_search : bool
        Refine the rounded x with :func:`~qapcorr.solvers.local_search.local_search`.
    threads : int, optional
        HiGHS threads.
    verbose : bool
        Show HiGHS's log.
    backend_options : dict, optional
        Raw HiGHS options (override ``algorithm``).

    Returns
    -------
    SolverOutput
        ``bound`` is the LP optimum when HiGHS proves it (None otherwise); status ``feasible``
        (``optimal`` is granted by :func:`qapcorr.solve` when the rounding meets the bound) or
        ``time_limit``.
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"lp algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
    if not isinstance(local_search, bool):
        raise TypeError(f"local_search must be True or False, got {local_search!r}")
    if backend_options is not None and not isinstance(backend_options, dict):
        raise TypeError(f"backend_options must be a dict, got {type(backend_options).__name__}")
    start = time.perf_counter()
    deadline = None if time_limit is None else start + float(time_limit)
    model = build_rlt(problem)
    remaining = None if deadline is None else max(1e-3, deadline - time.perf_counter())
    if algorithm == "auto":
        algorithm = "simplex" if problem.constraints.column_rule is None else "ipm"
    opts = {"solver": algorithm, **(backend_options or {})}
    out = run_highs(model, integral=False, time_limit=remaining, gap=GAP_TOL, seed=seed,
                    verbose=verbose, threads=threads, options=opts)
    n_x, n_y = problem.shape
    extra = {"columns": model.num_col, "rows": model.num_row, "raw_status": out.raw_status,
             "algorithm": algorithm, "lp_seconds": time.perf_counter() - start}
    if out.status == "optimal" and out.z is not None:
        X = np.clip(out.z[: n_x * n_y].reshape(n_x, n_y), 0.0, 1.0)
        extra["lp_integral"] = bool(np.all(np.minimum(X, 1.0 - X) <= 1e-6))
        a = problem.constraints.round(X)
        bound, status = out.bound, "feasible"
    else:
        # No LP optimum within the limit: no bound, and the cheap deterministic start instead
        # of an unfinished LP point.
        a, bound = cheap_start(problem), None
        status = "time_limit" if out.status == "time_limit" else "feasible"
        extra["fallback_start"] = True
    if local_search and (deadline is None or time.perf_counter() < deadline):
        ls = local_search_info(problem, a, deadline=deadline)
        a = ls.assignment
        extra["local_search_moves"] = ls.moves
        if ls.timed_out:
            status = "time_limit"
    return SolverOutput(a, bound, status, None, extra)
