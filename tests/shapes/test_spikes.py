"""Spikes (qapcorr.shapes.spikes): found on shot noise, left alone on clean and noisy meshes."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from qapcorr.correspondence.config import MatchConfig
from qapcorr.correspondence.pipeline import match_shapes
from qapcorr.shapes.mesh import Mesh, load_mesh, make_mesh
from qapcorr.shapes.spikes import (
    CONE_HEIGHT,
    CONE_RATIO,
    SPIKE_MIN_HEIGHT,
    SPIKE_RATIO,
    despike,
    spike_ratio,
    spike_vertices,
)
from qapcorr.studies.transforms import (
    PARAMETERS,
    apply_transform,
    gaussian_noise,
    mesh_units,
    shot_noise,
)

DATA = Path(__file__).resolve().parents[2] / "src" / "qapcorr" / "data"
MESHES = Path(__file__).resolve().parents[3] / "shared" / "data" / "meshes"
TOSCA = sorted((MESHES / "tosca").glob("*.off")) + sorted((MESHES / "tosca_r5k").glob("*.off"))


@pytest.fixture(scope="module")
def wolf() -> Mesh:
    return load_mesh(DATA / "wolf0.off")


def _shots(mesh: Mesh, strength: int) -> np.ndarray:
    """The vertices shot_noise(seed=0) displaces (its own draw, repeated)."""
    n = mesh.n_vertices
    count = max(1, int(round(PARAMETERS["shot-noise"][strength - 1] * n)))
    return np.sort(np.random.default_rng(0).permutation(n)[:count])


def test_a_clean_or_gaussian_noisy_mesh_is_left_alone(wolf):
    assert spike_ratio(wolf.vertices, wolf.faces).max() < SPIKE_RATIO / 2
    same, moved = despike(wolf)
    assert same is wolf and moved == 0
    noisy, _ = gaussian_noise(wolf, 5)  # sigma = 0.5 mean edge lengths along the normals
    assert spike_vertices(noisy.vertices, noisy.faces).size == 0
    assert despike(noisy)[0] is noisy


def test_shot_noise_is_found_and_moved_back(wolf):
    y, _ = shot_noise(wolf, 2)
    shots = _shots(wolf, 2)
    np.testing.assert_array_equal(spike_vertices(y.vertices, y.faces), shots)
    fixed, moved = despike(y)
    assert moved == shots.size
    np.testing.assert_array_equal(fixed.faces, y.faces)
    np.testing.assert_array_equal(fixed.vertex_map, y.vertex_map)
    assert fixed.name == y.name
    others = np.setdiff1d(np.arange(y.n_vertices), shots)
    np.testing.assert_array_equal(fixed.vertices[others], y.vertices[others])
    # back within an edge of where the spike came from (10 edges away)
    _, h = mesh_units(wolf)
    back = np.linalg.norm(fixed.vertices[shots] - wolf.vertices[shots], axis=1)
    assert back.max() < h
    assert spike_vertices(fixed.vertices, fixed.faces).size == 0


def test_the_pipeline_despikes_unless_told_not_to(wolf, caplog):
    y, _ = shot_noise(wolf, 1)
    small = dict(n_x=8, n_y=12, n_coarse=100, n_clusters=8, shells_k=60, time_limit=5,
                 cache=False, refine=False, progress=False)
    with caplog.at_level(logging.INFO, logger="qapcorr"):
        r = match_shapes(wolf, y, MatchConfig(**small))
    assert "spike vertices" in caplog.text
    assert r.x.mesh is wolf
    assert spike_vertices(r.y.mesh.vertices, r.y.mesh.faces).size == 0
    kept = match_shapes(wolf, y, MatchConfig(**small, despike=False))
    assert kept.y.mesh is y


# ----------------------------------------------------------------------------- coarse parts
def _plane(ticks: np.ndarray) -> tuple[Mesh, np.ndarray]:
    """The flat grid on ``ticks x ticks`` (z = 0), two triangles a cell; vertex ids by (i, j)."""
    x, y = np.meshgrid(ticks, ticks, indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    idx = np.arange(x.size).reshape(x.shape)
    a, b, c, d = (idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(),
                  idx[:-1, 1:].ravel())
    F = np.concatenate([np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)])
    return make_mesh(V, F, "plane"), idx


@pytest.fixture(scope="module")
def graded() -> tuple[Mesh, np.ndarray, float]:
    """Spacing 1 on most of the plane, 4 in one corner: mean edge h = 1.9, median edge 1."""
    mesh, idx = _plane(np.concatenate([np.arange(0.0, 40.0), np.arange(40.0, 81.0, 4.0)]))
    return mesh, idx, mesh_units(mesh)[1]


def _raised(mesh: Mesh, ids, dz) -> Mesh:
    V = mesh.vertices.copy()
    V[ids, 2] += dz
    return mesh.with_vertices(V)


def test_a_shot_in_a_coarse_part_is_found_below_the_ratio(graded):
    mesh, idx, h = graded
    v = idx[45, 45]  # in the corner of spacing 4: a 10 h shot is 4.1 link edges high
    y = _raised(mesh, v, 10 * h)
    assert spike_ratio(y.vertices, y.faces)[v] < SPIKE_RATIO  # the ratio alone misses it
    np.testing.assert_array_equal(spike_vertices(y.vertices, y.faces), [v])
    fixed, moved = despike(y)
    assert moved == 1
    np.testing.assert_allclose(fixed.vertices, mesh.vertices, atol=1e-12)


@pytest.mark.parametrize("signs", [(1, 1), (1, -1)])
def test_adjacent_shots_in_a_coarse_part_are_found_together(graded, signs):
    mesh, idx, h = graded
    pair = np.array([idx[45, 45], idx[46, 45]])  # they lengthen each other's link edges
    y = _raised(mesh, pair, 10 * h * np.array(signs, dtype=float))
    assert (spike_ratio(y.vertices, y.faces)[pair] < SPIKE_RATIO / 2).all()
    np.testing.assert_array_equal(spike_vertices(y.vertices, y.faces), np.sort(pair))
    fixed, moved = despike(y)
    assert moved == 2
    np.testing.assert_allclose(fixed.vertices[:, 2], 0.0, atol=1e-12)  # back on the plane,
    shift = np.linalg.norm(fixed.vertices[pair] - mesh.vertices[pair], axis=1)
    assert shift.max() < 4.0  # within a local edge (the centroid of the other neighbours)


def test_a_coarse_vertex_a_little_off_the_plane_is_no_spike(graded):
    mesh, idx, _ = graded
    v = idx[45, 45]
    dz = CONE_HEIGHT + 0.5  # median edges: a cone candidate, but only 1.4 link edges high
    y = _raised(mesh, v, dz)
    assert spike_ratio(y.vertices, y.faces)[v] < CONE_RATIO
    assert spike_vertices(y.vertices, y.faces).size == 0
    assert despike(y)[0] is y


def test_a_sub_resolution_spike_of_a_fine_part_is_left_alone():
    ticks = np.concatenate([np.arange(0.0, 40.0), 40 + 0.05 * np.arange(1, 11),
                            np.arange(41.0, 60.0)])  # a block of spacing 0.05; median edge 1
    mesh, idx = _plane(ticks)
    v = idx[45, 45]
    low = _raised(mesh, v, 0.75 * SPIKE_MIN_HEIGHT)
    assert spike_ratio(low.vertices, low.faces)[v] > 5 * SPIKE_RATIO
    assert spike_vertices(low.vertices, low.faces).size == 0
    high = _raised(mesh, v, 1.5 * SPIKE_MIN_HEIGHT)
    np.testing.assert_array_equal(spike_vertices(high.vertices, high.faces), [v])


# ----------------------------------------------------------------------------- TOSCA
@pytest.mark.parametrize("path", TOSCA or [None], ids=lambda p: p and f"{p.parent.name}/{p.stem}")
def test_clean_tosca_meshes_have_no_spikes(path):
    if path is None:
        pytest.skip(f"shared TOSCA meshes not found under {MESHES}")
    mesh = load_mesh(path)
    assert spike_vertices(mesh.vertices, mesh.faces).size == 0
    assert despike(mesh)[0] is mesh


@pytest.fixture(scope="module")
def cat() -> Mesh:
    path = MESHES / "tosca" / "cat0.off"
    if not path.exists():
        pytest.skip(f"shared TOSCA cat not found at {path}")
    return load_mesh(path)


@pytest.mark.parametrize("strength, seed", [(2, 0), (5, 1)])
def test_every_shot_on_the_tosca_cat_is_found(cat, strength, seed):
    # the ratio alone missed 11 of 112 (k = 2) and 40 of 279 (k = 5): coarse parts, neighbours
    y, _ = apply_transform("shot-noise", cat, strength, seed)
    shots = np.flatnonzero(np.linalg.norm(y.vertices - cat.vertices, axis=1) > 0)
    np.testing.assert_array_equal(spike_vertices(y.vertices, y.faces), shots)


@pytest.mark.parametrize("name", ["noise", "topology"])
def test_noise_and_welds_on_the_tosca_cat_are_no_spikes(cat, name):
    # noise k = 3: two vertices above the ratio, but sub-resolution (the ratio alone took them)
    y, _ = apply_transform(name, cat, 3, 0)
    assert spike_vertices(y.vertices, y.faces).size == 0
