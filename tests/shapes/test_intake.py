"""Mesh intake: meshes as they come are repaired, and every id stays in the file's numbering.

Each repair is tested alone on a damaged copy of the bundled wolf0 (4344 vertices), whose
repaired surface must be the clean one and whose file ids must land where the clean ids do;
then the whole pipeline on a copy with every kind of damage, and the CLI's report.
"""

from __future__ import annotations

import importlib.util
import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from qapcorr.shapes.cache import entry_key
from qapcorr.shapes.intake import MeshReport, orient_faces
from qapcorr.shapes.mesh import Mesh, from_original_ids, load_mesh, make_mesh, to_original_ids

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "src" / "qapcorr" / "data"
WOLF0, WOLF1 = DATA / "wolf0.off", DATA / "wolf1.off"


def _load_damage_module():
    spec = importlib.util.spec_from_file_location("_damage", ROOT / "benchmarks" / "_damage.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


damage_mod = _load_damage_module()


@pytest.fixture(scope="module")
def raw():
    tm = trimesh.load(WOLF0, process=False, force="mesh")
    return np.asarray(tm.vertices, dtype=np.float64), np.asarray(tm.faces, dtype=np.int64)


@pytest.fixture(scope="module")
def clean():
    return load_mesh(WOLF0)


def _mesh(V, F) -> Mesh:
    return make_mesh(V, F, "damaged")


def _nearest(points, V):
    return np.argmin(((points[:, None, :] - V[None]) ** 2).sum(axis=2), axis=1)


def _same_surface(m: Mesh, clean: Mesh):
    """The repaired mesh is the clean one: same vertices, same triangles, same orientation."""
    np.testing.assert_array_equal(m.vertices, clean.vertices)
    assert m.n_faces == clean.n_faces
    # the same oriented triangles, each up to a cyclic rotation, in the same order
    rot = [np.roll(m.faces, k, axis=1) for k in range(3)]
    assert np.all(np.any([np.all(r == clean.faces, axis=1) for r in rot], axis=0))


# ----------------------------------------------------------------------------- the clean path
def test_clean_wolf_is_taken_bit_for_bit(raw, caplog):
    V, F = raw
    with caplog.at_level(logging.WARNING, logger="qapcorr"):
        m = load_mesh(WOLF0)
    assert not caplog.records
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
    assert np.array_equal(m.vertices, V) and np.array_equal(m.faces, F)
    np.testing.assert_array_equal(m.vertex_map, np.arange(len(V)))
    np.testing.assert_array_equal(m.original_to_internal, np.arange(len(V)))
    assert m.report == MeshReport() and not m.report.repaired and m.report.summary() == "clean"
    # the stage cache keys on these arrays: a clean mesh keeps its key
    params = {"n_samples": 10}
    assert entry_key(m, params) == entry_key(Mesh(V, F, "other"), params)


# ----------------------------------------------------------------------------- each repair alone
def _split(V, F, vertices, *, front=False):
    """Give each vertex a coincident copy carrying half its faces (copy appended, or first)."""
    F = F.copy()
    copies = []
    for v in vertices:
        rows, cols = np.nonzero(F == v)
        half = slice(0, rows.size // 2)
        F[rows[half], cols[half]] = len(V) + len(copies)
        copies.append(V[v])
    V2 = np.vstack([V, copies])
    if not front:
        return V2, F, np.arange(len(V))
    # the copies first: they get the lowest file ids, so they become the representatives
    k, n = len(copies), len(V)
    new = np.concatenate([np.arange(k, n + k), np.arange(k)])
    order = np.argsort(new)
    return V2[order], new[F], new[:n]


def test_split_vertices_are_merged_onto_the_representative(raw, clean):
    V, F = raw
    picked = np.array([5, 100, 2000, 4000])
    V2, F2, old_to_new = _split(V, F, picked)
    m = _mesh(V2, F2)
    assert m.report == MeshReport(merged_vertices=4)
    _same_surface(m, clean)
    np.testing.assert_array_equal(m.faces, clean.faces)  # re-pointed back exactly
    copies = np.arange(len(V), len(V2))
    np.testing.assert_array_equal(from_original_ids(m, copies), picked)  # exactly the rep
    np.testing.assert_array_equal(to_original_ids(m, np.arange(m.n_vertices)), np.arange(len(V)))
    assert m.n_original == len(V2)


def test_representative_is_the_lowest_file_id(raw, clean):
    V, F = raw
    picked = np.array([7, 300])
    V2, F2, old_to_new = _split(V, F, picked, front=True)
    m = _mesh(V2, F2)
    assert m.report.merged_vertices == 2 and m.n_vertices == len(V)
    # file ids 0 and 1 are the copies: they represent clean vertices 7 and 300
    internal = from_original_ids(m, old_to_new)
    np.testing.assert_array_equal(m.vertices[internal], V)  # every clean id lands on its point
    np.testing.assert_array_equal(from_original_ids(m, [0, 1]), internal[picked])
    ids = to_original_ids(m, internal[picked])
    np.testing.assert_array_equal(ids, [0, 1])
    assert np.all(to_original_ids(m, np.arange(m.n_vertices)) < len(V2))


def test_unreferenced_vertices_land_on_their_nearest_vertex(raw, clean):
    V, F = raw
    rng = np.random.default_rng(1)
    extra = V[rng.choice(len(V), 5)] + rng.normal(scale=0.5, size=(5, 3))
    m = _mesh(np.vstack([V, extra]), F)
    assert m.report == MeshReport(unreferenced_vertices=5)
    _same_surface(m, clean)
    np.testing.assert_array_equal(from_original_ids(m, np.arange(len(V), len(V) + 5)),
                                  _nearest(extra, V))


def test_degenerate_faces_are_dropped(raw, clean):
    V, F = raw
    a, b = F[:6, 0], F[:6, 1]
    mids = 0.5 * (V[a] + V[b])
    m_ids = np.arange(len(V), len(V) + 6)
    F2 = np.vstack([F[:100], np.stack([a, m_ids, b], 1), F[100:], np.stack([a, a, b], 1)])
    m = _mesh(np.vstack([V, mids]), F2)
    assert m.report == MeshReport(dropped_faces=12, unreferenced_vertices=6)
    _same_surface(m, clean)


@pytest.mark.parametrize("fraction", [0.05, 0.6])
def test_flipped_faces_are_reoriented_to_the_majority(raw, clean, fraction):
    V, F = raw
    idx = np.random.default_rng(2).choice(len(F), int(fraction * len(F)), replace=False)
    F2 = F.copy()
    F2[idx] = F2[idx][:, ::-1]
    m = _mesh(V, F2)
    # Either way the flipped faces are the ones reversed back: with a flipped majority the
    # consistent winding faces inward, and the whole surface is turned outward again.
    assert m.report == MeshReport(reoriented_faces=idx.size, inverted=fraction > 0.5)
    _same_surface(m, clean)
    again, n = orient_faces(m.faces)
    assert n == 0 and again is m.faces  # consistent now


def test_an_inward_facing_mesh_is_turned_outward(raw, clean):
    V, F = raw
    m = _mesh(V, F[:, ::-1])  # consistent, but every normal points inward
    assert m.report == MeshReport(reoriented_faces=len(F), inverted=True)
    _same_surface(m, clean)


def test_a_stray_component_maps_to_the_nearest_vertex_of_the_largest(raw, clean, caplog):
    V, F = raw
    patch = F[np.any(F == 50, axis=1)]  # the fan around vertex 50
    ids, local = np.unique(patch, return_inverse=True)
    stray = V[ids] * 0.3 + [0.0, 0.0, 1.5 * np.ptp(V[:, 2])]
    V2 = np.vstack([stray, V])  # the stray vertices first: every clean id shifts
    F2 = np.vstack([local.reshape(-1, 3), F + len(stray)])
    with caplog.at_level(logging.WARNING, logger="qapcorr"):
        m = _mesh(V2, F2)
    assert m.report == MeshReport(components=2, vertices_outside_largest=len(ids))
    assert len(caplog.records) == 1 and "2 components" in caplog.records[0].getMessage()
    _same_surface(m, clean)
    np.testing.assert_array_equal(from_original_ids(m, np.arange(len(ids))),
                                  _nearest(stray, V))
    np.testing.assert_array_equal(from_original_ids(m, np.arange(len(V)) + len(ids)),
                                  np.arange(len(V)))
    np.testing.assert_array_equal(to_original_ids(m, [0, 1]), [len(ids), len(ids) + 1])


def test_duplicate_faces_are_dropped(raw, clean):
    V, F = raw
    again = F[[3, 30, 300]]
    F2 = np.vstack([F, again, again[:, ::-1], np.roll(again, 1, axis=1)])
    m = _mesh(V, F2)
    assert m.report == MeshReport(dropped_faces=9)
    np.testing.assert_array_equal(m.faces, clean.faces)


def test_non_manifold_edges_are_kept_and_counted(raw, caplog):
    """robust-laplacian and potpourri3d's heat method accept a fin on an interior edge."""
    from qapcorr.shapes.distances import HeatGeodesics, fmm_geodesics
    from qapcorr.shapes.spectral import spectrum

    V, F = raw
    a, b, c = F[0]
    n = np.cross(V[b] - V[a], V[c] - V[a])
    tip = 0.5 * (V[a] + V[b]) + n / np.linalg.norm(n) * np.linalg.norm(V[a] - V[b])
    with caplog.at_level(logging.WARNING, logger="qapcorr"):
        m = _mesh(np.vstack([V, tip]), np.vstack([F, [[a, b, len(V)]]]))
    assert m.report == MeshReport(non_manifold_edges=1) and not m.report.repaired
    assert "1 non-manifold edges (kept)" in caplog.text
    assert np.all(np.isfinite(HeatGeodesics(m).from_vertices([0])))
    assert np.all(np.isfinite(spectrum(m, 6, kind="robust").evals))
    with pytest.raises(ValueError, match="non-manifold"):
        fmm_geodesics(m, [0])


# ----------------------------------------------------------------------------- formerly refused
_TET_V = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
_TET_F = "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n"

#: Inputs tests/cli/test_bad_input.py used to expect an error for; now repaired on load.
REPAIRED_CASES = {
    "off-duplicate-vertex": ("OFF\n5 4 0\n" + _TET_V + "0 0 0\n3 0 2 1\n3 0 1 3\n3 4 3 2\n"
                             "3 1 2 3\n", MeshReport(merged_vertices=1)),
    "off-repeated-index": ("OFF\n4 4 0\n" + _TET_V + "3 0 2 1\n3 0 1 3\n3 0 3 3\n3 1 2 3\n",
                           MeshReport(dropped_faces=1)),
    "off-zero-area-face": ("OFF\n4 4 0\n0 0 0\n1 0 0\n2 0 0\n0 0 1\n" + _TET_F,
                           MeshReport(dropped_faces=1)),
    "off-non-manifold-edge": ("OFF\n5 3 0\n0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n"
                              "3 0 1 2\n3 0 1 3\n3 0 1 4\n", MeshReport(non_manifold_edges=1)),
}


@pytest.mark.parametrize("cid", sorted(REPAIRED_CASES))
def test_formerly_refused_files_are_repaired(tmp_path, cid):
    text, report = REPAIRED_CASES[cid]
    (tmp_path / f"{cid}.off").write_text(text)
    m = load_mesh(tmp_path / f"{cid}.off")
    assert m.report == report
    assert np.all(from_original_ids(m, np.arange(m.n_original)) >= 0)


def test_unrepairable_arrays_raise_one_line():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    for F, match in [([[0, 1, 1], [2, 2, 3]], "no faces left: all 2 are degenerate"),
                     ([[0, 1, 2]], "at least 4 vertices, 3 are left")]:
        with pytest.raises(ValueError, match=match) as info:
            make_mesh(V, F, "m")
        assert "\n" not in str(info.value)


# ----------------------------------------------------------------------------- the damage module
@pytest.mark.parametrize("kind", damage_mod.KINDS)
@pytest.mark.parametrize("shuffle", [False, True])
def test_damage_module_keeps_the_ground_truth_aligned(tmp_path, clean, kind, shuffle):
    text, old_to_new = damage_mod.damage(WOLF0, kind, seed=0, shuffle=shuffle)
    (tmp_path / "d.off").write_text(text)
    m = load_mesh(tmp_path / "d.off")
    r = m.report
    assert r.repaired == (kind != "none")  # "none" is the control: a renumbered copy at most
    assert m.n_original == m.n_vertices + r.merged_vertices + r.unreferenced_vertices \
        + r.vertices_outside_largest
    np.testing.assert_array_equal(m.vertices[from_original_ids(m, old_to_new)], clean.vertices)
    assert abs(m.area - clean.area) < 1e-9 * clean.area


# ----------------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def damaged_all(tmp_path_factory):
    text, old_to_new = damage_mod.damage(WOLF0, "all", seed=0)
    path = tmp_path_factory.mktemp("damaged") / "wolf0-damaged.off"
    path.write_text(text)
    return path, old_to_new


RUN = dict(n_x=8, n_y=16, n_coarse=150, shells_k=60, time_limit=30, cache=False,
           progress=False)


@pytest.mark.slow
def test_match_on_a_damaged_mesh_scores_like_the_clean_one(damaged_all):
    from qapcorr import match_shapes
    from qapcorr.correspondence.evaluation import GroundTruth, evaluate_match

    path, old_to_new = damaged_all
    ref = match_shapes(WOLF0, WOLF1, **RUN)
    evaluate_match(ref, "identity")
    r = match_shapes(path, WOLF1, **RUN)
    mx, my = r.x.mesh, r.y.mesh
    assert mx.report.repaired and mx.n_original > 4344
    ids = np.arange(my.n_original)
    evaluate_match(r, GroundTruth.from_pairs(mx, my, old_to_new[ids], ids))
    for a in r.alignments:  # pairs are ids of the damaged file, one per kept vertex
        assert np.all(np.isin(a.pairs[:, 0], mx.vertex_map))
    e_ref, e = ref.primary.scores["geodesic_error"], r.primary.scores["geodesic_error"]
    assert abs(e - e_ref) <= 0.005, (e, e_ref)
    d = r.to_dict()["mesh_report"]
    assert d["x"] == mx.report.to_dict() and d["y"]["repaired"] is False


@pytest.mark.slow
def test_cli_reports_the_repair_in_json_and_one_stderr_line(damaged_all):
    path, _ = damaged_all
    proc = subprocess.run(
        [sys.executable, "-m", "qapcorr", "match", str(path), str(WOLF1), "--n-x", "8",
         "--n-y", "16", "--n-coarse", "150", "--time-limit", "30", "--no-cache", "--json"],
        capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)  # one JSON object
    rep = out["mesh_report"]
    assert rep["x"]["repaired"] and rep["x"]["merged_vertices"] == 43
    assert rep["x"]["reoriented_faces"] > 0 and rep["x"]["components"] == 2
    assert not rep["y"]["repaired"]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("qapcorr: wolf0-damaged.off: merged 43 duplicate vertices")
