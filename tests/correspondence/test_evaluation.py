"""Ground-truth loading and the geodesic error (Eq. 30) on small meshes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from qapcorr.correspondence.evaluation import (
    GroundTruth,
    error_matrix,
    ground_truth_images,
    load_baryc_gt,
    load_vts,
    pair_errors,
    parse_ground_truth,
    row_consistency,
    sampling_floor,
)
from qapcorr.shapes.distances import HeatGeodesics, graph_geodesics
from qapcorr.shapes.mesh import make_mesh


@pytest.fixture(scope="module")
def sphere():
    s = trimesh.creation.icosphere(subdivisions=2)
    return make_mesh(s.vertices, s.faces, "sphere")


def _vts(path, ids):
    path.write_text("".join(f"{i}\n" for i in ids))
    return path


def test_load_vts_is_one_based(tmp_path):
    p = _vts(tmp_path / "a.vts", [1, 5, 3])
    np.testing.assert_array_equal(load_vts(p), [0, 4, 2])
    with pytest.raises(ValueError, match="1-based"):
        load_vts(_vts(tmp_path / "b.vts", [1, 0]))
    (tmp_path / "c.vts").write_text("1\nx\n")
    with pytest.raises(ValueError, match="c.vts:2"):
        load_vts(tmp_path / "c.vts")
    with pytest.raises(FileNotFoundError):
        load_vts(tmp_path / "missing.vts")


def test_load_baryc_gt_takes_the_heaviest_corner_of_a_one_based_face(tmp_path):
    faces = np.array([[0, 1, 2], [2, 3, 4], [4, 5, 0]])
    p = tmp_path / "a.baryc_gt"
    p.write_text("1 0.2 0.7 0.1\n3 0.1 0.1 0.8\n2 1.0 0.0 0.0\n")
    np.testing.assert_array_equal(load_baryc_gt(p, faces), [1, 0, 2])
    p.write_text("4 0.2 0.7 0.1\n")
    with pytest.raises(ValueError, match="within 1..3"):
        load_baryc_gt(p, faces)
    p.write_text("1 0.5 0.5\n")
    with pytest.raises(ValueError, match="three weights"):
        load_baryc_gt(p, faces)
    p.write_text("")
    with pytest.raises(ValueError, match="no rows"):
        load_baryc_gt(p, faces)
    with pytest.raises(FileNotFoundError):
        load_baryc_gt(tmp_path / "missing.baryc_gt", faces)


def test_shared_shrec16_truth_lands_on_the_full_shape(meshes_dir):
    d = meshes_dir / "shrec16_partial"
    if not d.is_dir():
        pytest.skip(f"no SHREC'16 partial shapes at {d}")
    full = trimesh.load(d / "null" / "wolf.off", process=False)
    part = trimesh.load(d / "cuts" / "cuts_wolf_shape_1.off", process=False)
    ids = load_baryc_gt(d / "cuts" / "cuts_wolf_shape_1.baryc_gt", full.faces)
    sym = load_baryc_gt(d / "cuts" / "cuts_wolf_shape_1.baryc_gt_sym", full.faces)
    assert ids.shape == sym.shape == (len(part.vertices),)
    assert 0 <= ids.min() and ids.max() < len(full.vertices)
    assert (ids != sym).mean() > 0.5  # the mirror differs off the plane of symmetry


def test_vts_pairs_several_rows_and_nearest_listed_rule(sphere, tmp_path):
    n = sphere.n_vertices
    # rows: X vertex -> Y vertex (1-based in the files); Y vertex 10 is listed twice
    xs = [1, 2, 3, 4]
    ys = [11, 11, 21, 31]
    gt = GroundTruth.from_vts(sphere, sphere, _vts(tmp_path / "x.vts", xs),
                              _vts(tmp_path / "y.vts", ys))
    assert set(gt.preimages(10).tolist()) == {0, 1}  # several rows: all preimages kept
    assert gt.preimages(20).tolist() == [2]
    assert gt.listed.sum() == 3 and gt.listed[[10, 20, 30]].all()
    # an unlisted vertex takes the preimages of its nearest listed vertex (edge graph)
    d = graph_geodesics(sphere, [10, 20, 30])
    for v in (0, 57, n - 1):
        owner = [10, 20, 30][int(np.argmin(d[:, v]))]
        assert set(gt.preimages(v).tolist()) == set(gt.preimages(owner).tolist())
    # error is the minimum distance over the preimages
    rows = HeatGeodesics(sphere).from_vertices([1, 5])
    e = pair_errors(rows, [10, 20], gt)
    assert e[0] == pytest.approx(min(rows[0, 0], rows[0, 1]))
    assert e[0] == 0.0  # x = vertex 1 is one of the preimages of y = 10
    assert e[1] == pytest.approx(rows[1, 2])


def test_identity_ground_truth_and_floor(sphere):
    gt = parse_ground_truth("identity", sphere, sphere)
    samples = np.array([0, 7, 30])
    rows = HeatGeodesics(sphere).from_vertices(samples)
    np.testing.assert_allclose(pair_errors(rows, samples, gt), 0.0)
    E = error_matrix(rows, np.array([7, 30, 100]), gt)
    assert E.shape == (3, 3)
    assert E[1, 0] == 0.0 and E[2, 1] == 0.0 and E[0, 0] > 0
    # floor: x=0 has no exact y sample, the other two do
    assert sampling_floor(rows, np.array([7, 30, 100]), gt) == pytest.approx(
        min(E[0]) / 3)


def test_ground_truth_images_are_the_zero_error_vertices(sphere, tmp_path):
    rows = HeatGeodesics(sphere).from_vertices([0, 7, 30])
    # identity: each x's image is its own vertex
    ident = GroundTruth.identity(sphere, sphere)
    np.testing.assert_array_equal(ground_truth_images(rows, ident), [0, 7, 30])
    # sparse rows: the image is a listed vertex with the smallest error over every Y vertex
    gt = GroundTruth.from_vts(sphere, sphere, _vts(tmp_path / "x.vts", [1, 8, 9, 31]),
                              _vts(tmp_path / "y.vts", [41, 51, 61, 71]))
    img = ground_truth_images(rows, gt)
    E = error_matrix(rows, np.arange(sphere.n_vertices), gt)
    assert gt.listed[img].all()
    np.testing.assert_allclose(pair_errors(rows, img, gt), np.nanmin(E, axis=1))
    assert img[0] == 40 and img[2] == 70  # x = 0 and 30 are listed: zero error
    with pytest.raises(ValueError, match="columns"):
        ground_truth_images(rows[:, :5], gt)


def test_ground_truth_errors(sphere, tmp_path):
    small = make_mesh(sphere.vertices[:4], [[0, 1, 2], [0, 2, 3]], "quad")
    with pytest.raises(ValueError, match="equal vertex counts"):
        GroundTruth.identity(sphere, small)
    with pytest.raises(ValueError, match="different lengths"):
        GroundTruth.from_pairs(sphere, sphere, [0, 1], [0])
    with pytest.raises(ValueError, match="outside"):
        GroundTruth.from_pairs(sphere, sphere, [0, 10_000], [0, 1])
    with pytest.raises(ValueError, match="identity"):
        parse_ground_truth("mirror", sphere, sphere)


def test_row_consistency_flags_misplaced_rows(sphere):
    ids = np.arange(sphere.n_vertices)
    heat = HeatGeodesics(sphere)
    wrong = np.array([3, 40, 77, 120, 150])
    ids_y = ids.copy()
    ids_y[wrong] = [int(np.argmax(heat.from_vertex(int(v)))) for v in wrong]  # antipodes
    score = row_consistency(sphere, sphere, ids, ids_y, n_ref=40)
    assert np.all(score[wrong] > 0.3)
    good = np.setdiff1d(ids, wrong)
    # the correct rows agree with almost every reference (the 5 bad ones are a small minority)
    assert np.nanmax(score[good]) < 0.05
    np.testing.assert_array_equal(row_consistency(sphere, sphere, ids, ids_y, n_ref=40), score)
    with pytest.raises(ValueError, match="same length"):
        row_consistency(sphere, sphere, ids, ids_y[:-1])
    with pytest.raises(ValueError, match="n_ref"):
        row_consistency(sphere, sphere, ids, ids_y, n_ref=0)


def test_shared_michael2_mirrored_ground_truth_has_misplaced_rows():
    from pathlib import Path

    from qapcorr.shapes.mesh import load_mesh

    d = Path(__file__).resolve().parents[3] / "shared" / "data" / "meshes" / "tosca_r5k"
    if not (d / "corres" / "michael2.sym.vts").is_file():
        pytest.skip("shared tosca_r5k data not found")
    m2 = load_mesh(d / "michael2.off")
    bad = []
    for other in ("michael0", "michael1"):
        s = row_consistency(load_mesh(d / f"{other}.off"), m2,
                            load_vts(d / "corres" / f"{other}.vts"),
                            load_vts(d / "corres" / "michael2.sym.vts"), seed=1)
        bad.append(set(np.flatnonzero(s > 0.3).tolist()))
        assert np.nanmedian(s) < 0.15
    # the same rows are off against both other poses: the file, not a pose, is at fault
    assert len(bad[0] & bad[1]) >= 20
