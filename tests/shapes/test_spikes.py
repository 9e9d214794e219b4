"""Spikes (qapcorr.shapes.spikes): found on shot noise, left alone on clean and noisy meshes."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from qapcorr.correspondence.config import MatchConfig
from qapcorr.correspondence.pipeline import match_shapes
from qapcorr.shapes.mesh import Mesh, load_mesh
from qapcorr.shapes.spikes import SPIKE_RATIO, despike, spike_ratio, spike_vertices
from qapcorr.studies.transforms import PARAMETERS, gaussian_noise, mesh_units, shot_noise

DATA = Path(__file__).resolve().parents[2] / "src" / "qapcorr" / "data"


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
    small = dict(n_x=8, n_y=12, n_coarse=100, n_clusters=8, time_limit=5, cache=False,
                 refine=False, progress=False)
    with caplog.at_level(logging.INFO, logger="qapcorr"):
        r = match_shapes(wolf, y, MatchConfig(**small))
    assert "spike vertices" in caplog.text
    assert r.x.mesh is wolf
    assert spike_vertices(r.y.mesh.vertices, r.y.mesh.faces).size == 0
    kept = match_shapes(wolf, y, MatchConfig(**small, despike=False))
    assert kept.y.mesh is y
