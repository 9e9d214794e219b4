"""Partial shapes: a part (a cut or holey scan) matched into the full shape it was taken from.

Every stage of :func:`qapcorr.match_shapes` compares two complete surfaces: the Laplace--Beltrami
eigenfunctions of a part are not those of the whole (its boundary changes them), so their signs
and the dense functional maps built on them mislead. :func:`match_partial` keeps what a part
shares with the whole -- geodesic distances between points away from the cut -- and proceeds as
follows (both shapes scaled by √area(full), so distances compare):

1. **Samples.** ``n_x`` farthest-point samples of the part, taken only at least
   :data:`BOUNDARY_MARGIN` from its boundary (distances near a cut are the ones a part changes),
   and ``n_y`` of the full shape.
2. **Hypotheses.** Local optima of the injective IQP (Eq. 8: distinct images) on the paper's
   distortion term ``|d_part - d_full|`` (Eq. 10): one tabu search per weight of
   :data:`HKS_WEIGHTS` (that weight times a heat-kernel-signature cost at times fixed by the
   full shape's spectrum and shared by both; 0: the distortion alone), and a descent from
   each of :data:`ANCHOR_TRIPLES` starts: the images of the part's three first samples (the
   farthest apart) that keep their three distances best, every other sample placed by its
   distances to those three. Three points fix a map's orientation, so the starts hold the
   direct and the mirrored placement of every region; a single search settles in one basin,
   and on a part the distortion of the wrong basin is often as low.
3. **Vertex images.** The :data:`REFINED_HYPOTHESES` local optima of lowest objective are
   refined off the full shape's samples: each sample in turn moves to the full-shape vertex
   (not taken by another) whose distances to the other images fit its own distances best,
   until no image moves (at most :data:`REFINE_SWEEPS` sweeps). A sample grid of 120 points
   leaves each image up to 0.02 √area away from its true point, and that noise hides the
   difference between the true map and a reflected one; at vertex resolution it shows.
   Each refined map is extended to every part vertex by a landmark embedding: a vertex takes
   the full-shape vertex whose geodesic distances to the images are nearest its own distances
   to the samples (distances away from the cut are what survives on a part). The map kept
   (step 4) is computed once more from every interior point and its image.
4. **Choice.** Each dense map's plausibility is the distortion of the geodesic distances among
   :data:`FRESH_POINTS` other interior points of the part (points the IQPs never saw). When
   the most plausible map reverses the orientation, it is also composed with the full
   shape's intrinsic symmetry (:func:`intrinsic_symmetry`) at every vertex (source
   ``"mirrored"``). Kept: the orientation-preserving map of lowest distortion within
   :data:`PLAUSIBLE` of the lowest (face orientation, :func:`~.orientation.face_orientation`:
   ≈ +1 direct, ≈ -1 mirrored); else the composed one; else the most plausible.
5. **Region.** The full shape's vertices within :data:`REGION_EDGES` of the part's mean edge
   lengths of the map's images (along the full shape's edges): the covered region.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..core.problem import QAPProblem
from ..shapes.distances import HeatGeodesics, graph_geodesics
from ..shapes.mesh import Mesh, from_original_ids, to_original_ids
from ..shapes.prepare import as_mesh, cached_spectrum
from ..shapes.sampling import fps
from .dense import to_file_numbering
from .orientation import face_orientation

__all__ = ["match_partial", "PartialMatch", "PartialHypothesis", "covered_region",
           "region_radius", "intrinsic_symmetry", "landmark_map"]

#: Samples on the part and on the full shape.
N_X, N_Y = 20, 120
#: Part samples lie at least this far (in √area(full)) from the part's boundary.
BOUNDARY_MARGIN = 0.05
#: The hypotheses' weights of the signature cost against the distortion term (both
#: max-normalised, as in Eq. 11; 0: the distortion alone).
HKS_WEIGHTS = (0.0, 1.0)
#: Eigenpairs of each shape for the signature; its longest time is ``4 ln 10 / λ_HKS_BAND``.
HKS_EIGS, HKS_BAND, HKS_TIMES = 100, 20, 8
#: Eigenfunctions whose signs the full shape's intrinsic symmetry is searched over, and the
#: vertices that score each sign combination.
SYMMETRY_EIGS, SYMMETRY_QUERIES = 8, 500
#: A hypothesis whose distortion is within this factor of the lowest counts as equally
#: plausible; among those the orientation-preserving one is kept (a half body fits either
#: half of the whole as well: only the orientation tells the direct map from the mirrored).
PLAUSIBLE = 1.25
#: Interior points of the part that score each hypothesis' dense map.
FRESH_POINTS = 15
#: The covered region's radius around the images, in mean edge lengths of the part.
REGION_EDGES = 2.0
#: Tabu moves per signature weight's IQP: a fixed count, so the map does not depend on the
#: machine's load (a time limit only caps it).
TABU_ITERATIONS = 20_000
#: Image triples of the part's three first samples, each the start of one descent.
ANCHOR_TRIPLES = 200
#: Local optima (lowest objective first) whose images are refined to vertices and scored.
REFINED_HYPOTHESES = 24
#: Sweeps of the vertex refinement at most.
REFINE_SWEEPS = 4
#: A part may exceed the whole's area by this factor (remeshing), not more.
AREA_SLACK = 1.05


@dataclass(frozen=True)
class PartialHypothesis:
    """One local optimum of :func:`match_partial`'s IQPs and its dense map's plausibility.

    ``source``: ``"tabu"`` (a tabu search with signature weight ``hks_weight``), ``"anchor"``
    (a descent from an anchor start) or ``"mirrored"`` (the most plausible map composed with
    the full shape's symmetry); ``objective``: the distortion IQP's value at the samples.
    """

    hks_weight: float
    source: str
    objective: float
    distortion: float  # mean |d_part - d_full| / mean d_part over the fresh points
    orientation: float


@dataclass(frozen=True, eq=False)
class PartialMatch:
    """A part matched into a full shape (see :func:`match_partial`).

    Attributes
    ----------
    part, full : Mesh
    pairs : ndarray of int64, shape (n_x, 2)
        Sample correspondences ``(part file id, full file id)``.
    dense : ndarray of int64, shape (part.n_original,)
        The full shape's file id for every vertex of the part's file.
    mask : ndarray of bool, shape (full.n_original,)
        The full shape's file vertices the part covers.
    orientation : float
        Face orientation of the dense map: ≈ +1 the direct map, ≈ -1 the mirrored one.
    hypotheses : list of PartialHypothesis
        Every IQP; ``kept`` indexes the one whose map this is.
    """

    part: Mesh
    full: Mesh
    pairs: np.ndarray
    dense: np.ndarray
    mask: np.ndarray
    orientation: float
    hypotheses: list[PartialHypothesis]
    kept: int
    area_ratio: float
    timings: dict = field(default_factory=dict)

    @property
    def mirrored(self) -> bool:
        """True when the kept map reverses the orientation (the mirrored map)."""
        return self.orientation < 0

    def to_dict(self) -> dict:
        """JSON-ready summary (``partial: true``; the dense map and mask are not included)."""
        return {"partial": True, "part": self.part.name, "full": self.full.name,
                "area_ratio": self.area_ratio, "pairs": self.pairs.tolist(),
                "orientation": self.orientation, "mirrored": self.mirrored,
                "covered_vertices": int(self.mask.sum()), "kept": self.kept,
                "hypotheses": [vars(h) for h in self.hypotheses], "timings": self.timings}


def covered_region(mesh: Mesh, points, radius: float) -> np.ndarray:
    """Mask of ``mesh``'s vertices within ``radius`` (along edges) of the vertices ``points``."""
    dist, _ = graph_geodesics(mesh, np.unique(np.asarray(points, dtype=np.int64)),
                              return_nearest=True)
    return dist <= radius


def region_radius(part: Mesh) -> float:
    """The covered region's radius: :data:`REGION_EDGES` mean edge lengths of ``part``."""
    edges = part.vertices[part.faces] - part.vertices[np.roll(part.faces, 1, axis=1)]
    return REGION_EDGES * float(np.linalg.norm(edges, axis=2).mean())


def _interior_samples(heat: HeatGeodesics, interior: np.ndarray, start: int, n: int
                      ) -> tuple[list[int], np.ndarray]:
    """Farthest-point samples among the ``interior`` vertices and their distance rows (not
    :func:`~qapcorr.shapes.sampling.fps`: it picks among every vertex, and near a cut the
    part's distances are not the whole's)."""
    samples, rows = [start], [heat.from_vertex(start)]
    near = rows[0].copy()
    for _ in range(n - 1):
        v = int(np.argmax(np.where(interior, near, -1.0)))
        samples.append(v)
        rows.append(heat.from_vertex(v))
        near = np.minimum(near, rows[-1])
    return samples, np.asarray(rows)


def _signature(spec, times, idx) -> np.ndarray:
    return np.log((spec.evecs[idx] ** 2) @ np.exp(-np.outer(spec.evals, times)))


def _check(part: Mesh, full: Mesh, n_x, n_y, time_limit) -> None:
    for name, v, low in (("n_x", n_x, 3), ("n_y", n_y, 3)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
    if n_y < n_x:
        raise ValueError(f"n_y ({n_y}) must be >= n_x ({n_x}): the part's samples take "
                         "distinct points of the full shape")
    if n_x > part.n_vertices or n_y > full.n_vertices:
        raise ValueError(f"too many samples: n_x={n_x} of {part.n_vertices} part vertices, "
                         f"n_y={n_y} of {full.n_vertices} full-shape vertices")
    if part.area > AREA_SLACK * full.area:
        raise ValueError(f"the part ({part.name}, area {part.area:.4g}) is larger than the "
                         f"full shape ({full.name}, area {full.area:.4g}): pass the part "
                         "first and the whole second")
    if time_limit is not None and not (isinstance(time_limit, int | float) and time_limit > 0):
        raise ValueError(f"time_limit must be a positive number of seconds, got {time_limit!r}")


def match_partial(part, full, *, n_x: int = N_X, n_y: int = N_Y,
                  iterations: int = TABU_ITERATIONS, time_limit: float | None = None,
                  seed: int = 0,
                  hks_weights: tuple[float, ...] = HKS_WEIGHTS,
                  cache=True) -> PartialMatch:
    """Match a partial shape into the full shape it was taken from (see the module docstring).

    Parameters
    ----------
    part, full : str, Path or mesh
        The part (a cut, a holey or single-view scan) and the whole.
    n_x, n_y : int
        Samples on the part (interior) and on the full shape.
    iterations : int
        Tabu moves per signature weight's IQP (``tabu`` and the descents are heuristics, so
        no IQP here is proven).
    time_limit : float, optional
        Seconds per search at most (stops it earlier; the map then depends on the machine's
        speed).
    seed : int
    hks_weights : tuple of float
        One tabu search per weight of the signature cost (0: the distortion alone).
    cache : bool or path
        The stage cache for the full shape's eigenpairs (as in ``match_shapes``).

    Returns
    -------
    PartialMatch

    Raises
    ------
    ValueError
        A bad setting, or a part larger than the whole.
    """
    t0 = time.perf_counter()
    part, full = as_mesh(part, "part"), as_mesh(full, "full")
    _check(part, full, n_x, n_y, time_limit)
    if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer) \
            or iterations < 1:
        raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
    if not hks_weights or any(not np.isfinite(w) or w < 0 for w in hks_weights):
        raise ValueError(f"hks_weights must be non-negative numbers, got {hks_weights!r}")
    data = _prepare(part, full, n_x, n_y, seed, cache)
    t_prep = time.perf_counter() - t0
    optima = _local_optima(data, hks_weights, (iterations, time_limit), seed)
    hyps, maps = [], []
    for key in sorted(optima, key=lambda k: optima[k][2])[:REFINED_HYPOTHESES]:
        images, rows = _vertex_images(data, np.asarray(key))
        local = landmark_map(data.RX, rows)
        hyps.append(PartialHypothesis(*optima[key], *_plausibility(data, local)))
        maps.append((local, images, rows))
    best = int(np.argmin([h.distortion for h in hyps]))
    if hyps[best].orientation < 0:
        # the most plausible map reverses: composed with the symmetry it is a direct map of
        # the same distortion when the symmetry is an isometry
        mirror = intrinsic_symmetry(data.spectrum, seed=seed)
        local = mirror[maps[best][0]]
        hyps.append(PartialHypothesis(hyps[best].hks_weight, "mirrored",
                                      hyps[best].objective, *_plausibility(data, local)))
        maps.append((local, mirror[maps[best][1]], None))
    kept = _choose(hyps)
    local, images, rows = maps[kept]
    local = _refined(data, local, images, rows)
    mask_local = covered_region(data.F, local, region_radius(data.P))
    mask = np.zeros(full.n_original, dtype=bool)
    inner = from_original_ids(full, np.arange(full.n_original))
    mask[inner >= 0] = mask_local[inner[inner >= 0]]
    pairs = np.stack([to_original_ids(part, np.asarray(data.xs)),
                      to_original_ids(full, images)], 1)
    return PartialMatch(part, full, pairs.astype(np.int64), to_file_numbering(local, part, full),
                        mask, hyps[kept].orientation, hyps, kept, float(part.area / full.area),
                        {"prepare": t_prep, "total": time.perf_counter() - t0})


@dataclass(frozen=True, eq=False)
class _Prepared:
    """What every hypothesis of one pair shares (both shapes scaled by √area(full))."""

    P: Mesh
    F: Mesh
    hf: HeatGeodesics
    xs: list[int]  # the part's samples
    RX: np.ndarray  # their distance rows on the part
    DX: np.ndarray
    fresh: list[int]  # the part's scoring points
    RF: np.ndarray  # their distance rows on the part
    DF: np.ndarray  # their distances among themselves
    ys: np.ndarray  # the full shape's samples
    RY: np.ndarray  # their distance rows on the full shape
    DY: np.ndarray
    B: np.ndarray  # the signature cost (n_x, n_y)
    spectrum: object  # the full shape's eigenpairs


def _prepare(part: Mesh, full: Mesh, n_x: int, n_y: int, seed: int, cache) -> _Prepared:
    s = 1.0 / np.sqrt(full.area)
    P, F = part.scaled(s), full.scaled(s)
    hp, hf = HeatGeodesics(P), HeatGeodesics(F)
    edge = P.boundary_edges()
    if edge.size:
        margin = graph_geodesics(P, np.unique(edge.ravel()), return_nearest=True)[0]
    else:
        margin = np.full(P.n_vertices, np.inf)
    interior = margin > BOUNDARY_MARGIN
    if interior.sum() < n_x + FRESH_POINTS:  # a small part: the inner half
        interior = margin >= np.median(margin)
    xs, rows = _interior_samples(hp, interior, int(np.argmax(margin)), n_x + FRESH_POINTS)
    xs, fresh, RX, RF = xs[:n_x], xs[n_x:], rows[:n_x], rows[n_x:]
    fy = fps(F, n_y, solver=hf, seed=seed)
    RY = fy.distances
    sx, sy = cached_spectrum(P, HKS_EIGS, cache=False), cached_spectrum(F, HKS_EIGS, cache=cache)
    lam = sy.evals[1:]
    times = np.geomspace(4 * np.log(10) / lam[-1], 4 * np.log(10) / lam[HKS_BAND - 1], HKS_TIMES)
    B = np.linalg.norm(_signature(sx, times, xs)[:, None, :]
                       - _signature(sy, times, fy.indices)[None, :, :], axis=2)
    return _Prepared(P, F, hf, xs, RX, 0.5 * (RX[:, xs] + RX[:, xs].T), fresh, RF, RF[:, fresh],
                     fy.indices, RY, 0.5 * (RY[:, fy.indices] + RY[:, fy.indices].T), B, sy)


def _local_optima(d: _Prepared, weights, budget: tuple, seed: int) -> dict:
    """Distinct local optima of the injective IQPs: assignment (tuple) -> ``(hks_weight,
    source, objective)``, the objective that of the distortion term alone (one scale for all).
    ``budget``: tabu moves and seconds per search."""
    import qapcorr

    iterations, time_limit = budget
    base = QAPProblem.from_metric(d.DX, d.DY, None, lam=1.0, constraints="injective")
    out = {}
    for start in _anchor_starts(d, ANCHOR_TRIPLES):
        r = qapcorr.solve(base, "local-search", time_limit=time_limit, seed=seed,
                          assignment=start)
        out.setdefault(tuple(r.assignment), (0.0, "anchor", float(r.objective)))
    for w in weights:
        # Eq. 11 with both terms max-normalised: b + λ Q, the signature's weight w = 1 / λ
        prob = base if w == 0 else QAPProblem.from_metric(d.DX, d.DY, d.B, lam=1.0 / w,
                                                          constraints="injective")
        r = qapcorr.solve(prob, "tabu", time_limit=time_limit, seed=seed,
                          iterations=int(iterations))
        out[tuple(r.assignment)] = (float(w), "tabu", float(base.objective(r.assignment)))
    return out


def _anchor_starts(d: _Prepared, n: int) -> list[np.ndarray]:
    """Starts from the ``n`` image triples of the part's samples 0, 1, 2 (the first farthest
    points) whose three distances fit best; every other sample goes, distinct images cheapest
    first, to the full-shape sample whose distances to the triple fit its own."""
    D, DY = d.DX, d.DY
    fit = (np.abs(D[0, 1] - DY)[:, :, None] + np.abs(D[0, 2] - DY)[:, None, :]
           + np.abs(D[1, 2] - DY)[None, :, :])  # fit[j, k, l]: samples 0, 1, 2 -> j, k, l
    m = np.arange(len(DY))
    fit[m, m, :] = fit[m, :, m] = fit[:, m, m] = np.inf
    starts = []
    for flat in np.argsort(fit, axis=None)[:n]:
        triple = np.unravel_index(flat, fit.shape)
        cost = sum(np.abs(D[:, t][:, None] - DY[j][None, :]) for t, j in enumerate(triple))
        starts.append(_greedy_distinct(cost))
    return starts


def _greedy_distinct(cost: np.ndarray) -> np.ndarray:
    """Rows to distinct columns, the cheapest (row, column) pairs first."""
    out = np.full(cost.shape[0], -1)
    taken = np.zeros(cost.shape[1], dtype=bool)
    for flat in np.argsort(cost, axis=None, kind="stable"):
        i, j = divmod(int(flat), cost.shape[1])
        if out[i] < 0 and not taken[j]:
            out[i], taken[j] = j, True
    return out


def _vertex_images(d: _Prepared, assignment: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The samples' images moved off the sample grid (see the module docstring, step 3), from
    ``assignment`` (the full-shape sample of each part sample): coordinate descent on the
    distortion over all full-shape vertices, distinct images. Returns the images (mesh ids)
    and their distance rows."""
    images = d.ys[assignment].astype(np.int64)
    rows = d.RY[assignment].copy()  # the grid's own rows: no heat solve until a sample moves
    n = len(images)
    for _ in range(REFINE_SWEEPS):
        moved = False
        for i in range(n):
            others = np.arange(n) != i
            cost = np.abs(d.DX[i, others][:, None] - rows[others]).sum(axis=0)
            cost[images[others]] = np.inf
            v = int(np.argmin(cost))
            if v != images[i]:
                images[i], rows[i], moved = v, d.hf.from_vertex(v), True
        if not moved:
            break
    return images, rows


def _plausibility(d: _Prepared, local: np.ndarray) -> tuple[float, float]:
    """``(distortion, orientation)`` of a dense map (mesh ids): the mean |d_part - d_full|
    among the scoring points over their mean distance, and the face orientation."""
    im = local[d.fresh]
    DFy = np.asarray([d.hf.from_vertex(int(v)) for v in im])[:, im]
    return (float(np.abs(d.DF - DFy).mean() / d.DF.mean()),
            float(face_orientation(d.P, d.F, local)))


def intrinsic_symmetry(spec, *, seed: int = 0) -> np.ndarray:
    """The full shape's reflective intrinsic symmetry: vertex -> its mirror (mesh ids).

    A reflective isometry maps each (simple) eigenfunction to itself or its negative, so the
    sign flip ``s`` of the first :data:`SYMMETRY_EIGS` eigenfunctions (scaled by
    ``1/√λ``: the global point signature, Rustamov 2007) that carries the embedding best onto
    itself, other than no flip, is the symmetry (Ovsjanikov et al. 2008); each vertex goes
    to its nearest neighbour in the flipped embedding. The flips are scored on
    :data:`SYMMETRY_QUERIES` random vertices.
    """
    import itertools

    k = min(SYMMETRY_EIGS, spec.evecs.shape[1] - 1)
    E = spec.evecs[:, 1:k + 1] / np.sqrt(spec.evals[1:k + 1])
    tree = cKDTree(E)
    q = np.random.default_rng(seed).choice(len(E), min(SYMMETRY_QUERIES, len(E)), replace=False)
    flips = [np.array(f) for f in itertools.product((1.0, -1.0), repeat=k)][1:]
    cost = [tree.query(E[q] * f, k=1)[0].mean() for f in flips]
    return tree.query(E * flips[int(np.argmin(cost))], k=1)[1]


def _choose(hyps: list[PartialHypothesis]) -> int:
    """The hypothesis to keep: the orientation-preserving one of lowest distortion among the
    plausible (:data:`PLAUSIBLE`); else, when the most plausible map reverses, its composition
    with the symmetry (source ``"mirrored"``); else the most plausible."""
    low = min(h.distortion for h in hyps)
    direct = [t for t, h in enumerate(hyps)
              if h.distortion <= PLAUSIBLE * low and h.orientation > 0]
    if direct:
        return min(direct, key=lambda t: hyps[t].distortion)
    mirrored = [t for t, h in enumerate(hyps) if h.source == "mirrored"]
    return mirrored[0] if mirrored else int(np.argmin([h.distortion for h in hyps]))


def _refined(d: _Prepared, local: np.ndarray, images: np.ndarray, rows) -> np.ndarray:
    """The landmark map again from every interior point: the samples at their ``images``
    (distance ``rows``, or ``None`` to compute them) and the scoring points at their images
    under ``local`` (more landmarks, on vertices)."""
    if rows is None:
        rows = [d.hf.from_vertex(int(v)) for v in images]
    fresh = [d.hf.from_vertex(int(v)) for v in local[d.fresh]]
    return landmark_map(np.vstack([d.RX, d.RF]), np.vstack([rows, fresh]))


def landmark_map(RX: np.ndarray, RY: np.ndarray) -> np.ndarray:
    """Each X vertex -> the Y vertex whose distances to the landmarks' images (rows of ``RY``)
    are nearest its own distances to the landmarks (rows of ``RX``, in the same order)."""
    _, local = cKDTree(RY.T).query(RX.T, k=1)
    return local
