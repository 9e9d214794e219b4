"""The ``sdp`` bound-only solver: certified bound, rounded assignment, options."""

from __future__ import annotations

import pytest

import qapcorr

from ..conftest import FORMS, SIZES, random_problem

pytest.importorskip("cvxpy")


@pytest.mark.parametrize("relaxation", ["qcr", "miqcr", "miqcr-gangster"])
@pytest.mark.parametrize("cons,n_x,n_y", SIZES)
def test_bound_below_the_optimum(relaxation, cons, n_x, n_y):
    p = random_problem("koopmans-beckmann", cons, n_x, n_y, seed=4)
    r = qapcorr.solve(p, "sdp", relaxation=relaxation)
    opt = qapcorr.solve(p, "brute").objective
    assert r.bound <= opt <= r.objective
    assert r.extra["sdp_bound"] == r.bound
    assert r.extra["relaxation"] == relaxation


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("cons,n_x,n_y", SIZES)
def test_pruned_sdp_bound_below_the_optimum(form, cons, n_x, n_y):
    """The pruned SDP (order kept + 1) bounds the whole problem, and is no weaker than the
    SDP of every label (it is that SDP with the dropped labels fixed to 0)."""
    p = random_problem(form, cons, n_x, n_y, seed=6)
    opt = qapcorr.solve(p, "brute").objective
    r = qapcorr.solve(p, "sdp", seed=0)
    full = qapcorr.solve(p, "sdp", seed=0, prune=False)
    assert r.bound <= opt <= r.objective <= r.extra["incumbent_objective"]
    assert r.bound >= full.bound - 1e-6 * max(1, abs(opt))
    assert r.extra["sdp_order"] == r.extra["labels_kept"] + 1 and r.extra["prune"] is True
    assert full.extra["sdp_order"] == n_x * n_y + 1 and "labels_kept" not in full.extra


def test_tight_sdp_proves_a_shape_like_instance():
    from qapcorr.core.synthetic import shape_like_instance

    p, _ = shape_like_instance(5, 8, seed=0)
    r = qapcorr.solve(p, "sdp")
    assert r.status == "optimal"
    assert r.objective == pytest.approx(qapcorr.solve(p, "brute").objective, rel=1e-9)


def test_scs_and_clarabel_agree():
    p = random_problem("metric", "bijective", 5, 5, seed=0)
    a = qapcorr.solve(p, "sdp", sdp_solver="CLARABEL").bound
    b = qapcorr.solve(p, "sdp", sdp_solver="SCS").bound
    assert a == pytest.approx(b, abs=1e-2 * max(1, abs(a)))


@pytest.mark.parametrize("opts,err", [({"relaxation": "rlt"}, ValueError),
                                      ({"local_search": 1}, TypeError),
                                      ({"prune": "yes"}, TypeError),
                                      ({"sdp_solver": "scs"}, ValueError)])
def test_bad_options(opts, err):
    p = random_problem("metric", "many-to-one", 3, 4, seed=0)
    with pytest.raises(err):
        qapcorr.solve(p, "sdp", **opts)
