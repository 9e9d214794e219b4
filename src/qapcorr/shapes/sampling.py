"""Farthest-point sampling in geodesic distance (paper Sec. 4.3).

The sampler is incremental: each new sample is the vertex farthest from all samples chosen so
far, and the distances from it (one heat-method solve) update the running minimum. The distance
rows it computes are returned, so the pipeline reuses them for ``D_X`` and for the sign
estimation instead of solving again. Because the order is greedy, the first ``n`` samples of an
``N``-sample run are exactly the ``n``-sample run: the matching points are a prefix of the
coarse points.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .distances import HeatGeodesics
from .mesh import Mesh

__all__ = ["FPSResult", "farthest_point_sampling", "fps", "covering_radius"]


@dataclass(frozen=True, eq=False)
class FPSResult:
    """Samples in the order chosen, with their distance rows.

    Attributes
    ----------
    indices : ndarray of int64, shape (n,)
        Vertex ids, in the order chosen (``indices[0]`` is the random start).
    distances : ndarray, shape (n, n_vertices)
        ``distances[r]`` = geodesic distances from ``indices[r]`` to every vertex.
    radii : ndarray, shape (n,)
        ``radii[r]`` = covering radius of the first ``r`` samples (distance of sample ``r`` to
        the nearest earlier one; ``inf`` for the start).
    """

    indices: np.ndarray
    distances: np.ndarray
    radii: np.ndarray

    def covering_radius(self, n: int | None = None) -> float:
        """Largest distance from any vertex to the nearest of the first ``n`` samples."""
        n = len(self.indices) if n is None else n
        return float(self.distances[:n].min(axis=0).max())

    def prefix(self, n: int) -> FPSResult:
        """The first ``n`` samples (what an ``n``-sample run from the same start returns)."""
        if not 1 <= n <= len(self.indices):
            raise ValueError(f"prefix length must be in 1..{len(self.indices)}, got {n}")
        return FPSResult(self.indices[:n], self.distances[:n], self.radii[:n])


def farthest_point_sampling(distance_from: Callable[[int], np.ndarray], n_vertices: int,
                            n: int, *, seed: int | None = 0, start: int | None = None,
                            dtype=np.float64) -> FPSResult:
    """Greedy farthest-point sampling for any distance oracle.

    Parameters
    ----------
    distance_from : callable
        ``distance_from(v)`` returns the distances from vertex ``v`` to all vertices, shape
        ``(n_vertices,)``.
    n_vertices : int
    n : int
        Number of samples, ``1 <= n <= n_vertices``.
    seed : int, optional
        Seeds ``np.random.default_rng`` for the start vertex.
    start : int, optional
        Start vertex (overrides ``seed``).
    dtype : numpy dtype
        Storage type of the returned distance rows (float32 halves the memory of large runs).

    Returns
    -------
    FPSResult
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer):
        raise TypeError(f"number of samples must be an integer, got {type(n).__name__}")
    if not 1 <= n <= n_vertices:
        raise ValueError(f"number of samples must be in 1..{n_vertices}, got {n}")
    if start is None:
        start = int(np.random.default_rng(seed).integers(n_vertices))
    elif not 0 <= int(start) < n_vertices:
        raise ValueError(f"start vertex must be in 0..{n_vertices - 1}, got {start}")
    idx = np.empty(n, dtype=np.int64)
    rows = np.empty((n, n_vertices), dtype=dtype)
    radii = np.empty(n)
    mind = np.full(n_vertices, np.inf)
    v, radius = int(start), np.inf
    for r in range(n):
        idx[r], radii[r] = v, radius
        d = np.asarray(distance_from(v), dtype=np.float64)
        rows[r] = d
        np.minimum(mind, d, out=mind)
        mind[idx[: r + 1]] = -1.0  # never pick a sample twice (heat distances are not 0 there)
        v = int(np.argmax(mind))
        radius = float(mind[v])
    return FPSResult(idx, rows, radii)


def fps(mesh: Mesh, n: int, *, seed: int | None = 0, start: int | None = None,
        solver: HeatGeodesics | None = None, dtype=np.float64) -> FPSResult:
    """Farthest-point sampling of ``mesh`` in heat-method geodesic distance."""
    solver = solver or HeatGeodesics(mesh)
    return farthest_point_sampling(solver.from_vertex, mesh.n_vertices, n, seed=seed,
                                   start=start, dtype=dtype)


def covering_radius(distances: np.ndarray) -> float:
    """Covering radius of samples given their distance rows ``(n_samples, n_vertices)``."""
    return float(np.asarray(distances).min(axis=0).max())
