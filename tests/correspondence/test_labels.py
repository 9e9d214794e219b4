"""The primary label from the returned maps (spectral order as the tie-breaker)."""

from __future__ import annotations

import numpy as np
import pytest

import qapcorr
from qapcorr.correspondence.labels import MAP_MIN, landmark_image, map_score, relabel
from qapcorr.correspondence.orientation import face_orientation
from qapcorr.correspondence.results import Alignment
from qapcorr.data import HERE
from qapcorr.shapes.mesh import load_mesh, make_mesh

WOLF0, WOLF1 = HERE / "wolf0.off", HERE / "wolf1.off"


def _alignment(kind: str) -> Alignment:
    z = np.zeros((2, 2), dtype=np.int64)
    return Alignment(kind=kind, signs=None, support=0, pairs=z, assignment=z[:, 0], dis_l=0.0,
                     dis_q=0.0, dis=0.0, status="optimal", gap=0.0, time_s=0.0,
                     orientation=0.0, result=None)


@pytest.mark.parametrize("scores,swapped", [
    ([-0.8, 0.7], True),            # the maps contradict the spectral order: swap
    ([0.8, -0.7], False),           # they agree
    ([-0.2, 0.7], False),           # the primary's score is not decisive
    ([-0.8, MAP_MIN / 2], False),   # nor the symmetric's
    ([-0.8, -0.7], False),          # both reversing: no mirror pair to swap
])
def test_swap_only_on_decisive_opposite_scores(scores, swapped):
    p, s, alt = _alignment("primary"), _alignment("symmetric"), _alignment("alternative")
    out = relabel([p, s, alt], [*scores, 0.0])
    assert [a.kind for a in out] == ["primary", "symmetric", "alternative"]
    assert (out[0] is s) == swapped and out[2] is alt
    assert {a.labelled_by for a in out[:2]} == ({"map"} if swapped else {"spectrum"})
    assert out[0].map_orientation == (scores[1] if swapped else scores[0])


def test_face_orientation_of_identity_mirror_and_noise():
    w0, w1 = load_mesh(WOLF0), load_mesh(WOLF1)
    ident = np.arange(w0.n_vertices)
    assert face_orientation(w0, w1, ident) > 0.99
    V = w1.vertices.copy()
    V[:, 0] *= -1  # a mirror image, faces reversed so that it still faces outward
    mirror = make_mesh(V, w1.faces[:, ::-1], "mirror")
    assert face_orientation(w0, mirror, ident) < -0.99
    noise = np.random.default_rng(0).integers(0, w1.n_vertices, w0.n_vertices)
    assert abs(face_orientation(w0, w1, noise)) < 0.05
    with pytest.raises(ValueError, match="one vertex of Y per vertex of X"):
        face_orientation(w0, w1, ident[:10])


@pytest.mark.slow
def test_the_wolves_maps_agree_with_the_spectrum():
    # the paper's pipeline: the labels of the sign stage, checked on the maps
    r = qapcorr.match_shapes(WOLF0, WOLF1, n_x=12, n_y=24, n_coarse=300, time_limit=30,
                             cache=False, verify=False)
    p, s = r.primary, r.symmetric
    assert p.map_orientation >= MAP_MIN and s.map_orientation <= -MAP_MIN
    assert p.labelled_by == s.labelled_by == "spectrum"
    d = r.to_dict()["alignments"][0]
    assert d["map_orientation"] == p.map_orientation and d["labelled_by"] == "spectrum"
    # the coarse extension of the primary map lands near the truth (identity ground truth)
    image = landmark_image(r.x, r.y, r.x.samples.distances[:12],
                           np.stack([r.y.heat.from_vertex(int(v)) for v in p.pairs[:, 1]]))
    cx = r.x.samples.indices[:60]
    err = [r.y.heat.from_vertex(int(c))[image[i]] for i, c in enumerate(cx)]
    assert np.median(err) < 0.05  # unit-area wolves: a few percent of √area
    assert map_score(r.x, r.y, p) == pytest.approx(p.map_orientation, abs=0.05)
