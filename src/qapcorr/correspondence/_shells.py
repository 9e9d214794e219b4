"""Smooth-Shells-style alignment: a dense map refined in an intrinsic-extrinsic product space.

Eisenberger, Lähner & Cremers, "Smooth Shells: Multi-Scale Shape Registration with Functional
Maps" (CVPR 2020). A shell of X at scale ``k`` is X's coordinates projected on its first ``k``
eigenfunctions (a smooth blob at ``k = 6``, the shape itself as ``k`` grows). At each scale of
a coarse-to-fine schedule the current correspondences give

- a deformation of X's shell towards Y's, ``τ`` (``k x 3`` coefficients in X's eigenbasis,
  least squares on the corresponding points),
- a functional map ``C`` (``k x k``, least squares on the same points),

and the next correspondences are the nearest neighbours, both ways, between the embeddings
``[X* , f_s Φ_X C, f_n n(X*)]`` and ``[Y_k, f_s Φ_Y, f_n n(Y_k)]``: the deformed shell's
positions, the spectral coordinates and the shells' normals. Between two bodies the deformation
absorbs what is not isometric (a thicker limb, a longer torso), where ZoomOut's nearest
neighbour in the spectral coordinates alone has only the intrinsic term.

The paper starts from a Markov-chain search over the first functional map; here the start is a
dense map (the ``"oriented"`` method's, seeded by the IQP), which also fixes the orientation:
the shapes are first aligned by the rigid motion (a reflection for an orientation-reversing
map) that best carries X onto its images.

Why our own code: the reference implementations (smooth-shells, deep-shells) are PyTorch
scripts, not packages; the algorithm is a few least-squares solves and nearest-neighbour
searches, which run here on pyfmaps' search (:func:`~qapcorr.correspondence._pyfm.nearest`).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lstsq

from . import _pyfm
from .orientation import normals_of

__all__ = ["shells_refine", "shell_schedule", "y_basis_size", "nearest_embedded",
           "PAPER_K_MIN", "SHELLS_STEPS", "FAC_SPEC", "FAC_NORM", "SMOOTH_THRESH",
           "N_CANDIDATES"]

#: The paper's first shell: six eigenfunctions, constant included.
PAPER_K_MIN = 6
#: Shells in the schedule, log-spaced from the first basis size to the last.
SHELLS_STEPS = 15
#: Weights of the spectral and normal parts of the embedding, relative to the positions' norm
#: (the reference implementation's defaults).
FAC_SPEC, FAC_NORM = 0.25, 0.04
#: Y's shell is smoothed with sigmoid weights over this many extra eigenfunctions (the
#: reference's ``smooth_thresh``), so that the two shells at one scale look alike.
SMOOTH_THRESH = 10


def shell_schedule(k_max: int, k_min: int = PAPER_K_MIN, steps: int = SHELLS_STEPS
                   ) -> list[int]:
    """Distinct basis sizes, log-spaced from ``k_min`` to ``k_max``."""
    if not 2 <= k_min <= k_max:
        raise ValueError(f"need 2 <= k_min <= k_max, got {k_min}, {k_max}")
    ks = np.rint(np.exp(np.linspace(np.log(k_min), np.log(k_max), steps))).astype(int)
    return sorted(set(int(k) for k in ks) | {k_max})


def y_basis_size(k: int) -> int:
    """Eigenfunctions of Y in its shell at scale ``k`` (:data:`SMOOTH_THRESH` - 2 more), the
    length of :func:`_y_weights`."""
    return 1 if k == 1 else k + min(k, SMOOTH_THRESH) - 2


def _y_weights(k: int, thresh: int = SMOOTH_THRESH, trunc: float = 1e-2) -> np.ndarray:
    """Sigmoid weights of Y's eigenfunctions for the shell at scale ``k``: 1 for the first ones,
    falling to ``trunc`` over ``thresh`` more."""
    if k == 1:
        return np.ones(1)
    m = min(k, thresh)
    t = -np.log(1.0 / (1.0 - trunc) - 1.0) / (m - 1)
    w = np.arange(-(k - 1), m - 1, dtype=np.float64)
    return 1.0 / (1.0 + np.exp(t * w))


def _rigid(src: np.ndarray, dst: np.ndarray, w: np.ndarray, reflect: bool
           ) -> tuple[np.ndarray, np.ndarray]:
    """``R, t`` minimising ``Σ w_i |R src_i + t - dst_i|²`` with ``det R = -1`` if ``reflect``
    else ``+1`` (weighted Kabsch)."""
    w = w / w.sum()
    cs, cd = w @ src, w @ dst
    H = (src - cs).T @ ((dst - cd) * w[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.ones(3)
    d[2] = (-1.0 if reflect else 1.0) * np.sign(np.linalg.det(U @ Vt))
    R = (U * d) @ Vt
    R = R.T
    return R, cd - R @ cs


def shells_refine(p2p: np.ndarray, vx: np.ndarray, fx: np.ndarray, spec_x, vy: np.ndarray,
                  fy: np.ndarray, spec_y, *, k_max: int, points: tuple[np.ndarray, np.ndarray],
                  orientation: int = 1, steps: int = SHELLS_STEPS,
                  k_min: int = PAPER_K_MIN) -> np.ndarray:
    """Refine the dense map ``p2p`` (X -> Y, vertex ids) by Smooth-Shells alignment.

    Parameters
    ----------
    p2p : ndarray of int, shape (n_x_vertices,)
        The starting map.
    vx, fx, vy, fy : ndarray
        Vertices and faces of X and of Y (the same scale on both).
    spec_x, spec_y : Spectrum
        X needs ``k_max`` eigenpairs, Y ``k_max + SMOOTH_THRESH - 2``.
    k_max : int
        The last shell's basis size.
    points : (ndarray, ndarray)
        The vertices of X and of Y the iterations run on (the final map uses all).
    orientation : {1, -1}
        Whether the map preserves or reverses orientation: the rigid start is then a rotation
        or a reflection, and X's normals are flipped with it.
    steps : int
        Shells in the schedule (:func:`shell_schedule`).
    k_min : int
        The first shell's basis size.

    Returns
    -------
    ndarray of int64, shape (n_x_vertices,)
    """
    ky_max = y_basis_size(k_max)
    if spec_x.k < k_max or spec_y.k < ky_max:
        raise ValueError(f"shells to k={k_max} need {k_max} eigenpairs of X and {ky_max} of Y; "
                         f"got {spec_x.k} and {spec_y.k}")
    if orientation not in (1, -1):
        raise ValueError(f"orientation must be 1 or -1, got {orientation!r}")
    p2p = np.asarray(p2p, dtype=np.int64)
    px, py = (np.asarray(p, dtype=np.int64) for p in points)
    ex, ey = spec_x.evecs, spec_y.evecs
    R, t = _rigid(vx, vy[p2p], spec_x.mass, reflect=orientation < 0)
    vx = vx @ R.T + t
    fx = fx if orientation > 0 else fx[:, ::-1]  # a reflection turns the winding inside out
    xi_x = ex[:, :k_max].T @ (spec_x.mass[:, None] * vx)
    xi_y = ey[:, :ky_max].T @ (spec_y.mass[:, None] * vy)
    # the starting correspondences on the iteration points: X's points and their images' nearest
    # iteration point of Y
    ix = px
    iy = py[_pyfm.nearest(vy[p2p[px]], vy[py])]
    col2 = np.einsum("ij,ij->j", ey[:, :k_max], ey[:, :k_max])  # ‖Φ_Y[:, :k]‖² by prefix sums
    with _pyfm.one_thread():
        return _iterate(ex, ey, xi_x, xi_y, fx, fy, px, py, ix, iy, col2,
                        shell_schedule(k_max, k_min, steps))


def _iterate(ex, ey, xi_x, xi_y, fx, fy, px, py, ix, iy, col2, ks) -> np.ndarray:
    """The schedule's shells from the correspondences ``(ix, iy)``; the map on every vertex."""
    for k in ks:
        w = _y_weights(k)
        xs = ex[:, :k] @ xi_x[:k]
        ys = ey[:, :len(w)] @ (w[:, None] * xi_y[:len(w)])
        # one least-squares solve for both: the deformation τ (Φ_X τ ≈ Y_k[T] - X_k) and the
        # functional map C (Φ_X C ≈ Φ_Y[T]) on the current correspondences
        sol = lstsq(ex[ix, :k], np.hstack([ys[iy] - xs[ix], ey[iy, :k]]),
                    lapack_driver="gelsy", check_finite=False)[0]
        tau, fm = sol[:, :3], sol[:, 3:]
        x_star = xs + ex[:, :k] @ tau
        # the iterations embed the points only; the last shell embeds every vertex
        rx, ry = (slice(None), slice(None)) if k == ks[-1] else (px, py)
        emb_x, emb_y = _embeddings(x_star, fx, ex[rx, :k] @ fm, ys, fy, ey[ry, :k], rx, ry,
                                   float(np.sqrt(col2[:k].sum())))
        if k == ks[-1]:
            return nearest_embedded(emb_x, emb_y)
        to_y = _pyfm.nearest(emb_x, emb_y)
        to_x = _pyfm.nearest(emb_y, emb_x)
        ix = np.concatenate([px, px[to_x]])
        iy = np.concatenate([py[to_y], py])
    raise AssertionError("unreachable: the schedule ends at k_max")


def _embeddings(x_star, fx, spec_x, ys, fy, spec_y, rx, ry, norm_spec_y
                ) -> tuple[np.ndarray, np.ndarray]:
    """The product-space embeddings of X's (deformed) rows ``rx`` and Y's rows ``ry``, weighted
    as the reference implementation weights them: relative to the norm of Y's whole shell
    (``norm_spec_y``: that of Y's spectral coordinates on every vertex)."""
    ny, nx = normals_of(ys, fy), normals_of(x_star, fx)
    scale = np.linalg.norm(ys)
    f_s = FAC_SPEC * scale / norm_spec_y
    f_n = FAC_NORM * scale / np.sqrt(len(ys))  # unit normals: ‖n_Y‖ = √n
    return (np.hstack([x_star[rx], f_s * spec_x, f_n * nx[rx]]),
            np.hstack([ys[ry], f_s * spec_y, f_n * ny[ry]]))


#: :func:`nearest_embedded`: candidates per query from the positions and normals.
N_CANDIDATES = 64


def nearest_embedded(queries: np.ndarray, points: np.ndarray, n_candidates: int = N_CANDIDATES,
                     chunk: int = 250) -> np.ndarray:
    """Nearest neighbours in a product embedding whose first three and last three columns
    (positions and normals) carry most of its norm.

    Why not a brute-force search: on every vertex of two 28k-vertex shapes in 150+
    dimensions it is the whole alignment's cost. The ``n_candidates`` nearest points in those
    six columns (a k-d tree, where six dimensions are cheap) are re-ranked by the full
    distance; the true neighbour is among them unless its spectral coordinates are closer than
    those of every one of the candidates, which are nearer in space (benchmarks/README.md,
    dense.py, compares it with the brute-force search).
    """
    from scipy.spatial import cKDTree

    cols = np.r_[0:3, points.shape[1] - 3:points.shape[1]]
    kk = min(int(n_candidates), len(points))
    _, cand = cKDTree(points[:, cols]).query(queries[:, cols], k=kk)
    cand = cand.reshape(len(queries), kk)
    out = np.empty(len(queries), dtype=np.int64)
    for a in range(0, len(queries), chunk):
        c = cand[a:a + chunk]
        diff = points[c] - queries[a:a + chunk, None, :]
        d = np.einsum("nkd,nkd->nk", diff, diff)
        out[a:a + chunk] = c[np.arange(len(c)), d.argmin(axis=1)]
    return out
