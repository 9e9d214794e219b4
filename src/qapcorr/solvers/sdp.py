"""``sdp``: the Shor SDP relaxation of the IQP (a certified bound), rounded, then local search.

The SDP is the one whose dual gives the ``cvxpy`` solver its QCR / MIQCR perturbation
(:mod:`qapcorr.solvers._qcr`): the lifted matrix ``[[1, xᵀ], [x, X]] ⪰ 0`` with
``diag(X) = x``, the assignment rows, and (``relaxation="miqcr-gangster"``, the default) the
products the constraints force to zero set to zero. Its bound is evaluated from the dual
solution by a certified eigenvalue computation, never taken from the solver's reported value,
so a tolerance cannot push it above the optimum. The first column of the SDP matrix (``x``) is
rounded to the nearest feasible assignment and refined by local search; when the SDP is tight
the rounding meets the bound and :func:`qapcorr.solve` reports ``optimal``.

With ``prune=True`` (the default) the SDP is that of the labels kept by a proven pruning
(:func:`qapcorr.solvers.pruning.prove_labels`): an incumbent of value ``U`` and label bounds
show that every assignment using a dropped label costs more than ``U``. The pruned SDP's
certified bound holds for every assignment using only kept labels, so ``min(U, bound)`` -- the
bound reported -- holds for every feasible assignment (the incumbent is the better of the
rounding and the pruning's). The SDP matrix's order drops from ``n_x·n_y + 1`` to
``kept + 1``.
"""

from __future__ import annotations

import time

from ..core.problem import DEFAULT_MAX_MEMORY, QAPProblem
from ..core.result import SolverOutput
from ._qcr import MODES, round_sdp, scatter, solve_sdp_dual
from .pruning import pruning_for
from .starts import cheap_start

__all__ = ["solve_sdp"]


def solve_sdp(problem: QAPProblem, *, time_limit=None, seed=None,
              relaxation: str = "miqcr-gangster", sdp_solver: str = "auto",
              local_search: bool = True, prune: bool = True, sdp_options: dict | None = None,
              verbose: bool = False, max_memory=DEFAULT_MAX_MEMORY) -> SolverOutput:
    """Solve the SDP relaxation; bound = its certified value, assignment = rounded ``x``.

    Parameters
    ----------
    relaxation : {"miqcr-gangster", "miqcr", "qcr"}
        Which constraints the SDP has (the matching ``cvxpy`` convexifications): ``qcr`` only
        ``diag(X) = x`` and the rows, ``miqcr`` also the row products, ``miqcr-gangster`` the
        forced zeros instead (which imply the row products).
    sdp_solver : {"auto", "CLARABEL", "SCS"}
        ``auto``: Clarabel up to an SDP matrix of order 100, SCS above.
    local_search : bool
        Refine the rounded ``x`` by local search.
    prune : bool
        Solve the SDP of the labels a proven pruning keeps (an incumbent and the min-sum
        diffusion label bounds, :func:`~qapcorr.solvers.pruning.prove_labels`): every other
        assignment costs more than the incumbent's ``U``, so ``min(U, pruned SDP bound)`` bounds
        every feasible assignment. ``False``: the SDP of every label.
    sdp_options : dict, optional
        Passed to the SDP solver through cvxpy.
    verbose : bool
        Show the SDP solver's log.
    max_memory : int
        Budget in bytes for the dense Q.

    Returns
    -------
    SolverOutput
        ``bound`` the certified SDP bound (None when the solver gave no point); ``extra`` holds
        the solver's own value, the SDP time, status and order, the perturbation and, with
        ``prune``, the labels kept and the pruning time.

    Examples
    --------
    >>> import qapcorr
    >>> from qapcorr.core.synthetic import shape_like_instance
    >>> p, _ = shape_like_instance(3, 4, seed=0)
    >>> r = qapcorr.solve(p, "sdp")
    >>> bool(r.bound <= r.objective), r.extra["sdp_order"] == r.extra["labels_kept"] + 1
    (True, True)
    """
    if relaxation not in MODES:
        raise ValueError(f"relaxation must be one of {MODES}, got {relaxation!r}")
    for name, flag in (("local_search", local_search), ("prune", prune)):
        if not isinstance(flag, bool):
            raise TypeError(f"{name} must be True or False, got {flag!r}")
    problem.check_dense_q(max_memory)  # refuse before the pruning allocates its pair costs
    start = time.perf_counter()
    deadline = None if time_limit is None else start + float(time_limit)
    pr = pruning_for(problem, prune, seed=seed, time_limit=time_limit)
    keep = None if pr is None else pr.keep
    sdp_limit = None if deadline is None else max(0.1, deadline - time.perf_counter())
    pert, x = solve_sdp_dual(problem, relaxation, sdp_solver=sdp_solver, time_limit=sdp_limit,
                             options=sdp_options, verbose=verbose, max_memory=max_memory,
                             primal=True, keep=keep)
    extra = {"relaxation": relaxation, "prune": prune, **({} if pr is None else pr.extra())}
    if pert is None:
        a = cheap_start(problem) if pr is None else pr.incumbent
        return SolverOutput(a, None, "time_limit" if time_limit else "feasible", None,
                            {**extra, "sdp_failed": True})
    bound = pert.bound if pr is None else pr.cap(pert.bound)
    extra.update(sdp_value=pert.sdp_value, sdp_bound=bound, sdp_seconds=pert.sdp_seconds,
                 sdp_solver=pert.sdp_solver, sdp_status=pert.sdp_status, min_eig=pert.min_eig,
                 sdp_order=(problem.n_x * problem.n_y if keep is None else len(keep)) + 1,
                 perturbation=pert.to_dict())
    status = "time_limit" if pert.sdp_status in ("user_limit", "optimal_inaccurate") and \
        time_limit is not None and time.perf_counter() >= deadline else "feasible"
    if x is None:
        a = cheap_start(problem)
    elif local_search:
        a, extra["local_search_moves"], timed_out = round_sdp(problem, x, deadline=deadline,
                                                              keep=keep)
        status = "time_limit" if timed_out else status
    else:
        a = problem.constraints.round(scatter(problem, x, keep).reshape(problem.shape).clip(0, 1))
    if pr is not None and problem.objective(pr.incumbent) < problem.objective(a):
        a = pr.incumbent  # the pruning's incumbent is a feasible point too
    return SolverOutput(a, bound, status, None, extra)
