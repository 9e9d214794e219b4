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
    mesh_units,
)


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

    return MatchConfig(n_x=8, n_y=16, n_coarse=100, n_clusters=10, time_limit=20,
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
    grid = dict(transforms=["holes", "global-scale"], strengths=[1], methods=["default"],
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
