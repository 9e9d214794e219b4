"""Laplace--Beltrami operator and its eigenpairs (paper Sec. 3).

The generalized problem ``L φ = λ M φ`` is solved with scipy's ``eigsh`` in shift-invert mode
around a slightly negative shift (``L`` is singular: the constants are in its kernel, and a
shift exactly at 0 would ask for a factorisation of a singular matrix). The eigenfunctions are
M-orthonormal: ``Φᵀ M Φ = I``.

Laplacians (``kind``):

* ``"cotan"`` -- cotangent weights with lumped (barycentric) mass, via potpourri3d. On a mesh
  with boundary this is the Neumann Laplacian (the natural boundary condition of the weak form).
* ``"robust"`` -- robust_laplacian's intrinsic-Delaunay cotangent Laplacian with lumped mass
  (the default: same operator on good meshes, no negative weights on poor ones).
* ``"graph"`` -- the combinatorial graph Laplacian ``D - A`` (the paper's Table 2 variant) with
  uniform mass ``area / n`` per vertex, so that its M-orthonormal eigenvectors have the same
  scale as the cotangent ones.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from threadpoolctl import threadpool_limits

from ..registry import Registry
from .mesh import Mesh, vertex_adjacency

__all__ = ["Spectrum", "laplacian", "eigenpairs", "spectrum", "Laplacian", "LAPLACIANS"]

#: A Laplacian builder: ``(vertices (n, 3) float64, faces (m, 3) int64) -> (L, M)``.
LaplacianBuilder = Callable[[np.ndarray, np.ndarray], tuple[sp.spmatrix, sp.spmatrix]]


@dataclass(frozen=True)
class Laplacian:
    """A registered Laplacian.

    Attributes
    ----------
    name : str
    build : callable
        ``build(V, F) -> (L, M)``: stiffness (positive semi-definite) and diagonal mass.
    requires : tuple of str
        Optional modules ``build`` imports; :meth:`qapcorr.registry.Registry.is_available`
        checks them.
    """

    name: str
    build: LaplacianBuilder
    requires: tuple[str, ...] = ()


def _robust(V: np.ndarray, F: np.ndarray):
    import robust_laplacian

    return robust_laplacian.mesh_laplacian(V, F)


def _cotan(V: np.ndarray, F: np.ndarray):
    import potpourri3d as pp3d

    return pp3d.cotan_laplacian(V, F), sp.diags(pp3d.vertex_areas(V, F))


def _graph(V: np.ndarray, F: np.ndarray):
    n = V.shape[0]
    A = vertex_adjacency(F, n)
    L = sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A
    e = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    area = 0.5 * float(np.linalg.norm(e, axis=1).sum())
    return L, sp.diags(np.full(n, area / n))


#: name -> :class:`Laplacian`, the default (``robust``) first.
LAPLACIANS: Registry[Laplacian] = Registry("Laplacian")
for _lap in (Laplacian("robust", _robust, requires=("robust_laplacian",)),
             Laplacian("cotan", _cotan, requires=("potpourri3d",)),
             Laplacian("graph", _graph)):
    LAPLACIANS.register(_lap.name, _lap)
del _lap


@dataclass(frozen=True, eq=False)
class Spectrum:
    """Eigenpairs of a Laplacian, the constant pair first.

    Attributes
    ----------
    evals : ndarray, shape (k,)
        Ascending eigenvalues (``evals[0] ≈ 0``).
    evecs : ndarray, shape (n, k)
        M-orthonormal eigenfunctions (``evecs[:, 0]`` constant).
    mass : ndarray, shape (n,)
        Diagonal of the lumped mass matrix.
    kind : str
        Which Laplacian.
    """

    evals: np.ndarray
    evecs: np.ndarray
    mass: np.ndarray
    kind: str = "robust"

    @property
    def k(self) -> int:
        return int(self.evals.shape[0])


def laplacian(vertices, faces, kind: str = "robust") -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Stiffness ``L`` (positive semi-definite) and diagonal mass ``M`` of a triangle mesh.

    Parameters
    ----------
    vertices : ndarray, shape (n, 3)
    faces : ndarray, shape (m, 3)
    kind : {"robust", "cotan", "graph"}
        A name in :data:`LAPLACIANS` (see the module docstring).

    Returns
    -------
    L, M : scipy.sparse.csr_matrix, shape (n, n)

    Raises
    ------
    ValueError
        Unknown ``kind``; the message suggests the closest one and lists the known ones.
    """
    entry = LAPLACIANS.get(kind)  # first, so that a misspelt kind fails before any work
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    L, M = entry.build(V, F)
    return sp.csr_matrix(L), sp.csr_matrix(M)


def eigenpairs(L, M, k: int, *, sigma: float | None = None, seed: int = 0
               ) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` smallest eigenpairs of ``L φ = λ M φ`` (shift-invert ``eigsh``).

    Parameters
    ----------
    L, M : sparse matrices, shape (n, n)
        Symmetric positive semi-definite stiffness, symmetric positive definite mass.
    k : int
        Number of eigenpairs, the constant one included.
    sigma : float, optional
        Shift; default ``-1e-3`` times the eigenvalue scale ``n / trace(M)`` -- negative so that
        ``L - σM`` is positive definite and the factorisation is well posed.
    seed : int
        Seed of the Lanczos start vector: it makes the (arbitrary) eigenfunction signs
        reproducible from run to run.

    Returns
    -------
    evals : ndarray, shape (k,)
    evecs : ndarray, shape (n, k)
        M-orthonormal.
    """
    n = L.shape[0]
    if isinstance(k, bool) or not isinstance(k, int | np.integer):
        raise TypeError(f"k must be an integer, got {type(k).__name__}")
    if not 1 <= k < n - 1:
        raise ValueError(f"k must be in 1..{n - 2} for a mesh with {n} vertices, got {k}")
    mdiag = M.diagonal()
    if sigma is None:
        # Eigenvalues of an area-A surface scale like 1/A; the first nonzero ones are O(1..10)/A.
        sigma = -1e-3 / float(mdiag.sum())
    v0 = np.random.default_rng(seed).standard_normal(n)
    # One BLAS thread: ARPACK's Lanczos steps are memory-bound products on (n, ~2k) blocks, and
    # a second thread spins against any other process on the cores (benchmarks/README.md,
    # robustness). Every process runs it so (prepare_shapes' worker too), so that a serial and
    # a parallel preparation give the same eigenpairs.
    with threadpool_limits(limits=1, user_api="blas"):
        evals, evecs = sla.eigsh(sp.csc_matrix(L), k=k, M=sp.csc_matrix(M), sigma=sigma,
                                 which="LM", v0=v0)
    order = np.argsort(evals)
    evals, evecs = evals[order], evecs[:, order]
    # eigsh returns M-orthonormal vectors up to round-off; renormalise so later sign tests and
    # descriptor distances do not inherit a drift.
    norms = np.sqrt(np.einsum("nk,n,nk->k", evecs, mdiag, evecs))
    evecs = evecs / norms
    evals = np.maximum(evals, 0.0)
    return evals, evecs


def spectrum(mesh: Mesh, k: int, *, kind: str = "robust", seed: int = 0) -> Spectrum:
    """Laplacian of ``mesh`` and its first ``k`` eigenpairs (constant first).

    Parameters
    ----------
    mesh : Mesh
    k : int
        Number of eigenpairs including the constant one (``k = K + 1`` for K descriptors).
    kind : {"robust", "cotan", "graph"}
    seed : int
        Start vector seed (fixes the arbitrary signs).
    """
    L, M = laplacian(mesh.vertices, mesh.faces, kind)
    evals, evecs = eigenpairs(L, M, k, seed=seed)
    # Make the constant eigenfunction positive (its sign carries no information).
    if evecs[:, 0].sum() < 0:
        evecs[:, 0] *= -1
    return Spectrum(evals, evecs, M.diagonal().copy(), kind)
