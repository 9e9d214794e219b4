"""Each shape stage alone on small meshes: validation, LBO, geodesics, FPS, descriptors, signs."""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh

from qapcorr.correspondence.orientation import orientation_score, orientation_tensor
from qapcorr.correspondence.signs import (
    classical_mds,
    coarse_map,
    distortion_matrix,
    estimate_sign_sequences,
    vote,
)
from qapcorr.shapes.descriptors import (
    DESCRIPTORS,
    descriptor_distance,
    get_descriptor,
)
from qapcorr.shapes.distances import (
    HeatGeodesics,
    commute_time_distances,
    exact_geodesics,
    fmm_geodesics,
    geodesic_diameter,
    get_metric,
    graph_geodesics,
)
from qapcorr.shapes.mesh import (
    Mesh,
    from_original_ids,
    load_mesh,
    make_mesh,
    validate_mesh,
)
from qapcorr.shapes.sampling import fps
from qapcorr.shapes.scale import normalize_scale
from qapcorr.shapes.spectral import eigenpairs, laplacian, spectrum

DATA = Path(__file__).resolve().parents[2] / "src" / "qapcorr" / "data"


@pytest.fixture(scope="module")
def sphere() -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=3)
    return make_mesh(s.vertices, s.faces, "sphere")


@pytest.fixture(scope="module")
def wolf() -> Mesh:
    return load_mesh(DATA / "wolf0.off")


def great_circle(V: np.ndarray, i: int) -> np.ndarray:
    u = V / np.linalg.norm(V, axis=1, keepdims=True)
    return np.arccos(np.clip(u @ u[i], -1.0, 1.0))


# ----------------------------------------------------------------------------- meshes
def _write(tmp_path, name, text) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


TRI = "OFF\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n"


def test_load_off_keeps_vertex_order(tmp_path):
    m = load_mesh(_write(tmp_path, "ok.off", TRI))
    assert m.n_vertices == 4 and m.n_faces == 2 and m.name == "ok"
    np.testing.assert_array_equal(m.vertices[2], [1, 1, 0])
    assert m.area == pytest.approx(1.0)


def test_load_ply_obj_and_coff(tmp_path):
    ico = trimesh.creation.icosphere(subdivisions=1)
    for suffix in (".ply", ".obj"):
        path = tmp_path / f"ico{suffix}"
        ico.export(path)
        m = load_mesh(path)
        assert m.n_vertices == len(ico.vertices) and m.n_faces == len(ico.faces)
        np.testing.assert_allclose(m.vertices, ico.vertices, atol=1e-6)  # order kept
    coff = "COFF\n4 2 0\n" + "".join(f"{v} 0 255 0 255\n" for v in ("0 0", "1 0", "1 1", "0 1"))
    m = load_mesh(_write(tmp_path, "c.off", coff + "3 0 1 2\n3 0 2 3\n"))
    assert m.n_faces == 2
    with pytest.raises(ValueError, match="unsupported mesh format"):
        load_mesh(_write(tmp_path, "m.stl", "solid"))


def test_missing_file_raises_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.off"):
        load_mesh(tmp_path / "nope.off")


@pytest.mark.parametrize("name,text,match", [
    ("junk.off", "hello world\n", "junk.off: bad OFF header"),
    ("short.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n", "short.off: the header declares 3 vertices"),
    ("quad.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n", "polygonal"),
    ("quad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n", "polygonal"),
    ("nan.off", "OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n", "non-finite"),
    ("flat.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n", "zero-area"),
    ("range.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "range.off"),
])
def test_bad_files_raise_value_error_naming_file_and_problem(tmp_path, name, text, match):
    with pytest.raises(ValueError, match=match) as info:
        load_mesh(_write(tmp_path, name, text))
    assert name in str(info.value)


def test_validate_arrays_name_the_problem():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    with pytest.raises(ValueError, match="outside 0..2"):
        validate_mesh(V, [[0, 1, 3]], "m")
    validate_mesh(V, [[0, 1, 1]], "m")  # degenerate: repaired later (make_mesh), not refused
    with pytest.raises(ValueError, match="triangles"):
        validate_mesh(V, [[0, 1, 2, 0]], "m")
    with pytest.raises(ValueError, match="shape"):
        validate_mesh(V[:, :2], [[0, 1, 2]], "m")
    validate_mesh(V, [[0, 1, 2]], "m")  # fine


def test_components_keep_largest_with_vertex_map(caplog):
    a = trimesh.creation.capsule(height=2.0, radius=0.5, count=[8, 8])
    b = trimesh.creation.icosphere(subdivisions=1)
    V = np.vstack([b.vertices + [5, 0, 0], a.vertices])  # small component first
    F = np.vstack([b.faces, a.faces + len(b.vertices)])
    with caplog.at_level(logging.WARNING, logger="qapcorr"):
        m = make_mesh(V, F, "two")
    assert "largest of 2 components" in caplog.text
    assert m.n_vertices == len(a.vertices) and m.n_original == len(V)
    np.testing.assert_allclose(m.vertices, V[m.vertex_map])
    np.testing.assert_array_equal(m.vertex_map, np.arange(len(b.vertices), len(V)))
    # a dropped vertex lands on the nearest kept one
    near = np.argmin(np.linalg.norm(m.vertices - V[0], axis=1))
    assert from_original_ids(m, [0])[0] == near
    assert from_original_ids(m, [len(b.vertices)])[0] == 0
    with pytest.raises(ValueError, match="2 connected components"):
        make_mesh(V, F, "two", keep="error")


def test_scale_normalisation(wolf):
    unit, f = normalize_scale(wolf, "area")
    assert unit.area == pytest.approx(1.0)
    assert f == pytest.approx(1 / np.sqrt(wolf.area))
    dm, _ = normalize_scale(wolf, "diameter")
    assert geodesic_diameter(dm) == pytest.approx(1.0, rel=1e-6)
    with pytest.raises(ValueError, match="scale mode"):
        normalize_scale(wolf, "volume")


# ----------------------------------------------------------------------------- spectrum
@pytest.mark.parametrize("kind", ["robust", "cotan"])
def test_sphere_spectrum_matches_l_l_plus_1(sphere, kind):
    spec = spectrum(sphere, 16, kind=kind)
    expected = np.repeat([0, 2, 6, 12], [1, 3, 5, 7]).astype(float)
    assert spec.evals[0] == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(spec.evals[1:], expected[1:], rtol=0.03)
    # multiplicities: the gaps between the groups are far larger than inside them
    assert spec.evals[4] / spec.evals[3] > 2.5 and spec.evals[9] / spec.evals[8] > 1.7
    G = spec.evecs.T @ (spec.mass[:, None] * spec.evecs)
    np.testing.assert_allclose(G, np.eye(16), atol=1e-8)
    assert np.ptp(spec.evecs[:, 0]) < 1e-8 and spec.evecs[0, 0] > 0  # constant, positive


def test_graph_laplacian_variant(sphere):
    spec = spectrum(sphere, 5, kind="graph")
    assert spec.evals[0] == pytest.approx(0, abs=1e-8)
    assert np.all(np.diff(spec.evals) >= -1e-12) and spec.evals[1] > 0
    assert spec.mass.sum() == pytest.approx(sphere.area)
    with pytest.raises(ValueError, match="unknown Laplacian"):
        laplacian(sphere.vertices, sphere.faces, "fem")


def test_neumann_boundary_on_open_capsule():
    cap = trimesh.creation.capsule(height=2.0, radius=0.5, count=[16, 16])
    keep = cap.triangles_center[:, 2] < 0.9  # cut one end off: an open tube with a cap
    m = make_mesh(cap.vertices, cap.faces[keep], "open")
    assert len(m.boundary_edges()) > 0
    L, M = laplacian(m.vertices, m.faces)
    np.testing.assert_allclose(L @ np.ones(m.n_vertices), 0, atol=1e-9)  # constants in kernel
    evals, evecs = eigenpairs(L, M, 4)
    assert evals[0] == pytest.approx(0, abs=1e-8)  # Neumann: 0 is an eigenvalue
    assert evals[1] > 1e-3
    with pytest.raises(ValueError, match="k must be"):
        eigenpairs(L, M, m.n_vertices)


# ----------------------------------------------------------------------------- geodesics
def _rel_err(d, truth):
    far = truth > 0.3
    return float(np.mean(np.abs(d[far] - truth[far]) / truth[far]))


def test_heat_geodesics_match_great_circles(sphere):
    d = HeatGeodesics(sphere).from_vertices([0, 17])
    for r, i in enumerate([0, 17]):
        truth = great_circle(sphere.vertices, i)
        assert d[r, i] == 0.0
        assert np.max(np.abs(d[r] - truth)) < 0.03 * np.pi
        # within a few %: the inscribed polyhedron's geodesics are ~1 % shorter anyway
        assert _rel_err(d[r], truth) < 0.03


def test_fmm_and_exact_geodesics(sphere):
    truth = great_circle(sphere.vertices, 5)
    f = fmm_geodesics(sphere, [5])[0]
    assert f[5] == 0.0 and _rel_err(f, truth) < 0.03
    pytest.importorskip("igl")
    e = exact_geodesics(sphere, [5])[0]
    assert e[5] == 0.0 and _rel_err(e, truth) < 0.01  # exact on the polyhedron
    np.testing.assert_allclose(exact_geodesics(sphere, [5], [0, 100])[0], e[[0, 100]])


def test_metric_registry_and_spectral_distances(sphere):
    spec = spectrum(sphere, 10)
    samples = np.array([0, 1, 50, 200])
    for name in ("heat", "commute", "diffusion"):
        D = get_metric(name)(sphere, spec, samples)
        assert D.shape == (4, 4)
        np.testing.assert_allclose(D, D.T)
        assert np.all(np.diag(D) == 0) and np.all(D[~np.eye(4, dtype=bool)] > 0)
    C = commute_time_distances(spec.evals, spec.evecs[samples])
    # on a sphere farther points are farther in commute time too
    g = great_circle(sphere.vertices, 0)[samples]
    assert np.argsort(C[0])[-1] == np.argsort(g)[-1]
    with pytest.raises(ValueError, match="unknown metric"):
        get_metric("manhattan")


def test_graph_geodesics_nearest_source(sphere):
    dist, nearest = graph_geodesics(sphere, [3, 40], return_nearest=True)
    assert dist[3] == 0 and nearest[3] == 0 and nearest[40] == 1
    full = graph_geodesics(sphere, [3, 40])
    np.testing.assert_allclose(dist, full.min(axis=0))
    # the reported source is a nearest one (ties may go either way)
    np.testing.assert_allclose(full[nearest, np.arange(sphere.n_vertices)], dist)


# ----------------------------------------------------------------------------- sampling
def test_fps_covering_radius_and_separation(sphere):
    res = fps(sphere, 30, seed=3)
    assert len(set(res.indices.tolist())) == 30
    r = res.covering_radius()
    # every vertex is within r of a sample ...
    assert np.all(res.distances.min(axis=0) <= r + 1e-12)
    # ... and samples are pairwise at least r apart (distance measured from the earlier one)
    D = res.distances[:, res.indices]
    assert np.min(D[np.triu_indices(30, 1)]) >= r - 1e-12
    # greedy: radii do not increase, and a prefix is the shorter run
    assert np.all(np.diff(res.radii[1:]) <= 1e-12)
    np.testing.assert_array_equal(fps(sphere, 10, seed=3).indices, res.indices[:10])


def test_fps_seeding(sphere):
    a, b = fps(sphere, 5, seed=1), fps(sphere, 5, seed=1)
    np.testing.assert_array_equal(a.indices, b.indices)
    starts = {int(fps(sphere, 1, seed=s).indices[0]) for s in range(6)}
    assert len(starts) > 1
    assert fps(sphere, 1, start=7).indices[0] == 7
    with pytest.raises(ValueError, match="number of samples"):
        fps(sphere, 0)


# ----------------------------------------------------------------------------- descriptors
def test_descriptors(sphere):
    spec = spectrum(sphere, 12)
    F = DESCRIPTORS["eig"](spec.evals, spec.evecs, 6, [1, -1, 1, 1, 1, 1])
    np.testing.assert_allclose(F[:, 1], -spec.evecs[:, 2])
    A = get_descriptor("abs")(spec.evals, spec.evecs, 6)
    np.testing.assert_allclose(A, np.abs(F))
    for name in ("hks", "wks"):
        H = get_descriptor(name)(spec.evals, spec.evecs, 6)
        assert H.shape[0] == sphere.n_vertices and np.all(np.isfinite(H))
    # HKS is intrinsic: on a sphere (all points alike) it is nearly constant
    H = get_descriptor("hks")(spec.evals, spec.evecs)
    assert np.ptp(H, axis=0).max() < 0.1 * H.mean()
    b = descriptor_distance(F[:3], F[:5])
    assert b.shape == (3, 5) and np.allclose(np.diag(b[:, :3]), 0)
    with pytest.raises(ValueError, match="signs"):
        DESCRIPTORS["eig"](spec.evals, spec.evecs, 6, [1, 0, 1, 1, 1, 1])
    with pytest.raises(ValueError, match="unknown descriptor"):
        get_descriptor("sift")


# ----------------------------------------------------------------------------- signs
def test_sign_stage_helpers():
    rng = np.random.default_rng(0)
    FX = rng.standard_normal((30, 4))
    perm = rng.permutation(30)
    assert np.array_equal(coarse_map(FX, FX[perm]), np.argsort(perm))
    D = rng.random((30, 30))
    D = D + D.T
    np.fill_diagonal(D, 0)
    assert np.allclose(distortion_matrix(D, D, np.arange(30)), 0)
    # MDS of Euclidean distances recovers them
    Z = rng.standard_normal((20, 3))
    E = np.linalg.norm(Z[:, None] - Z[None], axis=2)
    Y = classical_mds(E, 3)
    np.testing.assert_allclose(np.linalg.norm(Y[:, None] - Y[None], axis=2), E, atol=1e-8)
    v = vote(np.array([[1, -1], [1, -1], [-1, 1], [0, 0]]))
    assert v[0].signs == (1, -1) and v[0].support == 2 and v[0].fraction == pytest.approx(2 / 3)


def _coarse(mesh: Mesh, n: int, seed: int, k: int = 6):
    unit, _ = normalize_scale(mesh, "area")
    spec = spectrum(unit, k + 1)
    s = fps(unit, n, seed=seed)
    D = s.distances[:, s.indices]
    return unit, spec, s, 0.5 * (D + D.T)


@pytest.mark.slow
def test_sign_flipped_copy_recovers_flips(wolf):
    flips = np.array([1, -1, -1, 1, 1, -1])
    unit, spec, sx, DX = _coarse(wolf, 400, seed=0)
    sy = fps(unit, 400, seed=1)  # other samples of the same shape
    DY = sy.distances[:, sy.indices]
    DY = 0.5 * (DY + DY.T)
    PX = spec.evecs[sx.indices, 1:7]
    PY = spec.evecs[sy.indices, 1:7] * flips  # the copy's eigenfunctions, flipped
    est = estimate_sign_sequences(PX, PY, DX, DY, n_clusters=25, seed=0)
    kept = [q.signs for q in est.sequences]
    assert tuple(flips) in kept[:2]
    T = orientation_tensor(unit, spec.evecs[:, 1:7])
    TY = T * flips[:, None, None] * flips[None, :, None] * flips[None, None, :]
    assert orientation_score(T, TY, flips) == pytest.approx(1.0)
    # the vote of the paper also finds it among its best supported sequences
    assert tuple(flips) in [v.signs for v in est.votes[:3]]


@pytest.mark.slow
def test_mirror_image_gives_the_mirrored_sequence_and_reversed_orientation(wolf):
    unit, spec, sx, DX = _coarse(wolf, 400, seed=0)
    # reflect x -> -x and reverse the winding so the normals still point outwards
    mir = Mesh(unit.vertices * [-1, 1, 1], unit.faces[:, ::-1].copy(), "mirror")
    spec_m = spectrum(mir, 7, seed=5)
    sy = fps(mir, 400, seed=1)
    DY = sy.distances[:, sy.indices]
    DY = 0.5 * (DY + DY.T)
    # vertex i of the mirror is the mirror image of vertex i: signs under that map
    truth = np.sign(np.einsum("n,nk,nk->k", spec.mass, spec.evecs[:, 1:7],
                              spec_m.evecs[:, 1:7])).astype(int)
    est = estimate_sign_sequences(spec.evecs[sx.indices, 1:7], spec_m.evecs[sy.indices, 1:7],
                                  DX, DY, n_clusters=25, seed=0)
    kept = [q.signs for q in est.sequences]
    assert tuple(truth) in kept[:2]
    TX = orientation_tensor(unit, spec.evecs[:, 1:7])
    TY = orientation_tensor(mir, spec_m.evecs[:, 1:7])
    # vertex i -> vertex i is orientation-reversing: the score says so
    assert orientation_score(TX, TY, truth) < -0.5
    other = [s for s in kept[:2] if s != tuple(truth)]
    assert other and orientation_score(TX, TY, other[0]) > 0.5


def test_near_degenerate_eigenvalues_are_reported():
    from qapcorr.correspondence.signs import near_degenerate_pairs

    ev = np.array([0, 1.0, 2.0, 2.01, 5.0])
    assert near_degenerate_pairs(ev, ev, 4) == [(2, 3)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert near_degenerate_pairs(ev, ev, 2) == []
