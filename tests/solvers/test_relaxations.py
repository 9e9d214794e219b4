"""The relaxation solvers (spectral, frank-wolfe, lp) and the local search, with real solvers.

Complements the conformance suite: option variants (relaxation alone vs + local search,
restarts, starts), the lp bound against brute force over many seeds, local optimality checked
by enumerating every move, the Frank--Wolfe iterates (monotone, inside the polytope, products
carried correctly), determinism, limits and option errors, the two paths of the L1 product, and
the equivalence with scipy's FAQ on QAPLIB.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

import qapcorr
from qapcorr import QAPProblem
from qapcorr.core.pairwise import _l1_matvec
from qapcorr.solvers.frank_wolfe import QuadraticRelaxation, frank_wolfe
from qapcorr.solvers.local_search import (
    LocalSearch,
    improvement_tolerance,
    local_search,
    local_search_info,
)
from qapcorr.solvers.spectral import leading_eigenvector
from qapcorr.solvers.starts import linear_start, random_assignment, random_start

from ..conftest import FORMS, SIZES, random_problem

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data"
RELAXATIONS = ["spectral", "frank-wolfe", "lp", "local-search"]

_BRUTE: dict = {}


def brute(p: QAPProblem) -> float:
    key = (p.name, p.constraints.name)
    if key not in _BRUTE:
        _BRUTE[key] = qapcorr.solve(p, "brute").objective
    return _BRUTE[key]


def neighbours(p: QAPProblem, a: np.ndarray):
    """Every assignment one move away (swaps; reassignments unless bijective)."""
    n_x, n_y = p.shape
    rule = p.constraints.column_rule
    for r in range(n_x):
        for s in range(r + 1, n_x):
            if a[r] != a[s]:
                b = a.copy()
                b[r], b[s] = a[s], a[r]
                yield b
    if rule != "eq":
        for i in range(n_x):
            for q in range(n_y):
                if q != a[i] and not (rule == "le" and q in a):
                    b = a.copy()
                    b[i] = q
                    yield b


def make(form, cons, n_x, n_y, seed):
    """conftest's forms plus two more: asymmetric Koopmans--Beckmann (Q not symmetric, with
    negative entries) and the square-loss metric."""
    rng = np.random.default_rng(seed)
    if form == "asymmetric-kb":
        return QAPProblem.from_koopmans_beckmann(
            rng.normal(size=(n_x, n_x)), rng.normal(size=(n_y, n_y)), rng.random((n_x, n_y)),
            lam=0.7, constraints=cons, name=f"asym-{seed}")
    if form == "metric-l2":
        X, Y = rng.random((n_x, 3)), rng.random((n_y, 3))
        d = lambda Z: np.linalg.norm(Z[:, None] - Z[None], axis=2)  # noqa: E731
        return QAPProblem.from_metric(d(X), d(Y), rng.random((n_x, n_y)), lam=0.5, loss="l2",
                                      constraints=cons, name=f"l2-{seed}")
    return random_problem(form, cons, n_x, n_y, seed=seed)


EXTRA_FORMS = FORMS + ["asymmetric-kb", "metric-l2"]


# --------------------------------------------------------------------------- every relaxation
@pytest.mark.parametrize("solver", RELAXATIONS)
@pytest.mark.parametrize("form", EXTRA_FORMS)
@pytest.mark.parametrize("cons,n_x,n_y", SIZES)
def test_feasible_and_objective_recomputed(solver, form, cons, n_x, n_y):
    p = make(form, cons, n_x, n_y, seed=3)
    variants = [{}, {"local_search": False}] if solver != "local-search" else [{}, {"restarts": 3}]
    opt = brute(p)
    for opts in variants:
        r = qapcorr.solve(p, solver, seed=1, **opts)
        assert p.constraints.is_feasible(r.assignment, n_y)
        assert r.objective == pytest.approx(p.objective(r.assignment), rel=1e-12, abs=1e-12)
        assert r.objective >= opt - 1e-9 * max(1.0, abs(opt))
        assert r.status in ("feasible", "optimal")
        if opts.get("local_search", True):
            # a refined result is a local optimum: no single move improves it
            tol = improvement_tolerance(r.objective)
            assert all(p.objective(b) >= r.objective - tol for b in neighbours(p, r.assignment))


@pytest.mark.parametrize("form", EXTRA_FORMS)
@pytest.mark.parametrize("cons,n_x,n_y", SIZES)
def test_lp_bound_below_brute_force(form, cons, n_x, n_y):
    for seed in range(4):
        p = make(form, cons, n_x, n_y, seed=100 + seed)
        r = qapcorr.solve(p, "lp")
        opt = brute(p)
        assert r.bound is not None
        assert r.bound <= opt + 1e-7 * max(1.0, abs(opt))
        assert r.objective >= opt - 1e-9 * max(1.0, abs(opt))
        if r.status == "optimal":
            assert r.objective == pytest.approx(opt, rel=1e-9, abs=1e-9)


def test_lp_is_tight_and_optimal_on_a_descriptor_driven_instance():
    # Good descriptors (b almost decides) make the RLT LP integral: lp proves optimality.
    rng = np.random.default_rng(4)
    Y = rng.random((6, 3))
    X = Y[[4, 1, 3, 0]] + 0.01 * rng.normal(size=(4, 3))
    dist = lambda Z: np.linalg.norm(Z[:, None] - Z[None], axis=2)  # noqa: E731
    b = np.linalg.norm(X[:, None] - Y[None], axis=2)
    p = QAPProblem.from_metric(dist(X), dist(Y), b, lam=0.3, constraints="many-to-one")
    r = qapcorr.solve(p, "lp", local_search=False)
    assert r.extra["lp_integral"]
    assert r.status == "optimal"
    assert r.objective == pytest.approx(brute(p), rel=1e-9)
    assert list(r.assignment) == [4, 1, 3, 0]


# --------------------------------------------------------------------------- local search
@pytest.mark.parametrize("form", EXTRA_FORMS)
@pytest.mark.parametrize("cons,n_x,n_y", SIZES + [("many-to-one", 6, 8), ("injective", 5, 8)])
def test_local_search_improves_to_a_local_optimum(form, cons, n_x, n_y):
    for seed in range(3):
        p = make(form, cons, n_x, n_y, seed=200 + seed)
        rng = np.random.default_rng(seed)
        for _ in range(3):
            start = random_assignment(p, rng)
            out = local_search_info(p, start)
            a = out.assignment
            assert p.constraints.is_feasible(a, n_y)
            assert out.local_optimum
            f0, f = p.objective(start), p.objective(a)
            assert f <= f0 + 1e-12 * max(1.0, abs(f0))
            assert (out.moves == 0) == np.array_equal(a, start)
            tol = improvement_tolerance(f)
            worst = min(p.objective(b) - f for b in neighbours(p, a))
            assert worst >= -tol, f"improving move of {worst} left"


def test_local_search_limits_and_errors():
    p = random_problem("koopmans-beckmann", "bijective", 6, 6, seed=5)
    start = np.arange(6)
    out = local_search_info(p, start, max_moves=1)
    assert out.moves <= 1
    assert local_search_info(p, start, max_moves=0).assignment.tolist() == start.tolist()
    assert p.objective(local_search(p, start)) <= p.objective(start)
    with pytest.raises(ValueError, match="max_moves"):
        local_search(p, start, max_moves=-1)
    with pytest.raises(TypeError, match="max_moves"):
        local_search(p, start, max_moves=1.5)
    with pytest.raises(ValueError, match="time_limit"):
        local_search(p, start, time_limit=0)
    with pytest.raises(ValueError, match="not feasible"):
        local_search(p, np.zeros(6, dtype=int))
    with pytest.raises(TypeError, match="QAPProblem"):
        LocalSearch("chr12a")


def test_local_search_solver_from_a_given_assignment():
    p = random_problem("metric", "injective", 4, 6, seed=8)
    opt_a = qapcorr.solve(p, "brute").assignment
    r = qapcorr.solve(p, "local-search", assignment=opt_a)
    assert r.assignment.tolist() == opt_a.tolist()  # an optimum is a local optimum
    r = qapcorr.solve(p, "local-search", assignment=[5, 4, 3, 2], restarts=5, seed=3)
    assert r.extra["starts"] == 6
    with pytest.raises(ValueError, match="not feasible"):
        qapcorr.solve(p, "local-search", assignment=[0, 0, 1, 2])


# --------------------------------------------------------------------------- Frank-Wolfe
def _in_polytope(p: QAPProblem, P: np.ndarray, atol: float = 1e-8) -> bool:
    rows, cols = P.sum(axis=1), P.sum(axis=0)
    ok = P.min() >= -atol and np.allclose(rows, 1.0, atol=atol)
    rule = p.constraints.column_rule
    if rule == "eq":
        ok &= np.allclose(cols, 1.0, atol=atol)
    elif rule == "le":
        ok &= bool(cols.max() <= 1.0 + atol)
    return bool(ok)


@pytest.mark.parametrize("form", EXTRA_FORMS)
@pytest.mark.parametrize("cons,n_x,n_y", SIZES + [("injective", 5, 9)])
def test_frank_wolfe_monotone_and_inside_the_polytope(form, cons, n_x, n_y):
    p = make(form, cons, n_x, n_y, seed=300)
    rng = np.random.default_rng(0)
    for P0 in (p.constraints.barycenter(n_x, n_y), random_start(p, rng), linear_start(p)):
        assert _in_polytope(p, P0)
        model = QuadraticRelaxation(p)
        tr = frank_wolfe(model.grad, p.constraints.lmo, model.line_search, P0, maxiter=300,
                         tol=1e-10)
        h = np.array(tr.history)
        assert h[0] == pytest.approx(p.fractional_objective(P0))
        assert np.all(np.diff(h) <= 1e-10 * max(1.0, abs(h[0])))
        assert _in_polytope(p, tr.P)
        # the carried products QP (updated by linearity) still give the true objective
        assert tr.objective == pytest.approx(p.fractional_objective(tr.P), rel=1e-9, abs=1e-9)
        assert tr.gap >= 0.0
        assert len(h) == tr.iterations + 1


def test_frank_wolfe_from_a_vertex():
    for cons, n_x, n_y in SIZES:
        p = random_problem("metric", cons, n_x, n_y, seed=11)
        a = qapcorr.solve(p, "brute").assignment if cons != "bijective" else np.arange(n_x)
        V = p.assignment_matrix(a)
        model = QuadraticRelaxation(p)
        tr = frank_wolfe(model.grad, p.constraints.lmo, model.line_search, V, maxiter=50)
        assert tr.history[0] == pytest.approx(p.objective(a))
        assert tr.objective <= p.objective(a) + 1e-12
        r = qapcorr.solve(p, "frank-wolfe", P0=V, local_search=False)
        assert p.constraints.is_feasible(r.assignment, n_y)
        r = qapcorr.solve(p, "frank-wolfe", P0=V)
        assert r.objective >= brute(p) - 1e-9


def test_frank_wolfe_restarts_keep_the_best_and_are_seeded():
    p = random_problem("koopmans-beckmann", "bijective", 6, 6, seed=21)
    one = qapcorr.solve(p, "frank-wolfe", seed=4)
    many = qapcorr.solve(p, "frank-wolfe", restarts=8, seed=4)
    assert many.extra["starts"] == 9
    assert many.objective <= one.objective  # start 0 of the restarts is the same first start
    again = qapcorr.solve(p, "frank-wolfe", restarts=8, seed=4)
    assert again.assignment.tolist() == many.assignment.tolist()
    assert again.extra == many.extra
    for solver, opts in (("local-search", {"restarts": 5}), ("frank-wolfe", {"P0": "random"})):
        q = random_problem("metric", "many-to-one", 4, 6, seed=2)
        runs = [qapcorr.solve(q, solver, seed=9, **opts).assignment.tolist() for _ in range(2)]
        assert runs[0] == runs[1]


def test_random_and_linear_starts_lie_in_their_polytopes():
    rng = np.random.default_rng(1)
    for cons, n_x, n_y in SIZES + [("injective", 7, 30), ("bijective", 40, 40)]:
        p = random_problem("koopmans-beckmann", cons, n_x, n_y, seed=1)
        for _ in range(5):
            assert _in_polytope(p, random_start(p, rng), atol=1e-8)
        assert _in_polytope(p, linear_start(p), atol=1e-8)
        flat = p.with_(b=np.zeros((n_x, n_y)))
        assert np.array_equal(linear_start(flat), p.constraints.barycenter(n_x, n_y))


def test_frank_wolfe_honours_the_time_limit():
    p = random_problem("metric", "many-to-one", 12, 20, seed=3)
    t = time.perf_counter()
    r = qapcorr.solve(p, "frank-wolfe", restarts=10**6, time_limit=0.3, seed=0)
    assert time.perf_counter() - t < 3.0
    assert r.status == "time_limit"
    assert p.constraints.is_feasible(r.assignment, 20)
    r = qapcorr.solve(p, "local-search", restarts=10**6, time_limit=0.3, seed=0)
    assert r.status == "time_limit" and r.assignment is not None
    # the LP cannot finish in 50 ms: no bound, the cheap start instead, still feasible
    q = random_problem("koopmans-beckmann", "bijective", 10, 10, seed=0)
    r = qapcorr.solve(q, "lp", time_limit=0.05)
    assert r.status == "time_limit" and r.bound is None and r.extra["fallback_start"]
    assert q.constraints.is_feasible(r.assignment, 10)


@pytest.mark.parametrize("solver,opts,exc,match", [
    ("frank-wolfe", {"maxiter": 0}, ValueError, "maxiter"),
    ("frank-wolfe", {"maxiter": 2.5}, TypeError, "maxiter"),
    ("frank-wolfe", {"restarts": -1}, ValueError, "restarts"),
    ("frank-wolfe", {"tol": -1.0}, ValueError, "tol"),
    ("frank-wolfe", {"P0": "centre"}, ValueError, "P0"),
    ("frank-wolfe", {"P0": np.ones((3, 3))}, ValueError, "shape"),
    ("frank-wolfe", {"P0": np.full((6, 6), 0.5)}, ValueError, "sum to 1"),
    ("frank-wolfe", {"P0": np.eye(6)[[0, 0, 1, 2, 3, 4]]}, ValueError, "doubly stochastic"),
    ("frank-wolfe", {"local_search": "yes"}, TypeError, "local_search"),
    ("frank-wolfe", {"rounding": "best"}, ValueError, "rounding"),
    ("spectral", {"method": "lanczos"}, ValueError, "method"),
    ("spectral", {"maxiter": 0}, ValueError, "maxiter"),
    ("lp", {"algorithm": "barrier"}, ValueError, "algorithm"),
    ("lp", {"backend_options": "fast"}, TypeError, "backend_options"),
    ("local-search", {"restarts": -2}, ValueError, "restarts"),
    ("local-search", {"max_moves": -1}, ValueError, "max_moves"),
])
def test_bad_options_are_precise_errors(solver, opts, exc, match):
    p = random_problem("koopmans-beckmann", "bijective", 6, 6, seed=0)
    with pytest.raises(exc, match=match):
        qapcorr.solve(p, solver, **opts)


# --------------------------------------------------------------------------- spectral
def test_spectral_operator_paths_agree_with_the_dense_affinity():
    for form, cons, n_x, n_y in (("metric", "many-to-one", 5, 7), ("koopmans-beckmann",
                                                                   "bijective", 6, 6)):
        p = random_problem(form, cons, n_x, n_y, seed=13)
        dense, _ = leading_eigenvector(p, method="dense")
        assert dense.min() >= -1e-12  # Perron vector of a nonnegative K
        for method in ("power", "eigsh"):
            v, info = leading_eigenvector(p, method=method, tol=1e-13, maxiter=20000)
            assert info["converged"]
            assert np.allclose(v, dense, atol=1e-6), method


def test_spectral_never_builds_q_when_it_does_not_fit():
    p = random_problem("metric", "many-to-one", 6, 9, seed=2)
    with pytest.raises(ValueError, match="memory budget"):
        p.dense_q(max_memory=1)
    r = qapcorr.solve(p, "spectral", max_memory=1)  # falls back to the operator
    assert r.extra["method"] == "power"
    assert r.objective == pytest.approx(qapcorr.solve(p, "spectral").objective)


def test_spectral_with_lam_zero_solves_the_linear_problem():
    p = random_problem("lawler", "bijective", 6, 6, seed=1).with_(lam=0.0)
    r = qapcorr.solve(p, "spectral", local_search=False)
    assert r.objective == pytest.approx(brute(p))


# --------------------------------------------------------------------------- the L1 product
@pytest.mark.parametrize("ties", [False, True])
def test_l1_matvec_sparse_and_sorted_paths_are_exact(ties):
    rng = np.random.default_rng(7)
    for n_x, n_y in ((1, 1), (1, 4), (5, 1), (7, 11), (13, 9)):
        DX, DY = rng.random((n_x, n_x)), rng.random((n_y, n_y))
        if ties:
            DX, DY = np.round(DX * 3), np.round(DY * 3)
        DX, DY = np.triu(DX, 1) + np.triu(DX, 1).T, np.triu(DY, 1) + np.triu(DY, 1).T
        dense = np.abs(DX[:, None, :, None] - DY[None, :, None, :])
        vertex = np.zeros((n_x, n_y))
        vertex[np.arange(n_x), rng.integers(0, n_y, n_x)] = 1.0
        for P in (rng.random((n_x, n_y)), vertex,  # dense (sorted path), vertex (sparse)
                  rng.random((n_x, n_y)) * (rng.random((n_x, n_y)) < 0.3), np.zeros((n_x, n_y))):
            assert np.allclose(_l1_matvec(DX, DY, P), np.einsum("ijmn,mn->ij", dense, P),
                               rtol=1e-12, atol=1e-10)


# --------------------------------------------------------------------------- QAPLIB vs scipy
@pytest.fixture
def qaplib():
    path = SHARED / "qaplib"
    if not path.exists():
        pytest.skip(f"shared QAPLIB data not available at {path}")
    return path


@pytest.mark.parametrize("name", ["chr12a", "had12", "nug12", "tai12a"])
def test_frank_wolfe_is_faq_and_local_search_only_helps(qaplib, name):
    from scipy.optimize import quadratic_assignment

    p = qapcorr.read_qaplib(qaplib / f"{name}.dat")
    A, B = p.pairwise.A, p.pairwise.B
    # Run to convergence, both are the same algorithm from the barycenter: same permutation.
    # an explicit rng: FAQ from the barycenter draws nothing, but scipy >= 1.17 warns when the
    # global RNG (seeded by hypothesis) would otherwise be consulted
    opts = {"maxiter": 2000, "tol": 1e-12, "rng": np.random.default_rng(0)}
    faq = quadratic_assignment(A, B, method="faq", options=opts)
    fw = qapcorr.solve(p, "frank-wolfe", P0="barycenter", local_search=False, maxiter=2000,
                       tol=1e-12, rounding="final")
    assert fw.assignment.tolist() == faq.col_ind.tolist()
    assert fw.objective == pytest.approx(faq.fun)
    # FAQ's default run stops early on an iterate of the same path: rounding the best iterate
    # of the path is never worse, and local search only improves on it.
    default = quadratic_assignment(A, B, method="faq", options={"rng": np.random.default_rng(0)})
    path = qapcorr.solve(p, "frank-wolfe", local_search=False)
    assert path.objective <= default.fun
    assert qapcorr.solve(p, "frank-wolfe").objective <= path.objective
