"""The Smooth-Shells dense method (``dense_method="shells"``, correspondence/_shells.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from qapcorr.correspondence._shells import shell_schedule, shells_refine, y_basis_size
from qapcorr.correspondence.dense import zoomout_map
from qapcorr.correspondence.dense_eval import dense_errors
from qapcorr.shapes.distances import HeatGeodesics
from qapcorr.shapes.mesh import load_mesh, make_mesh
from qapcorr.shapes.prepare import normalize_scale
from qapcorr.shapes.spectral import spectrum

WOLF = Path(__file__).resolve().parents[2] / "src" / "qapcorr" / "data" / "wolf0.off"


def test_schedule_is_increasing_and_ends_at_k_max():
    ks = shell_schedule(150, 20, 15)
    assert ks[0] == 20 and ks[-1] == 150 and ks == sorted(set(ks)) and len(ks) <= 15
    assert shell_schedule(6, 6, 5) == [6]
    with pytest.raises(ValueError, match="k_min"):
        shell_schedule(5, 6)
    # Y's shell at scale k uses a few more eigenfunctions, smoothly weighted
    assert y_basis_size(150) == 158 and y_basis_size(4) == 6


@pytest.fixture(scope="module")
def stretched_wolf():
    """The bundled wolf and the same wolf stretched x1.4 along its longest axis (not an
    isometry: the torso and the limbs along it get longer), vertex i <-> vertex i."""
    x, _ = normalize_scale(load_mesh(WOLF), "area")
    V = x.vertices - x.vertices.mean(axis=0)
    axis = np.linalg.svd(V, full_matrices=False)[2][0]
    y, _ = normalize_scale(make_mesh(V + 0.4 * np.outer(V @ axis, axis), x.faces, "tall"),
                           "area")
    return x, y, spectrum(x, 80), spectrum(y, y_basis_size(80))


def _error(maps, x, y) -> list[float]:
    ids = np.arange(x.n_vertices)
    return dense_errors(maps, x, y, ids, ids, heat=HeatGeodesics(y), unit=np.sqrt(y.area),
                        max_rows=500)["error"]


@pytest.mark.slow
def test_shells_leave_zoomouts_isometric_fixed_point(stretched_wolf):
    """ZoomOut started from the true map drifts to the nearest near-isometry of the stretched
    wolf; the shells, started from ZoomOut's map, deform X towards Y and come back close to
    the truth."""
    x, y, sx, sy = stretched_wolf
    ids = np.arange(x.n_vertices)
    z = zoomout_map(ids, sx, sy, 60)
    s = shells_refine(z, x.vertices, x.faces, sx, y.vertices, y.faces, sy, k_max=80, k_min=20,
                      points=(ids[::4], ids[::4]))
    assert s.dtype == np.int64 and s.shape == (x.n_vertices,)
    e_zoomout, e_shells = _error([z, s], x, y)
    # measured: 0.017 and 0.005
    assert e_zoomout > 0.012 and e_shells < 0.5 * e_zoomout


@pytest.mark.slow
def test_shells_align_an_orientation_reversing_map(stretched_wolf):
    """Y mirrored (its faces flipped, so its normals still point out): the true map reverses
    the orientation, and the shells find it only when told so (the rigid start is then a
    reflection)."""
    x, y, sx, sy = stretched_wolf
    mirrored = make_mesh(y.vertices * np.array([-1.0, 1.0, 1.0]), y.faces[:, ::-1], "mirror")
    ids = np.arange(x.n_vertices)
    z = zoomout_map(ids, sx, sy, 60)  # the spectra of a mirror image are the same
    kw = dict(k_max=80, k_min=20, points=(ids[::4], ids[::4]))
    rev = shells_refine(z, x.vertices, x.faces, sx, mirrored.vertices, mirrored.faces, sy,
                        orientation=-1, **kw)
    e_rev, = _error([rev], x, mirrored)
    assert e_rev < 0.01  # measured 0.005, the same as the direct case


def test_shells_refuse_what_they_cannot_use(stretched_wolf):
    x, y, sx, sy = stretched_wolf
    ids = np.arange(x.n_vertices)
    kw = dict(points=(ids[::8], ids[::8]))
    with pytest.raises(ValueError, match="eigenpairs"):
        shells_refine(ids, x.vertices, x.faces, sx, y.vertices, y.faces, sy, k_max=100, **kw)
    with pytest.raises(ValueError, match="orientation"):
        shells_refine(ids, x.vertices, x.faces, sx, y.vertices, y.faces, sy, k_max=40,
                      orientation=0, **kw)


@pytest.mark.slow
def test_the_mapper_aligns_finished_maps_and_refuses_turned_over_ones(monkeypatch):
    """``DenseMapper.finish`` aligns a ``"shells"`` screening (its eigenpairs shared with
    ZoomOut's), and keeps the converted map when the alignment would turn faces over."""
    import dataclasses

    from qapcorr.correspondence import _pyfm, dense
    from qapcorr.correspondence.dense import DenseMapper, Screened
    from qapcorr.shapes.prepare import prepare_shape

    x = load_mesh(WOLF)
    V = x.vertices - x.vertices.mean(axis=0)
    axis = np.linalg.svd(V, full_matrices=False)[2][0]
    y = make_mesh(V + 0.4 * np.outer(V @ axis, axis), x.faces, "tall")
    sx, sy = (prepare_shape(m, n_samples=520, n_eigs=11, cache=False) for m in (x, y))
    mapper = DenseMapper(sx, sy, 10, "shells", 30, 20, shells_k=60)
    spec_x, spec_y = mapper.spectra()
    assert spec_x.k == 30 and mapper.shell_spectra()[1].k == 68
    np.testing.assert_array_equal(spec_y.evecs, mapper.shell_spectra()[1].evecs[:, :30])
    ids = np.arange(x.n_vertices)
    px, py = mapper.subsamples()
    fm = _pyfm.p2p_to_fm(ids, spec_y.evecs, spec_x.evecs, mass_x=spec_x.mass)
    fm, points = _pyfm.zoomout(fm, spec_y.evecs, spec_x.evecs, 30, subsample=(px, py))
    scr = Screened(fm, points, 1, shells=True)
    aligned, converted = mapper.finish(scr), mapper.finish(dataclasses.replace(scr, shells=False))
    e_aligned, e_converted = _error([aligned, converted], sx.scaled, sy.scaled)
    assert e_aligned < e_converted and mapper.timings["shells"] > 0
    assert mapper.shells_refused == 0
    monkeypatch.setattr(dense, "SHELLS_GUARD", -3.0)  # every alignment "turns faces over"
    np.testing.assert_array_equal(mapper.finish(scr), converted)
    assert mapper.shells_refused == 1
