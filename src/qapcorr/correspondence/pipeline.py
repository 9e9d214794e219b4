"""The paper's pipeline end to end: two meshes in, one alignment per symmetry out.

Stages (each a plain function in :mod:`qapcorr.shapes`, so any one can be run alone):

1. load and validate the meshes, scale both to unit area (``scale="area"``, the default), to
   unit geodesic diameter (``scale="diameter"``, the paper's choice) or to unit mean geodesic
   distance between the coarse samples (``scale="mean-distance"``);
2. Laplace--Beltrami eigenpairs (:func:`qapcorr.shapes.spectral.spectrum`);
3. farthest-point sampling in heat-method geodesic distance, ``N₁`` coarse samples per shape; the
   matching samples are the first ``n_x`` (``n_y``) of them (FPS is greedy, so they are exactly
   the ``n``-sample FPS);
4. sign sequences from the coarse samples (:mod:`qapcorr.correspondence.signs`, Sec. 5.3);
5. for each kept sign sequence one problem ``QAPProblem.from_metric(D_X, D_Y, b, lam)`` with
   ``b`` the L2 distance of the sign-corrected eigenfunctions (Eq. 9) and ``C = |D_X - D_Y|``
   (Eq. 10), both max-normalised (Eq. 11), solved with :func:`qapcorr.solve`;
6. (``refine=True``, the default; not in the paper) each matched y moved from its sample to the
   nearby vertex of Y that lowers the same objective on vertices (:mod:`qapcorr.correspondence.refine`).

The alignments come out as ``primary`` then ``symmetric``: the orientation test of
:func:`qapcorr.correspondence.signs.orientation_score` (which uses the face winding) puts the
orientation-preserving sign sequence first. Intrinsically the direct and the mirrored map are
equally good, so this is the only thing that tells them apart; it needs both meshes to have
consistent (e.g. outward) winding.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.pairwise import MetricDistortion
from ..core.problem import QAPProblem
from ..core.result import Result
from ..shapes.descriptors import descriptor_distance, get_descriptor
from ..shapes.distances import SPECTRAL_METRICS, get_metric
from ..shapes.mesh import from_original_ids, to_original_ids
from ..shapes.prepare import (
    ShapeData,
    as_mesh,
    check_scale,
    check_workers,
    prepare_shape,
    prepare_shapes,
)
from ..shapes.spectral import LAPLACIANS, Spectrum
from .refine import Fields, RefineResult, distortion, refine_matches
from .signs import (
    SignEstimate,
    estimate_sign_sequences,
    orientation_score,
    orientation_tensor,
)

__all__ = ["match_shapes", "MatchResult", "Alignment", "ShapeData", "prepare_shape",
           "prepare_shapes", "build_problem", "as_mesh"]

#: Orientation scores below this magnitude are treated as uninformative.
ORIENTATION_MIN = 0.2

#: How much less consistent (relative coarse distortion) a mirrored sequence may be and still be
#: added as the symmetric alignment (see :func:`_mirror_partner`).
MIRROR_TOLERANCE = 0.3

#: Number of eigenpairs used by the spectral metrics (commute time, diffusion).
SPECTRAL_METRIC_EIGS = 51

#: Per-solver default options for the IQPs (none today: the default solver, ``pruned-milp``,
#: already proves optima with label pruning -- 5-10x faster than plain ``milp`` on the shape
#: problems whose LP relaxation is not tight, e.g. tosca_r5k cat: 36 s instead of 222 s).
DEFAULT_SOLVER_OPTIONS: dict[str, dict[str, Any]] = {}


@dataclass(eq=False)
class Alignment:
    """One correspondence (one sign sequence).

    Attributes
    ----------
    kind : str
        ``"primary"``, ``"symmetric"`` or ``"alternative"``.
    signs : tuple of int or None
        Sign sequence applied to Y's eigenfunctions (None for sign-free descriptors).
    support : int
        Clusters that voted for the sequence (0 when the descriptor needs no signs).
    pairs : ndarray of int64, shape (n_x, 2)
        ``(vertex of X, vertex of Y)``, ids of the input files.
    assignment : ndarray of int64, shape (n_x,)
        Index into the Y samples for each X sample.
    dis_l, dis_q, dis : float
        Objective pieces of the normalised problem.
    status : str
        Solver status.
    gap : float or None
    time_s : float
        Solver wall time.
    orientation : float
        Orientation score of the sign sequence (+1 preserving, -1 reversing).
    result : Result
        The solver's full result.
    pairs_iqp : ndarray of int64, shape (n_x, 2)
        The IQP's pairs (matched samples), before refinement; equal to ``pairs`` without it.
    refinement : RefineResult or None
        The vertex-level refinement (:mod:`qapcorr.correspondence.refine`), when it ran.
    metrics : dict
        Filled by :func:`qapcorr.correspondence.evaluation.evaluate_match` (``geodesic_error``...).
    """

    kind: str
    signs: tuple[int, ...] | None
    support: int
    pairs: np.ndarray
    assignment: np.ndarray
    dis_l: float
    dis_q: float
    dis: float
    status: str
    gap: float | None
    time_s: float
    orientation: float
    result: Result
    pairs_iqp: np.ndarray | None = None
    refinement: RefineResult | None = None
    metrics: dict[str, float] = field(default_factory=dict)

    def __post_init__(self):
        if self.pairs_iqp is None:
            self.pairs_iqp = self.pairs

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the CLI's alignment record)."""
        d = {
            "kind": self.kind,
            "signs": None if self.signs is None else list(self.signs),
            "support": self.support,
            "pairs": self.pairs.tolist(),
            "dis_l": self.dis_l,
            "dis_q": self.dis_q,
            "dis": self.dis,
            "status": self.status,
            "gap": self.gap,
            "time_s": self.time_s,
            "orientation": self.orientation,
        }
        if self.refinement is not None:
            d["pairs_iqp"] = self.pairs_iqp.tolist()
            d["refinement"] = self.refinement.to_dict()
        d.update(self.metrics)
        return d


@dataclass(eq=False)
class MatchResult:
    """Output of :func:`match_shapes`.

    Attributes
    ----------
    alignments : list of Alignment
        ``primary`` first, then ``symmetric``, then any others.
    timings : dict
        Seconds: ``load``, ``lbo``, ``geodesics``, ``sampling`` (each summed over the two
        shapes), ``prepare`` (wall time of those three stages), ``signs``, ``iqp`` and ``refine``
        (lists, one per alignment), ``total``.
    x, y : ShapeData
        Per-shape data (meshes, spectra, samples).
    samples_x, samples_y : ndarray of int64
        Matching samples, ids of the input files.
    signs : SignEstimate or None
        The sign estimation (None for sign-free descriptors).
    params : dict
        The parameters of the run.
    """

    alignments: list[Alignment]
    timings: dict[str, Any]
    x: ShapeData
    y: ShapeData
    samples_x: np.ndarray
    samples_y: np.ndarray
    signs: SignEstimate | None
    params: dict[str, Any]
    _vertex_level: Any = field(default=None, repr=False)

    @property
    def primary(self) -> Alignment:
        return self.alignments[0]

    @property
    def symmetric(self) -> Alignment | None:
        return next((a for a in self.alignments if a.kind == "symmetric"), None)

    def vertex_objective(self, y_vertices, alignment: int | Alignment = 0) -> dict[str, float]:
        """Eq. 11 on vertices for the map ``samples_x[i] -> y_vertices[i]``.

        The objective the refinement lowers (:mod:`qapcorr.correspondence.refine`), for any candidate map,
        e.g. the ground truth's images of the x samples
        (:func:`qapcorr.correspondence.evaluation.ground_truth_images`).

        Parameters
        ----------
        y_vertices : array_like of int, shape (n_x,)
            One vertex of Y per x sample, ids of Y's file (like ``Alignment.pairs[:, 1]``).
        alignment : int or Alignment
            Whose sign sequence sets Y's descriptors (default: the primary).

        Returns
        -------
        dict
            ``dis_l``, ``dis_q`` and ``dis = dis_l + λ·dis_q``, normalised as the IQP's.

        Raises
        ------
        ValueError
            Wrong length or ids outside Y.
        """
        vl, local, FX, FYall, scale_b = self._vertex_problem(y_vertices, alignment)
        dl, dq = vl.objective(local, FX, FYall, scale_b)
        return dict(dis_l=dl, dis_q=dq, dis=dl + self.params["lam"] * dq)

    def refine_from(self, y_vertices, alignment: int | Alignment = 0, *,
                    radius: float | None = None, relocate: bool = False) -> RefineResult:
        """Run the vertex-level refinement from any map ``samples_x[i] -> y_vertices[i]``.

        With the ground truth's images as the start this asks what a perfect IQP would have
        returned: where the model's local optimum near the truth lies.

        Parameters
        ----------
        y_vertices : array_like of int, shape (n_x,)
            Start (and anchors), ids of Y's file.
        alignment : int or Alignment
            Whose sign sequence sets Y's descriptors.
        radius : float, optional
            Search radius in covering radii (default: the run's ``refine_radius``).
        relocate : bool
            Go on with unanchored single-point moves over all of Y
            (:func:`~qapcorr.correspondence.refine.refine_matches`): a stronger search of the same objective,
            off in the pipeline because on the TOSCA cats and michaels the lower objective it
            reaches is not a lower error (README, "What misses, and why").

        Returns
        -------
        RefineResult
            ``vertices`` are ids of the Y mesh (:func:`~qapcorr.shapes.mesh.to_original_ids`
            gives the file's).
        """
        vl, local, FX, FYall, scale_b = self._vertex_problem(y_vertices, alignment)
        radius = self.params["refine_radius"] if radius is None else radius
        _check_radius("radius", radius)
        return vl.refine(local, FX, FYall, scale_b, lam=self.params["lam"], radius=radius,
                         exclusive=self.params["constraints"] != "many-to-one",
                         relocate=relocate)

    def _vertex_problem(self, y_vertices, alignment):
        a = self.alignments[alignment] if isinstance(alignment, int | np.integer) else alignment
        n_x, n_y = self.params["n_x"], self.params["n_y"]
        y = np.asarray(y_vertices)
        if y.shape != (n_x,) or not np.issubdtype(y.dtype, np.integer):
            raise ValueError(f"y_vertices must be {n_x} integer vertex ids, got shape {y.shape} "
                             f"and dtype {y.dtype}")
        local = from_original_ids(self.y.mesh, y)
        if np.any(local < 0):
            raise ValueError(f"y_vertices must be vertex ids of {self.y.mesh.name} kept by the "
                             "loader")
        if self._vertex_level is None:
            self._vertex_level = _VertexLevel.of(self.x, self.y, n_x, n_y)
        desc = get_descriptor(self.params["descriptor"])
        FX, FYall = _features(self.x, self.y, n_x, desc, self.params["k"], a.signs)
        # the IQP's s_b: b is normalised by its maximum over the sample pairs
        scale_b = float(descriptor_distance(FX, FYall[self.y.samples.indices[:n_y]]).max())
        return self._vertex_level, local, FX, FYall, scale_b or 1.0

    def to_dict(self) -> dict[str, Any]:
        """``{"alignments": [...], "timings": {...}, ...}`` (the CLI's JSON)."""
        return {
            "alignments": [a.to_dict() for a in self.alignments],
            "timings": self.timings,
            "samples_x": self.samples_x.tolist(),
            "samples_y": self.samples_y.tolist(),
            "params": self.params,
            "near_degenerate": [] if self.signs is None else self.signs.near_degenerate,
        }


def build_problem(DX, DY, PX, PY, *, lam: float = 0.3, constraints: str = "many-to-one",
                  name: str = "") -> QAPProblem:
    """Eq. 9--11 from the matching samples: ``b = ‖F_X[i] - F_Y[j]‖``, ``C = |D_X - D_Y|``."""
    b = descriptor_distance(PX, PY)
    return QAPProblem.from_metric(DX, DY, b, lam=lam, loss="l1", constraints=constraints,
                                  normalize=True, name=name)


def _check_radius(name: str, v) -> None:
    if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive number, got {v!r}")


def _check_int(name: str, v, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int | np.integer):
        raise TypeError(f"{name} must be an integer, got {type(v).__name__}")
    if v < lo:
        raise ValueError(f"{name} must be >= {lo}, got {v}")
    return int(v)


# ----------------------------------------------------------------------------- entry point
def match_shapes(X, Y, *, n_x: int = 20, n_y: int = 40, k: int = 6, lam: float = 0.3,
                 descriptor: str = "eig", metric: str = "heat", solver: str = "pruned-milp",
                 constraints: str = "many-to-one", symmetries: int | None = None, seed: int = 0,
                 time_limit: float | None = None, solver_options: dict | None = None,
                 n_coarse: int = 1000, n_clusters: int = 50, laplacian: str = "robust",
                 scale: str = "area", sign_rank: str = "consistency", refine: bool = True,
                 refine_radius: float = 1.0, workers: int | None = None) -> MatchResult:
    """Correspondence between two approximately isometric shapes (the paper's method).

    Parameters
    ----------
    X, Y : str, Path or mesh
        Paths to .off/.obj/.ply files, :class:`~qapcorr.shapes.mesh.Mesh` objects or anything
        with ``vertices`` and ``faces`` (e.g. a ``trimesh.Trimesh``).
    n_x, n_y : int
        Matching samples on X and Y (FPS). ``many-to-one``/``injective`` want ``n_y >= n_x``.
    k : int
        Number of non-constant eigenfunctions in the descriptor (paper: 5--10, default 6).
    lam : float
        λ of Eq. 11.
    descriptor : {"eig", "abs", "hks", "wks"}
        Pointwise descriptor (see :mod:`qapcorr.shapes.descriptors`); only ``"eig"`` depends on
        the sign sequences, the others give one alignment.
    metric : {"heat", "fmm", "exact", "commute", "diffusion"}
        Distances ``D_X``, ``D_Y`` between the samples.
    solver : str
        Registered solver name (see :func:`qapcorr.list_solvers`).
    constraints : {"many-to-one", "injective", "bijective"}
    symmetries : int, optional
        Number of sign sequences (alignments) to keep; None chooses by support.
    seed : int
        Seeds the FPS starts (independent draws for X and Y), the Lanczos start vectors and the
        k-means of the sign estimation.
    time_limit : float, optional
        Seconds per IQP.
    solver_options : dict, optional
        Extra options for :func:`qapcorr.solve`, over :data:`DEFAULT_SOLVER_OPTIONS`.
    n_coarse : int
        ``N₁``, coarse samples for the sign estimation (paper: 1000).
    n_clusters : int
        ``J``, clusters of the sign estimation (paper: 50).
    laplacian : {"robust", "cotan", "graph"}
    scale : {"area", "diameter", "mean-distance"}
        Scale normalisation before everything (:func:`prepare_shape`); errors are reported in
        units of √area(X) whatever the choice.
    sign_rank : {"consistency", "vote"}
        How sign sequences are ranked and kept: the paper's cluster vote alone (``"vote"``) or
        with the global consistency check (default; see
        :func:`qapcorr.correspondence.signs.estimate_sign_sequences`).
    refine : bool
        After each IQP, move every matched y to the vertex of Y near it that lowers the same
        objective on vertices (:func:`qapcorr.correspondence.refine.refine_matches`); ``False`` gives the
        paper's sample-to-sample map. The alignment keeps the IQP's pairs in ``pairs_iqp`` and
        its ``dis``/``status``/``gap`` are the IQP's.
    refine_radius : float
        Search radius of the refinement, in units of the covering radius of the ``n_y``
        samples of Y (1: each y stays in the region its sample stands for).
    workers : {None, 1, 2}
        Processes for stages 1--3 (:func:`prepare_shapes`): 1 serial, 2 prepares Y in a child
        process, None (default) 2 only on large meshes with two CPUs free. The result does not
        depend on it; with 2 the per-stage ``timings`` of the shapes overlap in wall time
        (``timings["prepare"]`` is the wall time of stages 1--3).

    Returns
    -------
    MatchResult
    """
    n_x = _check_int("n_x", n_x, 1)
    n_y = _check_int("n_y", n_y, 1)
    k = _check_int("k", k, 1)
    n_coarse = _check_int("n_coarse", n_coarse, 2)
    n_clusters = _check_int("n_clusters", n_clusters, 1)
    seed = _check_int("seed", seed, 0)
    if symmetries is not None:
        symmetries = _check_int("symmetries", symmetries, 1)
    check_workers(workers)
    if not isinstance(refine, bool | np.bool_):
        raise TypeError(f"refine must be a bool, got {type(refine).__name__}")
    _check_radius("refine_radius", refine_radius)
    desc = get_descriptor(descriptor)
    metric_fn = get_metric(metric)
    if laplacian not in LAPLACIANS:
        raise ValueError(f"unknown Laplacian {laplacian!r} (known: {', '.join(LAPLACIANS)})")
    check_scale(scale)
    from ..core.constraints import get_constraints
    from ..solvers import get_solver

    get_solver(solver)  # fail before the expensive stages
    get_constraints(constraints).check_shape(n_x, n_y)

    t_all = time.perf_counter()
    t0 = time.perf_counter()
    mx, my = as_mesh(X, "X"), as_mesh(Y, "Y")
    t_load = time.perf_counter() - t0
    for name, m, n in (("n_x", mx, n_x), ("n_y", my, n_y)):
        if n > m.n_vertices:
            raise ValueError(f"{name}={n} exceeds the {m.n_vertices} vertices of {m.name}")

    n_eigs = max(desc.n_eigs(k), k + 1)
    if metric in SPECTRAL_METRICS:
        n_eigs = max(n_eigs, SPECTRAL_METRIC_EIGS)
    # Independent draws for the two start vertices: identical triangulations (TOSCA poses)
    # with the same start would give near-identical samples and an unrealistically easy problem.
    starts = np.random.default_rng(seed).integers(0, [mx.n_vertices, my.n_vertices])
    use_signs = desc.signed
    n_cx = max(n_x, n_coarse) if use_signs else n_x
    n_cy = max(n_y, n_coarse) if use_signs else n_y
    common = dict(n_eigs=n_eigs, laplacian=laplacian, scale=scale, seed=seed)
    t0 = time.perf_counter()
    sx, sy = prepare_shapes(mx, my, dict(common, n_samples=n_cx, start=int(starts[0])),
                            dict(common, n_samples=n_cy, start=int(starts[1])), workers=workers)
    t_prepare = time.perf_counter() - t0
    ix, iy = sx.samples.indices[:n_x], sy.samples.indices[:n_y]

    # ---- sign sequences (Sec. 5.3)
    t0 = time.perf_counter()
    estimate = None
    seqs: list[tuple[tuple[int, ...] | None, int, float]]
    if use_signs:
        cx, cy = sx.samples.indices, sy.samples.indices
        DXc = _symmetric(sx.samples.distances[:, cx])
        DYc = _symmetric(sy.samples.distances[:, cy])
        PX = sx.spectrum.evecs[cx, 1:k + 1]
        PY = sy.spectrum.evecs[cy, 1:k + 1]
        estimate = estimate_sign_sequences(
            # With a fixed number of alignments ask for one more candidate than a single one:
            # the orientation test below decides which of a direct/mirrored pair comes first.
            PX, PY, DXc, DYc, n_clusters=n_clusters,
            n_sequences=None if symmetries is None else max(symmetries, 2), seed=seed,
            rank=sign_rank, evals=(sx.spectrum.evals, sy.spectrum.evals))
        if estimate.near_degenerate:
            warnings.warn(
                f"{mx.name}/{my.name}: eigenfunctions {estimate.near_degenerate} have nearly "
                "repeated eigenvalues and may rotate rather than flip; consider another k",
                stacklevel=2)
        TX = orientation_tensor(sx.scaled, sx.spectrum.evecs[:, 1:k + 1])
        TY = orientation_tensor(sy.scaled, sy.spectrum.evecs[:, 1:k + 1])
        seqs = [(q.signs, q.support, orientation_score(TX, TY, q.signs))
                for q in estimate.sequences]
        if symmetries is None:
            seqs += _mirror_partner(seqs, estimate, TX, TY)
    else:
        seqs = [(None, 0, 0.0)]
    t_signs = time.perf_counter() - t0

    # ---- distances between the matching samples
    t0 = time.perf_counter()
    DX = metric_fn(sx.scaled, _restricted(sx.spectrum, n_eigs), ix,
                   heat_rows=sx.samples.distances[:n_x])
    DY = metric_fn(sy.scaled, _restricted(sy.spectrum, n_eigs), iy,
                   heat_rows=sy.samples.distances[:n_y])
    t_metric = time.perf_counter() - t0

    # ---- one IQP per sign sequence
    from ..solvers import solve

    seqs = _order(seqs)
    if symmetries is not None:
        seqs = seqs[:symmetries]
    alignments: list[Alignment] = []
    iqp_times: list[float] = []
    refine_times: list[float] = []
    t0 = time.perf_counter()
    vertex_level = _VertexLevel.of(sx, sy, n_x, n_y) if refine else None
    t_refine_setup = time.perf_counter() - t0  # counted in the first alignment's refine time
    opts = {**DEFAULT_SOLVER_OPTIONS.get(solver, {}), **(solver_options or {})}
    for rank, (signs, support, orient) in enumerate(seqs):
        FX, FYall = _features(sx, sy, n_x, desc, k, signs)
        t0 = time.perf_counter()
        prob = build_problem(DX, DY, FX, FYall[iy], lam=lam, constraints=constraints,
                             name=f"{mx.name}-{my.name}#{rank}")
        res = solve(prob, solver, time_limit=time_limit, seed=seed, **opts)
        iqp_times.append(time.perf_counter() - t0)
        if res.assignment is None:
            raise RuntimeError(f"solver {solver!r} found no feasible assignment "
                               f"(status {res.status})")
        a = np.asarray(res.assignment, dtype=np.int64)
        pairs = np.stack([to_original_ids(mx, ix), to_original_ids(my, iy[a])], axis=1)
        ref = None
        if vertex_level is not None:
            t0 = time.perf_counter()
            ref = vertex_level.refine(iy[a], FX, FYall, prob.scale_b, lam=lam,
                                      radius=refine_radius,
                                      exclusive=constraints != "many-to-one")
            refine_times.append(time.perf_counter() - t0 + (0.0 if refine_times else
                                                              t_refine_setup))
        alignments.append(Alignment(
            kind="", signs=signs, support=support,
            pairs=pairs if ref is None else np.stack(
                [pairs[:, 0], to_original_ids(my, ref.vertices)], axis=1),
            assignment=a, dis_l=float(res.dis_l), dis_q=float(res.dis_q),
            dis=float(res.objective), status=res.status, gap=res.gap, time_s=res.time_s,
            orientation=orient, result=res, pairs_iqp=pairs, refinement=ref))
    _label(alignments)

    timings = {
        "load": t_load,
        "lbo": sx.timings["lbo"] + sy.timings["lbo"],
        "geodesics": sx.timings["geodesics"] + sy.timings["geodesics"] + t_metric,
        "sampling": sx.timings["sampling"] + sy.timings["sampling"],
        "prepare": t_prepare,
        "signs": t_signs,
        "iqp": iqp_times,
        "refine": refine_times,
    }
    timings["total"] = time.perf_counter() - t_all
    params = dict(n_x=n_x, n_y=n_y, k=k, lam=lam, descriptor=descriptor, metric=metric,
                  solver=solver, constraints=constraints, symmetries=symmetries, seed=seed,
                  time_limit=time_limit, n_coarse=n_coarse, n_clusters=n_clusters,
                  laplacian=laplacian, scale=scale, sign_rank=sign_rank, refine=refine,
                  refine_radius=refine_radius, workers=workers, x=mx.name, y=my.name)
    return MatchResult(alignments, timings, sx, sy, to_original_ids(mx, ix),
                       to_original_ids(my, iy), estimate, params, vertex_level)


def _features(sx: ShapeData, sy: ShapeData, n_x: int, desc, k: int, signs):
    """Descriptors of the ``n_x`` matching samples of X and of every vertex of Y (signed)."""
    ne = desc.n_eigs(k)
    FX = desc(sx.spectrum.evals[:ne], sx.spectrum.evecs[sx.samples.indices[:n_x], :ne], k, None)
    FYall = desc(sy.spectrum.evals[:ne], sy.spectrum.evecs[:, :ne], k, signs)
    return FX, FYall


@dataclass(eq=False)
class _VertexLevel:
    """Eq. 11 on vertices of Y for one pair: what refinement and
    :meth:`MatchResult.vertex_objective` share.

    The sample distances, ``s_q``, the covering radius and the known fields are computed once
    per pair. The fields are the heat solver's (the FPS rows are reused), whatever ``metric``
    built the IQP: vertex-level distances from any vertex are only cheap with the geodesic
    solver, so ``s_q`` is recomputed on the heat distances of the samples; ``s_b`` is the
    IQP's.
    """

    DX: np.ndarray
    known: dict[int, np.ndarray]
    field: Any
    scale_q: float
    cover: float

    @classmethod
    def of(cls, sx: ShapeData, sy: ShapeData, n_x: int, n_y: int) -> _VertexLevel:
        ix, iy = sx.samples.indices[:n_x], sy.samples.indices[:n_y]
        DX = _symmetric(sx.samples.distances[:n_x][:, ix])
        DY = _symmetric(sy.samples.distances[:n_y][:, iy])
        known = {int(v): sy.samples.distances[j] for j, v in enumerate(sy.samples.indices)}
        return cls(DX, known, sy.heat.from_vertex, MetricDistortion(DX, DY, "l1").max_abs(),
                   sy.samples.covering_radius(n_y))

    def refine(self, y0, FX, FYall, scale_b: float, *, lam: float, radius: float,
               exclusive: bool, relocate: bool = False) -> RefineResult:
        """:func:`~qapcorr.correspondence.refine.refine_matches` with ``radius`` in covering radii."""
        return refine_matches(y0, self.DX, FX, FYall, self.field, radius=radius * self.cover,
                              lam=lam, scale_b=scale_b, scale_q=self.scale_q,
                              known_fields=self.known, exclusive=exclusive, relocate=relocate)

    def objective(self, vertices, FX, FYall, scale_b: float) -> tuple[float, float]:
        """``(Dis_l, Dis_q)`` of ``x_i -> vertices[i]`` (:func:`~qapcorr.correspondence.refine.distortion`)."""
        return distortion(self.DX, FX, FYall, vertices, Fields(self.field, self.known),
                          scale_b=scale_b, scale_q=self.scale_q)


def _symmetric(D) -> np.ndarray:
    D = np.asarray(D, dtype=np.float64)
    return 0.5 * (D + D.T)


def _restricted(spec: Spectrum, n: int) -> Spectrum:
    return Spectrum(spec.evals[:n], spec.evecs[:, :n], spec.mass, spec.kind)


def _mirror_partner(seqs, estimate: SignEstimate, TX, TY) -> list:
    """The mirrored sequence when the automatic rule kept only same-orientation sequences.

    A pose pair that is less symmetric than the shapes (tosca_r5k cat1--cat2) makes the mirrored
    sequence's coarse map 10--20 % less consistent than the direct one's, outside the tolerance of
    :func:`~qapcorr.correspondence.signs.estimate_sign_sequences`. When the orientation test is
    informative, the most consistent candidate of opposite orientation within
    :data:`MIRROR_TOLERANCE` of the best distortion is added.
    """
    o0 = seqs[0][2]
    if abs(o0) < ORIENTATION_MIN or any(s[2] * o0 <= -ORIENTATION_MIN ** 2 for s in seqs):
        return []
    best = estimate.candidates[0].distortion
    have = {s[0] for s in seqs}
    for c in estimate.candidates:
        if c.distortion > best * (1 + MIRROR_TOLERANCE):
            break
        if c.signs in have:
            continue
        o = orientation_score(TX, TY, c.signs)
        if o * np.sign(o0) <= -ORIENTATION_MIN:
            return [(c.signs, c.support, o)]
    return []


def _order(seqs):
    """The sequence of highest orientation score first, the others in their given order.

    The score is ≈ +1 for the orientation-preserving sequence and ≈ -1 for its mirror; when
    both are weak (below :data:`ORIENTATION_MIN`, as on tosca_r5k michael1--michael2) the larger
    one is still the better guess -- the consistency order carries no orientation information.
    """
    if len(seqs) < 2:
        return seqs
    best = max(range(len(seqs)), key=lambda i: seqs[i][2])
    return [seqs[best]] + [s for i, s in enumerate(seqs) if i != best]


def _label(alignments: list[Alignment]) -> None:
    """``primary`` for the first; ``symmetric`` for the most consistent orientation-reversing one
    (or, when no score is informative, the next one); the rest ``alternative``."""
    if not alignments:
        return
    alignments[0].kind = "primary"
    rest = alignments[1:]
    for a in rest:
        a.kind = "alternative"
    if not rest:
        return
    rev = [a for a in rest if a.orientation <= -ORIENTATION_MIN]
    if alignments[0].orientation >= ORIENTATION_MIN and rev:
        rev[0].kind = "symmetric"
    elif max(abs(a.orientation) for a in alignments) < ORIENTATION_MIN:
        rest[0].kind = "symmetric"
