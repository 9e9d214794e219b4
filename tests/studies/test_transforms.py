"""The SHREC'10-style transformations (qapcorr.studies.transforms) on the bundled wolf."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from qapcorr.commands.demo import demo_paths
from qapcorr.shapes.mesh import Mesh, load_mesh, make_mesh
from qapcorr.studies.transforms import (
    PARAMETERS,
    STRENGTHS,
    TRANSFORMS,
    apply_transform,
    global_scale,
    holes,
    isometry,
    mesh_units,
)

from ..conftest import MESHES, require


@pytest.fixture(scope="module")
def wolf() -> tuple[Mesh, Mesh]:
    x, y = demo_paths()
    return load_mesh(x), load_mesh(y)


@pytest.fixture(scope="module")
def outputs(wolf):
    """Every transform × strength, seed 0 (intake notes silenced: they are expected)."""
    null, pose = wolf
    logging.getLogger("qapcorr").setLevel(logging.ERROR)
    try:
        return {(t, k): apply_transform(t, null, k, 0, pose=pose)
                for t in TRANSFORMS for k in STRENGTHS}
    finally:
        logging.getLogger("qapcorr").setLevel(logging.NOTSET)


@pytest.mark.parametrize("name", list(TRANSFORMS))
def test_valid_mesh_and_ground_truth(wolf, outputs, name):
    null, _ = wolf
    for k in STRENGTHS:
        m, gt = outputs[name, k]
        assert isinstance(m, Mesh) and m.n_vertices >= 100, (name, k)
        assert np.isfinite(m.vertices).all() and m.area > 0
        assert m.report.components >= 1 and m.faces.max() < m.n_vertices
        assert gt.dtype == np.int64 and gt.ndim == 2 and gt.shape[1] == 2 and len(gt) > 0
        assert gt[:, 0].min() >= 0 and gt[:, 0].max() < null.n_original, (name, k)
        assert gt[:, 1].min() >= 0 and gt[:, 1].max() < m.n_original, (name, k)
        # the transformed mesh survives a second intake unchanged in size (it is clean now)
        again = make_mesh(m.vertices, m.faces, "again")
        assert again.n_vertices == m.n_vertices


def _removed_area(null, out):
    return null.area - out[0].area


def _displacement(null, out):
    m, gt = out
    lx, ly = gt[:, 0], m.original_to_internal[gt[:, 1]]
    return float(np.linalg.norm(m.vertices[ly] - null.vertices[lx], axis=1).mean())


@pytest.mark.parametrize("name, measure", [
    ("micro-holes", _removed_area), ("holes", _removed_area),
    ("noise", _displacement), ("shot-noise", _displacement), ("local-scale", _displacement),
    ("isometry", _displacement), ("global-scale", _displacement),
])
def test_strength_is_monotone(wolf, outputs, name, measure):
    null, _ = wolf
    values = [measure(null, outputs[name, k]) for k in STRENGTHS]
    assert all(a < b for a, b in zip(values, values[1:], strict=False)), (name, values)


def test_sampling_and_topology_monotone(outputs):
    kept = [outputs["sampling", k][0].n_vertices for k in STRENGTHS]
    assert all(a > b for a, b in zip(kept, kept[1:], strict=False)), kept
    welded = [outputs["topology", k][0].report.merged_vertices for k in STRENGTHS]
    assert welded[0] > 0 and all(a < b for a, b in zip(welded, welded[1:], strict=False))


def test_topology_makes_a_shortcut(wolf, outputs):
    """Welded: two vertices far apart on the null shape are now (nearly) neighbours."""
    from qapcorr.shapes.distances import graph_geodesics

    null, _ = wolf
    m, _ = outputs["topology", 3]
    sqrt_a, _ = mesh_units(null)
    rep = m.vertex_map[m.original_to_internal]  # file id each file vertex was merged into
    welded = np.flatnonzero(rep != np.arange(null.n_original))
    assert welded.size > 0
    d = graph_geodesics(null, welded)[np.arange(welded.size), rep[welded]]
    # some vertex merged with one far along the surface (0.25 √area minus two weld radii);
    # others only with a neighbour that landed on the same vertex
    assert d.max() > 0.1 * sqrt_a


def test_deterministic_per_seed(wolf):
    null, pose = wolf
    for name in TRANSFORMS:
        a, ga = apply_transform(name, null, 2, 7, pose=pose)
        b, gb = apply_transform(name, null, 2, 7, pose=pose)
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
        assert np.array_equal(ga, gb), name
    c, _ = holes(null, 2, 8)
    d, _ = holes(null, 2, 7)
    assert c.n_vertices != d.n_vertices or not np.array_equal(c.vertices, d.vertices)


def test_global_scale_is_identity_truth(wolf):
    null, _ = wolf
    for k in STRENGTHS:
        m, gt = global_scale(null, k)
        assert np.array_equal(gt[:, 0], gt[:, 1])
        assert np.allclose(m.vertices, null.vertices * PARAMETERS["global-scale"][k - 1])


@pytest.mark.parametrize("bad, exc, match", [
    (dict(strength=0), ValueError, "strength must be an int in 1..5"),
    (dict(strength=2.0), ValueError, "strength must be an int in 1..5"),
    (dict(seed=-1), ValueError, "seed must be a non-negative int"),
    (dict(name="twirl"), ValueError, "unknown transformation 'twirl'"),
    (dict(name="isometry", pose=None), ValueError, "isometry needs another pose"),
])
def test_bad_arguments(wolf, bad, exc, match):
    null, pose = wolf
    kw = dict(name="holes", strength=1, seed=0, pose=pose) | bad
    with pytest.raises(exc, match=match):
        apply_transform(kw["name"], null, kw["strength"], kw["seed"], pose=kw["pose"])


def test_isometry_needs_same_class(wolf):
    null, _ = wolf
    other = make_mesh(null.vertices[:100], null.faces[(null.faces < 100).all(axis=1)], "small")
    with pytest.raises(ValueError, match="same class"):
        apply_transform("isometry", null, 1, pose=other)
    with pytest.raises(TypeError, match="qapcorr Mesh"):
        holes(null.vertices, 1)  # type: ignore[arg-type]


def test_pipeline_accepts_a_transformed_mesh(wolf, outputs):
    """One fast cell end to end: holes at strength 2, small problem, scored."""
    from qapcorr.studies.robustness import run_cell

    null, _ = wolf
    c = run_cell(null, "holes", 2, config=_small(), dense=False)
    assert c["transform"] == "holes" and c["error"] is not None and np.isfinite(c["error"])
    assert c["error"] < 0.3


def _small():
    from qapcorr.correspondence.config import MatchConfig

    return MatchConfig(n_x=8, n_y=16, n_coarse=100, n_clusters=10, shells_k=60, time_limit=20,
                       progress=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(TRANSFORMS))
def test_pipeline_accepts_every_transform(wolf, name):
    from qapcorr.studies.robustness import run_cell

    null, pose = wolf
    c = run_cell(null, name, 5, pose=pose, config=_small(), dense=True, dense_rows=200)
    assert np.isfinite(c["error"]) and np.isfinite(c["dense_error"])


def test_run_cells_in_two_processes_matches_serial(wolf):
    """``n_jobs=2`` runs the cells in worker processes: the same cells, in grid order."""
    from qapcorr.studies.robustness import run_cells

    null, _ = wolf
    grid = dict(transforms=["holes", "global-scale"], strengths=[1], methods=["paper"],
                config=_small(), dense=False)
    seen: list[str] = []
    serial = run_cells(null, **grid)
    both = run_cells(null, **grid, n_jobs=2, on_cell=lambda c: seen.append(c["transform"]))
    assert [c["transform"] for c in both] == ["holes", "global-scale"]
    assert sorted(seen) == ["global-scale", "holes"]
    for a, b in zip(serial, both, strict=True):
        assert a["error"] == b["error"] and a["error_sym"] == b["error_sym"]
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="n_jobs must be"):
            run_cells(null, **grid, n_jobs=bad)


# ----------------------------------------------------------------------------- isometry: ARAP
def _tube(turn: float, n: int = 90, m: int = 8, r: float = 2.0, rho: float = 0.1):
    """An open tube along x (radius ``rho``) and the same tube bent by ``turn`` radians round
    an axis at distance ``r`` (its inner side compressed by ``rho / r``): ``(X, P, faces)``."""
    s, phi = np.meshgrid(np.linspace(0, turn * r, n + 1), 2 * np.pi * np.arange(m) / m,
                         indexing="ij")
    y, z = rho * np.cos(phi), rho * np.sin(phi)
    X = np.stack([s, y, z], axis=-1).reshape(-1, 3)
    P = np.stack([(r - y) * np.sin(s / r), r - (r - y) * np.cos(s / r), z], axis=-1).reshape(-1, 3)
    k, j = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(m), indexing="ij"))
    v = lambda kk, jj: kk * m + jj % m  # noqa: E731
    faces = np.concatenate([np.stack([v(k, j), v(k + 1, j), v(k + 1, j + 1)], axis=1),
                            np.stack([v(k, j), v(k + 1, j + 1), v(k, j + 1)], axis=1)])
    return X, P, faces


def _edge_change(V: np.ndarray, X: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """|length in V / length in X - 1| of every edge."""
    e = np.unique(np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    return np.abs(np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1)
                  / np.linalg.norm(X[e[:, 0]] - X[e[:, 1]], axis=1) - 1)


def test_isometry_strength_5_is_the_pose(wolf):
    from qapcorr.studies._interpolate import _arap_interpolate

    null, pose = wolf
    m, gt = isometry(null, 5, pose=pose)
    target = pose.vertices[pose.original_to_internal[null.vertex_map]]
    assert np.array_equal(m.vertices, target) and np.array_equal(gt[:, 0], gt[:, 1])
    # the interpolation itself reaches the pose at t = 1 and starts at the null at t = 0
    sqrt_a, _ = mesh_units(null)
    assert np.abs(_arap_interpolate(null.vertices, target, null.faces, 1.0) - target).max() \
        < 1e-9 * sqrt_a
    assert np.abs(_arap_interpolate(null.vertices, target, null.faces, 0.0)
                  - null.vertices).max() < 1e-9 * sqrt_a


@pytest.mark.parametrize("degrees", [90.0, 179.0])
def test_isometry_of_a_rigid_motion_is_rigid(degrees):
    """P = R X + T: every intermediate is a rigid motion of X (a coordinate blend is not: it
    shrinks the shape towards the rotation's axis mid-way)."""
    from scipy.spatial.transform import Rotation

    _, X, faces = _tube(1.5)  # a bent tube: no symmetry the rotation could hide in
    R = Rotation.from_rotvec(np.radians(degrees) * np.array([1.0, 2.0, 3.0]) / 14 ** 0.5)
    null = make_mesh(X, faces, "tube")
    pose = make_mesh(R.apply(X) + [3.0, -1.0, 2.0], faces, "tube-moved")
    for k in STRENGTHS:
        m, _ = isometry(null, k, pose=pose)
        assert _edge_change(m.vertices, X, faces).max() < 1e-8, k
        t = PARAMETERS["isometry"][k - 1]
        assert np.allclose(m.vertices.mean(axis=0),
                           (1 - t) * X.mean(axis=0) + t * pose.vertices.mean(axis=0))


def test_isometry_rotations_past_half_a_turn():
    """A tube bent by 2.4π: after the best-fit rotation, the faces at its ends are still
    turned by more than π, where the principal logarithm jumps to the other branch (the
    interpolated faces tear: edges 40-100 % off mid-way); the consistent branches keep every
    intermediate within the bent pose's own edge change (5 %, the compressed inner side)."""
    from qapcorr.studies._interpolate import _arap_interpolate

    X, P, faces = _tube(2.4 * np.pi)
    pose_change = _edge_change(P, X, faces).max()
    for t in (0.2, 0.5, 0.8):
        V = _arap_interpolate(X, P, faces, t)
        assert _edge_change(V, X, faces).max() < 1.2 * pose_change, t


def test_isometry_is_deterministic():
    X, P, faces = _tube(2.4 * np.pi)  # the branch-propagation path
    null, pose = make_mesh(X, faces, "tube"), make_mesh(P, faces, "tube-bent")
    a, ga = isometry(null, 3, pose=pose)
    b, gb = isometry(null, 3, pose=pose)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(ga, gb)


def test_polar_matches_scipy():
    from scipy.linalg import polar

    from qapcorr.studies._interpolate import _polar

    A = np.random.default_rng(0).standard_normal((20, 3, 3))
    A[np.linalg.det(A) < 0, :, 0] *= -1  # face gradients have det > 0
    R, S = _polar(A)
    for a, r, s in zip(A, R, S, strict=True):
        u, p = polar(a)
        assert np.allclose(r, u) and np.allclose(s, p)
    assert np.allclose(np.linalg.det(R), 1.0) and np.allclose(R @ S, A)


def test_isometry_keeps_the_area_on_the_cat():
    """TOSCA cat0 -> cat2: the intermediate shapes keep the area between the two poses'
    (cat2 has about 0.97 of cat0's) and their edges change less than the pose's do. The
    coordinate blend lost about a fifth of the area there (thresholds: 1 % slack). Strengths
    2 and 3, mid-way, where the blend was least isometric (28k vertices: about a second each)."""
    tosca = require(MESHES / "tosca")
    null, pose = load_mesh(tosca / "cat0.off"), load_mesh(tosca / "cat2.off")
    target = pose.vertices[pose.original_to_internal[null.vertex_map]]
    lo, hi = min(1.0, pose.area / null.area) - 0.01, max(1.0, pose.area / null.area) + 0.01
    pose_change = _edge_change(target, null.vertices, null.faces).mean()
    for k in (2, 3):
        m, _ = isometry(null, k, pose=pose)
        assert lo < m.area / null.area < hi, k
        assert _edge_change(m.vertices, null.vertices, null.faces).mean() < pose_change, k
