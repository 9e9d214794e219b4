"""Label pruning with a proof: drop labels (i, j) that no optimal assignment can use.

For a feasible value ``U`` (an incumbent), any label whose lower bound exceeds U is in no
optimum; removing it and every RLT column that uses it shrinks the linear model by orders of
magnitude when the descriptors discriminate (the paper's "utilizing the problem structure to
diminish the space of possible solutions").

The bound is of Gilmore--Lawler type. Write the objective with the unary cost
``u(i,j) = b_ij + λ C[i,j,i,j]`` and the symmetrised pair cost
``S(i,j,m,n) = C[i,j,m,n] + C[m,n,i,j]``:

    Dis(a) = Σ_i u(i, a_i) + λ Σ_{i<m} S(i, a_i, m, a_m).

Fix ``a_i = j``. Every pair (i, m) is then a function of ``a_m`` alone, and every other pair
(m, m') is split in halves between m and m' and bounded by its best partner label:

    Dis(a) ≥ u(i,j) + Σ_{m≠i} H_ij(m, a_m),
    H_ij(m,n) = u(m,n) + λ S(i,j,m,n) + (λ/2) Σ_{m'∉{i,m}} min_{n'} S(m,n,m',n').

Minimising the right-hand side over the other points -- independently for many-to-one, by a
linear assignment avoiding column j for bijective/injective -- gives ``LB(i, j)``. Only labels
still allowed enter the minima, so pruning is iterated: each round's survivors tighten the
next round's bounds, until nothing changes. Labels of the incumbent are never pruned (its
value is U, so its labels' bounds are <= U up to round-off).

:func:`prove_labels` packages the pruning the solvers share (``pruned-milp``'s, then ``cvxpy``
and ``sdp`` before their SDP): an incumbent, the stronger min-sum diffusion label bounds of
:mod:`qapcorr.solvers.dual_bounds` (:func:`diffusion_prune`), and the kept labels as a
:class:`Pruning`. Its certificate: every assignment using a dropped label costs more than the
incumbent's ``U``, so the kept labels contain every optimum, and a lower bound proven for the
assignments inside them is one for the whole problem (``min(U, bound)`` clips its round-off).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..core.pairwise import MetricDistortion
from ..core.problem import QAPProblem
from ..core.result import GAP_TOL
from .base import find_incumbent, time_left
from .dual_bounds import MinSumDiffusion

__all__ = ["label_lower_bounds", "prune_labels", "pair_tensor", "diffusion_prune",
           "prove_labels", "pruning_for", "Pruning", "PRUNE_SHARE"]

_BIG = 1e300


def _pair_tensor(problem: QAPProblem) -> np.ndarray:
    """``S[i, m, j, n] = C[i,j,m,n] + C[m,n,i,j]`` for i != m (zero on the diagonal i == m)."""
    n_x, n_y = problem.shape
    ii, mm = np.meshgrid(np.arange(n_x), np.arange(n_x), indexing="ij")
    ii, mm = ii.ravel(), mm.ravel()
    blocks = problem.pairwise.pair_blocks(ii, mm)
    if isinstance(problem.pairwise, MetricDistortion):
        blocks *= 2.0  # exactly symmetric (its distance matrices are symmetrised on input)
    else:
        blocks = blocks + problem.pairwise.pair_blocks(mm, ii).transpose(0, 2, 1)
    S = blocks.reshape(n_x, n_x, n_y, n_y)
    S[np.arange(n_x), np.arange(n_x)] = 0.0
    if problem.constraints.column_rule is not None:
        # Two points never share a label: those products are infeasible, not cheap.
        S[:, :, np.arange(n_y), np.arange(n_y)] = _BIG
        S[np.arange(n_x), np.arange(n_x)] = 0.0
    return S


def label_lower_bounds(problem: QAPProblem, allowed: np.ndarray | None = None,
                       S: np.ndarray | None = None) -> np.ndarray:
    """``LB[i, j]``: a lower bound on ``Dis`` of every feasible assignment with ``a_i = j``.

    Parameters
    ----------
    allowed : ndarray of bool, shape (n_x, n_y), optional
        Restrict every assignment to these labels (bounds of disallowed labels are +inf).
    S : ndarray, optional
        The pair tensor of :func:`pair_tensor`, to reuse across rounds.

    Notes
    -----
    Memory is ``n_x² n_y²`` floats for S (20x40: 5 MB; 50x100: 200 MB).
    """
    n_x, n_y = problem.shape
    lam = problem.lam
    allowed = np.ones((n_x, n_y), bool) if allowed is None else np.asarray(allowed, bool)
    S = _pair_tensor(problem) if S is None else S
    diag = problem.pairwise.pair_blocks(np.arange(n_x), np.arange(n_x))
    u = problem.b + lam * np.diagonal(diag, axis1=1, axis2=2)  # (n_x, n_y)
    u = np.where(allowed, u, np.inf)
    # Mn[m, n, m'] = min over allowed n' of S(m, n, m', n')
    S_allowed = np.where(allowed[None, :, None, :], S, np.inf)  # mask n' by m' = axis 1
    Mn = S_allowed.min(axis=3).transpose(0, 2, 1)  # (m, n, m')
    Mn[np.arange(n_x), :, np.arange(n_x)] = 0.0
    Mn = np.minimum(Mn, _BIG)
    R = Mn.sum(axis=2)  # (m, n)
    permutation_like = problem.constraints.column_rule is not None
    LB = np.full((n_x, n_y), np.inf)
    for i in range(n_x):
        js = np.flatnonzero(allowed[i])
        if js.size == 0:
            continue
        # H[j, m, n] = u(m,n) + λ S(i,j,m,n) + (λ/2)(R(m,n) - Mn(m,n,i))
        T = S[i][:, js, :].transpose(1, 0, 2)  # (|js|, m, n): S(i, j, m, n)
        H = u[None] + lam * T + 0.5 * lam * (R - Mn[:, :, i])[None]
        H = np.delete(H, i, axis=1)  # other points only
        if not permutation_like:
            LB[i, js] = u[i, js] + H.min(axis=2).sum(axis=1)
            continue
        for k, j in enumerate(js):
            Hk = np.delete(H[k], j, axis=1)  # column j is taken by i
            Hk = np.minimum(Hk, _BIG)
            if Hk.shape[0] > Hk.shape[1]:
                continue  # no room for the other points: (i, j) infeasible
            r, c = linear_sum_assignment(Hk)
            LB[i, j] = u[i, j] + Hk[r, c].sum()
    LB[LB >= _BIG / 10] = np.inf
    return LB


def pair_tensor(problem: QAPProblem) -> np.ndarray:
    """The symmetrised pair-cost tensor used by the bounds (compute once, pass to both)."""
    return _pair_tensor(problem)


def prune_labels(problem: QAPProblem, upper: float, incumbent: np.ndarray | None = None,
                 max_rounds: int = 20, rtol: float = 1e-9,
                 S: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Labels that may occur in an assignment of value ``<= upper``.

    Parameters
    ----------
    upper : float
        The value of a feasible assignment (an incumbent).
    incumbent : ndarray, optional
        That assignment: its labels are always kept.
    max_rounds : int
        Rounds of bound tightening.
    rtol : float
        A label is dropped only when its bound exceeds ``upper`` by more than
        ``rtol * max(1, |upper|)`` (round-off must never cut an optimum).
    S : ndarray, optional
        The pair tensor of :func:`pair_tensor`.

    Returns
    -------
    allowed : ndarray of bool, shape (n_x, n_y)
    info : dict
        ``rounds``, ``kept`` (labels per point), ``min_pruned_bound`` (the smallest bound of a
        dropped label: a proven lower bound on any solution outside the kept set), ``bound``
        (a proven lower bound on the optimum) and ``first_bounds`` (the label bounds of the
        first round, on the full label set).
    """
    n_x, n_y = problem.shape
    allowed = np.ones((n_x, n_y), bool)
    S = _pair_tensor(problem) if S is None else S
    tol = rtol * max(1.0, abs(upper))
    min_pruned = np.inf
    rounds = 0
    LB = None
    for rounds in range(1, max_rounds + 1):
        LB = label_lower_bounds(problem, allowed, S)
        if rounds == 1:
            first = LB
        drop = allowed & (LB > upper + tol)
        if incumbent is not None:
            drop[np.arange(n_x), np.asarray(incumbent)] = False
        if not drop.any():
            break
        min_pruned = min(min_pruned, float(LB[drop].min()))
        allowed &= ~drop
    # Any assignment inside the kept labels is worth at least max_i min_j LB(i, j); any other
    # one uses a dropped label, so is worth at least min_pruned.
    inside = float(np.max(np.min(np.where(allowed, LB, np.inf), axis=1)))
    info = {"rounds": rounds, "kept": allowed.sum(axis=1).tolist(),
            "kept_total": int(allowed.sum()), "min_pruned_bound": min_pruned,
            "bound": min(inside, min_pruned), "first_bounds": first}
    return allowed, info


def diffusion_prune(dual: MinSumDiffusion, LB0: np.ndarray, U: float, a0: np.ndarray,
                    tol: float, rounds: int, max_sweeps: int, time_limit: float | None,
                    start: float) -> tuple[np.ndarray, dict]:
    """Labels whose diffusion bound stays within ``U + tol``, tightened over ``rounds``.

    Every label outside the returned mask has a bound above U, so the dual bound of the whole
    model (restricted or not) stays a bound on the optimum. ``time_limit`` counts from
    ``start``; each round may take a fifth of what is left.
    """
    rows = np.arange(len(a0))
    allowed = LB0 <= U + tol
    allowed[rows, a0] = True
    for _ in range(rounds):  # tighten the bound on the survivors, prune again
        dual.restrict(allowed)
        dual.run(max_sweeps, time_limit=None if time_limit is None
                 else 0.2 * time_left(time_limit, start), target=U - tol)
        keep = allowed & (dual.label_bounds() <= U + tol)
        keep[rows, a0] = True
        if keep.sum() == allowed.sum():
            break
        allowed = keep
    return allowed, {"kept_total": int(allowed.sum()), "rounds": dual.sweeps,
                     "min_pruned_bound": np.inf, "bound": dual.bound()}


@dataclass(frozen=True)
class Pruning:
    """Labels kept by a proven pruning, and its certificate.

    Attributes
    ----------
    allowed : ndarray of bool, shape (n_x, n_y)
        The kept labels: every assignment using another one costs more than ``upper``.
    incumbent : ndarray
        The feasible assignment pruned against (its labels are kept).
    upper : float
        Its objective ``U``.
    dual_bound : float
        The diffusion dual bound on the whole problem (diagnostic).
    seconds : float
        Wall time of the incumbent and the pruning.
    sweeps : int
        Diffusion sweeps run.
    """

    allowed: np.ndarray
    incumbent: np.ndarray
    upper: float
    dual_bound: float
    seconds: float
    sweeps: int

    @property
    def keep(self) -> np.ndarray:
        """The kept labels as flat row-major indices of ``x = vec(P)``."""
        return np.flatnonzero(self.allowed.ravel())

    def cap(self, bound: float | None) -> float | None:
        """A bound proven on the kept labels as a bound on the whole problem.

        Every assignment outside them costs more than ``upper``, so ``min(upper, bound)`` is a
        bound on all of them. (The kept labels hold every optimum, so ``bound`` alone already
        is one; the min only clips a tolerance's excess over the incumbent they contain.)
        """
        return None if bound is None else min(float(bound), self.upper)

    def extra(self) -> dict:
        """The ``extra`` entries a pruned solve reports."""
        return {"labels_kept": int(self.allowed.sum()), "labels_total": int(self.allowed.size),
                "prune_s": self.seconds, "incumbent_objective": self.upper,
                "prune_dual_bound": self.dual_bound, "prune_sweeps": self.sweeps}


#: Share of a solver's time limit its pruning may take (a pruning cut short keeps more labels).
PRUNE_SHARE = 0.2


def pruning_for(problem: QAPProblem, prune: bool, *, seed=None,
                time_limit: float | None = None) -> Pruning | None:
    """:func:`prove_labels` with :data:`PRUNE_SHARE` of ``time_limit``, or None without
    ``prune`` (what ``cvxpy`` and ``sdp`` run before their SDP)."""
    if not prune:
        return None
    return prove_labels(problem, seed=seed,
                        time_limit=None if time_limit is None else PRUNE_SHARE * time_limit)


def prove_labels(problem: QAPProblem, *, incumbent=None, seed=None,
                 time_limit: float | None = None, incumbent_solver: str = "frank-wolfe",
                 max_sweeps: int = 500, rounds: int = 3) -> Pruning:
    """An incumbent and the labels no assignment cheaper than it can use.

    Parameters
    ----------
    incumbent : array_like, optional
        A feasible assignment to prune against (else ``incumbent_solver`` computes one,
        deterministic for a given ``seed``).
    time_limit : float, optional
        Budget of the whole pruning: a tenth for the incumbent, the diffusion a share of the
        rest per round. A budget cut short prunes less, never wrongly.
    max_sweeps, rounds : int
        Diffusion sweeps per bound computation, and rounds of "restrict, tighten, prune".

    Examples
    --------
    >>> from qapcorr.core.synthetic import shape_like_instance
    >>> p, _ = shape_like_instance(5, 10, seed=0)
    >>> pr = prove_labels(p, seed=0)
    >>> bool(pr.allowed[range(5), pr.incumbent].all()), pr.allowed.shape
    (True, (5, 10))
    """
    start = time.perf_counter()
    if incumbent is not None:
        a0 = problem.check_assignment(incumbent)
    else:
        a0 = find_incumbent(problem, solver=incumbent_solver, seed=seed,
                            time_limit=None if time_limit is None else 0.1 * time_limit)
    U = problem.objective(a0)
    tol = GAP_TOL * max(1.0, abs(U))
    dual = MinSumDiffusion(problem)
    dual.run(max_sweeps, target=U - tol,
             time_limit=None if time_limit is None else 0.3 * time_left(time_limit, start))
    allowed, info = diffusion_prune(dual, dual.label_bounds(), U, a0, tol, rounds, max_sweeps,
                                    time_limit, start)
    return Pruning(allowed, a0, U, info["bound"], time.perf_counter() - start, info["rounds"])
