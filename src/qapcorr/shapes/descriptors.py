"""Pointwise spectral descriptors (paper Sec. 4.1) and the descriptor distance ``d_F`` (Eq. 9).

A descriptor is a function ``(evals, evecs, k, signs) -> F`` with ``F`` of shape
``(n_points, d)``; ``evecs`` rows are the points (all vertices, or just sample points). The
registry :data:`DESCRIPTORS` maps names to :class:`Descriptor` entries:

* ``"eig"`` -- the first ``k`` non-constant eigenfunctions, each multiplied by its sign
  (``signs``, from :mod:`qapcorr.correspondence.signs`); the paper's descriptor.
* ``"abs"`` -- their absolute values, which need no signs (and cannot tell a point from its
  mirror image; the paper uses them for the coarse map, Eq. 27).
* ``"hks"`` -- heat kernel signature (Sun, Ovsjanikov & Guibas 2009) on all given eigenpairs.
* ``"wks"`` -- wave kernel signature (Aubry, Schlickewei & Cremers 2011) on all given eigenpairs.

HKS and WKS are sign-invariant and use more eigenpairs (``Descriptor.n_eigs``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import cdist

from ..registry import Registry

__all__ = [
    "Descriptor",
    "DESCRIPTORS",
    "get_descriptor",
    "eigenfunction_descriptor",
    "abs_eigenfunction_descriptor",
    "heat_kernel_signature",
    "wave_kernel_signature",
    "descriptor_distance",
]


def _check(evals, evecs, k: int | None) -> tuple[np.ndarray, np.ndarray]:
    evals = np.asarray(evals, dtype=np.float64)
    evecs = np.asarray(evecs, dtype=np.float64)
    if evecs.ndim != 2 or evals.shape != (evecs.shape[1],):
        raise ValueError(f"evals (k,) and evecs (n, k) disagree: {evals.shape} vs {evecs.shape}")
    if k is not None:
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise TypeError(f"k must be an integer, got {type(k).__name__}")
        if not 1 <= k <= evecs.shape[1] - 1:
            raise ValueError(f"k must be in 1..{evecs.shape[1] - 1} (number of non-constant "
                             f"eigenfunctions given), got {k}")
    return evals, evecs


def _signs(signs, k: int) -> np.ndarray:
    if signs is None:
        return np.ones(k)
    s = np.asarray(signs, dtype=np.float64)
    if s.shape != (k,) or not np.all(np.abs(s) == 1):
        raise ValueError(f"signs must be {k} values of +1/-1, got {np.asarray(signs).tolist()}")
    return s


def eigenfunction_descriptor(evals, evecs, k: int = 6, signs=None) -> np.ndarray:
    """``F[p] = (s_1 φ_1(p), ..., s_k φ_k(p))`` -- the first ``k`` non-constant eigenfunctions.

    ``evecs[:, 0]`` is the constant eigenfunction and is skipped.
    """
    _, evecs = _check(evals, evecs, k)
    return evecs[:, 1:k + 1] * _signs(signs, k)


def abs_eigenfunction_descriptor(evals, evecs, k: int = 6, signs=None) -> np.ndarray:
    """``F[p] = (|φ_1(p)|, ..., |φ_k(p)|)`` -- sign-free (``signs`` is ignored)."""
    _, evecs = _check(evals, evecs, k)
    return np.abs(evecs[:, 1:k + 1])


def heat_kernel_signature(evals, evecs, k: int | None = None, signs=None, *,
                          n_times: int = 16) -> np.ndarray:
    """HKS ``h_t(p) = Σ_i e^{-t λ_i} φ_i(p)²`` at ``n_times`` log-spaced times, scale-normalised.

    The times span ``[4 ln 10 / λ_max, 4 ln 10 / λ_1]`` (Sun et al.), and each time's column is
    divided by its total ``Σ_i e^{-t λ_i}`` so that all times weigh alike. ``k`` and ``signs``
    are accepted for interface uniformity; all given eigenpairs are used.
    """
    evals, evecs = _check(evals, evecs, None)
    lam = evals[1:]
    phi2 = evecs[:, 1:] ** 2
    if lam.size == 0 or lam[0] <= 0:
        raise ValueError("HKS needs at least one positive eigenvalue")
    t = np.geomspace(4 * np.log(10) / lam[-1], 4 * np.log(10) / lam[0], n_times)
    w = np.exp(-np.outer(lam, t))  # (k-1, n_times)
    return (phi2 @ w) / w.sum(axis=0)


def wave_kernel_signature(evals, evecs, k: int | None = None, signs=None, *,
                          n_energies: int = 16, sigma_factor: float = 7.0) -> np.ndarray:
    """WKS with log-normal energy filters (Aubry et al. 2011), each energy normalised to sum 1."""
    evals, evecs = _check(evals, evecs, None)
    lam = evals[1:]
    if lam.size < 2 or lam[0] <= 0:
        raise ValueError("WKS needs at least two positive eigenvalues")
    loglam = np.log(lam)
    e = np.linspace(loglam[0], loglam[-1], n_energies)
    sigma = sigma_factor * (e[1] - e[0]) if n_energies > 1 else 1.0
    w = np.exp(-((e[None, :] - loglam[:, None]) ** 2) / (2 * sigma**2))  # (k-1, n_energies)
    return (evecs[:, 1:] ** 2 @ w) / w.sum(axis=0)


@dataclass(frozen=True)
class Descriptor:
    """A registered descriptor.

    Attributes
    ----------
    name : str
    func : callable
        ``func(evals, evecs, k, signs) -> F``.
    signed : bool
        True when the descriptor depends on the eigenfunction signs (so one problem per sign
        sequence has to be built).
    n_eigs : callable
        ``n_eigs(k)``: how many eigenpairs (constant included) it needs.
    requires : tuple of str
        Optional modules it imports (none of the bundled ones does); see
        :meth:`qapcorr.registry.Registry.is_available`.
    """

    name: str
    func: Callable[..., np.ndarray]
    signed: bool
    n_eigs: Callable[[int], int]
    requires: tuple[str, ...] = ()

    def __call__(self, evals, evecs, k: int = 6, signs=None) -> np.ndarray:
        return self.func(evals, evecs, k, signs)


def _first_k(k: int) -> int:
    return k + 1  # the constant eigenfunction and the k it keeps


def _kernel_band(k: int) -> int:
    return max(k + 1, 51)  # kernel signatures sum over a band of eigenpairs, whatever k is


#: name -> :class:`Descriptor`; add one with ``DESCRIPTORS.register(name, Descriptor(...))``.
DESCRIPTORS: Registry[Descriptor] = Registry("descriptor")
for _d in (Descriptor("eig", eigenfunction_descriptor, True, _first_k),
           Descriptor("abs", abs_eigenfunction_descriptor, False, _first_k),
           Descriptor("hks", heat_kernel_signature, False, _kernel_band),
           Descriptor("wks", wave_kernel_signature, False, _kernel_band)):
    DESCRIPTORS.register(_d.name, _d)
del _d


def get_descriptor(name: str) -> Descriptor:
    """The registered :class:`Descriptor` called ``name``.

    Raises
    ------
    TypeError
        ``name`` is not a string.
    ValueError
        Unknown name; the message suggests the closest one and lists the known descriptors.
    """
    return DESCRIPTORS.get(name)


def descriptor_distance(FX, FY) -> np.ndarray:
    """``b[i, j] = ‖F_X[i] - F_Y[j]‖₂`` (Eq. 9), shape (n_x, n_y)."""
    FX = np.atleast_2d(np.asarray(FX, dtype=np.float64))
    FY = np.atleast_2d(np.asarray(FY, dtype=np.float64))
    if FX.shape[1] != FY.shape[1]:
        raise ValueError(f"descriptor dimensions differ: {FX.shape[1]} vs {FY.shape[1]}")
    return cdist(FX, FY)
