"""What the pipeline returns: an :class:`Alignment` per sign sequence, in a :class:`MatchResult`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.checks import check_positive
from ..core.result import Result
from ..shapes.mesh import from_original_ids
from ..shapes.prepare import ShapeData
from .pair import PairProblems
from .refine import RefineResult, VertexLevel
from .signs import SignEstimate

__all__ = ["Alignment", "MatchResult"]


@dataclass(eq=False)
class Alignment:
    """One correspondence (one sign sequence).

    Attributes
    ----------
    kind : str
        ``"primary"``, ``"symmetric"`` or ``"alternative"`` (``"candidate"`` for a
        hypothesis's IQP before the verification keeps it).
    signs : tuple of int or None
        Sign sequence applied to Y's eigenfunctions (None for sign-free descriptors).
    support : int
        Clusters that voted for the sequence (0 when the descriptor needs no signs).
    pairs : ndarray of int64, shape (n_x, 2)
        ``(vertex of X, vertex of Y)``, ids of the input files: the refined IQP's matches, or
        with the verification (``labelled_by="verification"``) the kept dense map's images of
        the samples.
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
    perm : tuple of int or None
        Order of Y's first ``k`` eigenfunctions the signs apply to, when eigenfunction
        switching reordered them (:mod:`~qapcorr.correspondence.switching`); None otherwise.
    map_orientation : float or None
        Orientation score of the returned map itself (:mod:`~qapcorr.correspondence.labels`).
    labelled_by : str
        ``"spectrum"`` (the spectral order stood), ``"map"`` (the map scores swapped the
        primary and symmetric labels) or ``"verification"`` (kept among the hypotheses'
        dense maps, :mod:`~qapcorr.correspondence.verify`; the solver fields are those of the
        hypothesis's IQP, which seeded the map).
    dense : ndarray of int64 or None, shape (n_original of X,)
        The dense map (``match_shapes(..., dense=True)``, stage 7): entry ``i`` is the 0-based
        file id of Y matched to vertex ``i`` of X's file (:mod:`~qapcorr.correspondence.dense`).
    dense_method : str or None
        The method that made ``dense``.
    descriptor : str or None
        The IQP's descriptor when it is not the run's (a sign-free hypothesis); None: the
        run's (``params["descriptor"]``).
    scores : dict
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
    dense: np.ndarray | None = field(default=None, repr=False)
    dense_method: str | None = None
    scores: dict[str, float] = field(default_factory=dict)
    perm: tuple[int, ...] | None = None
    map_orientation: float | None = None
    labelled_by: str = "spectrum"
    descriptor: str | None = None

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
            "perm": None if self.perm is None else list(self.perm),
            "map_orientation": self.map_orientation,
            "labelled_by": self.labelled_by,
        }
        if self.refinement is not None:
            d["pairs_iqp"] = self.pairs_iqp.tolist()
            d["refinement"] = self.refinement.to_dict()
        if self.dense is not None:  # its length and method only: the array would be huge
            d["dense"] = {"method": self.dense_method, "n_vertices": int(self.dense.size)}
        d.update(self.scores)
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
        shapes), ``prepare`` (wall time of those three stages), ``signs``, ``iqp``, ``refine``
        (lists, one per IQP: per alignment, or per hypothesis with the verification),
        ``dense`` (a list, one per alignment of the paper's pipeline with ``dense=True``;
        empty otherwise), ``hypotheses`` and ``verify`` (the verification: every candidate's
        dense map and score), ``dense_lbo`` (the dense stage's eigenpairs), ``total``.
    x, y : ShapeData
        Per-shape data (meshes, spectra, samples).
    samples_x, samples_y : ndarray of int64
        Matching samples, ids of the input files.
    signs : SignEstimate or None
        The sign estimation (None for sign-free descriptors).
    params : dict
        The parameters of the run (:meth:`MatchConfig.params
        <qapcorr.correspondence.config.MatchConfig.params>` and the mesh names).
    pair : PairProblems
        The pair's problems: ``pair.problem(a.signs, ...)`` rebuilds any alignment's IQP.
    verification : Verification or None
        With ``verify=True``: every hypothesis's candidate maps, their scores and what was
        kept (:class:`~qapcorr.correspondence.verify.Verification`).
    """

    alignments: list[Alignment]
    timings: dict[str, Any]
    x: ShapeData
    y: ShapeData
    samples_x: np.ndarray
    samples_y: np.ndarray
    signs: SignEstimate | None
    params: dict[str, Any]
    pair: PairProblems | None = field(default=None, repr=False)
    _vertex_level: VertexLevel | None = field(default=None, repr=False)
    verification: Any = field(default=None, repr=False)

    @property
    def candidates(self) -> list:
        """The verification's candidates (empty without ``verify``)."""
        return [] if self.verification is None else self.verification.candidates

    @property
    def primary(self) -> Alignment:
        return self.alignments[0]

    @property
    def symmetric(self) -> Alignment | None:
        return next((a for a in self.alignments if a.kind == "symmetric"), None)

    def vertex_objective(self, y_vertices, alignment: int | Alignment = 0) -> dict[str, float]:
        """Eq. 11 on vertices for the map ``samples_x[i] -> y_vertices[i]``.

        The objective the refinement lowers (:mod:`~qapcorr.correspondence.refine`), for any
        candidate map,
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
            (:func:`~qapcorr.correspondence.refine.refine_matches`): a stronger search of the
            same objective,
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
        check_positive("radius", radius)
        return vl.refine(local, FX, FYall, scale_b, lam=self.params["lam"], radius=radius,
                         exclusive=self.params["constraints"] != "many-to-one",
                         relocate=relocate)

    def _vertex_problem(self, y_vertices, alignment):
        a = self.alignments[alignment] if isinstance(alignment, int | np.integer) else alignment
        n_x = self.params["n_x"]
        y = np.asarray(y_vertices)
        if y.shape != (n_x,) or not np.issubdtype(y.dtype, np.integer):
            raise ValueError(f"y_vertices must be {n_x} integer vertex ids, got shape {y.shape} "
                             f"and dtype {y.dtype}")
        local = from_original_ids(self.y.mesh, y)
        if np.any(local < 0):
            raise ValueError(f"y_vertices must be vertex ids of {self.y.mesh.name} kept by the "
                             "loader")
        if self._vertex_level is None:
            self._vertex_level = VertexLevel.of(self.x, self.y, n_x, self.params["n_y"])
        desc = a.descriptor or self.params["descriptor"]
        pair = self.pair if a.descriptor is None else self.verification.wide_pair
        FX, FYall = pair.features(a.signs, desc, a.perm)
        # the IQP's s_b: b is normalised by its maximum over the sample pairs
        scale_b = float(pair.linear_cost(a.signs, desc, a.perm).max())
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
            # what the loader repaired on each mesh (all zeros for a clean one)
            "mesh_report": {"x": self.x.mesh.report.to_dict(), "y": self.y.mesh.report.to_dict()},
            **({} if self.verification is None else self.verification.to_dict()),
        }
