"""Dense-map error, the ZoomOut / BCICP protocol.

For every ground-truth row ``k`` (vertex ``a_k`` of X <-> vertex ``b_k`` of Y) the error is the
geodesic distance on Y between the map's image of ``a_k`` and ``b_k``; the figure is the mean
over the rows divided by √area(Y). Unlike Eq. 30 (:mod:`~qapcorr.correspondence.evaluation`)
it is measured on Y and over every row, so it scores the whole dense map.

Geodesics are heat-method distances on the (scaled) Y, one solve per distinct true vertex or
per distinct image, whichever is fewer; the true vertices are shared by every map scored in one
call (a primary and a symmetric alignment against the same truth cost one set of solves).
"""

from __future__ import annotations

import numpy as np

from ..shapes.distances import HeatGeodesics
from ..shapes.mesh import Mesh, from_original_ids

__all__ = ["dense_errors", "DenseScore", "score_dense", "gt_rows", "DENSE_MAX_ROWS"]


class DenseScore(dict):
    """``{"error": [...], "rows": n, "rows_total": N, "seed": s}`` -- a dict, JSON-ready."""


def dense_errors(maps, mesh_x: Mesh, mesh_y: Mesh, ids_x, ids_y, *,
                 heat: HeatGeodesics | None = None, unit: float | None = None,
                 max_rows: int | None = None, seed: int = 0) -> DenseScore:
    """Mean geodesic error on Y of dense maps against ground-truth rows.

    Parameters
    ----------
    maps : sequence of ndarray
        Dense maps in file numbering: ``m[i]`` = 0-based file id of Y for file vertex ``i``
        of X (length ``mesh_x.n_original``).
    mesh_x, mesh_y : Mesh
    ids_x, ids_y : array_like of int
        Ground-truth rows as 0-based file ids (``load_vts``), or ``np.arange(n)`` twice for the
        identity.
    heat : HeatGeodesics, optional
        Solver on Y (any scale); default: one on ``mesh_y``.
    unit : float, optional
        Length that the mean is divided by; default √area of ``heat``'s mesh.
    max_rows : int, optional
        Score a seeded random subset of this many rows (large identity truths).
    seed : int
        Seeds the subset.

    Returns
    -------
    DenseScore
        ``error`` (one float per map), ``rows`` scored, ``rows_total`` usable rows (both
        vertices kept by the loader), ``seed``.
    """
    ids_x, ids_y = np.asarray(ids_x, dtype=np.int64), np.asarray(ids_y, dtype=np.int64)
    if ids_x.shape != ids_y.shape or ids_x.ndim != 1:
        raise ValueError(f"ground-truth id lists differ: {ids_x.shape} vs {ids_y.shape}")
    maps = [np.asarray(m, dtype=np.int64) for m in maps]
    for m in maps:
        if m.shape != (mesh_x.n_original,):
            raise ValueError(f"a dense map needs {mesh_x.n_original} entries (X's file "
                             f"vertices), got shape {m.shape}")
    heat = heat or HeatGeodesics(mesh_y)
    unit = float(np.sqrt(heat.mesh.area)) if unit is None else float(unit)
    ok = (from_original_ids(mesh_x, ids_x) >= 0) & (from_original_ids(mesh_y, ids_y) >= 0)
    rows = np.flatnonzero(ok)
    total = rows.size
    if max_rows is not None and rows.size > max_rows:
        rows = np.sort(np.random.default_rng(seed).choice(rows, int(max_rows), replace=False))
    truth = from_original_ids(mesh_y, ids_y[rows])
    images = [from_original_ids(mesh_y, m[ids_x[rows]]) for m in maps]
    if any((im < 0).any() for im in images):
        raise ValueError(f"a dense map names vertices of {mesh_y.name} the loader dropped")
    n_truth = np.unique(truth).size
    n_images = sum(np.unique(im).size for im in images)
    if n_truth <= n_images:
        err = _distances(heat, truth, images)
    else:
        err = [_distances(heat, im, [truth])[0] for im in images]
    return DenseScore(error=[float(e.mean()) / unit for e in err], rows=int(rows.size),
                      rows_total=int(total), seed=int(seed))


def _distances(heat: HeatGeodesics, sources: np.ndarray, targets: list[np.ndarray]
               ) -> list[np.ndarray]:
    """``d(sources[k], t[k])`` for each target array, one heat solve per distinct source.

    A source whose rows all target the source itself needs no solve: the heat method's
    distance is shifted to 0 at its source, so 0 is exactly what the solve would give (a good
    dense map hits the true vertex itself on a quarter to a third of the rows).
    """
    out = [np.zeros(sources.size) for _ in targets]
    order = np.argsort(sources, kind="stable")
    uniq, starts = np.unique(sources[order], return_index=True)
    bounds = np.append(starts, sources.size)
    for j, v in enumerate(uniq):
        rows = order[bounds[j]:bounds[j + 1]]
        if all((t[rows] == v).all() for t in targets):
            continue
        d = heat.from_vertex(int(v))  # one field at a time: memory stays O(n_vertices)
        for o, t in zip(out, targets, strict=True):
            o[rows] = d[t[rows]]
    return out


#: Rows :func:`score_dense` scores at most (a seeded subset beyond): every row of the shared
#: 5000-row ``.vts`` files and of the 4344-vertex wolves; 5000 of the 28k-row identity of the cat.
DENSE_MAX_ROWS = 5000


def gt_rows(gt) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of a :class:`~qapcorr.correspondence.evaluation.GroundTruth`, as mesh
    ids ``(x, y)``: every listed ``y`` with each of its preimages (the nearest-listed rule of
    unlisted vertices is Eq. 30's, not a row)."""
    counts = np.diff(gt.indptr)
    ys = np.repeat(np.arange(gt.n_y), counts)
    keep = gt.listed[ys]
    return gt.indices[keep], ys[keep]


def score_dense(result, gt, key: str = "", *, max_rows: int | None = DENSE_MAX_ROWS,
                seed: int = 0, primary_only: bool = False) -> None:
    """``a.scores["dense_error" + key]`` for each alignment of ``result`` with a dense map.

    Rows are ``gt``'s distinct rows (:func:`gt_rows`); duplicated file rows count once. Also
    records ``dense_error{key}_rows``: rows scored (of ``_rows_total``, a seeded subset beyond
    ``max_rows``). ``primary_only``: score the primary alignment alone (the others' maps need
    heat solves of their own wherever their images differ from the primary's).
    """
    from ..shapes.mesh import to_original_ids

    aligns = [a for a in (result.alignments[:1] if primary_only else result.alignments)
              if getattr(a, "dense", None) is not None]
    if not aligns:
        return
    mx, my = result.x.mesh, result.y.mesh
    lx, ly = gt_rows(gt)
    s = dense_errors([a.dense for a in aligns], mx, my, to_original_ids(mx, lx),
                     to_original_ids(my, ly), heat=result.y.heat, unit=result.y.sqrt_area,
                     max_rows=max_rows, seed=seed)
    for a, e in zip(aligns, s["error"], strict=True):
        a.scores[f"dense_error{key}"] = e
        a.scores[f"dense_error{key}_rows"] = s["rows"]
        a.scores[f"dense_error{key}_rows_total"] = s["rows_total"]
