"""Eigenfunction switching: near-degenerate eigenfunctions that come in another order on Y."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import qapcorr
from qapcorr.correspondence.evaluation import evaluate_match
from qapcorr.correspondence.switching import (
    degenerate_groups,
    estimate_with_switching,
    group_permutations,
)
from qapcorr.data import HERE
from qapcorr.shapes.mesh import load_mesh
from qapcorr.shapes.prepare import prepare_shape

WOLF0, WOLF1 = HERE / "wolf0.off", HERE / "wolf1.off"


def test_groups_are_runs_of_close_eigenvalues_on_either_shape():
    ev_x = np.array([0.0, 1.0, 2.0, 2.05, 2.09, 5.0, 9.0])
    ev_y = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 5.1])
    # columns: 0..5 for eigenfunctions 1..6; X groups (1,2,3), Y groups (4,5)
    assert degenerate_groups(ev_x, ev_y, 6, 0.05) == [(1, 2, 3), (4, 5)]
    assert degenerate_groups(ev_x, ev_y, 6, 0.0) == []
    assert degenerate_groups(ev_x, ev_y, 3, 0.05) == [(1, 2)]


def test_permutations_stay_inside_groups_identity_first():
    perms = group_permutations([(1, 2), (4, 5)], 6)
    assert perms[0] == tuple(range(6)) and len(perms) == 4
    for p in perms:
        assert sorted(p) == list(range(6))
        assert p[0] == 0 and p[3] == 3 and set(p[1:3]) == {1, 2} and set(p[4:6]) == {4, 5}
    assert len(group_permutations([(0, 1, 2, 3, 4)], 5, max_count=24)) == 24


@pytest.fixture(scope="module")
def wolf_coarse():
    s = prepare_shape(load_mesh(WOLF0), n_samples=300, n_eigs=7, seed=0, cache=False)
    c = s.samples.indices
    D = np.asarray(s.samples.distances[:, c], dtype=float)
    return s.spectrum.evecs[c, 1:7], 0.5 * (D + D.T), s.spectrum.evals


# D_X = D_Y exactly: every coarse pair is consistent, so k-means finds fewer distinct clusters
@pytest.mark.filterwarnings("ignore:Number of distinct clusters")
def test_a_swapped_and_flipped_copy_is_recognised(wolf_coarse):
    P, D, ev = wolf_coarse
    # Y = X with eigenfunctions 3 and 4 (columns 2, 3) swapped and two of them flipped
    perm_y = [0, 1, 3, 2, 4, 5]
    flips = np.array([1, -1, 1, 1, -1, 1])
    PY = P[:, perm_y] * flips
    est = estimate_with_switching(P, PY, D, D, evals=(ev, ev), n_clusters=20, seed=0,
                                  rel_gap=0.05)
    # the kept order undoes the swap, and the best sequence then undoes the flips
    assert est.perm == (0, 1, 3, 2, 4, 5)
    best = np.asarray(est.sequences[0].signs)
    np.testing.assert_array_equal(PY[:, list(est.perm)] * best, P)
    assert est.perm_distortions[est.perm] < 0.5 * est.perm_distortions[tuple(range(6))]
    # no group, no search: the identity, as without switching
    plain = estimate_with_switching(P, PY, D, D, evals=(ev, ev), n_clusters=20, seed=0,
                                    rel_gap=0.0)
    assert plain.perm == tuple(range(6)) and len(plain.perm_distortions) == 1


@pytest.mark.filterwarnings("ignore:Number of distinct clusters")
def test_an_unswapped_pair_keeps_the_identity(wolf_coarse):
    P, D, ev = wolf_coarse
    est = estimate_with_switching(P, P * -1, D, D, evals=(ev, ev), n_clusters=20, seed=0)
    assert est.perm == tuple(range(6))


@pytest.mark.slow
def test_switching_changes_the_outcome_on_a_stretched_wolf(tmp_path):
    """wolf1 stretched by 8 % along y swaps its eigenfunctions 3 and 4 (eigenvalues 17.6, 17.8
    against wolf0's 17.3, 17.5): without switching no sign sequence aligns the descriptors (every
    candidate's coarse distortion ≈ 0.215, orientation scores ≈ 0, eight IQPs, some stopped by
    the limit); with it the order is found (distortion 0.052), the two mirror sequences come out
    with orientation ±0.99 and the primary map is the better one."""
    w1 = load_mesh(WOLF1)
    V = w1.vertices.copy()
    V[:, 1] *= 1.08
    path = tmp_path / "wolf1_stretched.off"
    trimesh.Trimesh(V, w1.faces, process=False).export(path)
    kw = dict(n_x=12, n_y=24, n_coarse=400, shells_k=60, time_limit=20, symmetries=2, cache=False)
    on = qapcorr.match_shapes(WOLF0, path, **kw)
    off = qapcorr.match_shapes(WOLF0, path, switch_gap=0.0, **kw)
    evaluate_match(on, "identity")
    evaluate_match(off, "identity")
    assert on.signs.perm == (0, 1, 3, 2, 4, 5) and on.primary.perm == on.signs.perm
    assert off.primary.perm is None
    assert on.primary.orientation > 0.8 and on.symmetric.orientation < -0.8
    assert abs(off.primary.orientation) < 0.3
    assert on.primary.dis < off.primary.dis
    assert on.primary.scores["geodesic_error"] < 0.02
    assert on.to_dict()["alignments"][0]["perm"] == [0, 1, 3, 2, 4, 5]
