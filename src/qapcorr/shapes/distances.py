"""Intrinsic distances between sample points (the ``D_X``, ``D_Y`` of Eq. 10).

Geodesic distances:

* ``"heat"`` -- the heat method (Crane, Weischedel & Wardetzky 2013) through potpourri3d's
  prefactored :class:`potpourri3d.MeshHeatMethodDistanceSolver`: one factorisation, then two
  sparse solves per source. The default everywhere (sampling, matching, evaluation).
* ``"fmm"`` -- fast marching (potpourri3d's ``MeshFastMarchingDistanceSolver``).
* ``"exact"`` -- the exact polyhedral geodesic (Mitchell--Mount--Papadimitriou) of libigl's
  ``igl.exact_geodesic`` (PyPI package ``libigl``, an optional dependency).

Spectral distances from the eigenpairs (paper Fig. 10):

* ``"commute"`` -- commute-time distance ``d² = Σ_{i≥1} (φ_i(p) - φ_i(q))² / λ_i``.
* ``"diffusion"`` -- diffusion distance ``d_t² = Σ_{i≥1} e^{-2tλ_i} (φ_i(p) - φ_i(q))²``.

Both are truncated at the eigenpairs given and use no volume factor, which cancels because both
shapes are normalised the same way before the max-normalisation of ``C``.

The registry :data:`METRICS` maps a name to a :class:`Metric`: the function
``f(mesh, spectrum, samples, heat_rows=None)`` returning the symmetric ``(n_s, n_s)`` matrix
between the samples (what :func:`get_metric` returns), whether it is spectral, how it scales
and which optional modules it needs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import dijkstra

from ..registry import Registry
from .mesh import Mesh
from .spectral import Spectrum

__all__ = [
    "HeatGeodesics",
    "heat_geodesics",
    "fmm_geodesics",
    "exact_geodesics",
    "graph_geodesics",
    "geodesic_diameter",
    "commute_time_distances",
    "diffusion_distances",
    "Metric",
    "METRICS",
    "get_metric",
    "SPECTRAL_METRICS",
]


def _sources(mesh: Mesh, sources) -> np.ndarray:
    s = np.atleast_1d(np.asarray(sources))
    if not np.issubdtype(s.dtype, np.integer):
        raise TypeError(f"source vertices must be integers, got dtype {s.dtype}")
    s = s.astype(np.int64)
    if s.ndim != 1 or (s.size and (s.min() < 0 or s.max() >= mesh.n_vertices)):
        raise ValueError(f"{mesh.name}: source vertex ids must lie in 0..{mesh.n_vertices - 1}")
    return s


class HeatGeodesics:
    """Heat-method geodesic distances on one mesh, factorised once.

    Parameters
    ----------
    mesh : Mesh
    t_coef : float
        Heat time as a multiple of the squared mean edge length (potpourri3d's ``t_coef``).
    """

    def __init__(self, mesh: Mesh, t_coef: float = 1.0):
        import potpourri3d as pp3d

        self.mesh = mesh
        self._solver = pp3d.MeshHeatMethodDistanceSolver(mesh.vertices, mesh.faces,
                                                         t_coef=t_coef)

    def from_vertex(self, v: int) -> np.ndarray:
        """Distances from vertex ``v`` to every vertex, shape (n,)."""
        d = np.asarray(self._solver.compute_distance(int(v)), dtype=np.float64)
        # The heat method recovers distance up to an additive constant fixed at the source and
        # small negative round-off near it; both are removed so d(v, v) = 0 exactly.
        d = np.maximum(d - d[int(v)], 0.0)
        return d

    def from_vertices(self, sources) -> np.ndarray:
        """Distances from each source to every vertex, shape (len(sources), n)."""
        s = _sources(self.mesh, sources)
        out = np.empty((s.size, self.mesh.n_vertices))
        for r, v in enumerate(s):
            out[r] = self.from_vertex(v)
        return out


def heat_geodesics(mesh: Mesh, sources, targets=None) -> np.ndarray:
    """Heat-method distances from ``sources`` (rows) to ``targets`` (columns; default all)."""
    d = HeatGeodesics(mesh).from_vertices(sources)
    return d if targets is None else d[:, _sources(mesh, targets)]


def fmm_geodesics(mesh: Mesh, sources, targets=None) -> np.ndarray:
    """Fast-marching distances from ``sources`` to ``targets`` (default all vertices)."""
    import potpourri3d as pp3d

    s = _sources(mesh, sources)
    if mesh.report.non_manifold_edges:
        # potpourri3d's fast marching refuses them ("handling of nonmanifold mesh not yet
        # implemented", a RuntimeError the CLI would take for a failed solve)
        raise ValueError(f"{mesh.name}: the fmm metric needs a manifold mesh, this one has "
                         f"{mesh.report.non_manifold_edges} non-manifold edges; use "
                         "metric='heat'")
    solver = pp3d.MeshFastMarchingDistanceSolver(mesh.vertices, mesh.faces)
    d = np.stack([np.asarray(solver.compute_distance([[(int(v), [])]])).ravel() for v in s])
    return d if targets is None else d[:, _sources(mesh, targets)]


def exact_geodesics(mesh: Mesh, sources, targets=None) -> np.ndarray:
    """Exact polyhedral geodesic distances (libigl's MMP), shape (len(sources), len(targets))."""
    try:
        import igl
    except ImportError as exc:  # optional dependency
        raise ImportError("metric 'exact' needs libigl: pip install libigl") from exc
    s = _sources(mesh, sources)
    t = np.arange(mesh.n_vertices) if targets is None else _sources(mesh, targets)
    V = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    F = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    return np.stack([igl.exact_geodesic(V, F, VS=np.array([v]), VT=t) for v in s])


def graph_geodesics(mesh: Mesh, sources, *, return_nearest: bool = False):
    """Shortest paths along mesh edges (Dijkstra).

    With ``return_nearest=True`` the sources are treated as one set and the result is
    ``(distance to the nearest source, index into sources of that nearest source)`` for every
    vertex -- the nearest-listed-vertex rule of the evaluation.
    """
    s = _sources(mesh, sources)
    g = mesh.edge_graph()
    if not return_nearest:
        return dijkstra(g, directed=False, indices=s)
    dist, _, src = dijkstra(g, directed=False, indices=s, min_only=True,
                            return_predecessors=True)
    pos = np.full(mesh.n_vertices, -1, dtype=np.int64)
    pos[s[::-1]] = np.arange(s.size)[::-1]  # first occurrence wins for repeated sources
    nearest = np.where(src >= 0, pos[np.maximum(src, 0)], -1)  # -9999 marks unreachable
    return dist, nearest


def geodesic_diameter(mesh: Mesh, solver: HeatGeodesics | None = None, *, seed: int = 0
                      ) -> float:
    """Maximal geodesic distance, estimated by a double sweep of heat-method distances.

    From a random vertex go to the farthest vertex ``a``, then the farthest ``b`` from ``a``;
    ``d(a, b)`` is a lower bound on the diameter that is tight on the elongated shapes used here.
    """
    solver = solver or HeatGeodesics(mesh)
    v = int(np.random.default_rng(seed).integers(mesh.n_vertices))
    a = int(np.argmax(solver.from_vertex(v)))
    return float(solver.from_vertex(a).max())


# ----------------------------------------------------------------------------- spectral
def _spectral_coords(evals, evecs, weights) -> np.ndarray:
    evecs = np.asarray(evecs, dtype=np.float64)
    return evecs[:, 1:] * weights[None, :]


def _pairwise_euclidean(Z: np.ndarray) -> np.ndarray:
    sq = np.einsum("nd,nd->n", Z, Z)
    d2 = sq[:, None] + sq[None, :] - 2.0 * Z @ Z.T
    d = np.sqrt(np.maximum(d2, 0.0))
    np.fill_diagonal(d, 0.0)
    return 0.5 * (d + d.T)


def commute_time_distances(evals, evecs) -> np.ndarray:
    """Commute-time distances between the rows of ``evecs`` (constant column first).

    Parameters
    ----------
    evals : ndarray, shape (k,)
    evecs : ndarray, shape (n_s, k)
        Eigenfunctions restricted to the points (rows).
    """
    lam = np.asarray(evals, dtype=np.float64)[1:]
    if np.any(lam <= 0):
        raise ValueError("commute-time distance needs positive non-constant eigenvalues")
    return _pairwise_euclidean(_spectral_coords(evals, evecs, 1.0 / np.sqrt(lam)))


def diffusion_distances(evals, evecs, t: float = 0.1) -> np.ndarray:
    """Diffusion distances at time ``t`` (in units of the unit-area shape) between the rows."""
    if not t > 0:
        raise ValueError(f"diffusion time must be > 0, got {t}")
    lam = np.asarray(evals, dtype=np.float64)[1:]
    return _pairwise_euclidean(_spectral_coords(evals, evecs, np.exp(-t * lam)))


# ----------------------------------------------------------------------------- registry
def _heat_metric(mesh, spectrum, samples, heat_rows=None):
    rows = heat_rows if heat_rows is not None else heat_geodesics(mesh, samples)
    d = np.asarray(rows)[:, samples]
    return 0.5 * (d + d.T)  # the heat method is only nearly symmetric


def _fmm_metric(mesh, spectrum, samples, heat_rows=None):
    d = fmm_geodesics(mesh, samples, samples)
    return 0.5 * (d + d.T)


def _exact_metric(mesh, spectrum, samples, heat_rows=None):
    d = exact_geodesics(mesh, samples, samples)
    return 0.5 * (d + d.T)


def _commute_metric(mesh, spectrum: Spectrum, samples, heat_rows=None):
    return commute_time_distances(spectrum.evals, spectrum.evecs[samples])


def _diffusion_metric(mesh, spectrum: Spectrum, samples, heat_rows=None):
    return diffusion_distances(spectrum.evals, spectrum.evecs[samples])


@dataclass(frozen=True)
class Metric:
    """A registered distance between sample points.

    Attributes
    ----------
    name : str
    func : callable
        ``func(mesh, spectrum, samples, heat_rows=None) -> D``, ``D`` symmetric
        ``(n_s, n_s)`` with a zero diagonal. ``heat_rows`` (heat-method distances from the
        samples to every vertex, when the caller has them) is only read by ``heat``.
    spectral : bool
        True when ``D`` is computed from ``spectrum`` (the eigenpairs) rather than the surface:
        the pipeline then computes more eigenpairs than the descriptor needs.
    requires : tuple of str
        Optional modules ``func`` imports; :meth:`qapcorr.registry.Registry.is_available`
        checks them.
    scale_degree : float or None
        ``D`` of the mesh scaled by ``s`` (spectrum recomputed) is ``s ** scale_degree`` times
        ``D``: 1 for geodesic distances, 0 for the commute-time distance (eigenvalues scale as
        ``s**-2``, M-orthonormal eigenfunctions as ``s**-1``); None when there is no such law
        (the diffusion distance's time is not rescaled).
    """

    name: str
    func: Callable[..., np.ndarray]
    spectral: bool = False
    requires: tuple[str, ...] = ()
    scale_degree: float | None = 1.0

    def __call__(self, mesh, spectrum, samples, heat_rows=None) -> np.ndarray:
        return self.func(mesh, spectrum, samples, heat_rows)


#: name -> :class:`Metric`; add one with ``METRICS.register(name, Metric(...))``.
METRICS: Registry[Metric] = Registry("metric")
for _m in (Metric("heat", _heat_metric, requires=("potpourri3d",)),
           Metric("fmm", _fmm_metric, requires=("potpourri3d",)),
           Metric("exact", _exact_metric, requires=("igl",)),  # PyPI package libigl
           Metric("commute", _commute_metric, spectral=True, scale_degree=0.0),
           Metric("diffusion", _diffusion_metric, spectral=True, scale_degree=None)):
    METRICS.register(_m.name, _m)
del _m

#: Metrics computed from the eigenpairs (they want more than the descriptor's eigenpairs): the
#: names whose entry has ``spectral=True``, metrics registered later included.
SPECTRAL_METRICS = METRICS.where(lambda m: m.spectral)


def symmetrized(D) -> np.ndarray:
    """``(D + Dᵀ) / 2`` in float64: heat-method distances are only nearly symmetric."""
    D = np.asarray(D, dtype=np.float64)
    return 0.5 * (D + D.T)


def get_metric(name: str) -> Callable[..., np.ndarray]:
    """The distance function of the registered metric ``name``.

    ``METRICS.get(name)`` is the whole :class:`Metric` entry, with its capabilities.

    Raises
    ------
    TypeError
        ``name`` is not a string.
    ValueError
        Unknown name; the message suggests the closest one and lists the known metrics.
    """
    return METRICS.get(name).func
