"""The cvxpy solver's convexifications: exact on feasible points, PSD, certified bounds."""

from __future__ import annotations

import numpy as np
import pytest

import qapcorr
from qapcorr.solvers._qcr import MODES, solve_sdp_dual

from ..conftest import FORMS, SIZES, random_problem

pytest.importorskip("cvxpy")
from qapcorr.solvers.cvxpy import CONVEXIFY, convex_objective  # noqa: E402

SMALL = [("bijective", 5, 5), ("many-to-one", 3, 5), ("injective", 3, 5)]


@pytest.mark.parametrize("mode", CONVEXIFY)
@pytest.mark.parametrize("cons,n_x,n_y", SMALL)
@pytest.mark.parametrize("form", FORMS)
def test_convexified_objective_equals_the_original(mode, cons, n_x, n_y, form):
    p = random_problem(form, cons, n_x, n_y, seed=3)
    P, c, extra, _ = convex_objective(p, mode)
    assert np.linalg.eigvalsh(P)[0] >= 0  # PSD: cvxpy's psd_wrap is not a lie
    opt = qapcorr.solve(p, "brute").objective
    for a in p.constraints.enumerate(n_x, n_y):
        x = p.assignment_matrix(a).ravel()
        assert x @ P @ x + c @ x == pytest.approx(p.objective(a), rel=1e-9, abs=1e-9)
    if mode != "mineig":
        assert extra["sdp_bound"] <= opt + 1e-9


@pytest.mark.parametrize("cons,n_x,n_y", SIZES)
def test_sdp_bounds_are_ordered_and_safe(cons, n_x, n_y):
    """More constraints in the SDP, higher bound; every certified bound below the optimum."""
    p = random_problem("metric", cons, n_x, n_y, seed=1)
    opt = qapcorr.solve(p, "brute").objective
    bounds = [solve_sdp_dual(p, m)[0].bound for m in ("qcr", "miqcr", "miqcr-gangster")]
    assert bounds[0] <= bounds[1] + 1e-6 and bounds[0] <= bounds[2] + 1e-6
    assert max(bounds) <= opt


def test_certified_bound_survives_a_perturbed_dual():
    """A dual point pushed off optimality still gives a bound below the optimum."""
    p = random_problem("koopmans-beckmann", "bijective", 5, 5, seed=0)
    opt = qapcorr.solve(p, "brute").objective
    pert = solve_sdp_dual(p, "miqcr-gangster")[0].to_dict()
    z = np.array(pert["z"])
    z[0] += 0.05 * max(1.0, abs(z[0]))  # t above the SDP value: M is no longer PSD
    pert["z"] = z.tolist()
    P, c, extra, _ = convex_objective(p, "miqcr-gangster", perturbation=pert)
    assert extra["sdp_bound"] <= opt
    assert np.linalg.eigvalsh(P)[0] >= 0


def test_perturbation_round_trip_skips_the_sdp():
    p = random_problem("metric", "many-to-one", 4, 6, seed=0)
    r1 = qapcorr.solve(p, "cvxpy", convexify="miqcr")
    r2 = qapcorr.solve(p, "cvxpy", convexify="miqcr", perturbation=r1.extra["perturbation"])
    assert r2.extra["sdp_seconds"] == 0.0 and r2.extra["sdp_status"] == "reused"
    assert r2.objective == pytest.approx(r1.objective)
    assert r2.extra["sdp_bound"] == pytest.approx(r1.extra["sdp_bound"], abs=1e-7)


@pytest.mark.parametrize("prune", [True, False])
@pytest.mark.parametrize("mode", CONVEXIFY)
def test_every_convexification_is_exact(mode, prune):
    p = random_problem("lawler", "injective", 3, 5, seed=2)
    r = qapcorr.solve(p, "cvxpy", convexify=mode, prune=prune)
    assert r.status == "optimal"
    assert r.objective == pytest.approx(qapcorr.solve(p, "brute").objective, rel=1e-7)
    assert r.extra["convexify"] == mode and r.extra["prune"] is prune


# --------------------------------------------------------------------------- pruning
@pytest.mark.parametrize("mode", CONVEXIFY)
@pytest.mark.parametrize("cons,n_x,n_y", SMALL)
def test_restricted_convexification_is_exact_and_bounds_what_it_keeps(mode, cons, n_x, n_y):
    """On any label subset holding a feasible assignment (here random, no proof): exact on
    the assignments inside it, PSD, and the certified SDP bound is below their minimum."""
    p = random_problem("lawler", cons, n_x, n_y, seed=8)
    a0 = np.array(next(iter(p.constraints.enumerate(n_x, n_y))))
    allowed = np.random.default_rng(0).random((n_x, n_y)) < 0.5
    allowed[np.arange(n_x), a0] = True
    keep = np.flatnonzero(allowed)
    P, c, extra, _ = convex_objective(p, mode, keep=keep)
    assert np.linalg.eigvalsh(P)[0] >= 0 and extra["variables"] == len(keep)
    inside = [a for a in p.constraints.enumerate(n_x, n_y) if allowed[np.arange(n_x), a].all()]
    for a in inside:
        x = p.assignment_matrix(a).ravel()[keep]
        assert x @ P @ x + c @ x == pytest.approx(p.objective(a), rel=1e-9, abs=1e-9)
    if mode != "mineig":
        assert extra["sdp_order"] == len(keep) + 1
        assert extra["sdp_bound"] <= min(p.objective(a) for a in inside) + 1e-9


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("cons,n_x,n_y", SIZES)
def test_pruned_and_unpruned_agree_with_brute_force(form, cons, n_x, n_y):
    p = random_problem(form, cons, n_x, n_y, seed=6)
    opt = qapcorr.solve(p, "brute").objective
    pruned = qapcorr.solve(p, "cvxpy", seed=0)
    full = qapcorr.solve(p, "cvxpy", seed=0, prune=False)
    assert pruned.status == full.status == "optimal"
    assert pruned.objective == pytest.approx(opt, rel=1e-7, abs=1e-9)
    assert full.objective == pytest.approx(opt, rel=1e-7, abs=1e-9)
    assert pruned.bound <= opt + 1e-9 * max(1, abs(opt))
    assert pruned.extra["sdp_bound"] <= opt + 1e-9 * max(1, abs(opt))
    kept = pruned.extra["labels_kept"]
    assert n_x <= kept <= n_x * n_y == pruned.extra["labels_total"]
    assert pruned.extra["sdp_order"] == kept + 1 and pruned.extra["prune_s"] >= 0
    assert full.extra["sdp_order"] == n_x * n_y + 1 and "labels_kept" not in full.extra


def test_a_pruned_perturbation_needs_its_labels_proven():
    p = random_problem("metric", "many-to-one", 4, 6, seed=0)
    pert = qapcorr.solve(p, "cvxpy", seed=0).extra["perturbation"]
    assert pert["keep"] is not None
    with pytest.raises(ValueError, match="prune=True"):
        qapcorr.solve(p, "cvxpy", perturbation=pert, prune=False)
    fewer = {**pert, "keep": pert["keep"][:-1]}  # a label this run's pruning keeps is missing
    with pytest.raises(ValueError, match="miss"):
        qapcorr.solve(p, "cvxpy", perturbation=fewer, seed=0)
    with pytest.raises(ValueError, match="flat variable indices"):
        qapcorr.solve(p, "cvxpy", perturbation={**pert, "keep": [0, 10**6]}, seed=0)


@pytest.mark.parametrize("opts,err", [
    ({"convexify": "shor"}, ValueError), ({"sdp_solver": "MOSEK"}, ValueError),
    ({"sdp_share": 0}, ValueError), ({"sdp_share": "half"}, TypeError),
    ({"prune": 1}, TypeError),
    ({"convexify": "mineig", "perturbation": {"mode": "qcr", "z": []}}, ValueError),
    ({"convexify": "qcr", "perturbation": [1, 2]}, TypeError),
    ({"convexify": "qcr", "perturbation": {"mode": "miqcr", "z": [0.0]}}, ValueError),
    ({"convexify": "qcr", "perturbation": {"mode": "qcr", "z": [0.0]}}, ValueError),
])
def test_bad_options(opts, err):
    p = random_problem("metric", "many-to-one", 3, 4, seed=0)
    with pytest.raises(err):
        qapcorr.solve(p, "cvxpy", **opts)


def test_modes_match_the_sdp_relaxations():
    assert set(CONVEXIFY) == set(MODES) | {"mineig"}
    assert CONVEXIFY[0] == "miqcr-gangster"  # the default (README's measured best)
