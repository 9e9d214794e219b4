"""Spikes: isolated vertices far off the surface (a scanner's outliers, SHREC'10 shot noise).

A spike is one vertex pulled far from the surface its neighbours describe. It costs little area
in the file but a lot in the pipeline: a tall spike is a cone of many one-ring areas, so a few
of them inflate the area (the scale normalisation shrinks the rest), mix the Laplace--Beltrami
eigenfunctions, and -- being far from everything -- are what farthest-point sampling picks
first (the measurements: benchmarks/README.md, robustness).

:func:`spike_ratio` measures, per vertex, its distance to the centroid of its neighbours in units
of the mean length of its *link* (the edges of its one-ring opposite it, which a displaced
vertex does not lengthen). On a clean mesh the ratio stays below 1 in flat regions and a few
units at sharp tips; :data:`SPIKE_RATIO` = 5 flags only what is clearly not a sampled surface
(its margins on TOSCA and on noisy meshes: benchmarks/README.md, robustness). :func:`despike`
moves each flagged vertex to the centroid of its unflagged neighbours: the vertex numbering,
the faces and every other vertex stay as they are.
"""

from __future__ import annotations

import numpy as np

from .mesh import Mesh, vertex_adjacency

__all__ = ["SPIKE_RATIO", "spike_ratio", "spike_vertices", "despike"]

#: A vertex is a spike when its distance to its neighbours' centroid exceeds this many mean
#: link-edge lengths (see the module docstring for the margins on clean and noisy meshes).
SPIKE_RATIO = 5.0

# Passes of despike: a spike next to a spike is moved once its neighbour has been.
_PASSES = 3


def spike_ratio(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Distance of each vertex to its neighbours' centroid over its mean link-edge length.

    Returns
    -------
    ndarray of float64, shape (n,)
        0 for a vertex in no face.
    """
    V, F = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    n = len(V)
    adj = vertex_adjacency(F, n)
    deg = np.asarray(adj.sum(axis=1)).ravel()
    centroid = (adj @ V) / np.maximum(deg, 1)[:, None]
    link, count = np.zeros(n), np.zeros(n)
    for corner in range(3):  # the edge of each face opposite each of its corners
        a, b = F[:, (corner + 1) % 3], F[:, (corner + 2) % 3]
        np.add.at(link, F[:, corner], np.linalg.norm(V[a] - V[b], axis=1))
        np.add.at(count, F[:, corner], 1.0)
    scale = np.where(count > 0, link / np.maximum(count, 1), np.inf)
    return np.where(deg > 0, np.linalg.norm(V - centroid, axis=1) / scale, 0.0)


def spike_vertices(vertices: np.ndarray, faces: np.ndarray,
                   threshold: float = SPIKE_RATIO) -> np.ndarray:
    """Ids of the vertices whose :func:`spike_ratio` exceeds ``threshold``."""
    return np.flatnonzero(spike_ratio(vertices, faces) > threshold).astype(np.int64)


def despike(mesh: Mesh, threshold: float = SPIKE_RATIO) -> tuple[Mesh, int]:
    """``mesh`` with every spike moved to the centroid of its unflagged neighbours.

    Parameters
    ----------
    mesh : Mesh
    threshold : float
        :data:`SPIKE_RATIO` by default.

    Returns
    -------
    (Mesh, int)
        The mesh (the very object when there is no spike; else the same faces, numbering and
        name with the moved coordinates) and the number of vertices moved.
    """
    V, F = mesh.vertices, mesh.faces
    adj, moved = None, np.zeros(mesh.n_vertices, dtype=bool)
    for _ in range(_PASSES):
        bad = spike_ratio(V, F) > threshold
        if not bad.any():
            break
        adj = vertex_adjacency(F, len(V)) if adj is None else adj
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
