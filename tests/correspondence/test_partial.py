"""``match_partial`` / ``qapcorr match --partial``: a part cut from a shared TOSCA pose, whose
truth is known by construction (TOSCA's poses of one class share their vertex numbering)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from qapcorr.correspondence.dense_eval import dense_errors
from qapcorr.correspondence.partial import (
    REFINED_HYPOTHESES,
    PartialMatch,
    covered_region,
    match_partial,
    region_radius,
)
from qapcorr.shapes.mesh import load_mesh, make_mesh

from ..conftest import MESHES, require

FAST = {"n_y": 80, "iterations": 30_000}


@pytest.fixture(scope="module")
def wolves():
    tosca = require(MESHES / "tosca")
    full = load_mesh(tosca / "wolf0.off")
    pose = load_mesh(tosca / "wolf1.off")
    # a plane cut: keep the faces whose three vertices lie on one side of the body's middle
    keep = pose.vertices[:, 0] < np.quantile(pose.vertices[:, 0], 0.55)
    faces = pose.faces[keep[pose.faces].all(axis=1)]
    used = np.unique(faces)
    lut = np.full(pose.n_vertices, -1)
    lut[used] = np.arange(used.size)
    part = make_mesh(pose.vertices[used], lut[faces], "wolf1-cut")
    truth = used[part.vertex_map]  # the full shape's vertex of each part vertex (same ids)
    return part, full, truth


@pytest.fixture(scope="module")
def matched(wolves):
    part, full, _ = wolves
    return match_partial(part, full, **FAST)


def test_a_cut_is_matched_into_its_full_shape(wolves, matched):
    part, full, truth = wolves
    r = matched
    assert isinstance(r, PartialMatch)
    assert 0.4 < r.area_ratio < 0.7
    assert r.dense.shape == (part.n_original,) and r.dense.max() < full.n_original
    err = dense_errors([r.dense], part, full, np.arange(part.n_original), truth)["error"][0]
    # this half body fits the other half as well (its mirror scores 0.27): only the orientation
    # tells them apart; the landmark map from the true samples' nearest samples scores 0.028
    assert r.orientation > 0.5
    assert err < 0.08
    # every sample on a distinct point of the full shape (the injective IQP)
    assert len(set(r.pairs[:, 1].tolist())) == len(r.pairs)


def test_the_covered_region_overlaps_the_true_one(wolves, matched):
    part, full, truth = wolves
    true = covered_region(full, truth, region_radius(part))
    got = matched.mask
    assert got.shape == (full.n_original,)
    assert (got & true).sum() / (got | true).sum() > 0.7


def test_the_json_says_it_is_partial(matched):
    d = json.loads(json.dumps(matched.to_dict()))
    assert d["partial"] is True and d["covered_vertices"] == int(matched.mask.sum())
    # the refined local optima, and the composed map when the most plausible one reverses
    hyps = d["hypotheses"]
    assert 2 <= len(hyps) <= REFINED_HYPOTHESES + 1 and 0 <= d["kept"] < len(hyps)
    assert {h["source"] for h in hyps} <= {"tabu", "anchor", "mirrored"}
    # the anchor starts hold both placements: direct and mirrored maps among the hypotheses
    assert min(h["orientation"] for h in hyps) < -0.5 < 0.5 < max(h["orientation"] for h in hyps)
    assert d["mirrored"] is (matched.orientation < 0)


def test_a_part_larger_than_the_whole_is_refused(wolves):
    part, full, _ = wolves
    with pytest.raises(ValueError, match="larger than the full shape"):
        match_partial(full, part, **FAST)


@pytest.mark.parametrize("opts, match", [
    ({"n_x": 2}, "n_x must be"), ({"n_y": 10}, "n_y"), ({"time_limit": -1}, "time_limit"),
    ({"iterations": 0}, "iterations"),
    ({"hks_weights": ()}, "hks_weights"), ({"n_x": True}, "n_x must be"),
])
def test_bad_settings_are_refused(wolves, opts, match):
    part, full, _ = wolves
    with pytest.raises(ValueError, match=match):
        match_partial(part, full, **opts)


def test_cli_partial_writes_the_map_and_the_covered_vertices(wolves, tmp_path, capsys):
    from qapcorr.cli import main

    part, full, _ = wolves
    px = tmp_path / "part.off"
    trimesh.Trimesh(part.vertices, part.faces, process=False).export(px)
    fy = tmp_path / "full.off"
    trimesh.Trimesh(full.vertices, full.faces, process=False).export(fy)
    out = tmp_path / "dense"
    fig = tmp_path / "partial.png"
    code = main(["match", str(px), str(fy), "--partial", "--json", "--dense", str(out),
                 "--n-y", "80", "--time-limit", "4", "--plot", str(fig)])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    assert d["partial"] is True
    assert fig.stat().st_size > 10_000  # the part and the whole, drawn
    lines = (out / "partial.vts").read_text().split()
    assert len(lines) == part.n_vertices and min(map(int, lines)) >= 1
    covered = [int(v) for v in (out / "covered.vts").read_text().split()]
    assert len(covered) == d["covered_vertices"] and max(covered) <= full.n_vertices
    # the whole first: one line, exit 2, nothing written
    other = tmp_path / "none"
    assert main(["match", str(fy), str(px), "--partial", "--dense", str(other)]) == 2
    assert "larger than the full shape" in capsys.readouterr().err
    assert not (other / "partial.vts").exists()


def test_vertex_images_fit_the_distances_better_than_the_grid(wolves):
    from qapcorr.correspondence.partial import _prepare, _vertex_images

    part, full, _ = wolves
    d = _prepare(part, full, 20, 80, 0, False)
    start = np.arange(20)  # any distinct grid images: the descent may only improve them
    grid = d.ys[start]

    def distortion(images):
        rows = np.asarray([d.hf.from_vertex(int(v)) for v in images])
        return np.abs(d.DX - rows[:, images]).mean()

    images, rows = _vertex_images(d, start)
    assert len(set(images.tolist())) == 20  # distinct images
    assert np.allclose(rows, [d.hf.from_vertex(int(v)) for v in images])
    assert distortion(images) < distortion(grid)
