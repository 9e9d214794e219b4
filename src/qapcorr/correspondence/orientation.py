"""Orientation: which of two sign sequences is the direct map and which the mirrored one.

Intrinsically the direct and the mirrored correspondence are equally good. To say which is which
:func:`orientation_tensor` uses the surface orientation (the face winding):
``T[a, b, c] = ∫ φ_c ⟨n, ∇φ_a × ∇φ_b⟩ dA`` is preserved by an orientation-preserving isometry and
changes sign under an orientation-reversing one, so :func:`orientation_score` is ≈ +1 for the
direct sign sequence and ≈ -1 for the mirrored one (for meshes of consistent winding).
"""

from __future__ import annotations

import numpy as np

from ..shapes.mesh import Mesh

__all__ = ["face_gradients", "orientation_tensor", "orientation_score", "vertex_normals",
           "normals_of", "map_orientation", "face_orientation", "gradient_cross_field",
           "pointwise_orientation"]


def face_gradients(mesh: Mesh, f) -> np.ndarray:
    """Gradient of piecewise-linear vertex functions on each face.

    Parameters
    ----------
    mesh : Mesh
    f : ndarray, shape (n,) or (n, k)

    Returns
    -------
    ndarray, shape (m, 3) or (m, 3, k)
    """
    f = np.asarray(f, dtype=np.float64)
    squeeze = f.ndim == 1
    f = f[:, None] if squeeze else f
    V, F = mesh.vertices, mesh.faces
    v0, v1, v2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(v1 - v0, v2 - v0)
    dbl = np.linalg.norm(n, axis=1)
    n = n / dbl[:, None]
    # ∇f = Σ_i f_i (n × e_i) / (2A), e_i the edge opposite vertex i, counter-clockwise.
    g = np.zeros((F.shape[0], 3, f.shape[1]))
    for vi, e in ((0, v2 - v1), (1, v0 - v2), (2, v1 - v0)):
        g += np.cross(n, e)[:, :, None] * f[F[:, vi]][:, None, :]
    g /= dbl[:, None, None]
    return g[:, :, 0] if squeeze else g


def orientation_tensor(mesh: Mesh, phi) -> np.ndarray:
    """``T[a, b, c] = ∫ φ_c ⟨n, ∇φ_a × ∇φ_b⟩ dA`` for the columns of ``phi`` (n, k).

    Antisymmetric in ``(a, b)``. It uses the face winding (the normal ``n``), so it is the one
    quantity here that tells a correspondence from its mirror image.
    """
    phi = np.asarray(phi, dtype=np.float64)
    V, F = mesh.vertices, mesh.faces
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    area = 0.5 * np.linalg.norm(nrm, axis=1)
    nrm = nrm / (2 * area)[:, None]
    g = face_gradients(mesh, phi)  # (m, 3, k)
    # ⟨n, ∇φ_a × ∇φ_b⟩ = det[n, ∇φ_a, ∇φ_b] = ⟨n × ∇φ_a, ∇φ_b⟩
    ng = np.cross(nrm[:, :, None], g, axis=1)  # (m, 3, k)
    t = np.einsum("mda,mdb->mab", ng, g)  # (m, k, k)
    pbar = phi[F].mean(axis=1)  # (m, k): φ_c at the face centroid
    return np.einsum("m,mab,mc->abc", area, t, pbar)


def orientation_score(TX, TY, signs) -> float:
    """Cosine between ``T_X`` and the sign-corrected ``T_Y``: ≈ +1 orientation-preserving,
    ≈ -1 orientation-reversing, near 0 when the sign sequence aligns neither."""
    s = np.asarray(signs, dtype=np.float64)
    TYs = TY * s[:, None, None] * s[None, :, None] * s[None, None, :]
    den = float(np.linalg.norm(TX) * np.linalg.norm(TY))
    return float((TX * TYs).sum() / den) if den > 0 else 0.0


def vertex_normals(mesh: Mesh) -> np.ndarray:
    """Area-weighted vertex normals (unit length), oriented by the face winding."""
    return normals_of(mesh.vertices, mesh.faces)


def normals_of(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """:func:`vertex_normals` of the vertex array ``V`` with the faces ``F`` (a deformed copy
    of a mesh, without building one)."""
    c = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])  # |c| = 2 * area
    idx, w = F.ravel(), np.repeat(c, 3, axis=0)  # each face's vector to its three corners
    n = np.stack([np.bincount(idx, w[:, d], minlength=len(V)) for d in range(3)], axis=1)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def map_orientation(mesh_x: Mesh, mesh_y: Mesh, xs, ys, DX, *, ranks: tuple[int, int] = (1, 2)
                    ) -> float:
    """Does a point map keep the orientation? ≈ +1 preserving, ≈ -1 reversing.

    For every sample ``x_m`` and its two geodesically nearest samples ``x_a, x_b``, the
    orientation of the small triangle ``(x_m, x_a, x_b)`` about the normal at ``x_m`` is compared
    with that of the image triangle ``(y_m, y_a, y_b)`` about the normal at ``y_m``; the score is
    the mean agreement (+1 / -1) over the triangles whose images are not degenerate. Wrong pairs
    contribute noise of either sign, so a mostly right map scores well away from 0.

    Parameters
    ----------
    mesh_x, mesh_y : Mesh
    xs, ys : ndarray of int, shape (N,)
        Vertex ids of the samples on X and of their images on Y.
    DX : ndarray, shape (N, N)
        Geodesic distances between the X samples (to find neighbours).
    """
    xs, ys = np.asarray(xs, dtype=np.int64), np.asarray(ys, dtype=np.int64)
    D = np.array(DX, dtype=np.float64)
    np.fill_diagonal(D, np.inf)
    nb = np.argsort(D, axis=1)
    a, b = nb[:, ranks[0] - 1], nb[:, ranks[1] - 1]
    nx, ny = vertex_normals(mesh_x)[xs], vertex_normals(mesh_y)[ys]
    P, Q = mesh_x.vertices[xs], mesh_y.vertices[ys]
    ox = np.einsum("nd,nd->n", nx, np.cross(P[a] - P, P[b] - P))
    oy = np.einsum("nd,nd->n", ny, np.cross(Q[a] - Q, Q[b] - Q))
    ok = (ys[a] != ys) & (ys[b] != ys) & (ys[a] != ys[b]) & (ox != 0)
    if not ok.any():
        return 0.0
    return float(np.mean(np.sign(ox[ok]) * np.sign(oy[ok])))


def face_orientation(mesh_x: Mesh, mesh_y: Mesh, image) -> float:
    """Does a dense map keep the face winding? ≈ +1 preserving, ≈ -1 reversing.

    Every face ``(i, j, k)`` of X is sent to the triangle ``(image[i], image[j], image[k])`` of
    Y's vertices; its normal is compared with Y's vertex normals there. The score is the
    area-weighted mean agreement (+1 / -1) over the faces whose image is not degenerate. With
    thousands of faces it is far steadier than :func:`map_orientation` on a few samples, and it
    tests the returned map itself, not the spectrum.

    Parameters
    ----------
    mesh_x, mesh_y : Mesh
    image : ndarray of int, shape (mesh_x.n_vertices,)
        Internal vertex of Y for every internal vertex of X.
    """
    image = np.asarray(image, dtype=np.int64)
    if image.shape != (mesh_x.n_vertices,):
        raise ValueError(f"image must give one vertex of Y per vertex of X "
                         f"({mesh_x.n_vertices}), got shape {image.shape}")
    T = image[mesh_x.faces]
    Q = mesh_y.vertices[T]
    n_img = np.cross(Q[:, 1] - Q[:, 0], Q[:, 2] - Q[:, 0])
    n_y = vertex_normals(mesh_y)[T].sum(axis=1)
    dot = np.einsum("fd,fd->f", n_img, n_y)
    ok = (T[:, 0] != T[:, 1]) & (T[:, 1] != T[:, 2]) & (T[:, 0] != T[:, 2]) & (dot != 0)
    if not ok.any():
        return 0.0
    w = mesh_x.face_areas[ok]
    return float(np.sum(w * np.sign(dot[ok])) / np.sum(w))


def gradient_cross_field(mesh: Mesh, phi) -> np.ndarray:
    """``t_ab = ⟨n, ∇φ_a × ∇φ_b⟩`` for all pairs ``a < b``, averaged from faces to vertices.

    Returns
    -------
    ndarray, shape (n_vertices, k(k-1)/2)
        Column order of ``np.triu_indices(k, 1)``.
    """
    phi = np.asarray(phi, dtype=np.float64)
    V, F = mesh.vertices, mesh.faces
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    area = 0.5 * np.linalg.norm(nrm, axis=1)
    nrm = nrm / (2 * area)[:, None]
    g = face_gradients(mesh, phi)
    ia, ib = np.triu_indices(phi.shape[1], 1)
    t = np.einsum("md,mdp->mp", nrm, np.cross(g[:, :, ia], g[:, :, ib], axis=1))
    out = np.zeros((mesh.n_vertices, ia.size))
    w = np.zeros(mesh.n_vertices)
    for k in range(3):
        np.add.at(out, F[:, k], t * area[:, None])
        np.add.at(w, F[:, k], area)
    return out / w[:, None]


def pointwise_orientation(tx, ty, signs) -> float:
    """Cosine between the gradient-cross fields at matched points, ``ty`` sign-corrected.

    ``tx``, ``ty``: :func:`gradient_cross_field` rows at the points of X and at their images on
    Y. ≈ +1 when the map preserves orientation, ≈ -1 when it reverses it.
    """
    s = np.asarray(signs, dtype=np.float64)
    ia, ib = np.triu_indices(s.size, 1)
    tys = np.asarray(ty) * (s[ia] * s[ib])[None, :]
    den = float(np.linalg.norm(tx) * np.linalg.norm(tys))
    return float((np.asarray(tx) * tys).sum() / den) if den > 0 else 0.0
