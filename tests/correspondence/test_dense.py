"""Stage 7: dense maps, their error (ZoomOut protocol), their files and the CLI option."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from qapcorr.correspondence.config import MatchConfig
from qapcorr.correspondence.dense import (
    DENSE_METHODS,
    check_dense_dir,
    read_dense,
    to_file_numbering,
    write_dense,
    write_dense_maps,
)
from qapcorr.correspondence.dense_eval import dense_errors
from qapcorr.correspondence.evaluation import evaluate_match
from qapcorr.correspondence.pipeline import match_shapes
from qapcorr.shapes.distances import HeatGeodesics
from qapcorr.shapes.mesh import make_mesh

BUNDLED = Path(__file__).resolve().parents[2] / "src" / "qapcorr" / "data"
WOLVES = (BUNDLED / "wolf0.off", BUNDLED / "wolf1.off")
# small and quick: 150 coarse samples, 10 clusters (two alignments), 20 ZoomOut eigenpairs,
# shells to 40
SMALL = dict(n_x=10, n_y=20, n_coarse=150, n_clusters=10, dense_k=20, dense_landmarks=60,
             shells_k=40, time_limit=30)


def _grid(n: int = 21):
    """A flat unit square, ``n`` x ``n`` vertices, vertex ``r * n + c`` at ``(c, r) / (n-1)``."""
    u = np.linspace(0.0, 1.0, n)
    X, Y = np.meshgrid(u, u)
    V = np.stack([X.ravel(), Y.ravel(), np.zeros(n * n)], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), \
        idx[1:, :-1].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return make_mesh(V, F, "grid")


@pytest.fixture(scope="module")
def wolves():
    r = match_shapes(*WOLVES, dense=True, **SMALL)
    evaluate_match(r, "identity")
    return r


def test_dense_error_identity_and_known_shift():
    m = _grid()
    n = 21
    ids = np.arange(m.n_original)
    s = dense_errors([ids], m, m, ids, ids)
    assert s["error"] == [0.0] and s["rows"] == s["rows_total"] == n * n
    # every vertex sent 5 columns to the right (the last 5 stay): rows of the other columns
    # are off by 5 grid steps, 5/(n-1) = 0.25 on a unit-area square (heat method: a few %)
    col = ids % n
    shifted = np.where(col < n - 5, ids + 5, ids)
    rows = ids[col < n - 5]
    e = dense_errors([shifted], m, m, rows, rows)["error"][0]
    assert e == pytest.approx(5.0 / (n - 1), rel=0.05)
    # a constant map: the mean heat distance from that vertex to the true vertices
    const = np.full(m.n_original, 0)
    e0 = dense_errors([const], m, m, ids, ids)["error"][0]
    assert e0 == pytest.approx(HeatGeodesics(m).from_vertex(0).mean(), rel=1e-9)
    sub = dense_errors([ids, shifted], m, m, ids, ids, max_rows=50, seed=1)
    assert sub["rows"] == 50 and sub["rows_total"] == n * n and len(sub["error"]) == 2
    with pytest.raises(ValueError, match="entries"):
        dense_errors([ids[:-1]], m, m, ids, ids)


class _CountingHeat(HeatGeodesics):
    """The package's heat solver, counting its solves."""

    solves = 0

    def from_vertex(self, v: int) -> np.ndarray:
        self.solves += 1
        return super().from_vertex(v)


def test_dense_errors_solve_only_where_a_map_misses():
    """Rows whose image is the true vertex cost no solve, and the errors stay exact."""
    m = _grid()
    ids = np.arange(m.n_original)
    heat = _CountingHeat(m)
    assert dense_errors([ids], m, m, ids, ids, heat=heat)["error"] == [0.0]
    assert heat.solves == 0
    # every third vertex sent to vertex 0: fewer distinct images than truths, so the solves
    # start at the images, and only vertex 0's rows miss: one solve, the field of vertex 0
    moved = np.where(ids % 3 == 0, 0, ids)
    e = dense_errors([moved], m, m, ids, ids, heat=heat)["error"][0]
    d = HeatGeodesics(m).from_vertex(0)[ids % 3 == 0]
    assert e == pytest.approx(d.sum() / ids.size, rel=1e-12)
    assert heat.solves == 1


def test_dense_map_shape_dtype_range_quick():
    # sign-free descriptor, one alignment, landmarks only, the paper's pipeline: the shortest
    # run with a dense map
    r = match_shapes(*WOLVES, n_x=8, n_y=16, descriptor="abs", dense=True,
                     dense_method="landmarks", cache=False, verify=False)
    d = r.primary.dense
    assert d.dtype == np.int64 and d.shape == (r.x.mesh.n_original,)
    assert 0 <= d.min() and d.max() < r.y.mesh.n_original
    assert r.primary.dense_method == "landmarks" and len(r.timings["dense"]) == 1


@pytest.mark.slow
def test_dense_map_in_file_numbering_and_small_error(wolves):
    r = wolves
    # verified: the dense maps are the verification's (its time), one per kept alignment
    assert r.timings["dense"] == [] and r.timings["verify"] > 0 and len(r.alignments) == 2
    for a in r.alignments:
        d = a.dense
        assert d.dtype == np.int64 and d.shape == (r.x.mesh.n_original,)
        assert d.min() >= 0 and d.max() < r.y.mesh.n_original
        assert a.dense_method == MatchConfig().dense_method
    prim, sym = r.primary, r.symmetric
    # measured 0.006 on the near-isometric wolves; the mirrored map is far from the truth
    assert prim.scores["dense_error"] < 0.05
    assert sym.scores["dense_error"] > 0.15
    rec = prim.to_dict()
    assert rec["dense"] == {"method": prim.dense_method, "n_vertices": r.x.mesh.n_original}
    assert len(json.dumps(r.to_dict())) < 200_000  # no dense array in the JSON


@pytest.mark.slow
@pytest.mark.parametrize("method", DENSE_METHODS)
def test_every_method_on_the_primary(wolves, method):
    from qapcorr.correspondence.dense import DenseMapper
    from qapcorr.shapes.mesh import from_original_ids

    cfg = MatchConfig(**{k: v for k, v in SMALL.items()}, dense_method=method)
    mapper = DenseMapper.of(wolves.x, wolves.y, cfg)
    d = mapper.map(from_original_ids(wolves.y.mesh, wolves.primary.pairs[:, 1]))
    ids = np.arange(wolves.x.mesh.n_original)
    e = dense_errors([d], wolves.x.mesh, wolves.y.mesh, ids, ids, heat=wolves.y.heat)
    assert e["error"][0] < 0.08


def test_dropped_file_vertices_get_the_nearest_kept_vertex():
    m = _grid(5)
    # append a stray vertex (no face) right next to vertex 24 = (1, 1)
    V = np.vstack([m.vertices, [[1.01, 1.0, 0.0]]])
    mx = make_mesh(V, m.faces, "stray")
    assert mx.n_original == 26 and mx.n_vertices == 25
    local = np.arange(25)[::-1].copy()  # any map on mesh ids
    d = to_file_numbering(local, mx, m, file_vertices=V)
    assert d.shape == (26,) and d[25] == local[24] and np.array_equal(d[:25], local)


def test_config_validates_the_dense_settings():
    with pytest.raises(ValueError, match="dense_method"):
        MatchConfig(dense_method="nope")
    with pytest.raises(ValueError, match="dense_k"):
        MatchConfig(dense_k=3)
    with pytest.raises(ValueError, match="shells_k"):
        MatchConfig(shells_k=10)
    with pytest.raises(TypeError, match="dense"):
        MatchConfig(dense="yes")


class _FailsHalfway(np.ndarray):
    """An int64 array whose iteration fails after two entries (a write interrupted midway)."""

    def __iter__(self):
        yield from np.asarray(self)[:2]
        raise RuntimeError("disk full")


def test_write_read_round_trip_and_atomic(tmp_path):
    d = np.array([4, 0, 2, 2, 1], dtype=np.int64)
    p = write_dense(tmp_path / "m.vts", d)
    assert p.read_text().splitlines() == ["5", "1", "3", "3", "2"]
    np.testing.assert_array_equal(read_dense(p), d)
    with pytest.raises(ValueError):
        write_dense(p, np.array([1.5, 2.0]))
    # a failure midway leaves the old file as it was and no temporary file behind
    with pytest.raises(RuntimeError, match="disk full"):
        write_dense(p, np.arange(10, dtype=np.int64).view(_FailsHalfway))
    with pytest.raises(RuntimeError, match="disk full"):
        write_dense(tmp_path / "new.vts", np.arange(10, dtype=np.int64).view(_FailsHalfway))
    np.testing.assert_array_equal(read_dense(p), d)
    assert sorted(f.name for f in tmp_path.iterdir()) == ["m.vts"]


def test_unwritable_dense_dir(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(OSError, match="cannot write"):
        check_dense_dir(f / "sub")
    assert check_dense_dir(tmp_path / "a" / "b").is_dir()


def test_write_dense_maps_names_alternatives(tmp_path):
    class A:
        def __init__(self, kind, d):
            self.kind, self.dense = kind, d

    d = np.arange(3)
    out = write_dense_maps(tmp_path, [A("primary", d), A("symmetric", d), A("alternative", d),
                                      A("alternative", None), A("alternative", d)])
    assert [p.name for p in out] == ["primary.vts", "symmetric.vts", "alternative-1.vts",
                                     "alternative-2.vts"]


def _cli(*args, timeout=300):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2] / "src")
    return subprocess.run([sys.executable, "-m", "qapcorr", *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


@pytest.mark.slow
def test_cli_dense_dir(tmp_path):
    out = tmp_path / "maps"
    p = _cli("match", *map(str, WOLVES), "--dense", str(out), "--gt", "identity", "--json",
             "--n-x", "10", "--n-y", "20", "--n-coarse", "150", "--time-limit", "30")
    assert p.returncode == 0, p.stderr
    rec = json.loads(p.stdout)
    assert rec["alignments"][0]["dense_error"] < 0.05
    for kind in ("primary", "symmetric"):
        ids = read_dense(out / f"{kind}.vts")
        lines = (out / f"{kind}.vts").read_text().splitlines()
        assert len(lines) == 4344 and ids.min() >= 0 and ids.max() < 4344
        assert min(int(s) for s in lines) >= 1


def test_cli_unwritable_dense_dir_fails_first(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    p = _cli("match", *map(str, WOLVES), "--dense", str(f / "sub"), timeout=60)
    assert p.returncode == 2 and "cannot write" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_colour_transfer_figure(tmp_path):
    from qapcorr.viz.plotting import plot_color_transfer, plot_match, transfer_colors

    r = match_shapes(*WOLVES, n_x=8, n_y=16, descriptor="abs", dense=True,
                     dense_method="landmarks", cache=False)
    cx, cy = transfer_colors(r, r.primary.dense)
    assert cx.shape == (r.x.mesh.n_vertices, 3) and cy.shape == (r.y.mesh.n_vertices, 3)
    assert 0 <= cx.min() and cx.max() <= 1 and 0 <= cy.min() and cy.max() <= 1
    fig = plot_color_transfer(r)
    assert len(fig.axes) == 2  # X, then Y through the primary's map
    assert len(plot_match(r).axes) == 1 + 2  # the lines panel, then the transfer row
    r.primary.dense = None
    with pytest.raises(ValueError, match="dense map"):
        plot_color_transfer(r)
    assert len(plot_match(r).axes) == 1


def test_match_iqp_time_limit_default_and_inf():
    """Matches are bounded by default; ``inf`` (the CLI's spelling) waits for the proof."""
    from qapcorr.correspondence.config import IQP_TIME_LIMIT

    assert MatchConfig().time_limit == IQP_TIME_LIMIT
    assert MatchConfig(time_limit=float("inf")).time_limit is None
    assert MatchConfig(time_limit=None).time_limit is None


SHARED = Path(__file__).resolve().parents[3] / "shared" / "data" / "meshes"


@pytest.mark.slow
def test_oriented_fit_escapes_zoomouts_reflected_fixed_point():
    """FAUST tr_reg_000 -> tr_reg_004 (one person, two poses): the paper's pipeline's primary
    seed sends the hands, feet and head to the right places, yet ZoomOut from it converges to
    the map with the body reflected front to back (its isometric fixed point); the
    orientation-preserving fit from the very same seed finds the direct map."""
    from qapcorr.correspondence.dense import DenseMapper
    from qapcorr.correspondence.evaluation import load_vts
    from qapcorr.shapes.mesh import from_original_ids

    folder = SHARED / "faust_r5k"
    x, y = folder / "tr_reg_000.off", folder / "tr_reg_004.off"
    if not (x.is_file() and y.is_file()):
        pytest.skip(f"shared FAUST data not found under {folder}")
    gt = (load_vts(folder / "corres" / "tr_reg_000.vts"),
          load_vts(folder / "corres" / "tr_reg_004.vts"))
    r = match_shapes(x, y, verify=False, dense=True, dense_method="zoomout", cache=False)
    seed = from_original_ids(r.y.mesh, r.primary.pairs[:, 1])
    mapper = DenseMapper.of(r.x, r.y, MatchConfig(dense_method="oriented"))
    maps = [r.primary.dense] + [mapper.map(seed, "oriented", o) for o in (1, -1)]
    e = dense_errors(maps, r.x.mesh, r.y.mesh, *gt, heat=r.y.heat, unit=r.y.sqrt_area,
                     max_rows=1000)["error"]
    # measured: zoomout 0.07 (reflected), oriented +1: 0.015, oriented -1: 0.07
    assert e[0] > 0.05 and e[1] < 0.03 and e[2] > 0.05


def test_oriented_fit_equals_pyfms_own_fit(wolves):
    """The cached orientation operators give pyFM's own fit, both orientations, to round-off
    (they are pyFM's operators, computed once instead of on every fit)."""
    from pyFM.functional import FunctionalMapping

    from qapcorr.correspondence import _pyfm
    from qapcorr.correspondence.dense import DenseMapper
    from qapcorr.shapes.mesh import from_original_ids

    r = wolves
    n_x = r.params["n_x"]
    mapper = DenseMapper.of(r.x, r.y, MatchConfig(**SMALL))
    sx, sy = mapper.spectra()
    dx = np.asarray(r.x.samples.distances[:n_x], dtype=float).T
    dy = np.stack([mapper.field_y(v) for v in
                   from_original_ids(r.y.mesh, r.primary.pairs[:, 1])]).T.astype(float)
    fit = _pyfm.OrientedFit(r.x.scaled, sx, r.y.scaled, sy, dx)
    for reversing in (False, True, False):
        ours = fit.fit(dy, 12, reversing=reversing, key="seed")
        model = FunctionalMapping(_pyfm._trimesh(r.y.scaled, sy), _pyfm._trimesh(r.x.scaled, sx))
        model.add_descriptors(dy, dx)
        model.fit(K=(12, 12), orient_reversing=reversing, **_pyfm.FIT_WEIGHTS)
        np.testing.assert_allclose(ours, model.FM_12, atol=1e-10)
    with pytest.raises(ValueError, match="differ in number"):
        fit.fit(dy[:, :3], 12, reversing=False)
