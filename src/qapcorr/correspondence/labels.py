"""Which alignment is the direct map: decided on the returned maps, the spectrum as tie-breaker.

Before the IQPs, the sign sequences are ordered by the spectral orientation score
(:func:`~qapcorr.correspondence.orientation.orientation_score`), which is weak on some pairs
(tosca_r5k michael1--michael2: 0.12 against -0.02) and says nothing about the maps the solver
actually returned. After them, every alignment's map is tested itself:

* with a dense map, :func:`~qapcorr.correspondence.orientation.face_orientation` over all faces
  of X;
* otherwise the sparse map is extended to the coarse samples of X by nearest neighbours in
  "geodesic distance to the matched points" (:func:`landmark_image`) and
  :func:`~qapcorr.correspondence.orientation.map_orientation` scores it.

The primary and the symmetric alignment swap labels only when the map scores are *decisive and
opposite* to the spectral order -- the primary's at most ``-MAP_MIN`` and the symmetric's at
least ``+MAP_MIN``; otherwise the spectral order stands. A mirror pair stays a pair.
"""

from __future__ import annotations

import numpy as np

from ..shapes.distances import symmetrized
from ..shapes.mesh import from_original_ids
from ..shapes.prepare import ShapeData
from .dense import landmark_map
from .orientation import face_orientation, map_orientation
from .results import Alignment

__all__ = ["MAP_MIN", "landmark_image", "map_score", "relabel"]

#: A map orientation score is decisive from this magnitude on (random maps score ≈ 0, the
#: returned maps of the shared pairs ±0.4 to ±1).
MAP_MIN = 0.3


def landmark_image(sx: ShapeData, sy: ShapeData, rows_x: np.ndarray, fields_y: np.ndarray
                   ) -> np.ndarray:
    """Image of each coarse sample of X: the coarse sample of Y nearest in landmark distances.

    Parameters
    ----------
    sx, sy : ShapeData
    rows_x : ndarray, shape (L, n_vertices_x)
        Geodesic distances from the L landmarks of X to every vertex of X.
    fields_y : ndarray, shape (L, n_vertices_y)
        The same from the L images on Y (same order).

    Returns
    -------
    ndarray of int64, shape (N₁,)
        Internal vertex of Y for each coarse sample of X (``sx.samples.indices``).
    """
    cx, cy = sx.samples.indices, sy.samples.indices
    return cy[landmark_map(np.asarray(rows_x)[:, cx], np.asarray(fields_y)[:, cy])]


def map_score(sx: ShapeData, sy: ShapeData, alignment: Alignment, fields_y=None) -> float:
    """Orientation of an alignment's own map (+1 preserving, -1 reversing).

    ``fields_y`` (L, n_vertices_y): distances from the alignment's matched points on Y, needed
    without a dense map (computed with Y's heat solver when None).
    """
    dense = getattr(alignment, "dense", None)
    if dense is not None:
        image = from_original_ids(sy.mesh, dense[sx.mesh.vertex_map])
        return face_orientation(sx.scaled, sy.scaled, image)
    n_x = len(alignment.pairs)
    ys = from_original_ids(sy.mesh, alignment.pairs[:, 1])
    if fields_y is None:
        fields_y = np.stack([sy.heat.from_vertex(int(v)) for v in ys])
    image = landmark_image(sx, sy, sx.samples.distances[:n_x], fields_y)
    cx = sx.samples.indices
    return map_orientation(sx.scaled, sy.scaled, cx, image,
                           symmetrized(sx.samples.distances[:, cx]))


def relabel(alignments: list[Alignment], scores: list[float]) -> list[Alignment]:
    """Store each map score and swap ``primary``/``symmetric`` when the maps say so.

    Returns the alignments with the primary first and the symmetric second.
    """
    for a, s in zip(alignments, scores, strict=True):
        a.map_orientation = float(s)
    sym = next((i for i, a in enumerate(alignments) if a.kind == "symmetric"), None)
    if sym is None or not alignments or alignments[0].kind != "primary":
        return alignments
    p, s = alignments[0], alignments[sym]
    if p.map_orientation <= -MAP_MIN and s.map_orientation >= MAP_MIN:
        p.kind, s.kind = "symmetric", "primary"
        p.labelled_by, s.labelled_by = "map", "map"
        rest = [a for i, a in enumerate(alignments) if i not in (0, sym)]
        return [s, p, *rest]
    return alignments
