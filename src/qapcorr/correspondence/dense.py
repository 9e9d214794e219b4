"""Stage 7 (not in the paper): a dense map, every vertex of X to a vertex of Y.

The IQP and the refinement match ``n_x`` samples; this stage extends that sparse map to every
vertex of X, seeded by it:

``"landmarks"``
    Each matched pair ``(x_i, y_i)`` is a landmark; a vertex is described by its geodesic
    distances to the landmarks of its shape (on X the FPS rows of the matching samples, already
    computed; on Y one heat field per matched vertex, the FPS rows where it is a sample) and
    goes to the nearest Y vertex in that descriptor space. Cheap, but with ``n_x = 20``
    landmarks the images are only as good as the 20 matched points, and noisy where two
    landmarks are nearly equidistant.
``"landmarks2"``
    A second round: the first ``dense_landmarks`` coarse FPS samples of X (rows already
    computed) with their images under the first round as landmarks. More landmarks average
    out the errors of single ones.
``"zoomout"``
    ZoomOut (Melzi et al. 2019) initialised by ``"landmarks"``: the map is turned into a
    functional map in ``ZOOMOUT_K0`` eigenfunctions, then alternately converted back to a
    point map and re-fitted with one more eigenfunction, up to ``dense_k``. pyfmaps'
    array-level :func:`pyFM.refine.zoomout.zoomout_refine` does the iterations; the extra
    eigenpairs are computed here (the pipeline only needs ``k + 1``).
``"landmarks2+zoomout"``
    ZoomOut initialised by ``"landmarks2"``. On the shared pairs it ends where ``"zoomout"``
    does (to ±0.0001 √area), at 2.4x the cost on a 28k-vertex mesh.
``"oriented"``
    pyfmaps' orientation-aware functional-map fit (Ren et al. 2018) on the distance functions
    from the seed's matched points, in :data:`ORIENTED_K0` eigenfunctions, with
    orientation-preserving or -reversing operators (``orientation``), then ZoomOut to
    ``dense_k``. ZoomOut alone converges to the nearest near-isometry of its start, which
    between two bodies is often the map with the torso reflected front to back; the
    orientation term rules that out (:mod:`~qapcorr.correspondence.verify` extends every seed
    both ways and keeps the plausible maps).
``"bijective"``
    ``"oriented"`` with the bijective ZoomOut of Ren et al. (2021) instead of ZoomOut
    (:mod:`~qapcorr.correspondence._discrete`).
``"shells"`` (the default)
    ``"oriented"``, then the converted map aligned by Smooth Shells (Eisenberger et al. 2020,
    :mod:`~qapcorr.correspondence._shells`, up to ``shells_k`` eigenfunctions); screened as
    ``"oriented"``, so only the maps converted on every vertex are aligned.

``benchmarks/README.md`` ("dense.py") compares them on the shared pairs;
``MatchConfig.dense_method``'s default is the best there. Maps come out in **file numbering**:
entry ``i`` is the 0-based file id of Y matched to vertex ``i`` of X's file.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ..shapes.mesh import Mesh, from_original_ids, to_original_ids
from ..shapes.prepare import ShapeData, cached_spectrum
from ..shapes.spectral import Spectrum
from . import _pyfm
from .refine import Fields

__all__ = ["DENSE_METHODS", "ORIENTED_METHODS", "ZOOMOUT_K0", "ORIENTED_K0", "SHELLS_K_MIN",
           "SHELLS_GUARD", "DenseMapper",
           "Screened",
           "landmark_map",
           "zoomout_map", "to_file_numbering", "file_vertices",
           "write_dense", "read_dense", "check_dense_dir", "write_dense_maps"]

#: The methods of :class:`DenseMapper` (see the module docstring).
DENSE_METHODS = ("landmarks", "landmarks2", "zoomout", "landmarks2+zoomout", "oriented",
                 "bijective", "shells")
#: The methods that fit each seed twice, once per orientation.
ORIENTED_METHODS = ("oriented", "bijective", "shells")

#: Eigenfunctions of ZoomOut's first functional map (constant included). Few enough that a
#: rough initial map still fits it well; ZoomOut's own paper starts at 4--20.
ZOOMOUT_K0 = 8

#: Basis of the orientation-aware fit that starts ``"oriented"`` (then ZoomOut to ``dense_k``;
#: at most ``dense_k - 1``):
#: enough eigenfunctions for the orientation term to see the torso's front from its back, few
#: enough for twenty distance functions to pin the map down (benchmarks/README.md, dense.py).
ORIENTED_K0 = 20

#: The first shell's: the oriented fit's basis, where the starting map is already right; from
#: the paper's six eigenfunctions the shells of a blob-like torso let whole regions turn over.
SHELLS_K_MIN = ORIENTED_K0
#: How much less consistent in face orientation than its start an aligned map may be before it
#: is refused (:meth:`DenseMapper._shells`; benchmarks/README.md, dense.py).
SHELLS_GUARD = 0.1

# ZoomOut iterates on the coarse FPS samples (already chosen) when each shape has at least this
# many, and converts only the final functional map on every vertex: each iteration is a brute
# nearest-neighbour search in k dimensions, quadratic in the point count. On the r5k cat0-cat1
# the 1000-sample iterations gave the same error as all 5000 vertices (0.0247 vs 0.0251 at
# k = 40) in 1.7 s instead of 3.7 s.
_ZOOMOUT_MIN_SUBSAMPLE = 500
_ZOOMOUT_SUBSAMPLE = 1000


def landmark_map(rows_x: np.ndarray, rows_y: np.ndarray) -> np.ndarray:
    """Nearest neighbour in geodesic-distance-to-landmark space.

    Parameters
    ----------
    rows_x : ndarray, shape (L, n_x_vertices)
        ``rows_x[l]`` = distances on X from landmark ``l`` to every vertex.
    rows_y : ndarray, shape (L, n_y_vertices)
        The same on Y, from the image of landmark ``l``.

    Returns
    -------
    ndarray of int64, shape (n_x_vertices,)
        Vertex of Y (mesh ids) for every vertex of X.
    """
    rows_x, rows_y = np.asarray(rows_x), np.asarray(rows_y)
    if rows_x.ndim != 2 or rows_y.ndim != 2 or rows_x.shape[0] != rows_y.shape[0]:
        raise ValueError(f"rows_x (L, n_x) and rows_y (L, n_y) disagree: {rows_x.shape} vs "
                         f"{rows_y.shape}")
    tree = cKDTree(np.ascontiguousarray(rows_y.T, dtype=np.float64))
    _, idx = tree.query(np.ascontiguousarray(rows_x.T, dtype=np.float64), workers=-1)
    return np.asarray(idx, dtype=np.int64)


def zoomout_map(p2p: np.ndarray, spec_x: Spectrum, spec_y: Spectrum, k: int, *,
                k0: int = ZOOMOUT_K0, subsample: tuple[np.ndarray, np.ndarray] | None = None
                ) -> np.ndarray:
    """ZoomOut from ``k0`` to ``k`` eigenfunctions, initialised by the point map ``p2p``.

    Parameters
    ----------
    p2p : ndarray of int, shape (n_x_vertices,)
        Initial map X -> Y (mesh ids).
    spec_x, spec_y : Spectrum
        At least ``k`` eigenpairs of each shape (mass-orthonormal).
    k : int
        Final basis size.
    k0 : int
        Initial basis size.
    subsample : (ndarray, ndarray), optional
        Vertices of X and of Y on which the iterations run (the final conversion uses all).

    Returns
    -------
    ndarray of int64, shape (n_x_vertices,)
    """
    if not 2 <= k0 < k <= min(spec_x.k, spec_y.k):
        raise ValueError(f"need 2 <= k0 < k <= eigenpairs ({spec_x.k}, {spec_y.k}); got "
                         f"k0={k0}, k={k}")
    ey, ex = spec_y.evecs[:, :k], spec_x.evecs[:, :k]
    fm = _pyfm.p2p_to_fm(p2p, ey[:, :k0], ex[:, :k0], mass_x=spec_x.mass)
    fm, _ = _pyfm.zoomout(fm, ey, ex, k, subsample=subsample,
                          mass_x=None if subsample is not None else spec_x.mass)
    return _pyfm.fm_to_p2p(fm, ey, ex)


def to_file_numbering(local: np.ndarray, mesh_x: Mesh, mesh_y: Mesh,
                      file_vertices: np.ndarray | None = None) -> np.ndarray:
    """A map on mesh ids -> one entry per vertex of X's file, holding file ids of Y.

    File vertices the loader did not keep (``from_original_ids`` gives -1: a stray component,
    an unused vertex) take the image of the nearest kept vertex in space; their positions come
    from ``file_vertices`` (all of X's file vertices, :func:`file_vertices`). Without them the
    centroid stands in for every dropped vertex (the mesh does not keep their positions).
    """
    local = np.asarray(local, dtype=np.int64)
    if local.shape != (mesh_x.n_vertices,):
        raise ValueError(f"map must have one entry per vertex of {mesh_x.name} "
                         f"({mesh_x.n_vertices}), got shape {local.shape}")
    inner = from_original_ids(mesh_x, np.arange(mesh_x.n_original))
    missing = np.flatnonzero(inner < 0)
    if missing.size:
        if file_vertices is not None and len(file_vertices) == mesh_x.n_original:
            pts = np.asarray(file_vertices, dtype=np.float64)[missing]
        else:
            pts = np.repeat(mesh_x.vertices.mean(axis=0, keepdims=True), missing.size, axis=0)
        _, near = cKDTree(mesh_x.vertices).query(pts)
        inner[missing] = near
    return to_original_ids(mesh_y, local[inner]).astype(np.int64)


def file_vertices(source, mesh: Mesh) -> np.ndarray | None:
    """Every vertex position of the file ``mesh`` came from, when it dropped some.

    None when nothing was dropped (not needed) or ``source`` is not a path.
    """
    if from_original_ids(mesh, np.arange(mesh.n_original)).min() >= 0:
        return None
    if not isinstance(source, str | Path):
        return None
    import trimesh

    return np.asarray(trimesh.load(source, process=False, force="mesh").vertices)


@dataclass(frozen=True, eq=False)
class Screened:
    """A dense map before its last step (:meth:`DenseMapper.screen`).

    Attributes
    ----------
    fm : ndarray or None
        The final functional map (``dense_k x dense_k``, Y's basis to X's) of the spectral
        methods; None for the landmark ones.
    points : ndarray of int64
        The map on ZoomOut's iteration points (:meth:`DenseMapper.subsamples`): for each point
        of X the index of its image among Y's points.
    orientation : int
        +1 / -1: what the orientation-aware fit of ``"oriented"`` asked for; 0 otherwise.
    full : ndarray or None
        The map on every vertex, when it is already known (landmark methods).
    shells : bool
        Whether :meth:`DenseMapper.finish` aligns the converted map by Smooth Shells
        (``"shells"``).
    """

    fm: np.ndarray | None
    points: np.ndarray
    orientation: int
    full: np.ndarray | None = None
    shells: bool = False


@dataclass(eq=False)
class DenseMapper:
    """Dense maps for the alignments of one pair (shared state: fields of Y, spectra).

    Build with :meth:`of`; :meth:`map` gives one alignment's map in file numbering.
    """

    sx: ShapeData
    sy: ShapeData
    n_x: int
    method: str
    k: int
    n_landmarks: int
    laplacian: str = "robust"
    shells_k: int = 150
    seed: int = 0
    file_vertices_x: np.ndarray | None = field(default=None, repr=False)
    cache: bool | str | Path | None = False
    timings: dict[str, float] = field(default_factory=dict)
    _fields: Fields | None = field(default=None, repr=False)
    _spectra: tuple[Spectrum, Spectrum] | None = field(default=None, repr=False)
    _fit: _pyfm.OrientedFit | None = field(default=None, repr=False)
    shells_refused: int = 0
    _shell_spectra: tuple[Spectrum, Spectrum] | None = field(default=None, repr=False)

    @classmethod
    def of(cls, sx: ShapeData, sy: ShapeData, cfg: Any, source_x=None) -> DenseMapper:
        """From a :class:`~qapcorr.correspondence.config.MatchConfig`'s dense settings.

        ``source_x`` (X's path) lets file vertices the loader dropped find their nearest kept
        vertex (:func:`to_file_numbering`).
        """
        return cls(sx, sy, cfg.n_x, cfg.dense_method, cfg.dense_k, cfg.dense_landmarks,
                   cfg.laplacian, cfg.shells_k, cfg.seed, file_vertices(source_x, sx.mesh),
                   cfg.cache)

    def field_y(self, v: int) -> np.ndarray:
        """Heat geodesics on scaled Y from vertex ``v`` (an FPS row when ``v`` is a sample)."""
        if self._fields is None:  # float32 like the FPS rows: many landmarks on large meshes
            self._fields = Fields(self.sy.heat.from_vertex, self.sy.distance_rows(), np.float32)
        return self._fields(v)

    def spectra(self) -> tuple[Spectrum, Spectrum]:
        """``dense_k`` eigenpairs of both scaled shapes, computed once (timed as ``lbo``),
        through the stage cache when ``cache`` says so (:func:`~qapcorr.shapes.prepare.
        cached_spectrum`)."""
        if self._spectra is None:
            if self.method == "shells" and self.k <= self.shells_k:
                # the shells need more of the same eigenpairs: solve once, keep the first k
                self._spectra = tuple(_first(s, self.k) for s in self.shell_spectra())
            else:
                self._spectra = self._eigenpairs(self.k, self.k)
        return self._spectra  # type: ignore[return-value]

    def shell_spectra(self) -> tuple[Spectrum, Spectrum]:
        """The eigenpairs ``"shells"`` needs, computed once like :meth:`spectra`'s."""
        from ._shells import y_basis_size

        if self._shell_spectra is None:
            self._shell_spectra = self._eigenpairs(self.shells_k, y_basis_size(self.shells_k))
        return self._shell_spectra

    def _eigenpairs(self, kx: int, ky: int) -> tuple[Spectrum, Spectrum]:
        t0 = time.perf_counter()
        out = tuple(s.spectrum if s.spectrum.k >= k else
                    cached_spectrum(s.scaled, k, kind=self.laplacian, seed=self.seed,
                                    cache=self.cache)
                    for s, k in ((self.sx, kx), (self.sy, ky)))
        self.timings["lbo"] = self.timings.get("lbo", 0.0) + time.perf_counter() - t0
        return out  # type: ignore[return-value]

    def map_local(self, y_vertices: np.ndarray, method: str | None = None,
                  orientation: int = 1) -> np.ndarray:
        """The dense map on mesh ids, seeded by ``x sample i -> y_vertices[i]`` (Y mesh ids).

        ``orientation`` (``"oriented"`` only): +1 for the orientation-preserving map, -1 for
        the reversing one.
        """
        return self.finish(self.screen(y_vertices, method, orientation))

    @property
    def orientations(self) -> tuple[int, ...]:
        """The orientations each seed is extended with: (+1, -1) for ``"oriented"``, else one
        map whatever its orientation (0)."""
        return (1, -1) if self.method in ORIENTED_METHODS else (0,)

    def screen(self, y_vertices: np.ndarray, method: str | None = None, orientation: int = 0
               ) -> Screened:
        """A dense map up to the last step: on ZoomOut's iteration points (the coarse samples)
        for the spectral methods, whole for the landmark ones.

        Parameters
        ----------
        y_vertices : ndarray of int, shape (n_x,)
            The seed: Y mesh vertex of each matching sample of X.
        method : str, optional
            Default: the mapper's.
        orientation : {1, -1, 0}
            What ``"oriented"`` asks of its fit (0 there means +1); ignored by the others.
        """
        method = method or self.method
        if method not in DENSE_METHODS:
            raise ValueError(f"dense method must be one of {', '.join(DENSE_METHODS)}, got "
                             f"{method!r}")
        if orientation not in (1, -1, 0):
            raise ValueError(f"orientation must be 1, -1 or 0, got {orientation!r}")
        y = np.asarray(y_vertices, dtype=np.int64)
        if method in ORIENTED_METHODS:
            scr = self._oriented(y, -1 if orientation < 0 else 1, method == "bijective")
            return dataclasses.replace(scr, shells=True) if method == "shells" else scr
        p2p = self._landmarks(y, second_round=method.startswith("landmarks2"))
        if not method.endswith("zoomout"):
            return Screened(None, self.points(p2p), 0, p2p)
        spec_x, spec_y = self.spectra()
        ey, ex = spec_y.evecs[:, :self.k], spec_x.evecs[:, :self.k]
        fm = _pyfm.p2p_to_fm(p2p, ey[:, :ZOOMOUT_K0], ex[:, :ZOOMOUT_K0], mass_x=spec_x.mass)
        return self._zoomout(fm, 0)

    def finish(self, screened: Screened) -> np.ndarray:
        """The dense map on every vertex of X (mesh ids of Y) of a :meth:`screen` result."""
        if screened.full is not None:
            return screened.full
        spec_x, spec_y = self.spectra()
        p2p = _pyfm.fm_to_p2p(screened.fm, spec_y.evecs[:, :self.k], spec_x.evecs[:, :self.k])
        return self._shells(p2p, screened.orientation) if screened.shells else p2p

    def points(self, p2p: np.ndarray) -> np.ndarray:
        """A whole dense map read on the iteration points: for each point of X its image's
        geodesically nearest point of Y (index into Y's points)."""
        px, py = self.subsamples()
        rows = np.flatnonzero(np.isin(self.sy.samples.indices, py))
        if rows.size == py.size:  # Y's points are its coarse samples: their rows are known
            return np.argmin(self.sy.samples.distances[rows][:, p2p[px]], axis=0)
        _, idx = cKDTree(self.sy.scaled.vertices[py]).query(self.sy.scaled.vertices[p2p[px]])
        return np.asarray(idx, dtype=np.int64)

    def subsamples(self) -> tuple[np.ndarray, np.ndarray]:
        """ZoomOut's iteration points of X and of Y (:meth:`_subsample`)."""
        return self._subsample(self.sx), self._subsample(self.sy)

    def _landmarks(self, y: np.ndarray, second_round: bool) -> np.ndarray:
        rows_x = self.sx.samples.distances[:self.n_x]
        p2p = landmark_map(rows_x, self._seed_fields(y))
        if second_round:
            m = min(self.n_landmarks, len(self.sx.samples.indices))
            if m > self.n_x:
                images = p2p[self.sx.samples.indices[:m]]
                # the matched pairs stay landmarks: they are the best-known points
                images[:self.n_x] = y
                p2p = landmark_map(self.sx.samples.distances[:m], self._seed_fields(images))
        return p2p

    def _seed_fields(self, y: np.ndarray) -> np.ndarray:
        return np.stack([self.field_y(v) for v in y])

    def _oriented(self, y: np.ndarray, orientation: int, bijective: bool = False) -> Screened:
        """Orientation-aware fit on the seed's distance functions, then ZoomOut (or its
        bijective variant, :mod:`~qapcorr.correspondence._discrete`)."""
        if self._fit is None:
            spec_x, spec_y = self.spectra()
            # the distance functions from the matched points: comparable on the two shapes
            # whatever the eigenfunctions' signs, exactly as good as the seed
            dx = np.asarray(self.sx.samples.distances[:self.n_x], dtype=np.float64).T
            self._fit = _pyfm.OrientedFit(self.sx.scaled, spec_x, self.sy.scaled, spec_y, dx)
        dy = np.asarray(self._seed_fields(y), dtype=np.float64).T
        fm = self._fit.fit(dy, min(ORIENTED_K0, self.k - 1), reversing=orientation < 0,
                           key=y.tobytes())
        if not bijective:
            return self._zoomout(fm, orientation)
        from ._discrete import bijective_zoomout

        spec_x, spec_y = self.spectra()
        px, py = self.subsamples()
        fm, points = bijective_zoomout(fm, spec_y.evecs[py, :self.k], spec_x.evecs[px, :self.k],
                                       self.k)
        return Screened(fm, points, orientation)

    def _shells(self, p2p: np.ndarray, orientation: int) -> np.ndarray:
        """Smooth-Shells alignment of the converted map (timed as ``shells``). Refused (the
        converted map kept, ``shells_refused`` counted) when its faces keep the requested
        orientation less consistently than the converted map's by more than
        :data:`SHELLS_GUARD` (:func:`~qapcorr.correspondence.orientation.face_orientation`):
        the alignment turned a region of the surface over."""
        from ._shells import shells_refine
        from .orientation import face_orientation

        spec_x, spec_y = self.shell_spectra()
        t0 = time.perf_counter()
        x, y = self.sx.scaled, self.sy.scaled
        o = -1 if orientation < 0 else 1
        out = shells_refine(p2p, x.vertices, x.faces, spec_x, y.vertices, y.faces, spec_y,
                            k_max=self.shells_k, k_min=min(SHELLS_K_MIN, self.shells_k),
                            points=self.subsamples(), orientation=o)
        if o * face_orientation(x, y, out) < o * face_orientation(x, y, p2p) - SHELLS_GUARD:
            self.shells_refused += 1
            out = p2p
        self.timings["shells"] = self.timings.get("shells", 0.0) + time.perf_counter() - t0
        return out

    def _zoomout(self, fm: np.ndarray, orientation: int) -> Screened:
        spec_x, spec_y = self.spectra()
        ey, ex = spec_y.evecs[:, :self.k], spec_x.evecs[:, :self.k]
        fm, sub = _pyfm.zoomout(fm, ey, ex, self.k, subsample=self.subsamples())
        return Screened(fm, sub, orientation)

    def _subsample(self, s: ShapeData) -> np.ndarray:
        """ZoomOut's iteration points: the coarse FPS samples, or a seeded random set of
        :data:`_ZOOMOUT_SUBSAMPLE` vertices when there are fewer (sign-free descriptors)."""
        if len(s.samples.indices) >= _ZOOMOUT_MIN_SUBSAMPLE:
            return s.samples.indices
        n = s.scaled.n_vertices
        if n <= _ZOOMOUT_SUBSAMPLE:
            return np.arange(n)
        return np.sort(np.random.default_rng(self.seed).choice(n, _ZOOMOUT_SUBSAMPLE,
                                                                replace=False))

    def map(self, y_vertices: np.ndarray, method: str | None = None, orientation: int = 1
            ) -> np.ndarray:
        """:meth:`map_local` in file numbering (length ``mesh_x.n_original``, file ids of Y)."""
        return to_file_numbering(self.map_local(y_vertices, method, orientation), self.sx.mesh,
                                 self.sy.mesh, self.file_vertices_x)


def _first(spec: Spectrum, k: int) -> Spectrum:
    """The first ``k`` eigenpairs of ``spec``."""
    return dataclasses.replace(spec, evals=spec.evals[:k], evecs=spec.evecs[:, :k])


# ----------------------------------------------------------------------------- files
def write_dense(path, dense: np.ndarray) -> Path:
    """Write a dense map as a ``.vts`` file: line ``i`` = 1-based Y vertex of X's vertex ``i``.

    Atomic: the lines go to a temporary file in the same folder, renamed over ``path`` only once
    complete, so a failure never leaves a partial file (nor replaces an old one).
    """
    import os
    import tempfile

    path = Path(path)
    d = np.asanyarray(dense)
    if d.ndim != 1 or not np.issubdtype(d.dtype, np.integer) or (d.size and d.min() < 0):
        raise ValueError(f"a dense map is a 1-D array of 0-based vertex ids, got shape "
                         f"{d.shape} and dtype {d.dtype}")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write("".join(f"{int(v) + 1}\n" for v in d))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_dense(path) -> np.ndarray:
    """Read a dense map written by :func:`write_dense` (any ``.vts``) -> 0-based int64 ids."""
    from .evaluation import load_vts

    return load_vts(path)


def check_dense_dir(folder) -> Path:
    """Create ``folder`` if needed and check that files can be written in it.

    Raises
    ------
    OSError
        One line naming the folder (the CLI turns it into exit code 2 before any work).
    """
    import tempfile

    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise OSError(f"--dense: cannot write in {folder}: {exc.strerror or exc}") from None
    return folder


def write_dense_maps(folder, alignments) -> list[Path]:
    """``folder/<kind>.vts`` for each alignment with a dense map (``alternative-1``, ...)."""
    folder = Path(folder)
    out, n_alt = [], 0
    for a in alignments:
        if getattr(a, "dense", None) is None:
            continue
        name = a.kind
        if name == "alternative":
            n_alt += 1
            name = f"alternative-{n_alt}"
        out.append(write_dense(folder / f"{name}.vts", a.dense))
    return out
