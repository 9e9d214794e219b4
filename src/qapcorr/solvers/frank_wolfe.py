"""``frank-wolfe``: conditional gradient on the continuous relaxation, then rounding.

The relaxation replaces the 0/1 assignments by the constraint set's polytope -- the Birkhoff
polytope of doubly-stochastic matrices for ``bijective`` (this is FAQ, Vogelstein et al. 2015,
PLOS ONE 10(4): e0121002), row-stochastic matrices for ``many-to-one``, and row-stochastic
matrices with column sums <= 1 for ``injective`` -- and minimises the same quadratic
``f(P) = <b, P> + λ <P, QP>`` over it with the Frank--Wolfe method.

One generic loop, :func:`frank_wolfe`, serves the three polytopes: it only receives callables
(the gradient, the linear minimisation oracle ``constraints.lmo`` and a line search), as POT's
``ot.optim.generic_conditional_gradient`` does. :class:`QuadraticRelaxation` supplies the
gradient and the exact line search of the quadratic: along ``P + t (S - P)``::

    f(P + t D) = f(P) + t <G, D> + t² λ <D, QD>,   D = S - P,

and ``QD = QS - QP`` needs one product with the *vertex* S (cheap: one nonzero per row) while
``QP`` is carried along by linearity, ``Q P_new = Q P + t (QS - QP)``. So an iteration costs one
vertex product and one LMO. The gradient is ``problem.gradient``'s formula
``b + λ (QP + QᵀP)`` from the same blockwise products (never the (n_x n_y)² matrix), computed
afresh at each start and updated along the way. The final iterate is rounded with
``constraints.round`` and refined by :func:`~qapcorr.solvers.local_search.local_search`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..core.checks import check_int
from ..core.problem import QAPProblem
from ..core.result import SolverOutput
from .local_search import LocalSearch
from .starts import linear_start, random_start

__all__ = ["frank_wolfe", "FWTrace", "QuadraticRelaxation", "solve_frank_wolfe"]


@dataclass
class FWTrace:
    """The outcome of one Frank--Wolfe run.

    Attributes
    ----------
    P : ndarray
        Final iterate (a point of the polytope).
    objective : float
        ``f(P)``.
    gap : float
        Last Frank--Wolfe gap ``<G, P - S>`` (≥ 0; an upper bound on ``f(P) - min f`` when f
        is convex, a stationarity measure otherwise).
    iterations : int
        Iterations done.
    converged : bool
        The relative gap fell to ``tol`` (or the step to 0).
    timed_out : bool
        The deadline stopped the run.
    history : list of float
        ``f`` at every iterate, start included (non-increasing: the line search is exact).
    """

    P: np.ndarray
    objective: float
    gap: float
    iterations: int
    converged: bool
    timed_out: bool
    history: list[float] = field(default_factory=list)


def frank_wolfe(grad_fn: Callable[[np.ndarray], tuple[float, np.ndarray]],
                lmo: Callable[[np.ndarray], np.ndarray],
                line_search: Callable[..., tuple[float, np.ndarray, float]],
                P0: np.ndarray, *, maxiter: int = 200, tol: float = 1e-6,
                deadline: float | None = None,
                callback: Callable[[np.ndarray, float], None] | None = None) -> FWTrace:
    """Generic Frank--Wolfe (conditional gradient) loop.

    Parameters
    ----------
    grad_fn : callable
        ``grad_fn(P) -> (f, G)``: objective and gradient at P.
    lmo : callable
        ``lmo(G) -> S``: a vertex of the polytope minimising ``<G, S>``.
    line_search : callable
        ``line_search(P, S, G, f) -> (t, P_new, f_new)`` with ``t`` in [0, 1] and
        ``P_new = P + t (S - P)``. ``grad_fn`` is next called with this very ``P_new`` object.
    P0 : ndarray
        Start, a point of the polytope.
    maxiter : int
        Iteration cap.
    tol : float
        Stop when the Frank--Wolfe gap ``<G, P - S>`` is at most ``tol * max(|f|, 1e-12)``.
    deadline : float, optional
        ``time.perf_counter()`` value at which to stop.
    callback : callable, optional
        ``callback(P, f)`` on every iterate, the start included (e.g. to round along the path).

    Returns
    -------
    FWTrace
    """
    P = P0
    f, G = grad_fn(P)
    history = [f]
    if callback is not None:
        callback(P, f)
    gap = np.inf
    converged = timed_out = False
    steps = 0
    while steps < maxiter:
        if deadline is not None and time.perf_counter() >= deadline:
            timed_out = True
            break
        S = lmo(G)
        gap = float(np.vdot(G, P - S))
        if gap <= tol * max(abs(f), 1e-12):
            converged = True
            break
        t, P_new, f_new = line_search(P, S, G, f)
        if t <= 0.0:
            converged = True  # no descent along the FW direction: stationary to round-off
            break
        P = P_new
        f, G = grad_fn(P)
        history.append(f)
        steps += 1
        if callback is not None:
            callback(P, f)
    return FWTrace(P, float(f), max(gap, 0.0), steps, converged, timed_out, history)


class QuadraticRelaxation:
    """Gradient and exact line search of ``f(P) = <b, P> + λ <P, QP>`` for :func:`frank_wolfe`.

    ``QP`` (and ``QᵀP`` when Q is not symmetric) of the last accepted iterate are kept, so the
    line search needs only the products with the vertex S and the next gradient is an update.
    """

    def __init__(self, problem: QAPProblem):
        self.problem = problem
        self.sym = problem.pairwise.symmetric
        self._P = None  # the iterate whose products are cached (identity, not value)
        self._QP = self._QtP = None

    def _products(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        QX = self.problem.quadratic_product(X)
        QtX = QX if self.sym else self.problem.pairwise.rmatvec(X)
        return QX, QtX

    def grad(self, P: np.ndarray) -> tuple[float, np.ndarray]:
        """``(f(P), ∇f(P))``; reuses the products carried by :meth:`line_search`."""
        p = self.problem
        if P is not self._P:
            # A new point (a start): the two blockwise products problem.gradient is made of.
            self._QP, self._QtP = self._products(P)
            self._P = P
        f = float(np.vdot(p.b, P) + p.lam * np.vdot(P, self._QP))
        return f, p.b + p.lam * (self._QP + self._QtP)

    def line_search(self, P: np.ndarray, S: np.ndarray, G: np.ndarray,
                    f: float) -> tuple[float, np.ndarray, float]:
        """Exact minimiser of ``f(P + t (S - P))`` over ``t`` in [0, 1]."""
        if P is not self._P:
            self.grad(P)
        lam = self.problem.lam
        QS, QtS = self._products(S)
        D = S - P
        QD = QS - self._QP
        slope = float(np.vdot(G, D))  # d/dt at t = 0 (<= 0 for a FW direction)
        curv = lam * float(np.vdot(D, QD))  # coefficient of t²
        if curv > 0.0:
            t = min(1.0, max(0.0, -slope / (2.0 * curv)))
        else:
            # concave (or linear) along the segment: the better end point
            t = 1.0 if slope + curv < 0.0 else 0.0
        if t == 0.0:
            return 0.0, P, f
        P_new = P + t * D
        self._QP = self._QP + t * QD
        self._QtP = self._QP if self.sym else self._QtP + t * (QtS - self._QtP)
        self._P = P_new
        return t, P_new, f + t * slope + t * t * curv


def _check_start(problem: QAPProblem, P0) -> np.ndarray:
    n_x, n_y = problem.shape
    try:
        P = np.asarray(P0, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"P0 must be a numeric (n_x, n_y) array, got {type(P0).__name__}") from exc
    if P.shape != (n_x, n_y):
        raise ValueError(f"P0 must have shape {(n_x, n_y)}, got {P.shape}")
    if not np.all(np.isfinite(P)) or P.min() < -1e-9:
        raise ValueError("P0 must be finite and nonnegative")
    if not np.allclose(P.sum(axis=1), 1.0, atol=1e-6):
        raise ValueError("P0 rows must sum to 1 (each x is matched once)")
    rule = problem.constraints.column_rule
    cols = P.sum(axis=0)
    if rule == "eq" and not np.allclose(cols, 1.0, atol=1e-6):
        raise ValueError("P0 must be doubly stochastic for bijective constraints")
    if rule == "le" and cols.max() > 1.0 + 1e-6:
        raise ValueError("P0 column sums must be <= 1 for injective constraints")
    return np.clip(P, 0.0, None)


# --------------------------------------------------------------------------- the solver
class _PathRounding:
    """A :func:`frank_wolfe` callback keeping the best rounding of the iterates."""

    def __init__(self, problem: QAPProblem):
        self.problem = problem
        self.best: np.ndarray | None = None
        self.value = np.inf
        self._last: np.ndarray | None = None

    def __call__(self, P: np.ndarray, f: float) -> None:
        a = self.problem.constraints.round(P)
        if self._last is not None and np.array_equal(a, self._last):
            return  # consecutive iterates often round alike: skip the evaluation
        self._last = a
        v = self.problem.objective(a)
        if v < self.value:
            self.best, self.value = a, v


def solve_frank_wolfe(problem: QAPProblem, *, time_limit=None, seed=None, maxiter: int = 200,
                      tol: float = 1e-6, restarts: int = 0, P0="linear",
                      rounding: str = "path", local_search: bool = True) -> SolverOutput:
    """Frank--Wolfe on the relaxation, rounded by ``constraints.round``, then local search.

    Parameters
    ----------
    maxiter : int
        Frank--Wolfe iterations per start.
    tol : float
        Relative Frank--Wolfe gap at which a start has converged (see :func:`frank_wolfe`).
    restarts : int
        Random starts (:func:`random_start`, seeded by ``seed``) run *in addition to* the first
        start; the best final assignment is kept. ``restarts=9`` means 10 starts.
    P0 : {"linear", "barycenter", "random"} or array_like
        The first start: :func:`linear_start` (the entropic minimiser of ``<b, P>``; the
        barycenter when b is constant, so FAQ's start on QAPLIB), the polytope's barycenter, a
        random point, or a given matrix in the polytope (a vertex, e.g. a known assignment
        matrix, is allowed).
    rounding : {"path", "final"}
        ``final``: round the last iterate (FAQ's rule). ``path`` (default): round every iterate
        and keep the rounding with the lowest objective -- one more linear assignment per
        iteration. Since an early-stopped FAQ run ends on an iterate of the same path, a
        ``path`` run from the same start is never worse than FAQ's rounding.
    local_search : bool
        Refine each start's rounding with
        :func:`~qapcorr.solvers.local_search.local_search`.

    Returns
    -------
    SolverOutput
        ``feasible`` (a heuristic: no bound) or ``time_limit``; ``extra`` has the continuous
        objective and gap of the best start, iterations and the number of starts run.
    """
    maxiter = check_int("maxiter", maxiter, 1)
    restarts = check_int("restarts", restarts, 0)
    if isinstance(tol, bool) or not isinstance(tol, int | float) or not tol >= 0:
        raise ValueError(f"tol must be a number >= 0, got {tol!r}")
    if not isinstance(local_search, bool):
        raise TypeError(f"local_search must be True or False, got {local_search!r}")
    if rounding not in ("path", "final"):
        raise ValueError(f"rounding must be 'path' or 'final', got {rounding!r}")
    rng = np.random.default_rng(seed)
    n_x, n_y = problem.shape
    cons = problem.constraints
    if isinstance(P0, str):
        if P0 == "linear":
            first = linear_start(problem)
        elif P0 == "barycenter":
            first = cons.barycenter(n_x, n_y)
        elif P0 == "random":
            first = random_start(problem, rng)
        else:
            raise ValueError(
                f"P0 must be 'linear', 'barycenter', 'random' or a matrix, got {P0!r}")
    else:
        first = _check_start(problem, P0)

    deadline = None if time_limit is None else time.perf_counter() + float(time_limit)
    model = QuadraticRelaxation(problem)  # holds the products of the current start's iterate
    searcher = LocalSearch(problem) if local_search else None
    best = None  # (value, assignment, trace, start index)
    iters = ls_moves = runs = 0
    timed_out = False
    for k in range(1 + restarts):
        if k > 0 and deadline is not None and time.perf_counter() >= deadline:
            timed_out = True
            break
        start = first if k == 0 else random_start(problem, rng)
        path = _PathRounding(problem) if rounding == "path" else None
        trace = frank_wolfe(model.grad, cons.lmo, model.line_search, start, maxiter=maxiter,
                            tol=float(tol), deadline=deadline, callback=path)
        runs += 1
        iters += trace.iterations
        a = cons.round(trace.P) if path is None else path.best
        if local_search and not trace.timed_out:
            ls = searcher.run(a, deadline=deadline)
            a, ls_moves = ls.assignment, ls_moves + ls.moves
            timed_out = timed_out or ls.timed_out
        timed_out = timed_out or trace.timed_out
        v = problem.objective(a)
        if best is None or v < best[0]:
            best = (v, a, trace, k)
        if timed_out:
            break
    _, a, trace, k = best
    extra = {"starts": runs, "best_start": k, "iterations": iters,
             "relaxed_objective": trace.objective, "fw_gap": trace.gap,
             "converged": trace.converged, "local_search_moves": ls_moves}
    return SolverOutput(a, None, "time_limit" if timed_out else "feasible", None, extra)
