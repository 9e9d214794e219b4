"""Figures of shape correspondences (matplotlib, headless).

Figures are built on ``matplotlib.figure.Figure`` with the Agg canvas -- no pyplot, no global
state, no display needed.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..correspondence.partial import PartialMatch
    from ..correspondence.results import MatchResult

__all__ = ["plot_match", "save_match_figure", "plot_color_transfer", "transfer_colors",
           "plot_partial", "save_partial_figure"]

#: Triangles drawn per shape at most; larger meshes are shown by a random subset of faces
#: (enough to read the shape, and plot_trisurf stays fast).
MAX_FACES = 6000



def frame_axes(ax, lo, hi, *, zoom: float = 1.0) -> None:
    """Fit a 3-D axes to the box ``[lo, hi]`` with true aspect, no axes, the shared view."""
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo, zoom=zoom)
    ax.set_axis_off()
    ax.view_init(elev=12, azim=-88)


def _faces_subset(faces: np.ndarray, rng: np.random.Generator, limit: int = MAX_FACES
                  ) -> np.ndarray:
    if len(faces) <= limit:
        return faces
    return faces[rng.choice(len(faces), limit, replace=False)]


def plot_match(result: MatchResult, *, max_alignments: int = 2, title: str | None = None
               ) -> Figure:
    """The two shapes side by side, matched points joined by lines, one panel per alignment.

    The shapes are drawn as shaded 2-D projections (painter's algorithm on the triangles):
    a 3-D axes keeps a square drawing area, which leaves a long pair of shapes tiny.

    Parameters
    ----------
    result : MatchResult
        From :func:`qapcorr.match_shapes`.
    max_alignments : int
        Panels (``primary`` and ``symmetric`` by default).
    title : str, optional
        Figure title (default: the shape names).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..shapes.mesh import from_original_ids

    aligns = result.alignments[:max_alignments]
    rng = np.random.default_rng(0)
    mx, my = result.x.mesh, result.y.mesh
    # Both shapes at unit area in X's principal axes (largest extent left-right, second
    # upwards, smallest in depth), Y beside X with a clear gap (a third of X's length) so
    # the lines between them are readable and the two shapes do not read as one.
    VX = (mx.vertices - mx.vertices.mean(axis=0)) / np.sqrt(mx.area)
    VY = (my.vertices - my.vertices.mean(axis=0)) / np.sqrt(my.area)
    _, _, axes = np.linalg.svd(VX, full_matrices=False)
    R = axes[[0, 1, 2]].T
    VX, VY = VX @ R, VY @ R
    gap = 0.35 * float(np.ptp(VX[:, 0]))
    VY = VY + np.array([VX[:, 0].max() - VY[:, 0].min() + gap, 0.0, 0.0])
    fx, fy = _faces_subset(mx.faces, rng), _faces_subset(my.faces, rng)
    allv = np.vstack([VX, VY])
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    width = 6.5
    height = min(6.0, max(2.2, width * (hi[1] - lo[1]) / (hi[0] - lo[0]) + 0.5))
    dense = [a for a in aligns if a.dense is not None]
    n_rows = len(aligns) + (1 if dense else 0)
    fig = Figure(figsize=(width, height * len(aligns) + (2.2 if dense else 0.0)))
    FigureCanvasAgg(fig)
    colors = _colors(len(result.samples_x))
    if dense:
        # the colour transfer: one extra row of small panels (X, then Y through each map)
        panels = len(dense) + 1
        _transfer_row(fig, result, dense, (n_rows, panels, n_rows * panels - panels + 1))
    for p, a in enumerate(aligns):
        ax = fig.add_subplot(n_rows, 1, p + 1)
        for V, F in ((VX, fx), (VY, fy)):
            _draw_shaded(ax, V, F)
        ix = from_original_ids(mx, a.pairs[:, 0])
        iy = from_original_ids(my, a.pairs[:, 1])
        PX, PY = VX[ix], VY[iy]
        for i in range(len(PX)):
            ax.plot(*np.stack([PX[i, :2], PY[i, :2]]).T, color=colors[i], lw=0.9, zorder=3)
        ax.scatter(*PX[:, :2].T, c=colors, s=22, zorder=4, edgecolors="k", linewidths=0.3)
        ax.scatter(*PY[:, :2].T, c=colors, s=22, zorder=4, edgecolors="k", linewidths=0.3)
        err = a.scores.get("geodesic_error")
        label = a.kind + ("" if err is None else f"  (error {err:.3f}·√area)")
        ax.set_title(label, fontsize=10)
        pad = 0.03 * (hi[0] - lo[0])
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.set_axis_off()
    fig.suptitle(title or f"{mx.name} → {my.name}", fontsize=11)
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.9, hspace=0.15, wspace=0.02)
    return fig


def transfer_colors(result: MatchResult, dense: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RGB per vertex of X (its principal coordinates, normalised) and of Y through ``dense``.

    All three principal axes make the colour, so a left-right mirrored map shows (a length-only
    function would look the same under the mirror). A vertex of Y takes the mean colour of the X
    vertices mapped onto it; one no X vertex reaches takes its nearest reached vertex's.

    Returns
    -------
    cx : ndarray, shape (n_vertices_x, 3)
    cy : ndarray, shape (n_vertices_y, 3)
    """
    from scipy.spatial import cKDTree

    from ..shapes.mesh import from_original_ids

    mx, my = result.x.mesh, result.y.mesh
    cx = _principal_colors(mx.vertices)
    img = from_original_ids(my, np.asarray(dense)[mx.vertex_map])  # X mesh vertex -> Y mesh id
    sums = np.zeros((my.n_vertices, 3))
    np.add.at(sums, img, cx)
    hits = np.bincount(img, minlength=my.n_vertices)
    reached = np.flatnonzero(hits)
    cy = np.zeros_like(sums)
    cy[reached] = sums[reached] / hits[reached, None]
    _, near = cKDTree(my.vertices[reached]).query(my.vertices)
    cy = cy[reached[near]]
    return cx, cy


def plot_color_transfer(result: MatchResult, *, max_alignments: int = 2) -> Figure:
    """X coloured by its principal coordinates, Y coloured through each dense map.

    Needs alignments with a dense map (``match_shapes(..., dense=True)``).

    Raises
    ------
    ValueError
        No alignment has a dense map.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dense = [a for a in result.alignments[:max_alignments] if a.dense is not None]
    if not dense:
        raise ValueError("no alignment has a dense map: run match_shapes(..., dense=True)")
    fig = Figure(figsize=(2.4 * (len(dense) + 1), 2.6))
    FigureCanvasAgg(fig)
    _transfer_row(fig, result, dense, (1, len(dense) + 1, 1))
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.88, wspace=0.02)
    return fig


def _transfer_row(fig, result: MatchResult, dense: list, grid: tuple[int, int, int]) -> None:
    """Panels ``grid[2]..``: X, then Y for each alignment in ``dense`` (each shape framed alone,
    in X's principal axes)."""
    rows, cols, first = grid
    mx, my = result.x.mesh, result.y.mesh
    _, _, axes = np.linalg.svd(mx.vertices - mx.vertices.mean(axis=0), full_matrices=False)
    rng = np.random.default_rng(0)
    # opaque colours show every gap of a face subset: draw up to 3x as many faces
    fx, fy = _faces_subset(mx.faces, rng, 3 * MAX_FACES), _faces_subset(my.faces, rng,
                                                                        3 * MAX_FACES)
    panels = [(mx, fx, None, f"{mx.name} (X)")]
    for a in dense:
        err = a.scores.get("dense_error" if a.kind != "symmetric" else "dense_error_sym")
        panels.append((my, fy, a, a.kind + ("" if err is None else f"\n{err:.3f}·√area")))
    for j, (m, F, a, label) in enumerate(panels):
        ax = fig.add_subplot(rows, cols, first + j)
        cx, cy = transfer_colors(result, (dense[0] if a is None else a).dense)
        c = cx if a is None else cy
        V = (m.vertices - m.vertices.mean(axis=0)) @ axes[[0, 1, 2]].T
        _colored_panel(ax, V, F, c, label)


def _colored_panel(ax, V: np.ndarray, F: np.ndarray, colors: np.ndarray, label: str) -> None:
    """One shape drawn flat (``V`` already in its view frame), per-vertex ``colors``."""
    _draw_shaded(ax, V, F, colors=colors[F].mean(axis=1))
    lo, hi = V.min(axis=0), V.max(axis=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(label, fontsize=8)


def _draw_shaded(ax, V: np.ndarray, F: np.ndarray, colors: np.ndarray | None = None) -> None:
    """Triangles of ``V[:, :2]`` back to front, shaded by the cosine to the view direction
    (grey, or ``colors`` per face, opaque)."""
    from matplotlib.collections import PolyCollection

    tri = V[F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-300
    shade = 0.45 + 0.4 * np.abs(n[:, 2])  # two-sided: winding is not trusted here
    order = np.argsort(tri[:, :, 2].mean(axis=1))  # far (small depth) first
    if colors is None:
        face, alpha = np.repeat(shade[order, None], 3, axis=1), 0.6
    else:
        face, alpha = np.clip(colors[order] * (0.35 + shade[order, None]), 0, 1), 1.0
    ax.add_collection(PolyCollection(tri[order, :, :2], facecolors=face, edgecolors="none",
                                     alpha=alpha, zorder=1))


def _colors(n: int) -> np.ndarray:
    from matplotlib import colormaps

    return colormaps["tab20"](np.arange(n) % 20)


def save_match_figure(result: MatchResult, path, **kwargs) -> Path:
    """:func:`plot_match` written to ``path`` (format from the suffix, PNG by default)."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        raise FileNotFoundError(f"no such directory for the figure: {path.parent}")
    fig = plot_match(result, **kwargs)
    fig.savefig(path, dpi=110)
    return path


def _principal_colors(V: np.ndarray) -> np.ndarray:
    """RGB from the three principal coordinates of ``V`` (each normalised to [0, 1])."""
    C = V - V.mean(axis=0)
    _, _, axes = np.linalg.svd(C, full_matrices=False)
    P = C @ axes.T
    return (P - P.min(axis=0)) / np.maximum(np.ptp(P, axis=0), 1e-300)


def plot_partial(result: PartialMatch) -> Figure:
    """The part and the full shape side by side: the whole coloured by its principal
    coordinates, the region the part covers in colour and the rest grey; the part coloured
    through its dense map (each shape framed alone, in its own principal axes)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..shapes.mesh import from_original_ids

    part, full = result.part, result.full
    cf = _principal_colors(full.vertices)
    covered = from_original_ids(full, np.flatnonzero(result.mask))
    shown = np.full_like(cf, 0.7)
    shown[covered] = cf[covered]
    cp = cf[from_original_ids(full, result.dense[part.vertex_map])]
    fig = Figure(figsize=(5.2, 2.8))
    FigureCanvasAgg(fig)
    rng = np.random.default_rng(0)
    side = "mirrored" if result.mirrored else "direct"
    for j, (m, c, label) in enumerate(((part, cp, f"{part.name} (part): {side} map"),
                                       (full, shown, f"{full.name}: covered "
                                                     f"{len(covered) / full.n_vertices:.0%}"))):
        ax = fig.add_subplot(1, 2, j + 1)
        F = _faces_subset(m.faces, rng, 3 * MAX_FACES)
        C = m.vertices - m.vertices.mean(axis=0)
        _, _, axes = np.linalg.svd(C, full_matrices=False)
        _colored_panel(ax, C @ axes.T, F, c, label)
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.9, wspace=0.02)
    return fig


def save_partial_figure(result: PartialMatch, path) -> Path:
    """:func:`plot_partial` written to ``path`` (format from the suffix, PNG by default)."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        raise FileNotFoundError(f"no such directory for the figure: {path.parent}")
    plot_partial(result).savefig(path, dpi=110)
    return path
