"""Spikes: isolated vertices far off the surface (a scanner's outliers, SHREC'10 shot noise).

A spike is one vertex pulled far from the surface its neighbours describe. It costs little area
in the file but a lot in the pipeline: a tall spike is a cone of many one-ring areas, so a few
of them inflate the area (the scale normalisation shrinks the rest), mix the Laplace--Beltrami
eigenfunctions, and -- being far from everything -- are what farthest-point sampling picks
first (the measurements: benchmarks/README.md, robustness).

Per vertex, three numbers describe its one-ring:

* the *ratio* (:func:`spike_ratio`): its distance to the centroid of its neighbours in units of
  the mean length of its *link* (the edges of its one-ring opposite it, which a displaced
  vertex does not lengthen) -- scale-free and local;
* the *height*: the same distance in units of the mesh's median edge length (robust to the
  spikes themselves, which lengthen only the edges that touch them);
* the *angle sum*: the sum of its faces' angles at it, 2π on a flat surface and small at the
  apex of a tall, thin cone, which is what a displaced vertex makes of its one-ring.

A vertex is a spike when its one-ring is a cone (angle sum < :data:`CONE_ANGLE` = 3π/2) and

1. its ratio exceeds :data:`SPIKE_RATIO` = 5 and its height :data:`SPIKE_MIN_HEIGHT` = 2
   (clearly not a sampled surface, and not a sub-resolution wiggle of a finely meshed part,
   where Gaussian noise reaches the ratio but not the height), or
2. it is an interior vertex (a closed fan), its height exceeds :data:`CONE_HEIGHT` = 6 and its
   ratio, recomputed without the vertices that pass this height-and-cone test themselves,
   exceeds :data:`CONE_RATIO` = 2. This finds the spikes of the coarsely meshed parts, where a
   shot ten mean edges high is only 2.5--5 local edges off the surface, and -- the
   recomputation -- two or three adjacent spikes, which lengthen each other's link edges and
   shift each other's centroid.

The margins of every threshold, measured on the TOSCA meshes under every transformation, are
in benchmarks/README.md (robustness, shot noise). :func:`despike` moves each flagged vertex to
the centroid of its unflagged neighbours: the vertex numbering, the faces and every other
vertex stay as they are.
"""

from __future__ import annotations

import numpy as np

from .mesh import Mesh, vertex_adjacency

__all__ = ["SPIKE_RATIO", "SPIKE_MIN_HEIGHT", "CONE_HEIGHT", "CONE_RATIO", "CONE_ANGLE",
           "spike_ratio", "spike_vertices", "despike"]

#: Rule 1: a vertex is a spike when its distance to its neighbours' centroid exceeds this many
#: mean link-edge lengths (see the module docstring for the margins on clean and noisy meshes).
SPIKE_RATIO = 5.0
#: Rule 1 also needs that distance above this many median edge lengths of the mesh (Gaussian
#: noise on finely meshed parts reaches the ratio, not this height).
SPIKE_MIN_HEIGHT = 2.0
#: Rule 2 (coarse parts): the distance to the neighbours' centroid in median edge lengths above
#: which an interior cone is a candidate (above clean and noisy cones, below 10 h shots).
CONE_HEIGHT = 6.0
#: Rule 2: the ratio, without candidate neighbours, above which a candidate is a spike (above
#: topology welds, below shots in coarse parts, single or adjacent).
CONE_RATIO = 2.0
#: Both rules: the angle sum at the vertex below which its one-ring is a cone (flat: 2π).
CONE_ANGLE = 1.5 * np.pi

# Passes of despike: a spike next to a spike is moved once its neighbour has been.
_PASSES = 3


def _one_ring(V: np.ndarray, F: np.ndarray, adj, keep: np.ndarray | None = None):
    """Per vertex: ``(ratio, distance to the centroid, angle sum)``.

    With ``keep`` (bool), the centroid is that of the kept neighbours and the link edges are
    those with both ends kept (ratio 0 without kept neighbours or link edges).
    """
    n = len(V)
    if keep is None:
        deg = np.asarray(adj.sum(axis=1)).ravel()
        centroid = (adj @ V) / np.maximum(deg, 1)[:, None]
        w = None
    else:
        w = keep.astype(np.float64)
        deg = adj @ w
        centroid = (adj @ (V * w[:, None])) / np.maximum(deg, 1)[:, None]
    link, count, angle = np.zeros(n), np.zeros(n), np.zeros(n)
    for corner in range(3):  # the edge of each face opposite each of its corners
        p, a, b = F[:, corner], F[:, (corner + 1) % 3], F[:, (corner + 2) % 3]
        length = np.linalg.norm(V[a] - V[b], axis=1)
        both = 1.0 if w is None else w[a] * w[b]
        np.add.at(link, p, length * both)
        np.add.at(count, p, np.broadcast_to(both, length.shape).astype(np.float64))
        ea, eb = V[a] - V[p], V[b] - V[p]
        np.add.at(angle, p, np.arctan2(np.linalg.norm(np.cross(ea, eb), axis=1),
                                       np.einsum("ij,ij->i", ea, eb)))
    scale = np.where(count > 0, link / np.maximum(count, 1), np.inf)
    dist = np.linalg.norm(V - centroid, axis=1)
    return np.where(deg > 0, dist / scale, 0.0), dist, angle


def _median_edge(V: np.ndarray, F: np.ndarray) -> float:
    """Median length of the mesh's (undirected, distinct) edges; 0 without edges."""
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    e = np.unique(e[:, 0] * len(V) + e[:, 1])
    if e.size == 0:
        return 0.0
    i, j = np.divmod(e, len(V))
    return float(np.median(np.linalg.norm(V[i] - V[j], axis=1)))


def spike_ratio(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Distance of each vertex to its neighbours' centroid over its mean link-edge length.

    Returns
    -------
    ndarray of float64, shape (n,)
        0 for a vertex in no face.
    """
    V, F = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    return _one_ring(V, F, vertex_adjacency(F, len(V)))[0]


def _spike_mask(V: np.ndarray, F: np.ndarray, threshold: float, adj=None) -> np.ndarray:
    """The spikes of the module docstring's two rules, as a bool mask (rule 1 at ``threshold``)."""
    adj = vertex_adjacency(F, len(V)) if adj is None else adj
    ratio, dist, angle = _one_ring(V, F, adj)
    h = _median_edge(V, F)
    height = dist / h if h > 0 else np.where(dist > 0, np.inf, 0.0)
    cone = angle < CONE_ANGLE
    spikes = cone & (ratio > threshold) & (height > SPIKE_MIN_HEIGHT)
    faces_at = np.bincount(F.ravel(), minlength=len(V))
    interior = faces_at == np.diff(adj.indptr)  # a closed fan: as many faces as neighbours
    candidate = cone & interior & (height > CONE_HEIGHT)
    if candidate.any():
        spikes |= candidate & (_one_ring(V, F, adj, keep=~candidate)[0] > CONE_RATIO)
    return spikes


def spike_vertices(vertices: np.ndarray, faces: np.ndarray,
                   threshold: float = SPIKE_RATIO) -> np.ndarray:
    """Ids of the spikes (the module docstring's rules; ``threshold`` is rule 1's ratio).

    Returns
    -------
    ndarray of int64
        Ascending vertex ids.
    """
    V, F = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    return np.flatnonzero(_spike_mask(V, F, threshold)).astype(np.int64)


def despike(mesh: Mesh, threshold: float = SPIKE_RATIO) -> tuple[Mesh, int]:
    """``mesh`` with every spike moved to the centroid of its unflagged neighbours.

    Parameters
    ----------
    mesh : Mesh
    threshold : float
        Rule 1's ratio, :data:`SPIKE_RATIO` by default (rule 2 has its own constants).

    Returns
    -------
    (Mesh, int)
        The mesh (the very object when there is no spike; else the same faces, numbering and
        name with the moved coordinates) and the number of vertices moved.
    """
    V, F = mesh.vertices, mesh.faces
    adj, moved = vertex_adjacency(F, len(V)), np.zeros(mesh.n_vertices, dtype=bool)
    for _ in range(_PASSES):
        bad = _spike_mask(V, F, threshold, adj)
        if not bad.any():
            break
        good = (~bad).astype(np.float64)
        weight = adj @ good  # unflagged neighbours: a spike's centroid must not use spikes
        fix = bad & (weight > 0)
        if not fix.any():
            break
        V = V.copy() if not moved.any() else V
        V[fix] = ((adj @ (V * good[:, None]))[fix] / weight[fix, None])
        moved |= fix
    if not moved.any():
        return mesh, 0
    return mesh.with_vertices(V), int(moved.sum())
