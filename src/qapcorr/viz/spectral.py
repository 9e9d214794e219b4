"""Figures of Laplace--Beltrami eigenfunctions on a surface (matplotlib, headless).

Like :mod:`qapcorr.viz.plotting`, figures are built on ``matplotlib.figure.Figure`` with the Agg
canvas -- no pyplot, no global state -- so they work in scripts, worker threads and notebooks.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from .plotting import frame_axes

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..shapes.mesh import Mesh
    from ..shapes.spectral import Spectrum

__all__ = ["plot_eigenfunctions", "MAX_FACES"]

#: Triangles drawn per panel at most (a random subset of larger meshes; 12k keeps the
#: bundled wolf, 8684 faces, whole).
MAX_FACES = 12000


def _view_frame(vertices: np.ndarray) -> np.ndarray:
    """Vertices centred, in principal axes: largest extent left-right, second upwards."""
    V = vertices - vertices.mean(axis=0)
    _, _, axes = np.linalg.svd(V, full_matrices=False)
    return V @ axes[[0, 2, 1]].T


def plot_eigenfunctions(mesh: Mesh, spectrum: Spectrum, k: int,
                        signs: Sequence[int] | None = None,
                        out: str | os.PathLike | None = None, *, ncols: int | None = None,
                        cmap: str = "RdBu_r", title: str | None = None) -> Figure:
    """The first ``k`` non-constant eigenfunctions coloured on the surface, one panel each.

    Each panel shows ``s_i φ_i`` on the faces (mean of the three vertex values) with a diverging
    colour map centred on zero (red positive, blue negative), so a sign flip swaps the colours;
    the title gives ``i``, the eigenvalue and the sign ``s_i``.

    Parameters
    ----------
    mesh : Mesh
        The surface the eigenfunctions live on (same vertex count as ``spectrum.evecs``).
    spectrum : Spectrum
        Eigenpairs, the constant one first.
    k : int
        Number of non-constant eigenfunctions to draw (``1 <= k < spectrum.k``).
    signs : sequence of {+1, -1}, optional
        Sign applied to each drawn eigenfunction (e.g. a sign sequence of
        :mod:`qapcorr.correspondence.signs`); default all ``+1``.
    out : str or path, optional
        Also write the figure there (``.png`` or ``.svg``, see
        :func:`qapcorr.viz.figures.save_figure`).
    ncols : int, optional
        Panels per row (default ``min(k, 3)``).
    cmap : str
        A diverging matplotlib colour map.
    title : str, optional
        Figure title (default the mesh name).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        For ``k`` out of range, a spectrum of another mesh, or signs that are not ``k`` values
        of ±1.
    """
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    evecs = np.asarray(spectrum.evecs)
    if isinstance(k, bool) or not isinstance(k, int | np.integer):
        raise TypeError(f"k must be an integer, got {type(k).__name__}")
    if not 1 <= k <= evecs.shape[1] - 1:
        raise ValueError(f"k must be in 1..{evecs.shape[1] - 1}, got {k}")
    if evecs.shape[0] != mesh.n_vertices:
        raise ValueError(f"the spectrum has {evecs.shape[0]} rows but {mesh.name} has "
                         f"{mesh.n_vertices} vertices")
    s = np.ones(k) if signs is None else np.asarray(signs, dtype=float)
    if s.shape != (k,) or not np.all(np.abs(s) == 1):
        raise ValueError(f"signs must be {k} values of +1/-1, got {np.asarray(signs).tolist()}")
    ncols = min(k, 3) if ncols is None else int(ncols)
    if ncols < 1:
        raise ValueError(f"ncols must be >= 1, got {ncols}")
    nrows = -(-k // ncols)

    V = _view_frame(np.asarray(mesh.vertices, dtype=float))
    faces = np.asarray(mesh.faces)
    if len(faces) > MAX_FACES:
        faces = faces[np.random.default_rng(0).choice(len(faces), MAX_FACES, replace=False)]
    tris = V[faces]
    lo, hi = V.min(axis=0), V.max(axis=0)
    cm = colormaps[cmap]

    fig = Figure(figsize=(3.4 * ncols, 3.0 * nrows + 0.4))
    FigureCanvasAgg(fig)
    for i in range(k):
        f = s[i] * evecs[:, i + 1]
        vmax = float(np.abs(f).max()) or 1.0
        norm = Normalize(-vmax, vmax)
        ax = fig.add_subplot(nrows, ncols, i + 1, projection="3d")
        coll = Poly3DCollection(tris, facecolors=cm(norm(f[faces].mean(axis=1))),
                                edgecolor="none")
        ax.add_collection3d(coll)
        frame_axes(ax, lo, hi, zoom=1.1)
        sign = "+" if s[i] > 0 else "−"
        ax.set_title(f"φ{i + 1}  (λ={spectrum.evals[i + 1]:.3g}, sign {sign})", fontsize=9)
    fig.suptitle(title or mesh.name)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=0.9, wspace=0, hspace=0.05)
    if out is not None:
        from .figures import save_figure

        save_figure(fig, out)
    return fig
