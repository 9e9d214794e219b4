"""pyfmaps (imported as ``pyFM``) behind one module: the functional-map steps of the dense stage.

Why a wrapper: pyFM names its shapes ``mesh1``/``mesh2`` and its point maps ``p2p_21`` (from
mesh 2 to mesh 1), which is easy to get backwards. Here X is always pyFM's mesh 2 and Y its
mesh 1, so every point map is X -> Y, and a functional map ``C`` (``k_x x k_y``) carries
coefficients of a function on Y to those of its pull-back on X (``Φ_X C ≈ Φ_Y[T]``). Every call
runs under one BLAS/OpenMP thread: the steps are many small products and nearest-neighbour
searches, where a second thread gains nothing on two cores and spins against any other process
(benchmarks/README.md, dense.py).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from threadpoolctl import ThreadpoolController

from ..shapes.mesh import Mesh
from ..shapes.spectral import Spectrum

__all__ = ["p2p_to_fm", "fm_to_p2p", "nearest", "zoomout", "OrientedFit", "one_thread"]

#: Weights of the orientation-aware fit (pyFM's ``FunctionalMapping.fit``; only their ratios
#: matter): descriptor preservation, Laplacian commutativity, descriptor commutativity and the
#: orientation term of Ren et al. (2018), as pyfmaps documents them.
FIT_WEIGHTS = dict(w_descr=1.0, w_lap=1e-2, w_dcomm=1e-1, w_orient=1.0)


_CONTROLLER: ThreadpoolController | None = None


def one_thread():
    """A context limiting BLAS and OpenMP to one thread, on a controller built once:
    ``threadpool_limits`` rescans the loaded libraries on every call (milliseconds each, and
    the shells make dozens of calls per map). Built after pyFM (and scikit-learn's OpenMP
    runtime) is imported, so that every library these steps use is under it."""
    global _CONTROLLER
    if _CONTROLLER is None:
        import pyFM.spectral  # noqa: F401  (loads the libraries the controller must see)

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=1)


def p2p_to_fm(p2p: np.ndarray, ey: np.ndarray, ex: np.ndarray, mass_x=None) -> np.ndarray:
    """The functional map of the point map ``p2p`` (X -> Y) in the bases ``ex``, ``ey``.

    ``mass_x`` (X's lumped mass) gives the exact pull-back when ``ex`` has every vertex of X;
    without it a least-squares fit on the rows given (a subsample).
    """
    from pyFM.spectral import p2p_to_FM

    with one_thread():
        return p2p_to_FM(np.asarray(p2p, dtype=np.int64), ey, ex, A2=mass_x)


def nearest(queries: np.ndarray, points: np.ndarray) -> np.ndarray:
    """For each row of ``queries`` the index of the nearest row of ``points`` (pyFM's search:
    brute force or a tree, whichever it finds faster for the sizes)."""
    from pyFM.spectral import knn_query

    with one_thread():
        return np.asarray(knn_query(points, queries, n_jobs=1), dtype=np.int64)


def fm_to_p2p(fm: np.ndarray, ey: np.ndarray, ex: np.ndarray) -> np.ndarray:
    """The point map X -> Y of a functional map: nearest rows of ``ey @ fm.T`` for ``ex``."""
    from pyFM.spectral import FM_to_p2p

    with one_thread():
        return np.asarray(FM_to_p2p(fm, ey, ex, n_jobs=1), dtype=np.int64)


def zoomout(fm: np.ndarray, ey: np.ndarray, ex: np.ndarray, k: int,
            subsample: tuple[np.ndarray, np.ndarray] | None = None, mass_x=None
            ) -> tuple[np.ndarray, np.ndarray]:
    """ZoomOut (Melzi et al. 2019) from ``fm`` up to ``k`` eigenfunctions, one per step.

    Parameters
    ----------
    fm : ndarray, shape (k0, k0)
    ey, ex : ndarray
        At least ``k`` eigenfunctions of Y and of X (every vertex).
    k : int
    subsample : (ndarray, ndarray), optional
        Vertices of X and of Y the iterations run on; None: every vertex (then ``mass_x``).

    Returns
    -------
    fm : ndarray, shape (k, k)
        The refined functional map.
    p2p : ndarray of int64
        Its point map on the iteration points: for each vertex of ``subsample[0]`` the index
        into ``subsample[1]`` (or X -> Y vertices without a subsample).
    """
    from pyFM.refine.zoomout import zoomout_refine

    k0 = fm.shape[0]
    with one_thread():
        if subsample is None:
            fm = zoomout_refine(fm, ey[:, :k], ex[:, :k], nit=k - k0, step=1, A2=mass_x,
                                n_jobs=1)
            return fm, fm_to_p2p(fm, ey[:, :k], ex[:, :k])
        sx, sy = subsample
        # pyFM's return_p2p converts on every vertex: the points' map is all that is needed
        fm = zoomout_refine(fm, ey[:, :k], ex[:, :k], nit=k - k0, step=1, subsample=(sy, sx),
                            n_jobs=1)
    return fm, fm_to_p2p(fm, ey[sy, :k], ex[sx, :k])


class OrientedFit:
    """Functional maps between X and Y that preserve -- or reverse -- the surface orientation.

    pyFM's ``FunctionalMapping.fit`` with its orientation term (Ren et al., "Continuous and
    orientation-preserving correspondences via functional maps", SIGGRAPH Asia 2018): the map
    must commute with the operators ``g -> <n, ∇f × ∇g>`` of the descriptors ``f``. With
    descriptors that a sparse map makes comparable (distances to its matched points) this tells
    a map from its front-to-back or left-to-right reflection, which the descriptors alone, and
    ZoomOut's isometric fixed points, cannot. The two shapes' pyFM meshes are built once and
    carry this package's spectra (no second eigensolve).

    X's descriptors are fixed (the distances from its matching samples, whatever the seed), so
    their orientation operators are computed once per basis size; Y's once per seed, for both
    orientations (the reversing operators are the preserving ones negated). pyFM would
    recompute both on every fit, which is most of a fit's time on a large mesh. The operators
    are pyFM's own (its meshes' ``gradient`` and ``orientation_op``); they reach its fit
    through ``FunctionalMapping._compute_orientation_op``, which is why pyfmaps is pinned below
    its next minor version.

    Parameters
    ----------
    mesh_x, mesh_y : Mesh
        The (scaled) meshes.
    spec_x, spec_y : Spectrum
        Their eigenpairs, at least ``k`` of them.
    descr_x : ndarray, shape (n_vertices_x, p)
        X's descriptors, one column per function.
    """

    def __init__(self, mesh_x: Mesh, spec_x: Spectrum, mesh_y: Mesh, spec_y: Spectrum,
                 descr_x: np.ndarray):
        self._x = _trimesh(mesh_x, spec_x)
        self._y = _trimesh(mesh_y, spec_y)
        self._descr_x = _normalized(self._x, descr_x)
        self._ops_x: dict[int, np.ndarray] = {}
        self._ops_y: dict[tuple, np.ndarray] = {}

    def fit(self, descr_y: np.ndarray, k: int, *, reversing: bool, key=None) -> np.ndarray:
        """The ``k x k`` functional map fitted to X's and these descriptors of Y.

        ``reversing=True`` uses the orientation-reversing operators (a mirror-type map);
        ``key`` (hashable) names ``descr_y`` so that its operators are computed once.
        """
        descr_y = _normalized(self._y, descr_y)
        if descr_y.shape[1] != self._descr_x.shape[1]:
            raise ValueError(f"descriptors of X and Y differ in number: "
                             f"{self._descr_x.shape[1]} vs {descr_y.shape[1]}")
        if k not in self._ops_x:
            self._ops_x[k] = _orientation_ops(self._x, self._descr_x, k)
        ky = (key, k)
        ops_y = self._ops_y.get(ky) if key is not None else None
        if ops_y is None:
            ops_y = _orientation_ops(self._y, descr_y, k)
            if key is not None:
                self._ops_y[ky] = ops_y
        model = _fitter()(self._y, self._x)  # copies the meshes: a few ms
        model.add_descriptors(descr_y, self._descr_x, normalize=False)
        # pyFM's mesh 2 (X) carries the sign of the reversing operators
        model.orientation_ops = (ops_y, -self._ops_x[k] if reversing else self._ops_x[k])
        with one_thread():
            model.fit(K=(k, k), orient_reversing=reversing, **FIT_WEIGHTS)
        return np.asarray(model.FM_12)


def _normalized(tm, descr) -> np.ndarray:
    """Each column over its L² norm (the mesh's mass): what pyFM's ``add_descriptors`` does
    before it computes any operator, done here so that the operators see the same columns."""
    descr = np.asarray(descr, dtype=np.float64)
    return descr / np.sqrt(tm.l2_sqnorm(descr))[None, :]


def _orientation_ops(tm, descr: np.ndarray, k: int) -> np.ndarray:
    """pyFM's orientation operators of each descriptor in ``k`` eigenfunctions, (p, k, k)."""
    ev = tm.eigenvectors[:, :k]
    pinv = np.asarray((tm.mass @ ev).T)  # Φᵀ M (M diagonal)
    with one_thread():
        return np.stack([pinv @ (tm.orientation_op(tm.gradient(descr[:, i])) @ ev)
                         for i in range(descr.shape[1])])


def _fitter():
    """pyFM's ``FunctionalMapping`` taking precomputed orientation operators."""
    from pyFM.functional import FunctionalMapping

    class _Fitter(FunctionalMapping):
        orientation_ops: tuple[np.ndarray, np.ndarray] | None = None

        def _compute_orientation_op(self, reversing=False, normalize=False):
            return self.orientation_ops

    return _Fitter


def _trimesh(mesh: Mesh, spec: Spectrum):
    from pyFM.mesh import TriMesh

    tm = TriMesh(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces))
    tm.mass = sp.diags(np.asarray(spec.mass, dtype=np.float64))
    tm.eigenvalues = np.asarray(spec.evals, dtype=np.float64)
    tm.eigenvectors = np.asarray(spec.evecs, dtype=np.float64)
    return tm
