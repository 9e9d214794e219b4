"""The pair's problems: one object from two prepared shapes to every IQP of that pair.

:class:`PairProblems` owns what all the pair's IQPs share -- the distances ``D_X``, ``D_Y``
between the matching samples and the spectra the descriptors are computed from -- and builds
the problem of any sign sequence, descriptor, λ and cost variant (Eq. 9--11):

* ``b[i, j] = ‖F_X(x_i) - F_Y(y_j)‖₂`` with ``F`` the descriptor, Y's eigenfunctions
  multiplied by the sign sequence (Eq. 9);
* ``C[i, j, m, n] = |D_X[i, m] - D_Y[j, n]|`` (Eq. 10);
* both max-normalised, ``Dis = bᵀP + λ·PᵀQP`` (Eq. 11).

The pipeline (:func:`qapcorr.match_shapes`), the ablation, the sweeps' ``mesh-pair`` kind and
the benchmarks all build their shape problems here, so the same settings give the same problem
everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.problem import DEFAULT_LAM, QAPProblem, apply_variant
from ..shapes.descriptors import descriptor_distance, get_descriptor
from ..shapes.distances import SPECTRAL_METRICS, get_metric
from ..shapes.prepare import ShapeData
from ..shapes.spectral import Spectrum

__all__ = ["PairProblems", "SPECTRAL_METRIC_EIGS", "eigenpairs_needed"]

#: Number of eigenpairs used by the spectral metrics (commute time, diffusion).
SPECTRAL_METRIC_EIGS = 51


def eigenpairs_needed(descriptor: str, k: int, metric: str) -> int:
    """Eigenpairs (constant included) that stages 1--3 must compute for these settings."""
    n = max(get_descriptor(descriptor).n_eigs(k), k + 1)
    return max(n, SPECTRAL_METRIC_EIGS) if metric in SPECTRAL_METRICS else n


@dataclass(eq=False)
class PairProblems:
    """Everything the IQPs of one shape pair are built from.

    Parameters
    ----------
    DX, DY : ndarray, shapes (n_x, n_x) and (n_y, n_y)
        Distances between the matching samples (symmetric).
    spectrum_x, spectrum_y : Spectrum
        Eigenpairs of the two (scaled) shapes; descriptors are computed from them.
    samples_x, samples_y : ndarray of int64
        The matching samples (vertex ids of the scaled meshes).
    k : int
        Non-constant eigenfunctions in the descriptors.
    name : str
        Prefix of the problems' names.

    Examples
    --------
    >>> import qapcorr
    >>> from qapcorr.commands.demo import demo_paths
    >>> from qapcorr.correspondence.pair import PairProblems
    >>> from qapcorr.shapes import prepare_shape, load_mesh
    >>> X, Y = (load_mesh(path) for path in demo_paths())  # the bundled TOSCA wolves
    >>> sx = prepare_shape(X, n_samples=10, n_eigs=7)
    >>> sy = prepare_shape(Y, n_samples=20, n_eigs=7)
    >>> pair = PairProblems.from_shapes(sx, sy, n_x=10, n_y=20, k=6)
    >>> p = pair.problem(signs=(1, -1, 1, 1, -1, 1), lam=0.3)
    >>> r = qapcorr.solve(p)
    >>> r.solver, r.status
    ('auto->pruned-milp', 'optimal')
    """

    DX: np.ndarray
    DY: np.ndarray
    spectrum_x: Spectrum
    spectrum_y: Spectrum
    samples_x: np.ndarray
    samples_y: np.ndarray
    k: int
    name: str = ""
    _features: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        self.samples_x = np.asarray(self.samples_x, dtype=np.int64)
        self.samples_y = np.asarray(self.samples_y, dtype=np.int64)
        n_x, n_y = len(self.samples_x), len(self.samples_y)
        if self.DX.shape != (n_x, n_x) or self.DY.shape != (n_y, n_y):
            raise ValueError(f"DX, DY must be ({n_x}, {n_x}) and ({n_y}, {n_y}) for the samples, "
                             f"got {self.DX.shape} and {self.DY.shape}")

    @classmethod
    def from_shapes(cls, sx: ShapeData, sy: ShapeData, *, n_x: int, n_y: int, k: int,
                    metric: str = "heat", name: str | None = None) -> PairProblems:
        """The pair's problems from two prepared shapes (the pipeline's stages 1--3).

        The matching samples are the first ``n_x`` (``n_y``) FPS samples; ``D_X``, ``D_Y`` are
        ``metric`` distances between them (the heat method reuses the FPS distance rows).
        """
        ix, iy = sx.samples.indices[:n_x], sy.samples.indices[:n_y]
        metric_fn = get_metric(metric)
        n_eigs = SPECTRAL_METRIC_EIGS if metric in SPECTRAL_METRICS else k + 1
        DX = metric_fn(sx.scaled, _restricted(sx.spectrum, n_eigs), ix,
                       heat_rows=sx.samples.distances[:n_x])
        DY = metric_fn(sy.scaled, _restricted(sy.spectrum, n_eigs), iy,
                       heat_rows=sy.samples.distances[:n_y])
        if name is None:
            name = f"{sx.mesh.name}-{sy.mesh.name}"
        return cls(DX, DY, sx.spectrum, sy.spectrum, ix, iy, k, name)

    def with_spectra(self, spectrum_x: Spectrum, spectrum_y: Spectrum) -> PairProblems:
        """The same pair's problems with other eigenpairs (e.g. enough for a kernel
        signature); the distances are shared."""
        return PairProblems(self.DX, self.DY, spectrum_x, spectrum_y, self.samples_x,
                            self.samples_y, self.k, self.name)

    @property
    def shape(self) -> tuple[int, int]:
        """``(n_x, n_y)``."""
        return len(self.samples_x), len(self.samples_y)

    def features(self, signs=None, descriptor: str = "eig", perm=None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Descriptors of the X samples and of *every* vertex of Y.

        Y's first ``k`` eigenpairs are taken in the order ``perm`` (eigenfunction switching,
        :mod:`~qapcorr.correspondence.switching`; None: as computed) and its eigenfunctions
        multiplied by ``signs``. Every vertex of Y because the vertex-level refinement moves
        the matches off the samples; the IQP uses the rows of the Y samples. Cached per
        (descriptor, signs, perm).
        """
        key = (descriptor, None if signs is None else tuple(int(s) for s in signs),
               None if perm is None else tuple(int(i) for i in perm))
        if key not in self._features:
            desc = get_descriptor(descriptor)
            ne = desc.n_eigs(self.k)
            sx, sy = self.spectrum_x, self.spectrum_y
            evals, evecs = sy.evals[:ne], sy.evecs[:, :ne]
            if key[2] is not None:
                order = np.r_[0, 1 + np.asarray(key[2]), np.arange(self.k + 1, ne)]
                evals, evecs = evals[order], evecs[:, order]
            FX = desc(sx.evals[:ne], sx.evecs[self.samples_x, :ne], self.k, None)
            FY = desc(evals, evecs, self.k, key[1])
            self._features[key] = (FX, FY)
        return self._features[key]

    def linear_cost(self, signs=None, descriptor: str = "eig", perm=None) -> np.ndarray:
        """``b`` before normalisation (Eq. 9)."""
        FX, FY = self.features(signs, descriptor, perm)
        return descriptor_distance(FX, FY[self.samples_y])

    def problem(self, signs=None, descriptor: str = "eig", lam: float = DEFAULT_LAM,
                variant: str = "combined", constraints: str = "many-to-one",
                name: str | None = None, perm=None) -> QAPProblem:
        """The IQP of one sign sequence (Eq. 11), max-normalised.

        Parameters
        ----------
        signs : sequence of ±1, optional
            Sign sequence of Y's eigenfunctions (ignored by sign-free descriptors).
        descriptor : str
            Registered descriptor (:mod:`qapcorr.shapes.descriptors`).
        lam : float
            λ of Eq. 11.
        variant : {"combined", "linear", "quadratic"}
            Eq. 11 as is, λ = 0, or b = 0 (:func:`qapcorr.core.problem.apply_variant`); the
            normalisation is the combined problem's in every case.
        constraints : {"many-to-one", "injective", "bijective"}
        name : str, optional
            Problem name (default: the pair's name).
        perm : sequence of int, optional
            Order of Y's first ``k`` eigenfunctions (eigenfunction switching).
        """
        prob = QAPProblem.from_metric(self.DX, self.DY,
                                      self.linear_cost(signs, descriptor, perm),
                                      lam=lam, loss="l1", constraints=constraints,
                                      normalize=True, name=self.name if name is None else name)
        return apply_variant(prob, variant)


def _restricted(spec: Spectrum, n: int) -> Spectrum:
    return Spectrum(spec.evals[:n], spec.evecs[:, :n], spec.mass, spec.kind)
