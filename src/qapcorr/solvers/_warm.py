"""``bnb``'s numba kernels compiled ahead of any solve (:func:`warm_up`; ``qapcorr cache warm``)."""

from __future__ import annotations

from ._kernels import hg_kernel

__all__ = ["warm_up"]


def warm_up() -> float:
    """Compile ``bnb``'s numba kernels now (or load them from numba's on-disk cache), outside
    any solve's time limit; the seconds it took.

    The first move to the compiled kernel on a machine compiles every kernel, seconds of CPU
    that otherwise come out of that solve's time limit (``kernel="auto"`` then moves later or
    not at all). Later processes load the cached kernels in a fraction of a second. The CLI:
    ``qapcorr cache warm``.

    Examples
    --------
    >>> import qapcorr.solvers
    >>> qapcorr.solvers.warm_up() >= 0  # doctest: +SKIP
    True

    Raises
    ------
    ImportError
        numba is not installed (``pip install 'qapcorr[fast]'``).
    """
    import time

    import numpy as np

    from ..core.problem import QAPProblem
    from .bnb import solve_bnb  # when called: `import qapcorr.solvers` stays light

    hg_kernel("numba")  # the ImportError with its hint, before any work
    rng = np.random.default_rng(0)
    # an instance whose search goes below the root: every kernel of the node loop runs
    A, B = (rng.integers(0, 10, (10, 10)).astype(float) for _ in range(2))
    t0 = time.perf_counter()
    solve_bnb(QAPProblem.from_koopmans_beckmann(A, B, lam=1.0, name="warm-up"), time_limit=None,
              seed=0, kernel="numba")
    return time.perf_counter() - t0
