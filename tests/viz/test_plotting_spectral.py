"""plot_eigenfunctions: one 3-D panel per eigenfunction, signs applied, bad input refused."""

from __future__ import annotations

import numpy as np
import pytest

from qapcorr.shapes.mesh import make_mesh
from qapcorr.shapes.spectral import spectrum
from qapcorr.viz.spectral import plot_eigenfunctions


@pytest.fixture(scope="module")
def octahedron():
    V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                  [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    mesh = make_mesh(V, F, "octahedron")
    return mesh, spectrum(mesh, 4)


def test_panels_and_signs(octahedron, tmp_path):
    mesh, spec = octahedron
    out = tmp_path / "eig.png"
    fig = plot_eigenfunctions(mesh, spec, 3, signs=[1, -1, 1], out=out)
    axes = [ax for ax in fig.axes if ax.name == "3d"]
    assert len(axes) == 3
    assert "sign −" in axes[1].get_title() and "sign +" in axes[0].get_title()
    assert out.is_file() and out.stat().st_size > 0
    # flipping a sign swaps the face colours of that panel only
    flipped = plot_eigenfunctions(mesh, spec, 3, signs=[1, 1, 1])
    c_a = axes[1].collections[0].get_facecolor()
    c_b = [ax for ax in flipped.axes if ax.name == "3d"][1].collections[0].get_facecolor()
    c_0 = axes[0].collections[0].get_facecolor()
    c_0b = [ax for ax in flipped.axes if ax.name == "3d"][0].collections[0].get_facecolor()
    assert not np.allclose(c_a, c_b) and np.allclose(c_0, c_0b)


@pytest.mark.parametrize("kwargs", [dict(k=0), dict(k=4), dict(k=2, signs=[1, 2]),
                                    dict(k=2, signs=[1])])
def test_bad_input(octahedron, kwargs):
    mesh, spec = octahedron
    with pytest.raises(ValueError):
        plot_eigenfunctions(mesh, spec, **kwargs)
