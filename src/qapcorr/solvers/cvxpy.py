"""``cvxpy``: the IQP made convex by a perturbation, solved by a mixed-integer solver via cvxpy.

cvxpy rejects an indefinite ``quad_form``. The objective is rewritten with terms that vanish on
every feasible assignment so that its quadratic part is PSD (``convexify``):

* ``"mineig"``: on binaries ``x² = x``, so ``xᵀQx = xᵀ(Q + μI)x - μ·Σx`` for any μ, and
  ``μ ≥ -λ_min(Q_sym)`` makes the form convex. Cheap, but the continuous relaxation is poor.
* ``"qcr"``, ``"miqcr"``, ``"miqcr-gangster"``: the perturbation maximising the continuous
  relaxation's bound, read from the dual of the Shor SDP relaxation
  (:mod:`qapcorr.solvers._qcr`; Billionnet & Elloumi's QCR, Billionnet, Elloumi & Lambert's
  MIQCR, and MIQCR with the products the constraints force to zero). The relaxation's bound is
  then the SDP bound; the SDP's certified bound is also a proven bound of the run.

Pruning (``prune=True``, the default): before the SDP, an incumbent ``a₀`` (value ``U``) and
the min-sum diffusion label bounds prove which labels no assignment of value ≤ ``U`` can use
(:func:`qapcorr.solvers.pruning.prove_labels`, the certificate of ``pruned-milp``). The SDP and
the MIQP are then those of the kept labels only (the others fixed to 0; the SDP matrix's order
drops from ``n_x·n_y + 1`` to ``kept + 1``). Soundness: the certified bound of the pruned SDP
(and SCIP's bound on the pruned MIQP) holds for every assignment using only kept labels; every
other assignment costs more than ``U`` by the pruning certificate; so ``min(U, bound)`` -- the
bound reported -- is a lower bound on every feasible assignment, never above the optimum.
(The kept labels contain ``a₀`` and every optimum, so the min only clips round-off.)
``prune=False`` builds the SDP and the MIQP of every label.

Whatever the perturbation, the quadratic part is made PSD by a last diagonal shift (exact on
binaries) computed from its eigenvalues, so an SDP solved only to a tolerance never reaches
SCIP as an indefinite form. ``extra`` reports the shift, the SDP bound and time, and the
perturbation itself (``extra["perturbation"]``), which ``perturbation=`` accepts back.

cvxpy reports SCIP's time / gap / node limits as ``OPTIMAL_INACCURATE``; the raw status, bound
and node count are read from ``problem.solver_stats.extra_stats`` (SCIP's model) instead, and
:func:`qapcorr.solve` grants ``optimal`` only on a closed gap.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import replace

import numpy as np

from ..core.problem import DEFAULT_MAX_MEMORY, QAPProblem
from ..core.result import GAP_TOL, SolverOutput, relative_gap
from ._backends import SCIP_STATUS
from ._qcr import (
    MODES,
    SDP_SOLVERS,
    as_keep,
    checked_keep,
    objective_matrices,
    perturbation_from,
    perturbed,
    psd_shift,
    restricted_rows,
    round_sdp,
    scatter,
    solve_sdp_dual,
    symmetric_q,
)
from .base import time_left
from .pruning import Pruning, pruning_for

#: The convexifications, the default first.
CONVEXIFY = ("miqcr-gangster", "mineig", "qcr", "miqcr")


def convexified_q(problem: QAPProblem, max_memory=DEFAULT_MAX_MEMORY, keep=None):
    """``(Q_sym, μ)``: the symmetrised dense Q and the smallest shift making it PSD.

    The entries ``i == m, j != n`` (zero on every feasible assignment) are removed first: they
    only make Q more indefinite. With ``keep`` (flat indices), Q restricted to those variables.
    """
    Q = symmetric_q(problem, max_memory)
    keep = as_keep(keep)
    if keep is not None:
        Q = Q[np.ix_(keep, keep)]
    return Q, psd_shift(Q)


def solve_cvxpy(problem: QAPProblem, *, time_limit=None, seed=None, mi_solver: str = "SCIP",
                convexify: str = "miqcr-gangster", perturbation: dict | None = None,
                prune: bool = True, sdp_solver: str = "auto", sdp_share: float = 0.5,
                sdp_options: dict | None = None, gap: float = GAP_TOL, verbose: bool = False,
                max_memory=DEFAULT_MAX_MEMORY, solver_options: dict | None = None) -> SolverOutput:
    """Solve the convexified MIQP through cvxpy.

    Parameters
    ----------
    mi_solver : str
        Any installed cvxpy solver that takes mixed-integer conic/quadratic problems
        (default ``"SCIP"``; limits and bound are read back for SCIP).
    convexify : {"miqcr-gangster", "mineig", "qcr", "miqcr"}
        How the objective is made convex (module docstring). The default has the best root
        bound measured (benchmarks/README.md, "Convex reformulations").
    perturbation : dict, optional
        A previous run's ``extra["perturbation"]`` for this problem and ``convexify``: skips
        the SDP (its bound is certified again here). One computed on pruned labels needs
        ``prune=True``, and is used only when this run's pruning keeps no label outside them.
    prune : bool
        First prove, from an incumbent and the min-sum diffusion label bounds
        (:func:`~qapcorr.solvers.pruning.prove_labels`), which labels no assignment cheaper
        than the incumbent can use, and build the SDP and the MIQP on the kept labels only
        (module docstring, "Pruning"). ``False``: the SDP and MIQP of every label.
    sdp_solver : {"auto", "CLARABEL", "SCS"}
        The SDP solver (``auto``: Clarabel for small SDPs, SCS above).
    sdp_share : float
        Fraction of the time left after the pruning that the SDP may take (in (0, 1]); an SDP
        stopped early still gives an exact (if weaker) reformulation and a certified bound.
    sdp_options : dict, optional
        Passed to the SDP solver through cvxpy (e.g. ``{"eps_abs": 1e-5}`` for SCS).
    max_memory : int
        Budget in bytes for the dense Q (this path needs it).
    solver_options : dict, optional
        Passed to ``problem.solve``.

    Examples
    --------
    >>> import qapcorr
    >>> from qapcorr.core.synthetic import shape_like_instance
    >>> p, _ = shape_like_instance(3, 4, seed=0)
    >>> r = qapcorr.solve(p, "cvxpy", convexify="miqcr-gangster")
    >>> r.status, bool(r.extra["sdp_bound"] <= r.objective), r.extra["labels_kept"] <= 12
    ('optimal', True, True)
    """
    import cvxpy as cp

    if mi_solver not in cp.installed_solvers():
        raise ValueError(
            f"cvxpy solver {mi_solver!r} is not installed (installed: "
            f"{', '.join(cp.installed_solvers())})"
        )
    _check_options(convexify, sdp_solver, sdp_share, perturbation, prune)
    problem.check_dense_q(max_memory)  # refuse before the pruning allocates its pair costs
    start = time.perf_counter()
    pr = pruning_for(problem, prune, seed=seed, time_limit=time_limit)
    keep = _keep(problem, pr, perturbation)
    sdp_limit = None if time_limit is None else sdp_share * time_left(time_limit, start)
    P, c, extra, x_sdp = convex_objective(problem, convexify, perturbation=perturbation,
                                          sdp_solver=sdp_solver, time_limit=sdp_limit,
                                          sdp_options=sdp_options, max_memory=max_memory,
                                          verbose=verbose, keep=keep)
    extra.update(mi_solver=mi_solver, prune=prune, **({} if pr is None else pr.extra()))
    cap = _identity if pr is None else pr.cap
    if "sdp_bound" in extra:  # the pruned SDP's bound, as one on the whole problem
        extra["sdp_bound"] = cap(extra["sdp_bound"])
    sdp_bound = extra.get("sdp_bound")
    inc = None if pr is None else pr.incumbent
    if x_sdp is not None:
        a_sdp = round_sdp(problem, x_sdp, keep=keep)[0]
        extra["sdp_incumbent"] = problem.objective(a_sdp)
        inc = _better(problem, inc, a_sdp)
    # An incumbent meeting the certified bound completes the proof: no MIQP needed.
    if inc is not None:
        rg = relative_gap(problem.objective(inc), sdp_bound)
        if rg is not None and rg <= gap:
            extra["miqp_skipped"] = True
            return SolverOutput(inc, sdp_bound, "feasible", 0, extra)
    out = _solve_miqp(problem, P, c, keep, mi_solver=mi_solver, gap=gap, time_limit=time_limit,
                      start=start, seed=seed, verbose=verbose, solver_options=solver_options,
                      extra=extra)
    # MIQP bounds hold on the kept labels; pruning makes them bounds on the whole problem.
    return replace(out, assignment=_better(problem, out.assignment, inc), bound=cap(out.bound))


def _solve_miqp(problem: QAPProblem, P, c, keep, *, mi_solver, gap, time_limit, start, seed,
                verbose, solver_options, extra) -> SolverOutput:
    """The convex MIQP ``min xᵀPx + cᵀx`` over the variables ``keep``; bounds on those only."""
    import cvxpy as cp

    sdp_bound = extra.get("sdp_bound")
    x = cp.Variable(len(c), boolean=True)
    lin = restricted_rows(problem, keep)
    cons = [lin.A_eq @ x == lin.b_eq]
    if lin.A_ub.shape[0]:
        cons.append(lin.A_ub @ x <= lin.b_ub)
    obj = c @ x
    if np.any(P):
        obj = obj + cp.quad_form(x, cp.psd_wrap(P))
    prob = cp.Problem(cp.Minimize(obj), cons)
    opts = dict(solver_options or {})
    backend = _scip_keeping_model() if mi_solver == "SCIP" else mi_solver
    if mi_solver == "SCIP":
        opts["scip_params"] = {**_scip_params(gap, time_limit, start, seed),
                               **opts.get("scip_params", {})}  # the caller's win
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
            return _interrupted(problem, model, backend.variables, keep, extra)
        # cvxpy reports "time limit, no solution yet" as a solver failure: that is a status.
        if time_limit is not None and time.perf_counter() - start >= 0.9 * time_limit:
            return SolverOutput(None, sdp_bound, "time_limit", None,
                                {**extra, "cvxpy_error": str(exc)})
        raise RuntimeError(f"cvxpy/{mi_solver} failed: {exc}") from exc
    extra["cvxpy_status"] = prob.status
    a = None if x.value is None else _assignment(problem, x.value, keep)
    stats = prob.solver_stats.extra_stats if prob.solver_stats is not None else None
    if mi_solver == "SCIP" and isinstance(stats, dict) and "model" in stats:
        model = stats["model"]
        raw = model.getStatus()
        status = SCIP_STATUS.get(raw, "feasible")
        extra["raw_status"] = raw
        extra["scip_bound"] = _finite(model.getDualbound())
        bound = _best(extra["scip_bound"], sdp_bound)
        return SolverOutput(a, bound, status, int(model.getNNodes()), extra)
    # Other backends: only the SDP's bound can be trusted; a solution is only "feasible".
    status = "infeasible" if prob.status in ("infeasible", "infeasible_inaccurate") else "feasible"
    return SolverOutput(a, sdp_bound, status, None, extra)


def convex_objective(problem: QAPProblem, convexify: str = "miqcr-gangster", *,
                     perturbation=None, sdp_solver: str = "auto", time_limit=None,
                     sdp_options=None, max_memory=DEFAULT_MAX_MEMORY, verbose=False, keep=None):
    """``(P, c, extra, x)``: a PSD ``P`` and ``c`` with ``xᵀPx + cᵀx`` = the objective on
    every feasible assignment, and the SDP's primal ``x`` (None for ``mineig`` or a given
    perturbation).

    With ``keep`` (flat indices of ``vec(P)``), over those variables only: exact on the
    feasible assignments using only them (the others fixed to 0), and the SDP is the
    restricted one of :mod:`qapcorr.solvers._qcr` (a given perturbation carries its own
    ``keep``, which must be this one).

    ``extra`` holds ``convexify``, the final diagonal ``shift``, ``variables`` (the MIQP's
    binaries) and, for the SDP modes, ``sdp_bound`` (certified, on the kept variables),
    ``sdp_value`` (the solver's), ``sdp_seconds``, ``sdp_solver``, ``sdp_status``,
    ``sdp_order`` (the SDP matrix's order) and ``perturbation``. An SDP that returns no point
    falls back to ``mineig`` (``extra["sdp_fallback"]``).

    Examples
    --------
    >>> from qapcorr.core.synthetic import shape_like_instance
    >>> p, _ = shape_like_instance(3, 4, seed=0)
    >>> P, c, extra, _ = convex_objective(p, "mineig")
    >>> a = p.constraints.round(p.b)
    >>> x = p.assignment_matrix(a).ravel()
    >>> bool(abs(x @ P @ x + c @ x - p.objective(a)) < 1e-9)
    True
    """
    keep = as_keep(keep)
    extra: dict = {"convexify": convexify}
    pert = x = None
    if convexify in MODES:
        if perturbation is not None:
            pert = perturbation_from(problem, perturbation, convexify)
            if not _same_keep(pert.keep, keep):
                raise ValueError("the perturbation's keep differs from the variables asked for")
        else:
            pert, x = solve_sdp_dual(problem, convexify, sdp_solver=sdp_solver,
                                     time_limit=time_limit, options=sdp_options,
                                     verbose=verbose, max_memory=max_memory, primal=True,
                                     keep=keep)
        if pert is None:
            extra["sdp_fallback"] = True
    if pert is None:
        Q, mu = convexified_q(problem, max_memory, keep)
        N = Q.shape[0]
        lam = problem.lam
        extra.update(shift=mu, variables=N)
        c = problem.b.ravel() if keep is None else problem.b.ravel()[keep]
        return lam * (Q + mu * np.eye(N)), c - lam * mu * np.ones(N), extra, None
    Q, c = objective_matrices(problem, max_memory, keep)
    P, c = perturbed(problem, pert, Q, c)
    P = 0.5 * (P + P.T)
    shift = psd_shift(P)
    N = P.shape[0]
    extra.update(shift=shift, variables=N, sdp_order=N + 1, sdp_bound=pert.bound,
                 sdp_value=pert.sdp_value, sdp_seconds=pert.sdp_seconds,
                 sdp_solver=pert.sdp_solver, sdp_status=pert.sdp_status,
                 perturbation=pert.to_dict())
    return P + shift * np.eye(N), c - shift * np.ones(N), extra, x


def _same_keep(a, b) -> bool:
    a, b = as_keep(a), as_keep(b)
    return (a is None and b is None) or (a is not None and b is not None
                                         and np.array_equal(a, b))


def _keep(problem: QAPProblem, pr: Pruning | None, perturbation) -> np.ndarray | None:
    """The variables of the SDP and the MIQP: the pruning's, or a given perturbation's.

    A perturbation computed on pruned labels is sound here only when this run's pruning
    proves every label outside them useless (its labels contain the kept ones).
    """
    if perturbation is None:
        return None if pr is None else pr.keep
    # (the rest of a malformed perturbation is reported by perturbation_from)
    given = perturbation.get("keep") if isinstance(perturbation, dict) else \
        getattr(perturbation, "keep", None)
    if given is None:
        return None  # a perturbation of every variable needs no pruning certificate
    if pr is None:
        raise ValueError("this perturbation was computed on pruned labels: pass prune=True "
                         "(its labels are then proven again)")
    given = checked_keep(problem, given)
    inside = np.zeros(pr.allowed.size, bool)
    inside[given] = True
    if (pr.allowed.ravel() & ~inside).any():
        raise ValueError("this perturbation's labels miss some this run's pruning keeps: "
                         "compute it again (perturbation=None)")
    return given


def _identity(bound):
    return bound


def _assignment(problem: QAPProblem, x, keep) -> np.ndarray:
    """The assignment of a (near-)binary ``x`` over the variables ``keep``."""
    return np.argmax(scatter(problem, x, keep).reshape(problem.shape), axis=1)


def _check_options(convexify, sdp_solver, sdp_share, perturbation, prune) -> None:
    if not isinstance(prune, bool):
        raise TypeError(f"prune must be True or False, got {prune!r}")
    if convexify not in CONVEXIFY:
        raise ValueError(f"convexify must be one of {CONVEXIFY}, got {convexify!r}")
    if sdp_solver not in SDP_SOLVERS:
        raise ValueError(f"sdp_solver must be one of {SDP_SOLVERS}, got {sdp_solver!r}")
    if isinstance(sdp_share, bool) or not isinstance(sdp_share, int | float | np.number):
        raise TypeError(f"sdp_share must be a number, got {sdp_share!r}")
    if not 0 < sdp_share <= 1:
        raise ValueError(f"sdp_share must be in (0, 1], got {sdp_share!r}")
    if perturbation is not None and convexify == "mineig":
        raise ValueError("perturbation= needs an SDP convexification (qcr, miqcr, "
                         "miqcr-gangster), not 'mineig'")


def _scip_params(gap, time_limit, start, seed) -> dict:
    # The quadratic objective reaches SCIP as an epigraph constraint, whose feasibility
    # tolerance becomes objective error: at SCIP's default 1e-6 it left gaps of ~1e-5
    # behind a reported "optimal" (a 3 x 3 Lawler instance); 1e-8 closes them.
    params = {"limits/gap": float(gap), "numerics/feastol": 1e-8}
    if time_limit is not None:
        # The convexification (and the SDP) counts against the limit; cvxpy's own compile
        # (inside solve) cannot be timed apart and is the remaining overhead.
        params["limits/time"] = time_left(time_limit, start)
    if seed is not None:
        params["randomization/randomseedshift"] = int(seed) % 2**31
    return params


def _better(problem: QAPProblem, a, b):
    """The better of two assignments (either may be None)."""
    if a is None or b is None:
        return b if a is None else a
    return a if problem.objective(a) <= problem.objective(b) else b


def _finite(bound) -> float | None:
    return float(bound) if np.isfinite(bound) and abs(bound) < 1e19 else None


def _best(*bounds) -> float | None:
    """The largest of the proven bounds given (None when there is none)."""
    vals = [b for b in bounds if b is not None]
    return max(vals) if vals else None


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


def _interrupted(problem: QAPProblem, model, variables, keep, extra) -> SolverOutput:
    """The interrupted SCIP model's incumbent (cvxpy's ``x`` is its first columns) and bound."""
    n = problem.n_x * problem.n_y if keep is None else len(keep)
    a = None
    if model.getNSols() > 0:
        sol = model.getBestSol()
        a = _assignment(problem, np.array([sol[v] for v in variables[:n]]), keep)
    bound = _best(_finite(model.getDualbound()), extra.get("sdp_bound"))
    return SolverOutput(a, bound, "interrupted", int(model.getNNodes()),
                        {**extra, "raw_status": "userinterrupt"})
