"""Bijective ZoomOut: the discrete optimisation of Ren, Melzi, Wonka & Ovsjanikov (2021).

ZoomOut alternates a point map X -> Y with its functional map; here the map Y -> X is kept as
well, and each point map is the nearest neighbour in an embedding that adds, to ZoomOut's
coupling term ``Φ_X[x] C_xy ≈ Φ_Y[T x]``, the bijectivity term ``Φ_Y[T x] C_yx ≈ Φ_X[x]`` (the
two maps should invert each other). Between shapes that are not isometric, ZoomOut's
nearest-neighbour step lets many points collapse onto the same image; the bijectivity term
spreads them ("Discrete Optimization for Shape Matching", CGF 2021, Sec. 4, the "bijective
ZoomOut" energy).

Why our own code: the authors' implementation (SmoothFunctionalMaps) is not published on PyPI,
and geomfum's (which has it) needs PyTorch; the algorithm is a few lines on top of pyfmaps'
nearest-neighbour search, which it uses.
"""

from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_limits

from . import _pyfm

__all__ = ["bijective_zoomout", "BIJECTIVITY_WEIGHT"]

#: Weight of the bijectivity term against the coupling term (the paper's default: equal).
BIJECTIVITY_WEIGHT = 1.0


def _pullback(phi_a: np.ndarray, phi_b_mapped: np.ndarray) -> np.ndarray:
    """``C`` with ``phi_a @ C ≈ phi_b_mapped`` (least squares on the points)."""
    return np.linalg.lstsq(phi_a, phi_b_mapped, rcond=None)[0]


def bijective_zoomout(fm: np.ndarray, ey: np.ndarray, ex: np.ndarray, k: int, *,
                      weight: float = BIJECTIVITY_WEIGHT) -> tuple[np.ndarray, np.ndarray]:
    """Bijective ZoomOut from ``fm`` up to ``k`` eigenfunctions, one per step.

    Parameters
    ----------
    fm : ndarray, shape (k0, k0)
        The starting functional map, ``Φ_X C ≈ Φ_Y[T]`` (this package's convention,
        :mod:`~qapcorr.correspondence._pyfm`).
    ey, ex : ndarray
        At least ``k`` eigenfunctions of Y and of X on the points the iterations run on.
    k : int
    weight : float
        The bijectivity term's weight.

    Returns
    -------
    fm : ndarray, shape (k, k)
        The functional map X <- Y of the final point map X -> Y.
    p2p : ndarray of int64
        That point map: for each point of X the index of its image among Y's points.
    """
    k0 = fm.shape[0]
    if not 2 <= k0 <= k <= min(ey.shape[1], ex.shape[1]):
        raise ValueError(f"need 2 <= k0 <= k <= eigenfunctions ({ey.shape[1]}, {ex.shape[1]}); "
                         f"got k0={k0}, k={k}")
    w = float(weight)
    with threadpool_limits(limits=1):
        # the start: X -> Y by ZoomOut's conversion, Y -> X by its transpose (an orthogonal
        # functional map is inverted by its transpose)
        t_xy = _pyfm.nearest(ex[:, :k0] @ fm, ey[:, :k0])
        t_yx = _pyfm.nearest(ey[:, :k0] @ fm.T, ex[:, :k0])
        for kk in range(k0, k + 1):
            px, py = ex[:, :kk], ey[:, :kk]
            c_xy = _pullback(px, py[t_xy])  # Φ_X C_xy ≈ Φ_Y[T_xy]
            c_yx = _pullback(py, px[t_yx])  # Φ_Y C_yx ≈ Φ_X[T_yx]
            t_xy = _pyfm.nearest(np.hstack([px @ c_xy, w * px]), np.hstack([py, w * py @ c_yx]))
            t_yx = _pyfm.nearest(np.hstack([py @ c_yx, w * py]), np.hstack([px, w * px @ c_xy]))
        return _pullback(ex[:, :k], ey[t_xy, :k]), t_xy
