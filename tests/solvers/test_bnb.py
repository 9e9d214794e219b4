"""The Gilmore-Lawler branch-and-bound: proofs checked against brute force and QAPLIB optima."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import qapcorr
from qapcorr.solvers._bnb_tree import gl_matrix as _gl_matrix

from ..conftest import random_problem


@pytest.mark.parametrize("seed", range(6))
def test_bnb_equals_brute(seed):
    p = random_problem("koopmans-beckmann", "bijective", 6, 6, seed)
    r = qapcorr.solve(p, "bnb", seed=0)
    assert r.status == "optimal"
    assert r.objective == pytest.approx(qapcorr.solve(p, "brute").objective, rel=1e-12)


def test_gl_root_bound_is_below_every_permutation():
    p = random_problem("koopmans-beckmann", "bijective", 6, 6, seed=3)
    A, B = p.pairwise.A, p.pairwise.B
    const, M = _gl_matrix(A, B, p.b, p.lam, np.zeros(0, int), np.zeros(0, int),
                          np.arange(6), np.arange(6))
    from scipy.optimize import linear_sum_assignment

    r, c = linear_sum_assignment(M)
    bound = const + M[r, c].sum()
    assert bound <= qapcorr.solve(p, "brute").objective + 1e-9


def test_node_limit_is_a_status_with_bound(qaplib_dir):
    p = qapcorr.read_qaplib(qaplib_dir / "nug12.dat")
    r = qapcorr.solve(p, "bnb", node_limit=50, incumbent=np.arange(12))
    assert r.status == "node_limit" and r.bound <= r.objective


@pytest.mark.parametrize("name", ["chr12a", "chr12c", "had12", "scr12", "tai12a"])
@pytest.mark.slow
def test_bnb_proves_qaplib_optimum(qaplib_dir, name):
    with open(qaplib_dir / "optima.csv", newline="") as fh:
        optimum = {row["name"]: float(row["optimum"]) for row in csv.DictReader(fh)}[name]
    r = qapcorr.solve(qapcorr.read_qaplib(qaplib_dir / f"{name}.dat"), "bnb", seed=0,
                      time_limit=300)
    assert r.status == "optimal" and r.objective == optimum


# --------------------------------------------------------------------------- Hahn--Grant bound
def _kb(n, seed, *, negative=False, null=(), lam=0.5, b_rows=None):
    """A random Koopmans--Beckmann bijective instance (asymmetric, diagonal, b != 0)."""
    rng = np.random.default_rng(seed)
    lo = -5 if negative else 0
    A = rng.integers(lo, 10, (n, n)).astype(float)
    B = rng.integers(lo, 10, (n, n)).astype(float)
    b = rng.random((n, n)) if b_rows is None else b_rows
    for i in null:
        A[i, :] = A[:, i] = 0.0
    return qapcorr.QAPProblem.from_koopmans_beckmann(A, B, b, lam=lam, constraints="bijective",
                                                     name=f"kb{n}-{seed}")


def _root_state(p):
    from qapcorr.solvers._hg import HGState

    n, e = p.n_x, np.zeros(0, dtype=np.int64)
    return HGState.initial(p.pairwise.A, p.pairwise.B, p.b, p.lam, e, e, np.arange(n),
                           np.arange(n))


def _all_values(p):
    import itertools

    perms = [np.array(q) for q in itertools.permutations(range(p.n_x))]
    return perms, np.array([p.objective(q) for q in perms])


@pytest.mark.parametrize("negative", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_hg_reformulation_is_exact_and_bounds_monotone(seed, negative):
    p = _kb(5, seed, negative=negative)
    perms, values = _all_values(p)
    state = _root_state(p)
    const, M = _gl_matrix(p.pairwise.A, p.pairwise.B, p.b, p.lam, np.zeros(0, int),
                          np.zeros(0, int), np.arange(5), np.arange(5))
    from scipy.optimize import linear_sum_assignment

    r, c = linear_sum_assignment(M)
    gl = const + M[r, c].sum()
    bounds = [state.sweep()]
    assert bounds[0] == pytest.approx(gl, rel=1e-12, abs=1e-9)  # first sweep = GL
    for _ in range(30):
        bounds.append(state.sweep())
        # every move is a reparametrisation: (*) reproduces every permutation's cost
        for q, v in zip(perms[::7], values[::7], strict=True):
            assert state.value(q) == pytest.approx(v, rel=1e-9, abs=1e-9)
    assert np.all(np.diff(bounds) >= -1e-9)  # monotone in the sweeps
    assert bounds[-1] <= values.min() + 1e-9
    assert state.L.min() >= -1e-9 and state.C.min() >= -1e-9  # dual feasible


@pytest.mark.parametrize("seed", range(3))
def test_hg_child_bounds_every_completion(seed):
    p = _kb(5, seed)
    perms, values = _all_values(p)
    state = _root_state(p)
    for _ in range(5):
        state.sweep()
    for i in range(5):
        for j in range(5):
            mine = values[[q[i] == j for q in perms]]
            assert state.const + state.L[i, j] <= mine.min() + 1e-9
            assert state.child_bounds()[i, j] <= mine.min() + 1e-9
            assert state.child_bounds(exact=True)[i, j] <= mine.min() + 1e-9
            child = state.child(i, j)
            assert child.const == pytest.approx(state.const + state.L[i, j])
            assert child.leader()[0] <= mine.min() + 1e-9
            assert child.sweep() <= mine.min() + 1e-9


def test_hg_child_reformulation_is_exact():
    # the child (point i on label j) keeps (*) exact: its value of a completion of the other
    # points equals the parent's value (and the cost) of the whole permutation
    p = _kb(5, 4, negative=True)
    perms, values = _all_values(p)
    state = _root_state(p)
    for _ in range(4):
        state.sweep()
    for i, j in ((0, 0), (2, 3), (4, 1)):
        child = state.child(i, j)
        rest = [m for m in range(5) if m != j]
        for q, v in zip(perms, values, strict=True):
            if q[i] == j:
                local = np.array([rest.index(x) for x in np.delete(q, i)])
                assert child.value(local) == pytest.approx(v, rel=1e-9, abs=1e-9)
        grandchild = child.child(1, 2)
        assert grandchild.k == 3 and grandchild.Cb.shape == (3, 3, 2, 2)


def test_hg_forbid_bounds_the_completions_below_the_cut():
    p = _kb(6, 7, b_rows=np.random.default_rng(3).random((6, 6)) * 60)
    perms, values = _all_values(p)
    state = _root_state(p)
    for _ in range(3):
        state.sweep()
    cb = state.child_bounds()
    cut = np.quantile(cb, 0.7)
    assert (values < cut).any()
    assert state.forbid(cut, cb) > 0
    for _ in range(10):
        b = state.sweep()
        state.forbid(cut, state.child_bounds(exact=True))
        assert b <= values.min() + 1e-9
        for q in np.flatnonzero(values < cut):
            assert not state.forbidden[np.arange(6), perms[q]].any()


def test_lap_duals_with_forbidden_entries():
    from scipy.optimize import linear_sum_assignment

    from qapcorr.solvers._hg import lap_duals

    rng = np.random.default_rng(1)
    C = rng.random((20, 6, 6)) * 10
    C[rng.random(C.shape) < 0.3] = np.inf
    C[3] = np.inf  # no finite assignment
    value, u, v, cols = lap_duals(C)
    for t in range(20):
        try:
            r, c = linear_sum_assignment(C[t])
        except ValueError:
            assert value[t] == np.inf
            continue
        assert value[t] == pytest.approx(C[t][r, c].sum())
        assert (C[t] - u[t][:, None] - v[t][None, :]).min() >= -1e-12
        assert u[t].sum() + v[t].sum() == pytest.approx(value[t])


@pytest.mark.parametrize("bound", ["hg", "gl"])
@pytest.mark.parametrize("seed", range(5))
def test_bnb_bounds_reach_brute(bound, seed):
    p = _kb(7, seed, negative=seed % 2 == 1)
    opt = qapcorr.solve(p, "brute").objective
    r = qapcorr.solve(p, "bnb", seed=0, bound=bound, incumbent=np.arange(7))
    assert r.status == "optimal" and r.extra["bound"] == bound
    assert r.objective == pytest.approx(opt, rel=1e-12)
    assert r.extra["root_bound"] <= opt + 1e-9
    assert r.extra["root_bound_gl"] <= r.extra["root_bound"] + 1e-9


@pytest.mark.parametrize("same_b", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_bnb_points_without_flow(seed, same_b):
    # esc-like: points with no flow at all are never branched on; the GL assignment completes
    # them exactly (their b rows still count), interchangeable ones count as one
    n = 7
    rng = np.random.default_rng(seed)
    b = rng.random((n, n))
    if same_b:
        b[[1, 4, 5]] = b[1]
    p = _kb(n, seed, null=(1, 4, 5), b_rows=b)
    opt = qapcorr.solve(p, "brute").objective
    for bound in ("hg", "gl"):
        r = qapcorr.solve(p, "bnb", seed=0, bound=bound, incumbent=np.arange(n))
        assert r.status == "optimal" and r.objective == pytest.approx(opt, rel=1e-12)
        assert r.extra["null_points"] == 3
        assert r.extra["point_symmetries"] > 1 if same_b else True


@pytest.mark.parametrize("seed", range(3))
def test_bnb_symmetric_distances(seed):
    # distances on a cycle (8 symmetries), flows of a random symmetric graph: one child per
    # orbit of the labels' stabiliser still reaches the optimum
    n = 7
    rng = np.random.default_rng(seed)
    d = np.arange(n)
    B = np.minimum(np.abs(d[:, None] - d), n - np.abs(d[:, None] - d)).astype(float)
    A = rng.integers(0, 6, (n, n)).astype(float)
    A = A + A.T
    np.fill_diagonal(A, 0)
    p = qapcorr.QAPProblem.from_koopmans_beckmann(A, B, lam=1.0, constraints="bijective")
    opt = qapcorr.solve(p, "brute").objective
    from qapcorr.solvers._symmetry import automorphisms

    G = automorphisms(B, p.b)
    assert G.shape[0] == 2 * n
    assert all(np.array_equal(B[np.ix_(g, g)], B) for g in G)
    for bound in ("hg", "gl"):
        r = qapcorr.solve(p, "bnb", seed=0, bound=bound, incumbent=np.arange(n))
        assert r.status == "optimal" and r.objective == opt
        assert r.extra["label_symmetries"] == 2 * n


def test_interchangeable_points_keep_their_orbits_beyond_the_automorphism_cap():
    # esc16b-like: points 1..6 carry identical flows (a clique) and equal b rows, so the
    # points' group holds S6; the backtracking enumeration capped at 8 elements never moves
    # point 1, the transpositions do, and the search still proves the brute-force optimum
    from qapcorr.solvers._symmetry import automorphisms, orbit_representatives, transpositions

    n = 8
    rng = np.random.default_rng(0)
    A = np.zeros((n, n))
    A[1:7, 1:7] = 2.0
    A[7, 1:7] = A[1:7, 7] = rng.integers(1, 4)
    np.fill_diagonal(A, 0.0)
    B = rng.integers(0, 9, (n, n)).astype(float)
    b = rng.random((n, n))
    b[2:7] = b[1]
    capped = automorphisms(A, b.T, max_count=8)
    assert orbit_representatives(capped, np.zeros(0, int))[1] == 1
    T = transpositions(A, b.T)
    assert {tuple(np.flatnonzero(g != np.arange(n))) for g in T} == {
        (i, m) for i in range(1, 7) for m in range(i + 1, 7)}
    rep = orbit_representatives(np.concatenate([capped, T]), np.zeros(0, int))
    assert np.all(rep[1:7] == 1) and rep[0] == 0 and rep[7] == 7
    rep = orbit_representatives(T, np.array([3]))  # the stabiliser of point 3 keeps the rest
    assert rep[3] == 3 and np.all(rep[[1, 2, 4, 5, 6]] == 1)
    p = qapcorr.QAPProblem.from_koopmans_beckmann(A, B, b, lam=1.0, constraints="bijective")
    opt = qapcorr.solve(p, "brute").objective
    for bound in ("hg", "gl"):
        r = qapcorr.solve(p, "bnb", seed=0, bound=bound, incumbent=np.arange(n))
        assert r.status == "optimal" and r.objective == pytest.approx(opt, rel=1e-12)


def test_time_limit_is_a_status_with_incumbent_and_bound(qaplib_dir):
    p = qapcorr.read_qaplib(qaplib_dir / "nug15.dat")
    r = qapcorr.solve(p, "bnb", time_limit=0.3, incumbent=np.arange(15))
    assert r.status == "time_limit"
    assert r.assignment is not None and r.bound is not None and r.bound <= r.objective


def test_bnb_rejects_unknown_bound():
    p = _kb(4, 0)
    with pytest.raises(ValueError, match="bound"):
        qapcorr.solve(p, "bnb", bound="eig")


def test_give_up_stops_a_hopeless_search_with_its_bound():
    p = _kb(16, 0, lam=1.0, b_rows=np.zeros((16, 16)))
    r = qapcorr.solve(p, "bnb", incumbent=np.arange(16), time_limit=20, give_up=0.2)
    # it gave up on its own, before the limit (how long the probe takes depends on the load)
    assert r.extra["gave_up"] and r.status == "time_limit" and r.time_s < 20
    assert 0 < r.extra["progress"] < 0.5 and r.bound <= r.objective
    done = qapcorr.solve(_kb(7, 0), "bnb", incumbent=np.arange(7), give_up=0.0)
    assert done.status == "optimal" and not done.extra["gave_up"]
    assert done.extra["progress"] == pytest.approx(1.0)
    for bad in (-1, "1", True):
        with pytest.raises(ValueError, match="give_up"):
            qapcorr.solve(p, "bnb", give_up=bad)


def _tree_of(p):
    import time

    from qapcorr.solvers._bnb_tree import Tree as _Tree

    return _Tree(p, np.arange(p.n_x), None, None, False, time.perf_counter())


def test_recent_rest_projects_from_the_last_half_of_the_search():
    from qapcorr.solvers._bnb_tree import PROGRESS_MARK_S

    p = random_problem("koopmans-beckmann", "bijective", 5, 5, seed=0)
    steady, front = _tree_of(p), _tree_of(p)
    step = 2 * PROGRESS_MARK_S
    for k in range(1, 26):  # 25 steps of search
        t = k * step
        steady.done = t / 2.0  # the whole tree in 2 s at a steady rate
        front.done = 0.98 + 1e-5 * k  # most of the progress at once, then next to none
        rest_steady, rest_front = steady.recent_rest(t), front.recent_rest(t)
    t = 25 * step
    assert rest_steady == pytest.approx(2.0 - t, rel=1e-9)
    # the overall rate projects almost nothing left for the front-loaded tree; its recent
    # rate projects (1 - done) / (1e-5 per step) steps
    assert t * (1 - front.done) / front.done < 0.05
    assert rest_front == pytest.approx((1 - front.done) / 1e-5 * step, rel=0.1)
    assert rest_front > 50
    stalled = _tree_of(p)
    stalled.done = 0.5
    assert stalled.recent_rest(step) == pytest.approx(step)  # 0.5 in the first step
    assert stalled.recent_rest(4 * step) == np.inf  # none since
