"""The compiled Hahn--Grant kernel against the numpy one: the same duals, reformulations,
bounds and trees to round-off; the kernel choice and what happens without numba.

numba is in the ``test`` extra; without it the comparisons skip (the fallback test still runs).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import qapcorr
from qapcorr.io.qaplib import read_sln
from qapcorr.solvers._hg import HGState, NumpyKernel, lap_duals
from qapcorr.solvers._kernels import KERNELS, hg_kernel, hg_state_class

from ..conftest import random_problem

numba = pytest.importorskip("numba", reason="the fast extra (numba) is not installed")

from qapcorr.solvers._hg_numba import NumbaHGState, lap_duals_numba  # noqa: E402

TOL = {"rtol": 1e-9, "atol": 1e-9}  # numpy.testing
APPROX = {"rel": 1e-9, "abs": 1e-9}  # pytest.approx


def _kb(n, seed, *, negative=False, null=()):
    rng = np.random.default_rng(seed)
    lo = -5 if negative else 0
    A = rng.integers(lo, 10, (n, n)).astype(float)
    B = rng.integers(lo, 10, (n, n)).astype(float)
    for i in null:
        A[i, :] = A[:, i] = 0.0
    return qapcorr.QAPProblem.from_koopmans_beckmann(A, B, rng.random((n, n)), lam=0.5,
                                                     constraints="bijective")


def _same_state(a: HGState, b: HGState) -> None:
    assert a.const == pytest.approx(b.const, **APPROX)
    assert np.array_equal(a.forbidden, b.forbidden)
    for x, y in ((a.L, b.L), (a.Cb, b.Cb)):
        assert np.array_equal(np.isinf(x), np.isinf(y))
        fin = np.isfinite(x)
        np.testing.assert_allclose(x[fin], y[fin], **TOL)


@pytest.mark.parametrize("p", [1, 2, 5, 9])
def test_lap_duals_agree_with_ties_and_forbidden_entries(p):
    rng = np.random.default_rng(p)
    C = rng.integers(0, 4, (60, p, p)).astype(float)  # small integers: many optimal duals
    C[20:40] += rng.random((20, p, p))
    C[rng.random(C.shape) < 0.25] = np.inf
    skip = rng.random(60) < 0.1
    ref, got = lap_duals(C, skip), lap_duals_numba(C, skip)
    assert np.array_equal(np.isinf(ref[0]), np.isinf(got[0]))
    fin = np.isfinite(ref[0])
    np.testing.assert_allclose(got[0][fin], ref[0][fin], **TOL)
    np.testing.assert_allclose(got[1], ref[1], **TOL)  # the canonical dual, not just any
    np.testing.assert_allclose(got[2], ref[2], **TOL)
    for t in np.flatnonzero(fin):  # the assignment may differ among ties; its value may not
        assert C[t][np.arange(p), got[3][t]].sum() == pytest.approx(ref[0][t], **APPROX)


@pytest.mark.parametrize("negative", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_every_move_gives_the_same_reformulation(seed, negative):
    p = _kb(7, seed, negative=negative, null=(2,) if seed == 2 else ())
    n, e = p.n_x, np.zeros(0, dtype=np.int64)
    args = (p.pairwise.A, p.pairwise.B, p.b, p.lam, e, e, np.arange(n), np.arange(n))
    ref, got = HGState.initial(*args), NumbaHGState.initial(*args)
    for _ in range(6):
        assert got.sweep() == pytest.approx(ref.sweep(), **APPROX)
        _same_state(ref, got)
    cut = float(np.quantile(ref.child_bounds(), 0.6))
    cb_ref, f_ref = ref.branch_bounds(cut, True)
    cb_got, f_got = got.branch_bounds(cut, True)
    assert f_ref == f_got > 0
    np.testing.assert_allclose(cb_got[np.isfinite(cb_ref)], cb_ref[np.isfinite(cb_ref)], **TOL)
    _same_state(ref, got)
    i, j = map(int, np.argwhere(~ref.forbidden)[0])
    kid_ref, kid_got = ref.child(i, j), got.child(i, j)
    assert isinstance(kid_got, NumbaHGState)
    _same_state(kid_ref, kid_got)
    (b_ref, _), (b_got, c_got) = kid_ref.leader(), kid_got.leader()
    assert b_got == pytest.approx(b_ref, **APPROX)
    assert kid_ref.L[np.arange(n - 1), c_got].sum() == pytest.approx(0.0, abs=1e-9)
    assert kid_got.tighten(b_got, cut, 8, True) == pytest.approx(
        kid_ref.tighten(b_ref, cut, 8, True), **APPROX)
    _same_state(kid_ref, kid_got)


def test_same_tree_on_shared_instances(qaplib_dir):
    # from the optimum, with a node budget: every node's bound decides the same way
    for name, budget in (("nug12", 150), ("tai12a", 60), ("had12", 60), ("chr12a", 60)):
        p = qapcorr.read_qaplib(qaplib_dir / f"{name}.dat")
        opt = read_sln(qaplib_dir / f"{name}.sln")[2]
        runs = [qapcorr.solve(p, "bnb", node_limit=budget, incumbent=opt, kernel=k)
                for k in ("numpy", "numba")]
        ref, got = (r.extra for r in runs)
        assert (ref["kernel"], got["kernel"]) == ("numpy", "numba")
        assert runs[0].nodes == runs[1].nodes and runs[0].status == runs[1].status
        for key in ("sweeps", "root_sweeps", "children", "fixed", "pruned_swept"):
            assert ref[key] == got[key], (name, key)
        for key in ("root_bound_gl", "root_bound"):
            assert got[key] == pytest.approx(ref[key], rel=1e-12), (name, key)
        assert runs[1].bound == runs[0].bound


@pytest.mark.parametrize("seed", range(4))
def test_same_proof_on_random_instances(seed):
    p = random_problem("koopmans-beckmann", "bijective", 8, 8, seed)
    runs = [qapcorr.solve(p, "bnb", incumbent=np.arange(8), kernel=k)
            for k in ("numpy", "numba")]
    assert runs[0].status == runs[1].status == "optimal"
    assert runs[1].objective == pytest.approx(runs[0].objective, rel=1e-12)
    assert runs[1].nodes == runs[0].nodes
    assert runs[1].extra["root_bound"] == pytest.approx(runs[0].extra["root_bound"], **APPROX)


def test_kernel_choice():
    assert KERNELS == ("auto", "numba", "numpy")
    assert hg_state_class("numpy") is HGState
    assert hg_state_class("auto") is hg_state_class("numba") is NumbaHGState
    assert hg_kernel("numpy") is NumpyKernel and hg_kernel("auto").name == "numba"
    p = _kb(6, 0)
    assert qapcorr.solve(p, "bnb", kernel="numpy").extra["kernel"] == "numpy"
    assert qapcorr.solve(p, "bnb", kernel="numba").extra["kernel"] == "numba"
    # "auto": a search shorter than AUTO_NUMBA_AFTER_S stays in numpy
    short = qapcorr.solve(p, "bnb")
    assert short.extra["kernel"] == "numpy" and short.extra["kernel_moved"] is None
    with pytest.raises(ValueError, match="bnb kernel must be one of"):
        qapcorr.solve(p, "bnb", kernel="cuda")


def test_auto_kernel_moves_to_numba_mid_search_on_the_same_tree(qaplib_dir, monkeypatch):
    from qapcorr.solvers import _bnb_tree, bnb

    p = qapcorr.read_qaplib(qaplib_dir / "nug12.dat")
    opt = read_sln(qaplib_dir / "nug12.sln")[2]
    ref = qapcorr.solve(p, "bnb", node_limit=120, incumbent=opt, kernel="numpy")
    # the switch after 0.05 s whatever the projected rest: mid-search here (120 numpy nodes
    # take longer)
    monkeypatch.setattr(bnb, "AUTO_NUMBA_AFTER_S", 0.05)
    monkeypatch.setattr(_bnb_tree, "AUTO_NUMBA_REST_S", 0.0)
    got = qapcorr.solve(p, "bnb", node_limit=120, incumbent=opt)
    assert got.extra["kernel"] == "numba"
    moved = got.extra["kernel_moved"]
    assert 0 <= moved["nodes"] < got.nodes and 0.0 <= moved["progress"] < 1.0
    assert (got.nodes, got.extra["sweeps"], got.bound) == (ref.nodes, ref.extra["sweeps"],
                                                           ref.bound)
    assert got.extra["root_bound"] == pytest.approx(ref.extra["root_bound"], rel=1e-12)


def test_without_numba_auto_falls_back_and_numba_is_a_clear_error():
    # a fresh interpreter in which `import numba` fails, as on a machine without the extra
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import numpy as np, qapcorr\n"
        "from qapcorr.solvers._kernels import hg_state_class\n"
        "from qapcorr.solvers._hg import HGState\n"
        "assert hg_state_class('auto') is HGState\n"
        "p = qapcorr.QAPProblem.from_koopmans_beckmann(np.eye(5) + 1, np.arange(25.0)"
        ".reshape(5, 5), constraints='bijective')\n"
        "r = qapcorr.solve(p, 'bnb')\n"
        "assert r.status == 'optimal' and r.extra['kernel'] == 'numpy'\n"
        "try:\n"
        "    qapcorr.solve(p, 'bnb', kernel='numba')\n"
        "except ImportError as exc:\n"
        "    print(exc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "needs numba: pip install 'qapcorr[fast]'" in out.stdout


def test_node_loop_helpers_agree():
    from qapcorr.solvers._hg_numba import NumbaKernel
    from qapcorr.solvers._symmetry import automorphisms, transpositions

    rng = np.random.default_rng(5)
    # a cycle's distances: 2n automorphisms, plus transpositions of equal columns
    n = 8
    d = np.arange(n)
    B = np.minimum(np.abs(d[:, None] - d), n - np.abs(d[:, None] - d)).astype(float)
    auts = np.unique(np.concatenate([automorphisms(B, np.zeros((n, n))),
                                     transpositions(B, np.zeros((n, n)))]), axis=0)
    for fixed in (np.zeros(0, int), np.array([0]), np.array([2, 5]), np.arange(n)):
        assert np.array_equal(NumbaKernel.orbits(auts, fixed), NumpyKernel.orbits(auts, fixed))
    for _ in range(20):
        cb = rng.integers(0, 6, (6, 7)).astype(float)
        cb[rng.random(cb.shape) < 0.2] = np.inf
        classes = rng.integers(0, 4, 7)
        ref = NumpyKernel.survivors(cb, 4.0, classes, cb)
        got = NumbaKernel.survivors(cb, 4.0, classes, cb)
        assert np.array_equal(ref[0], got[0]) and np.array_equal(ref[1], got[1])
    flow = rng.random((9, 9)) < 0.1
    for _ in range(20):
        free = rng.choice(9, 4, replace=False)
        assert NumbaKernel.interacts(flow, flow.T, free, free[::-1]) == \
            NumpyKernel.interacts(flow, flow.T, free, free[::-1])
    p = _kb(7, 3)
    a = rng.permutation(7)
    assert NumbaKernel.value(p.pairwise.A, p.pairwise.B, p.b, p.lam, a) == \
        pytest.approx(p.objective(a), rel=1e-12)


def test_cli_cache_warm_compiles_the_kernels_once(capsys):
    """``qapcorr cache warm`` runs the compiled kernels (compiling them on a fresh machine);
    a second call loads what the first left in numba's cache, in this process already."""
    import json

    from qapcorr.cli import main

    assert main(["cache", "warm", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["kernels"] == "numba" and first["seconds"] > 0
    assert main(["cache", "warm"]) == 0
    assert "numba kernels ready" in capsys.readouterr().out
    assert main(["cache", "warm", "--dir", "x"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "numba's own cache" in err


def test_cli_cache_warm_without_numba_is_one_line():
    code = ("import sys; sys.modules['numba'] = None\n"
            "from qapcorr.cli import main\n"
            "sys.exit(main(['cache', 'warm']))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.strip().splitlines() == [
        "qapcorr: error: bnb kernel='numba' needs numba: pip install 'qapcorr[fast]' "
        "(or kernel='numpy')"]
