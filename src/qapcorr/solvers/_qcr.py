"""Convexifying perturbations of the IQP from the dual of its Shor SDP relaxation (QCR, MIQCR).

The objective is ``f(x) = cᵀx + xᵀQ̃x`` over the row-major binaries ``x = vec(P)``, with
``c = vec(b)`` and ``Q̃ = λ·sym(Q)``. A *perturbation* adds terms that vanish on every feasible
assignment:

* ``u_l (x_l² - x_l)`` (binaries): the diagonal of QCR (Billionnet & Elloumi 2007);
* ``β_kl x_l (a_kᵀx - b_k)`` (products of the equality rows with the variables): MIQCR's
  "QCR for equality constraints" (Billionnet, Elloumi & Lambert 2012);
* ``2 w_lm x_l x_m`` on the pairs the constraints force to zero (two targets of one x; two
  sources of one y when each y is used at most once) -- the "gangster" entries of the QAP SDP
  of Zhao, Karisch, Rendl & Wolkowicz (1998). They span the row products, so this mode drops β.

The perturbed objective is ``xᵀP_πx + c_πᵀx`` with ``P_π = Q̃ + Diag(u) + W + sym(βᵀA)`` and
``c_π = c - u - βᵀb``. The dual of the Shor SDP (with the products as constraints) is

    max t  s.t.  M = [[-t - αᵀb - νᵀb_ub, ½gᵀ], [½g, P_π]] ⪰ 0,  ν ≥ 0,
    g = c_π + A_eqᵀα + A_ubᵀν,

and its optimal π makes ``P_π`` PSD with the continuous relaxation's bound equal to the SDP bound
(the QCR theorem). Every ``(t, π, α, ν)`` -- optimal or not -- gives a *certified* bound: on a
feasible assignment ``f(x) = (1, x)ᵀM(1, x) + t + (terms ≤ 0)`` and ``‖(1, x)‖² = 1 + n_x``, so
``f(x) ≥ t + (1 + n_x)·min(0, λ_min(M))``. The bound reported is that, with ``λ_min`` computed
in numpy from the rounded solver values (minus a margin for the eigensolver's round-off), so an
SDP solved to a tolerance never yields a bound above the optimum.

*Restricted* SDPs (``keep``): every function here also takes the flat indices ``K`` of the
variables allowed to be 1 (the others fixed to 0, e.g. labels removed by a proven pruning,
:mod:`qapcorr.solvers.pruning`). The SDP is then the one of ``x_K`` (order ``|K| + 1``): ``Q̃``
and ``c`` restricted to ``K``, the constraint rows to its columns, the forced zeros to its pairs.
Its certified bound holds for every feasible assignment using only labels in ``K`` (the
identity above holds with ``x_l = 0`` off ``K``, and still ``‖(1, x)‖² = 1 + n_x``); whether that
bounds the whole problem is for the caller's pruning certificate to say.
"""

from __future__ import annotations

import hashlib
import time
import warnings
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..core.constraints import LinearRows
from ..core.problem import DEFAULT_MAX_MEMORY, QAPProblem

#: The perturbations: diagonal only, plus the row products, plus the forced zeros.
MODES = ("qcr", "miqcr", "miqcr-gangster")
#: SDP solvers (through cvxpy); ``auto`` takes Clarabel for small matrices, SCS above.
SDP_SOLVERS = ("auto", "CLARABEL", "SCS")
#: Largest SDP matrix order given to Clarabel by ``auto``: its KKT system holds a dense block of
#: order ``n(n+1)/2`` per PSD cone, which outgrows memory and time beyond ~100.
CLARABEL_MAX_ORDER = 100

_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 8


@dataclass
class Perturbation:
    """The dual solution of the SDP: the perturbation and its certified bound.

    Attributes
    ----------
    mode : str
        One of :data:`MODES`.
    z : ndarray
        The dual variables stacked as ``[t, α, ν, u, w, β]`` (see :func:`dual_layout`).
    bound : float
        The certified lower bound on every feasible assignment's objective.
    sdp_value : float
        The SDP solver's own optimal value (may exceed the true bound by its tolerance).
    sdp_seconds : float
        Wall time of the SDP solve (0 when reused).
    sdp_solver, sdp_status : str
        Which solver ran, and its status.
    min_eig : float
        ``λ_min(M)`` at the solver's point (≥ 0 up to its tolerance).
    keep : list of int, optional
        The flat variable indices the SDP was solved on (None: all); ``bound`` then holds for
        the assignments using only those labels.
    """

    mode: str
    z: np.ndarray
    bound: float
    sdp_value: float
    sdp_seconds: float
    sdp_solver: str
    sdp_status: str
    min_eig: float
    keep: list[int] | None = None

    def to_dict(self) -> dict:
        """A plain dict (arrays as lists) that :func:`perturbation_from` accepts back."""
        return {"mode": self.mode, "z": np.asarray(self.z).tolist(), "bound": self.bound,
                "sdp_value": self.sdp_value, "sdp_seconds": self.sdp_seconds,
                "sdp_solver": self.sdp_solver, "sdp_status": self.sdp_status,
                "min_eig": self.min_eig, "keep": self.keep}


def symmetric_q(problem: QAPProblem, max_memory=DEFAULT_MAX_MEMORY) -> np.ndarray:
    """``sym(Q)`` without the entries ``i == m, j != n`` (zero on every feasible assignment:
    they only make Q more indefinite)."""
    n_x, n_y = problem.shape
    Q = problem.dense_q(max_memory)
    Q = 0.5 * (Q + Q.T)
    blocks = Q.reshape(n_x, n_y, n_x, n_y)
    for i in range(n_x):
        d = np.diag(blocks[i, :, i, :]).copy()
        blocks[i, :, i, :] = np.diag(d)
    return Q


def psd_shift(M: np.ndarray) -> float:
    """The smallest diagonal shift making ``M`` PSD, plus a margin relative to its entries."""
    lam_min = float(np.linalg.eigvalsh(M)[0]) if M.size else 0.0
    return max(0.0, -lam_min) + 1e-7 * max(1.0, float(np.abs(M).max(initial=0.0)))


def as_keep(keep) -> np.ndarray | None:
    """``keep`` as sorted unique flat indices (None stays None: every variable)."""
    return None if keep is None else np.unique(np.asarray(keep, dtype=np.int64))


def objective_matrices(problem: QAPProblem, max_memory=DEFAULT_MAX_MEMORY, keep=None):
    """``(Q̃, c)``: ``λ·sym(Q)`` without the same-row pairs (zero when feasible), ``vec(b)``;
    restricted to the variables ``keep`` when given."""
    Q, c = problem.lam * symmetric_q(problem, max_memory), problem.b.ravel().astype(float)
    keep = as_keep(keep)
    if keep is None:
        return Q, c
    return Q[np.ix_(keep, keep)], c[keep]


def restricted_rows(problem: QAPProblem, keep=None) -> LinearRows:
    """The constraint set's linear rows over the variables ``keep`` (all when None).

    Dropping columns is exact on the assignments using only ``keep``; a row left empty is
    vacuous for ``<=`` rows, and a pruning that keeps a feasible assignment never empties an
    equality row.
    """
    lin = problem.constraints.linear_rows(*problem.shape)
    keep = as_keep(keep)
    if keep is None:
        return lin
    return LinearRows(lin.A_eq[:, keep].tocsr(), lin.b_eq, lin.A_ub[:, keep].tocsr(), lin.b_ub)


def zero_pairs(problem: QAPProblem, keep=None) -> np.ndarray:
    """Index pairs ``(l, m)``, ``l < m``, with ``x_l x_m = 0`` on every feasible assignment
    (positions in ``keep`` when given: the pairs of two kept variables)."""
    pairs = _all_zero_pairs(problem)
    keep = as_keep(keep)
    if keep is None:
        return pairs
    pos = np.full(problem.n_x * problem.n_y, -1)
    pos[keep] = np.arange(len(keep))
    mapped = pos[pairs]
    return mapped[(mapped >= 0).all(axis=1)]


def _all_zero_pairs(problem: QAPProblem) -> np.ndarray:
    n_x, n_y = problem.shape
    idx = np.arange(n_x * n_y).reshape(n_x, n_y)
    groups = [idx[i] for i in range(n_x)]
    if problem.constraints.column_rule is not None:  # each y at most once
        groups += [idx[:, j] for j in range(n_y)]
    out = []
    for g in groups:
        r, s = np.triu_indices(len(g), 1)
        out.append(np.stack([g[r], g[s]], axis=1))
    return np.concatenate(out, axis=0)


def dual_layout(problem: QAPProblem, mode: str, keep=None) -> tuple[sp.csr_matrix, dict]:
    """``T`` with ``vec(M) = m0 + T z`` (row-major ``M``), and the slices of ``z`` by name
    (over the variables ``keep`` when given)."""
    lin = restricted_rows(problem, keep)
    N = lin.A_eq.shape[1]
    D = N + 1
    Aeq, Aub = lin.A_eq.tocoo(), lin.A_ub.tocoo()
    K, Kub = Aeq.shape[0], Aub.shape[0]
    pairs = zero_pairs(problem, keep) if mode == "miqcr-gangster" else np.zeros((0, 2), int)
    nb = K * N if mode == "miqcr" else 0
    sizes = {"t": 1, "alpha": K, "nu": Kub, "u": N, "w": len(pairs), "beta": nb}
    sl, pos = {}, 0
    for k, n in sizes.items():
        sl[k] = slice(pos, pos + n)
        pos += n
    rows, cols, vals = [], [], []

    def add(r, c, var, v, sym=True):
        r, c, var = np.atleast_1d(r), np.atleast_1d(c), np.atleast_1d(var)
        v = np.broadcast_to(np.asarray(v, dtype=float), r.shape)
        rows.append(r * D + c), cols.append(var), vals.append(v)
        off = r != c
        if sym and off.any():
            rows.append(c[off] * D + r[off]), cols.append(var[off]), vals.append(v[off])

    add(0, 0, sl["t"].start, -1.0)
    for A, b, name in ((Aeq, lin.b_eq, "alpha"), (Aub, lin.b_ub, "nu")):
        s = sl[name].start
        add(np.zeros(A.shape[0], int), np.zeros(A.shape[0], int), s + np.arange(A.shape[0]), -b)
        add(np.zeros(A.nnz, int), 1 + A.col, s + A.row, 0.5 * A.data)
    u = sl["u"].start + np.arange(N)
    add(1 + np.arange(N), 1 + np.arange(N), u, 1.0)
    add(np.zeros(N, int), 1 + np.arange(N), u, -0.5)
    if len(pairs):
        add(1 + pairs[:, 0], 1 + pairs[:, 1], sl["w"].start + np.arange(len(pairs)), 1.0)
    if nb:
        # β_kl x_l (a_kᵀx - b_k): ½A_km at (l, m) and (m, l); -½b_k at (0, l)
        Ad = lin.A_eq.toarray()
        for k in range(K):
            ms = np.flatnonzero(Ad[k])
            ll, mm = np.meshgrid(np.arange(N), ms, indexing="ij")
            var = sl["beta"].start + k * N + ll
            add(1 + ll.ravel(), 1 + mm.ravel(), var.ravel(), 0.5 * Ad[k, mm].ravel(), sym=False)
            add(1 + mm.ravel(), 1 + ll.ravel(), var.ravel(), 0.5 * Ad[k, mm].ravel(), sym=False)
            add(np.zeros(N, int), 1 + np.arange(N), var[:, 0], -0.5 * lin.b_eq[k])
    T = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(D * D, pos))
    return T, sl


def base_matrix(Q: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``m0``: ``M`` at ``z = 0`` (the unperturbed objective)."""
    N = len(c)
    M0 = np.zeros((N + 1, N + 1))
    M0[0, 1:] = M0[1:, 0] = 0.5 * c
    M0[1:, 1:] = Q
    return M0


def certified_bound(M: np.ndarray, t: float, n_x: int) -> tuple[float, float]:
    """``(bound, λ_min(M))``: ``t + (1 + n_x)·min(0, λ_min - margin)`` (see the module doc)."""
    lam = float(np.linalg.eigvalsh(M)[0])
    # eigvalsh is backward stable: the computed eigenvalues are exact for M + E with
    # ‖E‖ ≲ order·eps·‖M‖; forming M from z adds round-off of the same size.
    margin = 10 * M.shape[0] * np.finfo(float).eps * float(np.linalg.norm(M))
    return t + (1 + n_x) * min(0.0, lam - margin), lam


def perturbed(problem: QAPProblem, pert: Perturbation, Q, c):
    """``(P_π, c_π)`` of a perturbation: the perturbed objective ``xᵀP_πx + c_πᵀx`` (over the
    perturbation's ``keep``; ``Q, c`` from :func:`objective_matrices` with the same ``keep``)."""
    T, sl = dual_layout(problem, pert.mode, pert.keep)
    z = np.array(pert.z, dtype=float)
    M = (base_matrix(Q, c).ravel() + T @ z).reshape(len(c) + 1, len(c) + 1)
    lin = restricted_rows(problem, pert.keep)
    g = 2.0 * M[0, 1:]
    c_pi = g - lin.A_eq.T @ z[sl["alpha"]] - lin.A_ub.T @ z[sl["nu"]]
    return M[1:, 1:], np.asarray(c_pi).ravel()


def perturbation_from(problem: QAPProblem, value, mode: str) -> Perturbation:
    """Check and rebuild a perturbation given back by a caller (a dict from ``extra``).

    Its bound is certified again, on the variables of its ``keep`` (whether restricting to them
    is sound is the caller's pruning to prove).
    """
    if isinstance(value, Perturbation):
        value = value.to_dict()
    if not isinstance(value, dict) or "z" not in value or "mode" not in value:
        raise TypeError("perturbation must be a dict from a result's extra['perturbation'], "
                        f"got {type(value).__name__}")
    if value["mode"] != mode:
        raise ValueError(f"perturbation was computed for convexify={value['mode']!r}, "
                         f"not {mode!r}")
    keep = checked_keep(problem, value.get("keep"))
    T, _ = dual_layout(problem, mode, keep)
    z = np.asarray(value["z"], dtype=float)
    if z.shape != (T.shape[1],) or not np.all(np.isfinite(z)):
        raise ValueError(f"perturbation has {z.size} finite-checked values; this problem's "
                         f"{mode} needs {T.shape[1]} finite values")
    Q, c = objective_matrices(problem, keep=keep)
    M = (base_matrix(Q, c).ravel() + T @ z).reshape(len(c) + 1, len(c) + 1)
    # never trust a bound handed in: certify it again on this problem
    bound, lam = certified_bound(M, float(z[0]), problem.n_x)
    return Perturbation(mode, z, bound, float(value.get("sdp_value", bound)), 0.0,
                        str(value.get("sdp_solver", "given")), "reused", lam,
                        None if keep is None else keep.tolist())


def checked_keep(problem: QAPProblem, keep) -> np.ndarray | None:
    """A perturbation's ``keep`` checked as flat indices of this problem's variables."""
    if keep is None:
        return None
    arr = np.asarray(keep)
    N = problem.n_x * problem.n_y
    if arr.ndim != 1 or arr.size == 0 or not np.issubdtype(arr.dtype, np.integer) \
            or arr.min() < 0 or arr.max() >= N:
        raise ValueError(f"perturbation's keep must be flat variable indices in [0, {N})")
    return as_keep(arr)


def _key(problem: QAPProblem, Q, c, mode, sdp_solver, options, keep) -> str:
    h = hashlib.sha1()
    for arr in (Q, c, np.array([]) if keep is None else keep):
        h.update(np.ascontiguousarray(arr).tobytes())
    h.update(b"all" if keep is None else b"keep")
    h.update(repr((problem.shape, problem.constraints.name, mode, sdp_solver,
                   sorted((options or {}).items()))).encode())
    return h.hexdigest()


def solve_sdp_dual(problem: QAPProblem, mode: str = "miqcr-gangster", *,
                   sdp_solver: str = "auto", time_limit: float | None = None,
                   options: dict | None = None, verbose: bool = False,
                   max_memory=DEFAULT_MAX_MEMORY, primal: bool = False, keep=None):
    """The SDP dual's perturbation (cached per problem and mode), and the SDP's primal ``x``.

    Returns ``(Perturbation, x)`` with ``x`` the first column of the SDP matrix (None unless
    ``primal``, or when the solver returned none). ``None`` as the perturbation when the solver
    gave no point within ``time_limit``. With ``keep`` (flat indices), the SDP of those
    variables only (the module docstring): ``x`` then has ``len(keep)`` entries.
    """
    import cvxpy as cp

    if mode not in MODES:
        raise ValueError(f"SDP perturbation must be one of {MODES}, got {mode!r}")
    if sdp_solver not in SDP_SOLVERS:
        raise ValueError(f"sdp_solver must be one of {SDP_SOLVERS}, got {sdp_solver!r}")
    keep = as_keep(keep)
    Q, c = objective_matrices(problem, max_memory, keep)
    key = _key(problem, Q, c, mode, sdp_solver, options, keep)
    if key in _CACHE and not (primal and _CACHE[key][1] is None):
        _CACHE.move_to_end(key)
        pert, x = _CACHE[key]
        # a cache hit says so by its zero time only: the result is otherwise the same
        return Perturbation(**{**pert.__dict__, "sdp_seconds": 0.0}), x
    start = time.perf_counter()
    D = len(c) + 1
    T, sl = dual_layout(problem, mode, keep)
    m0 = base_matrix(Q, c)
    name = sdp_solver
    if name == "auto":
        name = "CLARABEL" if D <= CLARABEL_MAX_ORDER else "SCS"
    z = cp.Variable(T.shape[1])
    M = cp.reshape(m0.ravel() + T @ z, (D, D), order="C")
    psd = M >> 0
    cons = [psd]
    if sl["nu"].stop > sl["nu"].start:
        cons.append(z[sl["nu"]] >= 0)
    prob = cp.Problem(cp.Maximize(z[0]), cons)
    opts = dict(options or {})
    if time_limit is not None:
        key_t = "time_limit_secs" if name == "SCS" else "time_limit"
        opts.setdefault(key_t, max(0.1, float(time_limit)))
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            prob.solve(solver=name, verbose=verbose, **opts)
    except cp.error.SolverError:
        return None, None
    seconds = time.perf_counter() - start
    if z.value is None:
        return None, None
    zv = np.asarray(z.value, dtype=float).copy()
    zv[sl["nu"]] = np.maximum(zv[sl["nu"]], 0.0)
    Mv = (m0.ravel() + T @ zv).reshape(D, D)
    bound, lam = certified_bound(Mv, float(zv[0]), problem.n_x)
    pert = Perturbation(mode, zv, bound, float(zv[0]), seconds, name, str(prob.status), lam,
                        None if keep is None else keep.tolist())
    x = None
    if primal and psd.dual_value is not None:
        Y = np.asarray(psd.dual_value, dtype=float)
        x = Y[1:, 0] / Y[0, 0] if Y[0, 0] > 1e-12 else np.diag(Y)[1:]
    _CACHE[key] = (pert, x)
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return pert, x


def round_sdp(problem: QAPProblem, x, *, deadline: float | None = None, keep=None):
    """``(assignment, local-search moves, timed out)``: the SDP's ``x`` rounded, then improved.

    ``x`` (the first column of the SDP matrix, ``≈ vec(P)`` when the SDP is tight; over the
    variables ``keep`` when given, zero elsewhere) is rounded by the constraint set's nearest
    vertex (linear assignment for the permutation-like sets, row-wise argmax for
    many-to-one), then refined by best-improvement local search.
    """
    from .local_search import local_search_info

    X = np.clip(scatter(problem, x, keep).reshape(problem.shape), 0.0, 1.0)
    ls = local_search_info(problem, problem.constraints.round(X), deadline=deadline)
    return ls.assignment, ls.moves, ls.timed_out


def scatter(problem: QAPProblem, x, keep=None) -> np.ndarray:
    """A vector over the variables ``keep`` as one over all ``n_x·n_y`` (zeros elsewhere)."""
    x = np.asarray(x, dtype=float)
    keep = as_keep(keep)
    if keep is None:
        return x
    full = np.zeros(problem.n_x * problem.n_y)
    full[keep] = x
    return full
