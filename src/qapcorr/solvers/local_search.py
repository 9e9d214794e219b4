"""``local-search``: best-improvement descent over swaps and reassignments.

A refinement usable after any solver (:func:`local_search`) and a solver of its own
(:func:`solve_local_search`). The neighbourhood depends on the constraint set:

=================  =================================================================
``bijective``      swaps of the labels of two points (2-opt)
``many-to-one``    reassignment of one point to any label, and swaps
``injective``      reassignment of one point to an unused label, and swaps
=================  =================================================================

Every step evaluates *all* moves at once from the gradient ``G = b + λ (Q + Qᵀ) P`` at the
current vertex P. Writing a move as ``P' = P + E`` (E has 2 nonzeros for a reassignment, 4 for a
swap), the quadratic objective gives exactly ::

    f(P + E) - f(P) = <G, E> + λ EᵀQE

so the change of a move costs O(1) given G: ``<G, E>`` reads 2 or 4 entries of G and ``EᵀQE``
reads 4 or 16 entries of C (for Koopmans--Beckmann ``EᵀQE`` factorises into
``(cᵀAc)(dᵀBd)``, two n x n matrix expressions for all swaps). A swap of r and s therefore
costs O(1) instead of the O(n) of the textbook 2-opt formula, and all n²/2 swaps of a step are
one vectorised expression. After the best move (best improvement), G is updated with the 2 or 4
columns of C the move touches (and rows, when Q is not symmetric), O(n_x n_y); G is recomputed
from scratch every :data:`REFRESH` moves and before declaring a local optimum, so round-off
cannot accumulate into a wrong verdict.

The entries and columns of C are read through small form-specific helpers (Koopmans--Beckmann
``A[i, m] B[j, n]``, metric ``|D_X[i, m] - D_Y[j, n]|``, dense tensor), with a fallback through
``pair_blocks`` / ``matvec`` for any other :class:`~qapcorr.core.pairwise.PairwiseCost`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..core.checks import check_time_limit
from ..core.pairwise import DenseLawler, KoopmansBeckmann, MetricDistortion, PairwiseCost
from ..core.problem import QAPProblem
from ..core.result import SolverOutput
from .starts import cheap_start, random_assignment

__all__ = ["local_search", "local_search_info", "LocalSearch", "LocalSearchOutcome",
           "solve_local_search", "improvement_tolerance"]

#: Moves between two exact recomputations of the gradient.
REFRESH = 64


def improvement_tolerance(value: float) -> float:
    """A move must lower the objective by more than this to count as an improvement.

    Relative to the objective so that round-off in the incremental gradient never makes the
    search cycle on moves of change ~0 (QAPLIB values reach 1e8; normalised shapes are O(1)).
    """
    return 1e-9 * max(1.0, abs(value))


# --------------------------------------------------------------------------- C accessors
def _metric_loss(pw: MetricDistortion, d: np.ndarray) -> np.ndarray:
    return np.abs(d) if pw.loss == "l1" else d * d


def entries(pw: PairwiseCost, i, j, m, n) -> np.ndarray:
    """``C[i, j, m, n]`` elementwise for broadcastable integer index arrays."""
    i, j, m, n = np.broadcast_arrays(*(np.asarray(v, dtype=np.int64) for v in (i, j, m, n)))
    if isinstance(pw, KoopmansBeckmann):
        return pw.A[i, m] * pw.B[j, n]
    if isinstance(pw, MetricDistortion):
        return pw.scale * _metric_loss(pw, pw.DX[i, m] - pw.DY[j, n])
    if isinstance(pw, DenseLawler):
        return pw.C[i, j, m, n]
    # Generic form: one (n_y x n_y) block per entry, in chunks that bound the memory.
    n_y = pw.shape[1]
    fi, fj, fm, fn = (v.ravel() for v in (i, j, m, n))
    out = np.empty(fi.size)
    step = max(1, (16 * 2**20) // (8 * n_y * n_y))
    for s in range(0, fi.size, step):
        sl = slice(s, s + step)
        blk = pw.pair_blocks(fi[sl], fm[sl])
        out[sl] = blk[np.arange(blk.shape[0]), fj[sl], fn[sl]]
    return out.reshape(i.shape)


def column_sum(pw: PairwiseCost, m, n, w) -> np.ndarray:
    """``sum_k w_k C[:, :, m_k, n_k]`` = ``Q E`` for ``E = sum_k w_k e_{m_k n_k}``."""
    m, n, w = np.asarray(m), np.asarray(n), np.asarray(w, dtype=float)
    if isinstance(pw, KoopmansBeckmann):
        return (pw.A[:, m] * w) @ pw.B[:, n].T
    if isinstance(pw, MetricDistortion):
        cols = _metric_loss(pw, pw.DX[:, m][:, :, None] - pw.DY[:, n].T[None, :, :])
        return pw.scale * np.tensordot(cols, w, axes=([1], [0]))
    if isinstance(pw, DenseLawler):
        return pw.C[:, :, m, n] @ w
    E = np.zeros(pw.shape)
    np.add.at(E, (m, n), w)
    return pw.matvec(E)


def row_sum(pw: PairwiseCost, m, n, w) -> np.ndarray:
    """``sum_k w_k C[m_k, n_k, :, :]`` = ``Qᵀ E`` for ``E = sum_k w_k e_{m_k n_k}``."""
    m, n, w = np.asarray(m), np.asarray(n), np.asarray(w, dtype=float)
    if isinstance(pw, KoopmansBeckmann):
        return (pw.A[m, :].T * w) @ pw.B[n, :]
    if isinstance(pw, MetricDistortion):
        rows = _metric_loss(pw, pw.DX[m, :].T[:, :, None] - pw.DY[n, :][None, :, :])
        return pw.scale * np.tensordot(rows, w, axes=([1], [0]))
    if isinstance(pw, DenseLawler):
        return np.tensordot(w, pw.C[m, n], axes=([0], [0]))
    if pw.symmetric:
        return column_sum(pw, m, n, w)
    E = np.zeros(pw.shape)
    np.add.at(E, (m, n), w)
    return pw.rmatvec(E)


# --------------------------------------------------------------------------- the search
@dataclass
class LocalSearchOutcome:
    """What :func:`local_search_info` found.

    Attributes
    ----------
    assignment : ndarray of int
        The final assignment (a local optimum unless ``timed_out`` or ``move_limit``).
    moves : int
        Improving moves applied.
    timed_out : bool
        The time limit stopped the search before a local optimum.
    move_limit : bool
        ``max_moves`` stopped the search before a local optimum.
    """

    assignment: np.ndarray
    moves: int
    timed_out: bool
    move_limit: bool

    @property
    def local_optimum(self) -> bool:
        return not (self.timed_out or self.move_limit)


class LocalSearch:
    """Best-improvement local search on one problem, reusable across many starts.

    Everything that depends only on the problem (the diagonal of Q, the symmetry of C, the
    Koopmans--Beckmann swap factor) is computed once here, so multi-start solvers pay it once.

    Parameters
    ----------
    problem : QAPProblem
        The problem.
    """

    def __init__(self, problem: QAPProblem):
        if not isinstance(problem, QAPProblem):
            raise TypeError(f"problem must be a QAPProblem, got {type(problem).__name__}")
        self.problem = problem
        self.pw = problem.pairwise
        self.lam = problem.lam
        self.sym = self.pw.symmetric  # an allclose on the data: ask once, not per move
        self.rule = problem.constraints.column_rule
        n_x, n_y = problem.shape
        ii = np.arange(n_x)[:, None]
        jj = np.arange(n_y)[None, :]
        # d[i, q] = C[i, q, i, q]: the diagonal of Q.
        self.diag = entries(self.pw, ii, jj, ii, jj)
        # 0 strictly above the diagonal, +inf elsewhere: each pair r < s once, added to deltas
        self.upper_mask = np.where(np.triu(np.ones((n_x, n_x), bool), k=1), 0.0, np.inf)
        if isinstance(self.pw, KoopmansBeckmann):
            A = self.pw.A
            ad = np.diagonal(A)
            self.alpha = ad[:, None] + ad[None, :] - A - A.T  # cᵀAc for c = e_r - e_s
        self.a = np.zeros(n_x, np.int64)
        self.G = np.zeros((n_x, n_y))

    # ------------------------------------------------------------------ state
    def gradient(self, a: np.ndarray) -> np.ndarray:
        """``b + λ (Q + Qᵀ) P_a`` exactly (problem.gradient's formula)."""
        P = self.problem.assignment_matrix(a)
        QP = self.pw.matvec(P)
        return self.problem.b + self.lam * (2.0 * QP if self.sym else QP + self.pw.rmatvec(P))

    def refresh(self) -> None:
        """Recompute G exactly (the incremental updates drift by round-off)."""
        self.G = self.gradient(self.a)

    # ------------------------------------------------------------------ move values
    def reassign_deltas(self) -> np.ndarray:
        """``delta[i, q]``: change of moving x_i to y_q (+inf where not allowed)."""
        a, n_x = self.a, self.a.size
        rows = np.arange(n_x)
        ii = rows[:, None]
        qq = np.arange(self.G.shape[1])[None, :]
        pp = a[:, None]
        # E = e_iq - e_ip:  EᵀQE = C[iqiq] + C[ipip] - C[iqip] - C[ipiq]
        cross = entries(self.pw, ii, qq, ii, pp) + entries(self.pw, ii, pp, ii, qq)
        quad = self.diag + self.diag[rows, a][:, None] - cross
        delta = self.G - self.G[rows, a][:, None] + self.lam * quad
        delta[rows, a] = 0.0
        if self.rule == "le":
            used = np.zeros(self.G.shape[1], bool)
            used[a] = True
            delta[:, used] = np.inf
            delta[rows, a] = 0.0
        return delta

    def swap_deltas(self) -> np.ndarray:
        """``delta[r, s]``: change of swapping the labels of x_r and x_s (+inf unless r < s
        and the labels differ)."""
        a = self.a
        Ga = self.G.take(a, axis=1)  # Ga[u, v] = G[u, a_v]
        gd = np.diagonal(Ga)
        delta = Ga + Ga.T
        delta -= gd[:, None]
        delta -= gd[None, :]
        if self.lam != 0.0:
            delta += self.lam * self._swap_quad(a)
        delta += self.upper_mask  # +inf on and below the diagonal
        if self.rule is None:
            delta[a[:, None] == a[None, :]] = np.inf  # same label: not a move
        return delta

    def _swap_quad(self, a: np.ndarray) -> np.ndarray:
        """``EᵀQE`` of every swap: ``E = (e_r - e_s) ⊗ (e_{a_s} - e_{a_r})``."""
        pw = self.pw
        if isinstance(pw, KoopmansBeckmann):
            # C = A ⊗ B factorises: EᵀQE = (cᵀ A c)(dᵀ B d), c = e_r - e_s, d = e_q - e_p.
            Ba = pw.B.take(a, axis=0).take(a, axis=1)
            bd = np.diagonal(Ba)
            beta = Ba + Ba.T
            np.subtract(bd[:, None] + bd[None, :], beta, out=beta)
            return self.alpha * beta
        # 16 entries C[u, x, v, y], u, v in {r, s}, x, y their labels, signed.
        n = a.size
        R = np.broadcast_to(np.arange(n)[:, None], (n, n))
        S = R.T
        aR, aS = a[R], a[S]
        I = np.stack([R, R, S, S])
        J = np.stack([aS, aR, aR, aS])
        sgn = np.array([1.0, -1.0, 1.0, -1.0])
        vals = entries(pw, I[:, None], J[:, None], I[None, :], J[None, :])  # (4, 4, n, n)
        return np.einsum("uvrs,u,v->rs", vals, sgn, sgn)

    def apply(self, m: np.ndarray, n: np.ndarray, w: np.ndarray, new_a: np.ndarray) -> None:
        """Apply ``P += sum_k w_k e_{m_k n_k}`` (a move) and update G by its columns of C."""
        if self.lam != 0.0:
            upd = column_sum(self.pw, m, n, w)
            upd += upd if self.sym else row_sum(self.pw, m, n, w)
            self.G += self.lam * upd
        self.a = new_a

    # ------------------------------------------------------------------ the descent
    def run(self, assignment, *, max_moves: int | None = None,
            deadline: float | None = None) -> LocalSearchOutcome:
        """Descend from ``assignment`` (see :func:`local_search`); ``deadline`` is absolute
        ``time.perf_counter()`` time."""
        problem = self.problem
        a0 = problem.check_assignment(assignment)
        n_x, n_y = problem.shape
        use_reassign = self.rule != "eq"
        use_swaps = n_x >= 2
        self.a = a0.copy()
        self.refresh()
        value = start_value = problem.objective(a0)
        moves = since_refresh = 0
        timed_out = move_limit = False
        while True:
            if deadline is not None and time.perf_counter() >= deadline:
                timed_out = True
                break
            if max_moves is not None and moves >= max_moves:
                move_limit = True
                break
            best, kind, where = 0.0, None, None
            if use_reassign:
                d = self.reassign_deltas()
                k = int(np.argmin(d))
                if d.flat[k] < best:
                    best, kind, where = float(d.flat[k]), "reassign", divmod(k, n_y)
            if use_swaps:
                d = self.swap_deltas()
                k = int(np.argmin(d))
                if d.flat[k] < best:
                    best, kind, where = float(d.flat[k]), "swap", divmod(k, n_x)
            if kind is None or best >= -improvement_tolerance(value):
                if since_refresh == 0:
                    break  # verdict taken on an exact gradient
                self.refresh()
                since_refresh = 0
                continue
            a = self.a.copy()
            if kind == "reassign":
                i, q = where
                p = a[i]
                a[i] = q
                self.apply(np.array([i, i]), np.array([q, p]), np.array([1.0, -1.0]), a)
            else:
                r, s = where
                p, q = a[r], a[s]
                a[r], a[s] = q, p
                self.apply(np.array([r, r, s, s]), np.array([q, p, p, q]),
                           np.array([1.0, -1.0, 1.0, -1.0]), a)
            value += best
            moves += 1
            since_refresh += 1
            if since_refresh >= REFRESH:
                self.refresh()
                since_refresh = 0
        final = self.a
        # Every applied move had a negative change on the exact quadratic, so the objective
        # cannot have risen; this only guards against a wrong C accessor of a new form.
        if moves and problem.objective(final) > start_value + improvement_tolerance(start_value):
            raise RuntimeError("local search raised the objective: inconsistent C accessors")
        return LocalSearchOutcome(final, moves, timed_out, move_limit)


def _check_limits(max_moves, time_limit, deadline) -> float | None:
    if max_moves is not None:
        if isinstance(max_moves, bool) or not isinstance(max_moves, int | np.integer):
            raise TypeError(f"max_moves must be an integer or None, got {max_moves!r}")
        if max_moves < 0:
            raise ValueError(f"max_moves must be >= 0, got {max_moves}")
    if time_limit is not None:
        end = time.perf_counter() + check_time_limit(time_limit)
        deadline = end if deadline is None else min(deadline, end)
    return deadline


def local_search_info(problem: QAPProblem, assignment, *, max_moves: int | None = None,
                      time_limit: float | None = None,
                      deadline: float | None = None) -> LocalSearchOutcome:
    """Best-improvement local search from ``assignment``; see :func:`local_search`.

    Parameters
    ----------
    deadline : float, optional
        Absolute ``time.perf_counter()`` value at which to stop (combined with ``time_limit``
        by taking the earlier); lets a solver share one clock across phases.

    Returns
    -------
    LocalSearchOutcome
    """
    deadline = _check_limits(max_moves, time_limit, deadline)
    return LocalSearch(problem).run(assignment, max_moves=max_moves, deadline=deadline)


def local_search(problem: QAPProblem, assignment, *, max_moves: int | None = None,
                 time_limit: float | None = None) -> np.ndarray:
    """Refine ``assignment`` by best-improvement descent until no move improves it.

    Parameters
    ----------
    problem : QAPProblem
        The problem.
    assignment : array_like of int, shape (n_x,)
        A feasible start.
    max_moves : int, optional
        Stop after this many improving moves (default: run to a local optimum; the search
        always terminates because every move lowers the objective of a finite set).
    time_limit : float, optional
        Seconds; the best assignment so far is returned when it runs out.

    Returns
    -------
    ndarray of int
        An assignment with objective no higher than the start's: a local optimum of the
        neighbourhood of the constraint set (see the module docstring) unless a limit stopped
        it.
    """
    return local_search_info(problem, assignment, max_moves=max_moves,
                             time_limit=time_limit).assignment


# --------------------------------------------------------------------------- the solver
def solve_local_search(problem: QAPProblem, *, time_limit=None, seed=None, assignment=None,
                       restarts: int = 0, max_moves: int | None = None) -> SolverOutput:
    """Local search from a given assignment or from :func:`cheap_start`, plus random restarts.

    Parameters
    ----------
    assignment : array_like of int, optional
        The start. Default: :func:`cheap_start` (the LMO vertex at the linear start).
    restarts : int
        Additional starts from uniformly random assignments (seeded by ``seed``); the best
        local optimum is returned.
    max_moves : int, optional
        Improving moves allowed per start.

    Returns
    -------
    SolverOutput
        Status ``feasible`` (no bound is proven) or ``time_limit``.
    """
    if isinstance(restarts, bool) or not isinstance(restarts, int | np.integer):
        raise TypeError(f"restarts must be an integer, got {restarts!r}")
    if restarts < 0:
        raise ValueError(f"restarts must be >= 0, got {restarts}")
    _check_limits(max_moves, None, None)
    deadline = None if time_limit is None else time.perf_counter() + float(time_limit)
    rng = np.random.default_rng(seed)
    start = cheap_start(problem) if assignment is None else problem.check_assignment(assignment)
    searcher = LocalSearch(problem)
    best_a, best_v = None, np.inf
    timed_out = False
    total_moves = 0
    runs = 0
    for k in range(1 + int(restarts)):
        if k > 0:
            if deadline is not None and time.perf_counter() >= deadline:
                timed_out = True
                break
            start = random_assignment(problem, rng)
        out = searcher.run(start, max_moves=max_moves, deadline=deadline)
        runs += 1
        total_moves += out.moves
        v = problem.objective(out.assignment)
        if v < best_v:
            best_a, best_v = out.assignment, v
        if out.timed_out:
            timed_out = True
            break
    status = "time_limit" if timed_out else "feasible"
    return SolverOutput(best_a, None, status, None, {"starts": runs, "moves": total_moves})
