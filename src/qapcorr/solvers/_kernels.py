"""Which kernel runs ``bnb``'s Hahn--Grant search: numpy (:class:`._hg.NumpyKernel`) or
numba (:class:`._hg_numba.NumbaKernel`, imported only when asked for)."""

from __future__ import annotations

from ._hg import HGState, NumpyKernel

__all__ = ["KERNELS", "hg_kernel", "hg_state_class"]

#: The kernels ``kernel=`` accepts: ``"numba"`` the compiled dual ascent (:mod:`._hg_numba`,
#: the ``fast`` extra), ``"numpy"`` the plain one, ``"auto"`` numba when it is installed (``bnb``
#: starts in numpy and moves to it once it pays: ``bnb.AUTO_NUMBA_AFTER_S``).
KERNELS = ("auto", "numba", "numpy")


def hg_kernel(kernel: str = "auto"):
    """The kernel class of ``kernel`` (see :data:`KERNELS`): :class:`NumpyKernel` or
    :class:`._hg_numba.NumbaKernel`.

    Raises
    ------
    ValueError
        ``kernel`` is not one of :data:`KERNELS`.
    ImportError
        ``kernel="numba"`` and numba is not installed.
    """
    if kernel not in KERNELS:
        raise ValueError(f"bnb kernel must be one of {KERNELS}, got {kernel!r}")
    if kernel == "numpy":
        return NumpyKernel
    try:
        from ._hg_numba import NumbaKernel
    except ImportError as exc:
        if kernel == "numba":
            raise ImportError("bnb kernel='numba' needs numba: pip install 'qapcorr[fast]' "
                              "(or kernel='numpy')") from exc
        return NumpyKernel
    return NumbaKernel


def hg_state_class(kernel: str = "auto") -> type[HGState]:
    """The reformulation class of ``kernel`` (``hg_kernel(kernel).state``)."""
    return hg_kernel(kernel).state

