"""QAPProblem arithmetic, the three pairwise forms, constructors and files."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qapcorr import QAPProblem

from ..conftest import FORMS, SIZES, random_problem


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("cons,n_x,n_y", SIZES)
def test_value_matvec_gradient_match_dense_q(form, cons, n_x, n_y):
    p = random_problem(form, cons, n_x, n_y, seed=11)
    Q = p.dense_q()
    rng = np.random.default_rng(0)
    a = np.array(next(iter(p.constraints.enumerate(n_x, n_y))))
    x = p.assignment_matrix(a).ravel()
    assert p.dis_q(a) == pytest.approx(x @ Q @ x)
    assert p.dis_l(a) == pytest.approx(p.b.ravel() @ x)
    P = rng.random((n_x, n_y))
    assert np.allclose(p.quadratic_product(P).ravel(), Q @ P.ravel())
    assert np.allclose(p.gradient(P).ravel(), p.b.ravel() + p.lam * (Q + Q.T) @ P.ravel())
    assert p.fractional_objective(P) == pytest.approx(
        p.b.ravel() @ P.ravel() + p.lam * P.ravel() @ Q @ P.ravel())


def test_l1_matvec_exact_on_ties_and_rectangles():
    """The sorted prefix-sum L1 product equals the dense one, ties in the distances included."""
    rng = np.random.default_rng(5)
    DX = np.round(rng.random((7, 7)) * 3)
    DX = np.triu(DX, 1) + np.triu(DX, 1).T
    DY = np.round(rng.random((11, 11)) * 3)
    DY = np.triu(DY, 1) + np.triu(DY, 1).T
    p = QAPProblem.from_metric(DX, DY, None, normalize=False)
    P = rng.random((7, 11))
    dense = np.abs(DX[:, None, :, None] - DY[None, :, None, :])
    assert np.allclose(p.quadratic_product(P), np.einsum("ijmn,mn->ij", dense, P))


def test_l2_loss_factorised_product():
    rng = np.random.default_rng(1)
    DX, DY = rng.random((5, 5)), rng.random((6, 6))
    DX, DY = DX + DX.T, DY + DY.T
    p = QAPProblem.from_metric(DX, DY, None, loss="l2", normalize=False)
    P = rng.random((5, 6))
    dense = (DX[:, None, :, None] - DY[None, :, None, :]) ** 2
    assert np.allclose(p.quadratic_product(P), np.einsum("ijmn,mn->ij", dense, P))


def test_normalisation_divides_by_maxima():
    p = random_problem("metric", "many-to-one", 4, 6, seed=2)  # from_metric normalises
    assert np.abs(p.b).max() == pytest.approx(1.0)
    assert np.abs(p.dense_q()).max() == pytest.approx(1.0)
    assert p.scale_b > 0 and p.scale_q > 0
    raw = QAPProblem.from_metric(p.pairwise.DX, p.pairwise.DY, p.b * 3, normalize=False)
    assert raw.normalized().b == pytest.approx(p.b)


def test_dense_q_refuses_over_budget():
    p = random_problem("metric", "many-to-one", 4, 6, seed=0)
    with pytest.raises(ValueError, match="memory budget"):
        p.dense_q(max_memory=1000)


@pytest.mark.parametrize("form", FORMS)
def test_save_load_roundtrip(tmp_path, form):
    p = random_problem(form, "injective", 3, 5, seed=4)
    path = p.save(tmp_path / "prob.npz")
    q = QAPProblem.load(path)
    a = np.array([0, 2, 4])
    assert q.evaluate(a) == pytest.approx(p.evaluate(a))
    assert (q.constraints.name, q.lam, q.name) == (p.constraints.name, p.lam, p.name)
    assert q.pairwise.form == p.pairwise.form


def test_from_scipy_matches_scipy_objective():
    from scipy.optimize import quadratic_assignment

    rng = np.random.default_rng(0)
    A, B = rng.integers(0, 9, (7, 7)), rng.integers(0, 9, (7, 7))
    res = quadratic_assignment(A, B, method="faq", options={"rng": np.random.default_rng(0)})
    p = QAPProblem.from_scipy(A, B)
    assert p.objective(res.col_ind) == pytest.approx(res.fun)
    pmax = QAPProblem.from_scipy(A, B, maximize=True)
    assert pmax.objective(res.col_ind) == pytest.approx(-res.fun)


def test_from_pygmtools_column_major_affinity():
    """K indexed column-major (j*n1 + i), maximised: objective is minus the score."""
    rng = np.random.default_rng(0)
    n1, n2 = 3, 4
    K = rng.random((n1 * n2, n1 * n2))
    K = K + K.T
    p = QAPProblem.from_pygmtools(K, n1, n2, constraints="injective")
    a = np.array([2, 0, 3])
    X = np.zeros((n1, n2))
    X[np.arange(n1), a] = 1
    v = X.ravel(order="F")  # pygmtools' column-major vectorisation
    assert p.objective(a) == pytest.approx(-(v @ K @ v))


@pytest.mark.parametrize("kwargs,match", [
    ({"lam": -0.1}, "lam"),
    ({"lam": float("nan")}, "lam"),
    ({"constraints": "bijectiv"}, "did you mean 'bijective'"),
])
def test_bad_parameters(kwargs, match):
    rng = np.random.default_rng(0)
    D = rng.random((4, 4))
    D = D + D.T
    with pytest.raises(ValueError, match=match):
        QAPProblem.from_metric(D, D, None, **kwargs)


def test_bad_arrays():
    D = np.ones((3, 3)) - np.eye(3)
    with pytest.raises(ValueError, match="shape"):
        QAPProblem.from_metric(D, D, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="NaN"):
        QAPProblem.from_metric(D, D, np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="symmetric"):
        QAPProblem.from_metric(np.triu(D), D, None)
    with pytest.raises(ValueError, match="n_x == n_y"):
        QAPProblem.from_koopmans_beckmann(np.eye(3), np.eye(4))
    with pytest.raises(ValueError, match="n_x <= n_y"):
        QAPProblem.from_metric(np.ones((4, 4)) - np.eye(4), D, None, constraints="injective")
    with pytest.raises(TypeError, match="lam must be a real number"):
        QAPProblem.from_metric(D, D, None, lam="0.3")


def test_check_assignment_rejects_infeasible():
    p = random_problem("metric", "injective", 3, 5, seed=0)
    with pytest.raises(ValueError, match="not feasible"):
        p.check_assignment([1, 1, 2])
    with pytest.raises(ValueError, match="length"):
        p.check_assignment([1, 2])


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 4), st.integers(0, 3), st.integers(0, 10_000))
def test_permuted_problem_has_permuted_values(n_x, extra, seed):
    n_y = n_x + extra
    p = random_problem("koopmans-beckmann", "injective", n_x, n_y, seed)
    rng = np.random.default_rng(seed)
    px, py = rng.permutation(n_x), rng.permutation(n_y)
    q = p.permuted(px, py)
    a_new = rng.permutation(n_y)[:n_x]  # an injective assignment of q
    a_old = np.empty(n_x, dtype=int)
    a_old[px] = py[a_new]
    assert q.objective(a_new) == pytest.approx(p.objective(a_old))
