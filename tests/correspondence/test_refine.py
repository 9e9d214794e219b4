"""Vertex-level refinement (qapcorr.correspondence.refine) and its place in the pipeline."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from qapcorr.correspondence.refine import distortion, refine_matches
from qapcorr.shapes.distances import HeatGeodesics
from qapcorr.shapes.mesh import make_mesh
from qapcorr.shapes.sampling import farthest_point_sampling


@pytest.fixture(scope="module")
def sphere_setup():
    """A sphere matched to itself: x samples are FPS vertices, Y = X with all vertices."""
    s = trimesh.creation.icosphere(subdivisions=3)
    mesh = make_mesh(np.asarray(s.vertices), np.asarray(s.faces), "sphere")
    heat = HeatGeodesics(mesh)
    fps = farthest_point_sampling(heat.from_vertex, mesh.n_vertices, 12, seed=0)
    ix = fps.indices
    DX = fps.distances[:, ix]
    DX = 0.5 * (DX + DX.T)
    # a descriptor that is not symmetric under any rotation: the coordinates themselves
    F = np.asarray(mesh.vertices, dtype=float)
    return mesh, heat, ix, DX, F


def _perturbed(mesh, heat, ix, radius, seed=0):
    """Each true image replaced by a random vertex within ``radius`` of it."""
    rng = np.random.default_rng(seed)
    out = []
    for v in ix:
        near = np.flatnonzero(heat.from_vertex(int(v)) <= radius)
        near = near[near != v]
        out.append(int(rng.choice(near)))
    return np.array(out)


def test_recovers_true_images_from_perturbed_start(sphere_setup):
    mesh, heat, ix, DX, F = sphere_setup
    y0 = _perturbed(mesh, heat, ix, 0.3)
    r = refine_matches(y0, DX, F[ix], F, heat.from_vertex, radius=0.5, lam=0.3)
    np.testing.assert_array_equal(r.vertices, ix)
    assert r.dis < r.dis_initial and r.moved == len(ix)
    assert r.dis == pytest.approx(r.dis_l + 0.3 * r.dis_q)
    assert r.dis_l == pytest.approx(0.0, abs=1e-12)


def test_distortion_only_and_exclusive(sphere_setup):
    mesh, heat, ix, DX, F = sphere_setup
    y0 = _perturbed(mesh, heat, ix, 0.3, seed=1)
    # with the distance term alone the images still move toward an isometric placement
    r = refine_matches(y0, DX, np.zeros((len(ix), 1)), np.zeros((mesh.n_vertices, 1)),
                       heat.from_vertex, radius=0.4, lam=1.0)
    assert r.dis <= r.dis_initial
    # exclusive: never two x on one vertex, even when all start on the same one
    same = np.full(len(ix), ix[0])
    r = refine_matches(same, DX, F[ix], F, heat.from_vertex, radius=10.0, exclusive=True)
    assert len(set(r.vertices.tolist())) == len(ix)


def test_stays_within_radius_of_its_anchor(sphere_setup):
    mesh, heat, ix, DX, F = sphere_setup
    # anchors on the antipodes: the true images are outside every ball
    anti = np.array([int(np.argmax(heat.from_vertex(int(v)))) for v in ix])
    r = refine_matches(anti, DX, F[ix], F, heat.from_vertex, radius=0.2)
    d = np.array([heat.from_vertex(int(a))[v] for a, v in zip(anti, r.vertices, strict=True)])
    assert np.all(d <= 0.2)


def test_relocation_repairs_a_point_sent_to_the_wrong_region(sphere_setup):
    mesh, heat, ix, DX, F = sphere_setup
    y0 = ix.copy()
    y0[0] = int(np.argmax(heat.from_vertex(int(ix[0]))))  # one point on its antipode
    anchored = refine_matches(y0, DX, F[ix], F, heat.from_vertex, radius=0.2)
    assert anchored.vertices[0] != ix[0]  # outside its ball: the anchored descent cannot
    r = refine_matches(y0, DX, F[ix], F, heat.from_vertex, radius=0.2, relocate=True)
    np.testing.assert_array_equal(r.vertices, ix)
    assert r.dis < anchored.dis and r.moved == 1
    with pytest.raises(TypeError, match="relocate must be a bool"):
        refine_matches(y0, DX, F[ix], F, heat.from_vertex, radius=0.2, relocate="yes")


def test_objective_matches_its_definition(sphere_setup):
    mesh, heat, ix, DX, F = sphere_setup
    y = _perturbed(mesh, heat, ix, 0.3, seed=2)
    dl, dq = distortion(DX, F[ix], F, y, heat.from_vertex, scale_b=2.0, scale_q=3.0)
    G = np.stack([heat.from_vertex(int(u))[y] for u in y])
    G = 0.5 * (G + G.T)
    assert dl == pytest.approx(np.linalg.norm(F[ix] - F[y], axis=1).sum() / 2.0)
    assert dq == pytest.approx(np.abs(DX - G).sum() / 3.0)


@pytest.mark.parametrize("kwargs,match", [
    (dict(radius=0.0), "radius"),
    (dict(radius=0.1, scale_q=-1.0), "scale_q"),
    (dict(radius=0.1, max_sweeps=-1), "max_sweeps"),
])
def test_bad_arguments(sphere_setup, kwargs, match):
    mesh, heat, ix, DX, F = sphere_setup
    with pytest.raises(ValueError, match=match):
        refine_matches(ix, DX, F[ix], F, heat.from_vertex, **kwargs)


def test_bad_shapes(sphere_setup):
    mesh, heat, ix, DX, F = sphere_setup
    with pytest.raises(ValueError, match="DX must be"):
        refine_matches(ix, DX[:-1], F[ix], F, heat.from_vertex, radius=0.1)
    with pytest.raises(ValueError, match="disagree"):
        refine_matches(ix, DX, F[ix, :2], F, heat.from_vertex, radius=0.1)
    with pytest.raises(ValueError, match="vertex ids"):
        refine_matches(ix + mesh.n_vertices, DX, F[ix], F, heat.from_vertex, radius=0.1)
