"""Correspondence quality against ground truth (paper Eq. 30).

For a matched pair ``(x, y)`` the error is the geodesic distance *on X* from ``x`` to the
ground-truth preimage of ``y``; the reported figure is the mean over the pairs, divided by
``√area(X)`` (``geodesic_error``) or as a percentage of X's geodesic diameter
(``geodesic_error_pct_diameter``). The same against the mirrored ground truth gives
``geodesic_error_sym``.

Ground truth
------------
A :class:`GroundTruth` stores, for every vertex of Y, the set of its preimages on X:

* ``identity`` -- same vertex numbering (TOSCA poses of one class): the preimage of ``y`` is the
  vertex with the same file id.
* a pair of ``.vts`` files -- row ``k`` of the X file corresponds to row ``k`` of the Y file
  (1-based vertex ids).

Two rules make every vertex of Y scoreable:

* **several rows list y** (the ``.vts`` files map a 5000-row template onto ~3,600--3,950
  distinct vertices): every listed preimage counts and the error is the **minimum** distance
  over them -- the map hit y, and y stands for each of those template points equally;
* **no row lists y**: ``y`` takes the preimages of the **nearest listed vertex of Y**, nearest in
  shortest-path distance along the mesh edges (Dijkstra; the edge graph is exact enough at the
  scale of one ring and gives the nearest vertex itself, which the heat method does not).

Distances on X are the heat-method rows computed during sampling (same units as the reference
figures); pass other rows to use another geodesic.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..shapes.distances import HeatGeodesics, graph_geodesics
from ..shapes.mesh import Mesh, from_original_ids
from ..shapes.scale import normalize_scale

if TYPE_CHECKING:
    from .results import MatchResult

__all__ = [
    "GroundTruth",
    "load_vts",
    "load_baryc_gt",
    "parse_ground_truth",
    "pair_errors",
    "error_matrix",
    "ground_truth_images",
    "sampling_floor",
    "evaluate_match",
    "row_consistency",
]


def load_vts(path) -> np.ndarray:
    """Read a ``.vts`` file: one 1-based vertex id per row (extra columns ignored) -> 0-based.

    Raises
    ------
    FileNotFoundError
    ValueError
        Empty file, non-integer or non-positive ids.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such ground-truth file: {path}")
    ids = []
    with path.open() as fh:
        for lineno, line in enumerate(fh, 1):
            tok = line.split()
            if not tok or tok[0].startswith("#"):
                continue
            try:
                v = float(tok[0])
            except ValueError:
                raise ValueError(f"{path.name}:{lineno}: not a vertex id: {tok[0]!r}") from None
            if v != int(v) or v < 1:
                raise ValueError(f"{path.name}:{lineno}: vertex ids are 1-based positive "
                                 f"integers, got {tok[0]!r}")
            ids.append(int(v) - 1)
    if not ids:
        raise ValueError(f"{path.name}: no vertex ids")
    return np.asarray(ids, dtype=np.int64)


def load_baryc_gt(path, faces) -> np.ndarray:
    """Read a SHREC'16 ``.baryc_gt`` file -> for each of its rows the 0-based vertex of the
    full shape nearest the true point (the largest of the three weights).

    Each row is a 1-based face of the full shape and three barycentric weights on that face's
    vertices (one row per vertex of the partial shape, in its file order).

    Parameters
    ----------
    path : str or Path
    faces : array_like of int, shape (F, 3)
        The full shape's faces as in its file (0-based vertex ids).

    Raises
    ------
    FileNotFoundError
    ValueError
        Empty file, a row without four numbers, a face id outside ``1..F``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such ground-truth file: {path}")
    faces = np.asarray(faces, dtype=np.int64)
    try:
        rows = np.loadtxt(path, ndmin=2)
    except ValueError as exc:
        raise ValueError(f"{path.name}: not a table of numbers ({exc})") from None
    if rows.size == 0:
        raise ValueError(f"{path.name}: no rows")
    if rows.shape[1] != 4:
        raise ValueError(f"{path.name}: rows need a face id and three weights, got "
                         f"{rows.shape[1]} columns")
    face = rows[:, 0]
    if not np.all(face == np.round(face)) or face.min() < 1 or face.max() > len(faces):
        raise ValueError(f"{path.name}: face ids are 1-based, within 1..{len(faces)}")
    corner = np.argmax(rows[:, 1:], axis=1)
    return faces[face.astype(np.int64) - 1, corner]


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """Preimages on X of every vertex of Y (ids of the two :class:`Mesh` objects).

    Attributes
    ----------
    indptr : ndarray, shape (n_y + 1,)
    indices : ndarray
        ``indices[indptr[y]:indptr[y + 1]]`` are the X vertices that ``y`` stands for.
    listed : ndarray of bool, shape (n_y,)
        True where a row of the ground truth names ``y`` itself (False: nearest-listed rule).
    name : str
    """

    indptr: np.ndarray
    indices: np.ndarray
    listed: np.ndarray
    name: str = ""

    @property
    def n_y(self) -> int:
        return int(self.indptr.size - 1)

    def preimages(self, y: int) -> np.ndarray:
        """X vertices corresponding to Y vertex ``y``."""
        return self.indices[self.indptr[y]:self.indptr[y + 1]]

    @classmethod
    def from_pairs(cls, mesh_x: Mesh, mesh_y: Mesh, ids_x, ids_y, name: str = "") -> GroundTruth:
        """From rows ``ids_x[k] <-> ids_y[k]`` given as 0-based ids *of the files*.

        A row naming a vertex the loader merged, left out or dropped with another component
        lands where :func:`~qapcorr.shapes.mesh.from_original_ids` puts it (the
        representative, or the nearest kept vertex); rows mapped to ``-1`` are ignored.
        """
        ids_x = np.asarray(ids_x, dtype=np.int64)
        ids_y = np.asarray(ids_y, dtype=np.int64)
        if ids_x.shape != ids_y.shape or ids_x.ndim != 1:
            raise ValueError(f"ground truth {name!r}: the two id lists have different lengths "
                             f"({ids_x.size} and {ids_y.size})")
        for ids, m in ((ids_x, mesh_x), (ids_y, mesh_y)):
            if ids.size and (ids.min() < 0 or ids.max() >= m.n_original):
                bad = int(ids[(ids < 0) | (ids >= m.n_original)][0]) + 1
                raise ValueError(f"ground truth {name!r}: vertex id {bad} (1-based) is outside "
                                 f"{m.name}'s 1..{m.n_original}")
        lx, ly = from_original_ids(mesh_x, ids_x), from_original_ids(mesh_y, ids_y)
        ok = (lx >= 0) & (ly >= 0)
        lx, ly = lx[ok], ly[ok]
        if lx.size == 0:
            raise ValueError(f"ground truth {name!r}: no row names vertices of both meshes")
        # unique rows, grouped by y
        rows = np.unique(np.stack([ly, lx], axis=1), axis=0)
        n_y = mesh_y.n_vertices
        listed = np.zeros(n_y, dtype=bool)
        listed[rows[:, 0]] = True
        counts = np.bincount(rows[:, 0], minlength=n_y)
        src = np.flatnonzero(listed)
        if not listed.all():
            _, nearest = graph_geodesics(mesh_y, src, return_nearest=True)
            owner = np.where(listed, np.arange(n_y), src[np.maximum(nearest, 0)])
            if np.any(nearest < 0):
                # Y vertices in no component with a listed vertex cannot be scored.
                owner[nearest < 0] = -1
        else:
            owner = np.arange(n_y)
        start = np.concatenate([[0], np.cumsum(counts)])
        sizes = np.where(owner >= 0, counts[np.maximum(owner, 0)], 0)
        indptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        indices = np.empty(indptr[-1], dtype=np.int64)
        for y in range(n_y):
            o = owner[y]
            if o >= 0:
                indices[indptr[y]:indptr[y + 1]] = rows[start[o]:start[o + 1], 1]
        return cls(indptr, indices, listed, name)

    @classmethod
    def identity(cls, mesh_x: Mesh, mesh_y: Mesh) -> GroundTruth:
        """Vertex ``i`` of X's file <-> vertex ``i`` of Y's file."""
        if mesh_x.n_original != mesh_y.n_original:
            raise ValueError(f"identity ground truth needs equal vertex counts, got "
                             f"{mesh_x.n_original} ({mesh_x.name}) and {mesh_y.n_original} "
                             f"({mesh_y.name})")
        ids = np.arange(mesh_x.n_original)
        return cls.from_pairs(mesh_x, mesh_y, ids, ids, "identity")

    @classmethod
    def from_vts(cls, mesh_x: Mesh, mesh_y: Mesh, vts_x, vts_y) -> GroundTruth:
        """From two ``.vts`` files (paths) or arrays of 0-based ids."""
        name = ""
        if isinstance(vts_x, str | Path):
            name = f"{Path(vts_x).name},{Path(vts_y).name}"
            vts_x, vts_y = load_vts(vts_x), load_vts(vts_y)
        return cls.from_pairs(mesh_x, mesh_y, vts_x, vts_y, name)


def parse_ground_truth(spec: str, mesh_x: Mesh, mesh_y: Mesh) -> GroundTruth:
    """``"identity"`` or ``"X.vts,Y.vts"`` (the CLI's ``--gt``/``--sym-gt`` syntax)."""
    if not isinstance(spec, str):
        raise TypeError(f"ground truth must be a string, got {type(spec).__name__}")
    if spec == "identity":
        return GroundTruth.identity(mesh_x, mesh_y)
    parts = [p.strip() for p in spec.split(",")]
    if len(parts) != 2 or not all(parts):
        raise ValueError(f"ground truth must be 'identity' or 'X.vts,Y.vts', got {spec!r}")
    return GroundTruth.from_vts(mesh_x, mesh_y, parts[0], parts[1])


# ----------------------------------------------------------------------------- errors
def pair_errors(rows, y_vertices, gt: GroundTruth) -> np.ndarray:
    """Eq. 30 per pair: ``min_{p ∈ preimages(y_i)} rows[i, p]``.

    Parameters
    ----------
    rows : ndarray, shape (n_pairs, n_vertices_x)
        Geodesic distances on X from each matched x to every vertex of X.
    y_vertices : ndarray of int, shape (n_pairs,)
        The matched Y vertices (ids of the Y mesh).
    gt : GroundTruth

    Returns
    -------
    ndarray, shape (n_pairs,)
        ``nan`` where ``y`` has no preimage.
    """
    rows = np.asarray(rows)
    y = np.asarray(y_vertices, dtype=np.int64)
    if rows.ndim != 2 or rows.shape[0] != y.size:
        raise ValueError(f"rows must be (n_pairs={y.size}, n_vertices), got {rows.shape}")
    if y.size and (y.min() < 0 or y.max() >= gt.n_y):
        raise ValueError(f"matched Y vertices must lie in 0..{gt.n_y - 1}")
    out = np.full(y.size, np.nan)
    for i, v in enumerate(y):
        p = gt.preimages(int(v))
        if p.size:
            out[i] = float(rows[i, p].min())
    return out


def error_matrix(rows, y_samples, gt: GroundTruth) -> np.ndarray:
    """``E[i, j]`` = error of matching x sample ``i`` to y sample ``j`` (Eq. 30 per pair)."""
    rows = np.asarray(rows)
    ys = np.asarray(y_samples, dtype=np.int64)
    E = np.full((rows.shape[0], ys.size), np.nan)
    for j, v in enumerate(ys):
        p = gt.preimages(int(v))
        if p.size:
            E[:, j] = rows[:, p].min(axis=1)
    return E


def ground_truth_images(rows, gt: GroundTruth) -> np.ndarray:
    """For each matched x, the Y vertex with the smallest Eq. 30 error (its true image).

    Only vertices the ground truth lists are returned (an unlisted y borrows the preimages of
    a listed one, so it never does better); among tied listed vertices, the lowest id. This is
    the map the error calls perfect, e.g. to evaluate the objective at the truth
    (:meth:`qapcorr.correspondence.results.MatchResult.vertex_objective`).

    Parameters
    ----------
    rows : ndarray, shape (n_pairs, n_vertices_x)
        Geodesic distances on X from each x to every vertex of X.
    gt : GroundTruth

    Returns
    -------
    ndarray of int64, shape (n_pairs,)
        Vertex ids of the Y mesh.
    """
    rows = np.asarray(rows)
    if rows.ndim != 2:
        raise ValueError(f"rows must be (n_pairs, n_vertices), got shape {rows.shape}")
    if gt.indices.size and gt.indices.max() >= rows.shape[1]:
        raise ValueError(f"rows have {rows.shape[1]} columns but the ground truth names X "
                         f"vertex {int(gt.indices.max())}")
    # An unlisted y borrows the preimages of a listed one, so the listed vertices reach every
    # minimum; restricting to them also returns a vertex the ground truth actually names.
    listed = np.flatnonzero(gt.listed)
    cols = np.concatenate([gt.indices[gt.indptr[y]:gt.indptr[y + 1]] for y in listed])
    starts = np.concatenate([[0], np.cumsum(np.diff(gt.indptr)[listed])[:-1]])
    seg = np.minimum.reduceat(rows[:, cols], starts, axis=1)  # min over each y's preimages
    return listed[np.argmin(seg, axis=1)].astype(np.int64)


def row_consistency(mesh_x: Mesh, mesh_y: Mesh, ids_x, ids_y, *, n_ref: int = 60,
                    seed: int = 0, min_distance: float = 0.05) -> np.ndarray:
    """How well each ground-truth row agrees with the others: a check of the data itself.

    Row ``k`` (``ids_x[k] <-> ids_y[k]``) is scored by the median over ``n_ref`` random rows
    ``l`` of ``|d_Y(y_k, y_l) - d_X(x_k, x_l)| / d_X(x_k, x_l)`` (heat-method geodesics, both
    meshes at unit area; reference rows closer than ``min_distance`` √area on X are skipped,
    where the ratio is noise). A near-isometric pair scores a few percent on every row; a row
    whose Y vertex sits in the wrong place scores far above the rest against every other shape
    of its class (the shared ``michael2.sym.vts`` has 33 such rows, see README).

    Parameters
    ----------
    mesh_x, mesh_y : Mesh
    ids_x, ids_y : array_like of int
        Rows as 0-based ids of the files (what :func:`load_vts` returns).
    n_ref : int
        Reference rows (one heat solve on each mesh per row).
    seed : int
        Seeds the choice of reference rows.
    min_distance : float
        In units of √area(X).

    Returns
    -------
    ndarray of float64, shape (n_rows,)
        ``nan`` for rows naming a vertex the loader dropped or with no reference far enough.
    """
    ids_x = np.asarray(ids_x, dtype=np.int64)
    ids_y = np.asarray(ids_y, dtype=np.int64)
    if ids_x.shape != ids_y.shape or ids_x.ndim != 1 or ids_x.size < 2:
        raise ValueError(f"ids_x and ids_y must be two lists of the same length >= 2, got "
                         f"shapes {ids_x.shape} and {ids_y.shape}")
    if isinstance(n_ref, bool) or not isinstance(n_ref, int | np.integer) or n_ref < 1:
        raise ValueError(f"n_ref must be a positive integer, got {n_ref!r}")
    lx, ly = from_original_ids(mesh_x, ids_x), from_original_ids(mesh_y, ids_y)
    ok = np.flatnonzero((lx >= 0) & (ly >= 0))
    if ok.size < 2:
        raise ValueError("fewer than two rows name vertices of both meshes")
    ref = np.random.default_rng(seed).choice(ok, size=min(n_ref, ok.size), replace=False)
    ux, _ = normalize_scale(mesh_x, "area")
    uy, _ = normalize_scale(mesh_y, "area")
    DX = HeatGeodesics(ux).from_vertices(lx[ref])[:, lx[ok]]
    DY = HeatGeodesics(uy).from_vertices(ly[ref])[:, ly[ok]]
    rel = np.abs(DY - DX) / np.maximum(DX, min_distance)
    rel[DX < min_distance] = np.nan
    out = np.full(ids_x.size, np.nan)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-nan columns stay nan
        out[ok] = np.nanmedian(rel, axis=0)
    return out


def sampling_floor(rows, y_samples, gt: GroundTruth) -> float:
    """Mean over the x samples of the error of the best available y sample (in ``rows`` units).

    No assignment restricted to these samples can score below it.
    """
    return float(np.nanmean(np.nanmin(error_matrix(rows, y_samples, gt), axis=1)))


def evaluate_match(result: MatchResult, gt: GroundTruth | str | None = None,
                   sym_gt: GroundTruth | str | None = None) -> dict[str, float]:
    """Score every alignment of a :func:`~qapcorr.correspondence.pipeline.match_shapes` result.

    Fills ``alignment.scores`` with ``geodesic_error`` and ``geodesic_error_pct_diameter``
    (against ``gt``) and ``geodesic_error_sym`` / ``geodesic_error_sym_pct_diameter`` (against
    ``sym_gt``), and ``dense_error`` / ``dense_error_sym`` for alignments with a dense map
    (:func:`~qapcorr.correspondence.dense_eval.score_dense`); returns the pair-level figures
    ``sampling_floor`` (and ``sampling_floor_sym``).

    Parameters
    ----------
    result : MatchResult
    gt, sym_gt : GroundTruth or str, optional
        Ground truths between the result's two meshes (strings as in
        :func:`parse_ground_truth`).
    """
    mx, my = result.x.mesh, result.y.mesh
    if isinstance(gt, str):
        gt = parse_ground_truth(gt, mx, my)
    if isinstance(sym_gt, str):
        sym_gt = parse_ground_truth(sym_gt, mx, my)
    n_x = result.params["n_x"]
    # rows live on the scaled mesh: divide by its √area to report in units of √area(X)
    rows = np.asarray(result.x.samples.distances[:n_x], dtype=np.float64)
    unit = result.x.sqrt_area
    diam = float(np.max(result.x.samples.distances))
    iy_local = from_original_ids(my, result.samples_y)
    out: dict[str, float] = {}
    for key, g in (("", gt), ("_sym", sym_gt)):
        if g is None:
            continue
        out[f"sampling_floor{key}"] = sampling_floor(rows, iy_local, g) / unit
        for a in result.alignments:
            # the final pairs: refined vertices when refinement ran, matched samples otherwise
            e = pair_errors(rows, from_original_ids(my, a.pairs[:, 1]), g)
            m = float(np.nanmean(e))
            a.scores[f"geodesic_error{key}"] = m / unit
            a.scores[f"geodesic_error{key}_pct_diameter"] = 100.0 * m / diam
        if any(getattr(a, "dense", None) is not None for a in result.alignments):
            from .dense_eval import score_dense  # the dense map's error (ZoomOut protocol)

            score_dense(result, g, key)
    return out
