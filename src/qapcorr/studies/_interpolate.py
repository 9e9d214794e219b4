"""As-rigid-as-possible interpolation between two poses of one triangulation.

The shape at ``t`` has, per face, the deformation gradient ``A_t = R^t ((1 - t) I + t S)``
(``A = R S`` the polar decomposition of the face's gradient from one pose to the other), and
its vertices fit those gradients in the least-squares sense (Alexa, Cohen-Or & Levin 2000,
"As-rigid-as-possible shape interpolation"; Xu et al. 2005, "Poisson shape interpolation").

Own code, numpy/scipy only: none of the package's dependencies (numpy, scipy, trimesh,
potpourri3d, robust-laplacian, scikit-learn) offers shape interpolation; libigl (an optional
extra) has ARAP *deformation* under handle constraints, which is a different problem.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree
from scipy.sparse.linalg import splu
from scipy.spatial.transform import Rotation

__all__: list[str] = []

# (a, b) vertex slots of a face's three edges
_EDGES = ((0, 1), (1, 2), (2, 0))


def _frames(V: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per face the columns ``[e1, e2, n]``, ``n = e1 × e2 / sqrt|e1 × e2|`` (a length)."""
    e1 = V[faces[:, 1]] - V[faces[:, 0]]
    e2 = V[faces[:, 2]] - V[faces[:, 0]]
    c = np.cross(e1, e2)
    n = c / np.sqrt(np.maximum(np.linalg.norm(c, axis=1), 1e-300))[:, None]
    return np.stack([e1, e2, n], axis=2)


def _kabsch(X: np.ndarray, P: np.ndarray) -> np.ndarray:
    """The proper rotation ``R`` minimising ``Σ ‖(P_i - p̄) - R (X_i - x̄)‖²``."""
    H = (X - X.mean(axis=0)).T @ (P - P.mean(axis=0))
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    return Vt.T @ np.diag([1.0, 1.0, d]) @ U.T


def _polar(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched polar decomposition ``A = R S``, ``R`` proper (as ``scipy.linalg.polar``, with
    the smallest singular direction flipped where ``det A < 0``), ``S`` symmetric."""
    U, s, Vt = np.linalg.svd(A)
    flip = np.linalg.det(U @ Vt) < 0
    U[flip, :, 2] *= -1
    s[flip, 2] *= -1
    return U @ Vt, np.einsum("fji,fj,fjk->fik", Vt, s, Vt)


def _face_pairs(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of faces sharing an edge (the faces of a non-manifold edge chained in a run)."""
    e = np.sort(faces[:, list(_EDGES)], axis=2).reshape(-1, 2)
    key = e[:, 0] * (int(faces.max()) + 1) + e[:, 1]
    order = np.argsort(key, kind="stable")
    same = key[order[1:]] == key[order[:-1]]
    f = order // 3
    return f[:-1][same], f[1:][same]


def _consistent_logs(R: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Rotation vectors of ``R`` with branches consistent across neighbouring faces.

    ``as_rotvec`` returns angles in ``[0, π]``: a rotation field that passes through π (a limb
    turned by more than half a turn relative to the rest) jumps there to the other branch
    (angle ``θ - 2π``), and the interpolated faces would tear apart. As in quality-guided phase
    unwrapping, the faces are visited along a minimum spanning tree of the face graph weighted
    by the angle between neighbouring rotations (so that the few faces whose rotation is noise
    -- slivers -- hang off it rather than carry the choice to others), from the smallest
    rotation of each component; every face takes the representative ``ω + 2πj ω/|ω|`` (``j``
    in -1, 0, 1) closest to its parent's. A field below π/2 everywhere keeps its principal
    values (the other candidates are farther than π).
    """
    w = Rotation.from_matrix(R).as_rotvec()
    ang = np.linalg.norm(w, axis=1)
    if ang.max() < 0.5 * np.pi:
        return w
    m = len(faces)
    a, b = _face_pairs(faces)
    step = Rotation.from_matrix(np.einsum("fji,fjk->fik", R[a], R[b])).magnitude()
    tree = minimum_spanning_tree(sp.coo_matrix((step + 1e-12, (a, b)), shape=(m, m)))
    _, comp = connected_components(tree, directed=False)
    by_comp = np.lexsort((ang, comp))
    roots = by_comp[np.r_[True, np.diff(comp[by_comp]) != 0]]  # the least rotated per component
    link = sp.coo_matrix((np.ones(len(roots)), (roots, np.zeros_like(roots))), shape=(m, 1))
    tree = sp.bmat([[tree, link], [link.T, None]], format="csr")  # face m: the identity
    order, pred = breadth_first_order(tree, m, directed=False, return_predecessors=True)
    depth, parent = [0] * (m + 1), pred.tolist()
    for f in order[1:].tolist():
        depth[f] = depth[parent[f]] + 1
    level = np.asarray(depth)[order]  # non-decreasing: one vectorised step per tree level
    axis = w / np.where(ang > 0, ang, 1.0)[:, None]
    shift = 2 * np.pi * np.array([-1.0, 0.0, 1.0])[:, None, None]
    out = np.zeros((m + 1, 3))
    for f in np.split(order[1:], np.flatnonzero(np.diff(level[1:])) + 1):
        c = w[f] + shift * axis[f]  # (3, k, 3): the candidates of the faces at this level
        j = np.argmin(((c - out[pred[f]]) ** 2).sum(axis=2), axis=0)
        out[f] = c[j, np.arange(len(f))]
    return out[:m]


def _arap_interpolate(X: np.ndarray, P: np.ndarray, faces: np.ndarray, t: float) -> np.ndarray:
    """The as-rigid-as-possible shape between ``X`` (``t = 0``) and ``P`` (``t = 1``).

    Parameters
    ----------
    X, P : ndarray, shape (n, 3)
        Two poses of one triangulation (``X`` without degenerate faces; ``faces`` connected).
    faces : ndarray of int, shape (m, 3)
    t : float
        The interpolation parameter: 0 gives ``X`` and 1 gives ``P``, up to round-off (the
        edges of ``P`` fit its face gradients exactly).

    Returns
    -------
    ndarray, shape (n, 3)
        Vertices minimising ``Σ_f area_f(X) Σ_{edges (i,j) of f} ‖(x_j - x_i) -
        A_t,f (X_j - X_i)‖²``, translated so that their mean is ``(1 - t) X̄ + t P̄``.

    Notes
    -----
    ``A_f = [P-frame][X-frame]⁻¹`` with the frames ``[e1, e2, n]`` (``det A_f > 0``). A global
    best-fit rotation ``R_g`` (Kabsch) is taken out first and interpolated on its own (one
    rotation for the whole shape): the per-face rotations are then residuals about the
    identity, so a pose turned as a whole by nearly π does not put every face's rotation at
    the branch cut of the logarithm. ``A_t = R_g^t R_f^t ((1 - t) I + t S_f)``
    with ``R_g⁻¹ A_f = R_f S_f`` (polar) and ``R^t = exp(t log R)``; the residuals' logs are
    made consistent across faces (:func:`_consistent_logs`). The normal equations are the
    area-weighted graph Laplacian of the edges, one vertex pinned (then translated), factorised
    once for the three coordinates.
    """
    X, P = np.asarray(X, dtype=np.float64), np.asarray(P, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    n, m = len(X), len(faces)
    Rg = _kabsch(X, P)
    A = _frames(P, faces) @ np.linalg.inv(_frames(X, faces))
    Rf, S = _polar(Rg.T @ A)
    log_f = _consistent_logs(Rf, faces)
    rot = Rotation.from_rotvec(t * Rotation.from_matrix(Rg).as_rotvec()).as_matrix() \
        @ Rotation.from_rotvec(t * log_f).as_matrix()
    At = rot @ ((1 - t) * np.eye(3) + t * S)
    area = 0.5 * np.linalg.norm(np.cross(X[faces[:, 1]] - X[faces[:, 0]],
                                         X[faces[:, 2]] - X[faces[:, 0]]), axis=1)
    i = np.concatenate([faces[:, a] for a, _ in _EDGES])
    j = np.concatenate([faces[:, b] for _, b in _EDGES])
    rows = np.arange(3 * m)
    D = sp.csr_matrix((np.r_[-np.ones(3 * m), np.ones(3 * m)], (np.r_[rows, rows], np.r_[i, j])),
                      shape=(3 * m, n))
    w = np.tile(area, 3)
    target = np.einsum("eab,eb->ea", np.tile(At, (3, 1, 1)), X[j] - X[i])
    L = (D.T @ sp.diags(w) @ D).tocsc()
    b = D.T @ (w[:, None] * target)
    x = np.zeros((n, 3))
    x[1:] = splu(L[1:, 1:].tocsc()).solve(b[1:])  # vertex 0 pinned at the origin
    return x - x.mean(axis=0) + (1 - t) * X.mean(axis=0) + t * P.mean(axis=0)
