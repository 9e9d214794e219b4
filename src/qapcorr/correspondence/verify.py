"""Verification: which of a pair's dense maps are plausible, judged without ground truth.

Every hypothesis (:mod:`~qapcorr.correspondence.hypotheses`) gets its IQP, its refinement and
its dense maps (:class:`~qapcorr.correspondence.dense.DenseMapper`: with ``"oriented"`` one
orientation-preserving and one orientation-reversing map per seed). Each map is scored on
ZoomOut's iteration points (the coarse FPS samples), before the costly conversion on every
vertex (:func:`score_points`):

``commutativity``
    ``‖Λ_X C - C Λ_Y‖ / ‖C Λ_Y‖`` for the functional map ``C`` of the point map in the first
    :data:`VERIFY_K` eigenfunctions (fitted by least squares on the points). An isometry
    commutes with the Laplacian; a map that sends part of a body to the wrong place (the torso
    front to back, an arm to a leg) breaks it where the wrong part meets the rest.
``coverage``
    The fraction of Y's points that are some point's image.
``distortion``
    ``mean |d_X(x_m, x_n) - d_Y(T x_m, T x_n)| / mean d_X`` over the points.
``orientation``
    :func:`~qapcorr.correspondence.orientation.map_orientation` of the point map.

The ranking figure (:attr:`MapScores.score`, lower is better) is
``commutativity / (coverage · (1 + |orientation|))``: a map should commute with the Laplacians,
cover Y and keep (or reverse) the orientation consistently everywhere -- a map that is right on
part of the body and flipped elsewhere has a weak orientation. Then :func:`select` converts
the :data:`FINALISTS` best-ranked distinct maps of each orientation on every vertex (those
within :data:`FINALIST_RANGE` of the best), lets the
dense map's face orientation
(:func:`~qapcorr.correspondence.orientation.face_orientation`) decide which are
orientation-preserving, and keeps of each orientation the dense map that covers the most of Y
(``dense_coverage``, the fraction of Y's area it hits): the best preserving one as ``primary``,
the best reversing one as ``symmetric``. A body map "rotated" front to back (the mirror of the
right map with the torso reflected) can rank first on the coarse points and still be the
one that leaves more of Y without a preimage; measured on the shared FAUST, man/woman and
remeshed TOSCA pairs (``benchmarks/verify_scores.py``), this two-step rule kept the
lowest-error map of each orientation on every pair, the ranking figure alone on all but one.
The spectral orientation of the sign sequence breaks a tie only when the face orientation is
indecisive. The margin to the best *different* map of the same orientation says how close the
decision was.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..shapes.distances import symmetrized
from ..shapes.prepare import ShapeData
from .dense import DenseMapper, Screened, to_file_numbering
from .hypotheses import Hypothesis
from .orientation import face_orientation, map_orientation
from .results import Alignment

__all__ = ["MapScores", "Candidate", "Decision", "Verification", "score_points",
           "screen_candidates", "select", "log_decision", "VERIFY_K", "FINALISTS",
           "SAME_MAP", "ORIENTATION_MIN", "FINALIST_RANGE", "dense_coverage"]

#: Eigenfunctions of the commutativity score.
VERIFY_K = 30

#: At most this many maps of each orientation are converted on every vertex (in the order of
#: :attr:`MapScores.score`, until one's faces confirm the orientation).
FINALISTS = 2

#: A further finalist is converted only when its score is within this (relative) of the
#: first's, or when no converted map has confirmed the orientation yet.
FINALIST_RANGE = 0.25

#: Two maps whose images of the points are closer than this on average (√area units) are the
#: same map: the margin is taken to the best map that differs.
SAME_MAP = 0.05

#: Face orientations below this magnitude do not decide an orientation.
ORIENTATION_MIN = 0.2


@dataclass(frozen=True)
class MapScores:
    """The plausibility figures of one map (see the module docstring)."""

    commutativity: float
    coverage: float
    distortion: float
    orientation: float

    @property
    def score(self) -> float:
        """``commutativity / (coverage · (1 + |orientation|))``: lower is more plausible."""
        return float(self.commutativity
                     / (max(self.coverage, 1e-12) * (1.0 + abs(self.orientation))))

    def to_dict(self) -> dict[str, float]:
        return {"commutativity": self.commutativity, "coverage": self.coverage,
                "distortion": self.distortion, "orientation": self.orientation}


def score_points(sx: ShapeData, sy: ShapeData, px: np.ndarray, py: np.ndarray,
                 points: np.ndarray, spectra, *, k: int = VERIFY_K) -> MapScores:
    """The scores of a map on the iteration points.

    Parameters
    ----------
    sx, sy : ShapeData
    px, py : ndarray of int
        The points of X and of Y (vertex ids of the scaled meshes; coarse FPS samples).
    points : ndarray of int, shape (len(px),)
        For each point of X the index of its image in ``py``.
    spectra : (Spectrum, Spectrum)
        At least ``k`` eigenpairs of X and of Y.
    k : int
        Eigenfunctions of the commutativity.
    """
    spec_x, spec_y = spectra
    points = np.asarray(points, dtype=np.int64)
    k = min(k, spec_x.k, spec_y.k)
    phi_x, phi_y = spec_x.evecs[px, :k], spec_y.evecs[py, :k]
    C = np.linalg.lstsq(phi_x, phi_y[points], rcond=None)[0]  # Φ_X C ≈ Φ_Y[T]
    lx, ly = spec_x.evals[:k], spec_y.evals[:k]
    den = np.linalg.norm(C * ly[None, :])
    comm = float(np.linalg.norm(lx[:, None] * C - C * ly[None, :]) / den) if den > 0 else 0.0
    coverage = float(np.unique(points).size / len(py))
    dx, dy = _point_distances(sx, px), _point_distances(sy, py)
    if dx is None or dy is None:
        dist = float("nan")
    else:
        dist = float(np.abs(dx - dy[np.ix_(points, points)]).mean() / dx.mean())
    orient = map_orientation(sx.scaled, sy.scaled, px, py[points],
                             dx if dx is not None else _euclidean(sx, px))
    return MapScores(comm, coverage, dist, float(orient))


def _point_distances(s: ShapeData, pts: np.ndarray) -> np.ndarray | None:
    """Geodesic distances between ``pts`` when they are coarse samples (their rows are known)."""
    idx = s.samples.indices
    pos = {int(v): j for j, v in enumerate(idx)}
    rows = [pos.get(int(v)) for v in pts]
    if any(r is None for r in rows):
        return None
    return symmetrized(np.asarray(s.samples.distances[rows][:, pts], dtype=np.float64))


def _euclidean(s: ShapeData, pts: np.ndarray) -> np.ndarray:
    P = s.scaled.vertices[pts]
    return np.linalg.norm(P[:, None] - P[None], axis=-1)


@dataclass(eq=False)
class Candidate:
    """One dense map of a pair: a hypothesis's IQP, extended with one orientation.

    Attributes
    ----------
    index : int
        Its number among the pair's candidates.
    hypothesis : Hypothesis
    alignment : Alignment
        The hypothesis's IQP and refinement (shared by its orientations); ``dense`` is set on
        the copy a kept candidate returns as.
    requested : int
        The orientation the dense stage was asked for (+1, -1; 0: none).
    scores : MapScores
    screened : Screened
        The map before its conversion on every vertex.
    face_orientation : float or None
        The dense map's face orientation (finalists only).
    dense_coverage : float or None
        The fraction of Y's area (its vertices' masses) that the dense map hits (finalists
        only).
    dense : ndarray or None
        The dense map in file numbering (finalists only).
    kept : str or None
        ``"primary"`` or ``"symmetric"`` when kept.
    duplicate_of : int or None
        The candidate whose IQP gave the same seed (its map is that candidate's).
    """

    index: int
    hypothesis: Hypothesis
    alignment: Alignment
    requested: int
    scores: MapScores
    screened: Screened = field(repr=False)
    face_orientation: float | None = None
    dense_coverage: float | None = None
    dense: np.ndarray | None = field(default=None, repr=False)
    kept: str | None = None
    duplicate_of: int | None = None

    @property
    def orientation(self) -> float:
        """The best-known orientation: the dense map's faces, else the point map's."""
        return self.scores.orientation if self.face_orientation is None \
            else self.face_orientation

    def to_dict(self) -> dict:
        a = self.alignment
        return {"index": self.index, **self.hypothesis.to_dict(), "status": a.status,
                "gap": a.gap, "iqp_time_s": a.time_s, "dis": a.dis, "requested": self.requested,
                "score": self.scores.score, "scores": self.scores.to_dict(),
                "face_orientation": self.face_orientation,
                "dense_coverage": self.dense_coverage, "kept": self.kept,
                "duplicate_of": self.duplicate_of}


@dataclass(frozen=True)
class Decision:
    """What :func:`select` kept, and how close it was.

    Attributes
    ----------
    primary, symmetric : Candidate or None
    margins : dict
        ``{"primary": m, "symmetric": m}``: how far the kept map is ahead of the runner-up
        (the best map of the same orientation that is not the same map) on what decided
        between them: the dense coverage (kept over runner-up, minus 1) when both were
        converted, else the score (runner-up over kept, minus 1); ``inf`` when there is no
        different map of that orientation.
    runners_up : dict
        ``{"primary": index or None, ...}``.
    """

    primary: Candidate | None
    symmetric: Candidate | None
    margins: dict[str, float]
    runners_up: dict[str, int | None]


def screen_candidates(hypotheses: list[Hypothesis], alignments: list[Alignment],
                      mapper: DenseMapper, *, budget=None, always: int = 1) -> list[Candidate]:
    """Every hypothesis's seed extended with each of the mapper's orientations and scored.

    A seed equal to an earlier one (two hypotheses whose IQPs agree) is not extended again:
    its candidates point to the earlier ones (``duplicate_of``). With a
    :class:`~qapcorr.correspondence.budget.Budget`, the hypotheses after the first ``always``
    are extended only while it lasts (the others are recorded in ``budget.cut``).
    """
    import time

    from ..shapes.mesh import from_original_ids

    spectra = mapper.spectra()
    px, py = mapper.subsamples()
    out: list[Candidate] = []
    seen: dict[tuple[bytes, int], Candidate] = {}
    spent, made = 0.0, 0
    for rank, (h, a) in enumerate(zip(hypotheses, alignments, strict=True)):
        y = from_original_ids(mapper.sy.mesh, a.pairs[:, 1])
        fresh = [o for o in mapper.orientations if (y.tobytes(), o) not in seen]
        if (budget is not None and rank >= always and fresh and made
                and not budget.can_extend(spent / made, len(fresh), 2 * FINALISTS)):
            budget.cut.append({"stage": "verify", **h.to_dict()})
            continue
        for o in mapper.orientations:
            first = seen.get((y.tobytes(), o))
            if first is not None:
                out.append(Candidate(len(out), h, a, o, first.scores, first.screened,
                                     duplicate_of=first.index))
                continue
            t0 = time.perf_counter()
            scr = mapper.screen(y, orientation=o)
            c = Candidate(len(out), h, a, o,
                          score_points(mapper.sx, mapper.sy, px, py, scr.points, spectra), scr)
            spent, made = spent + time.perf_counter() - t0, made + 1
            seen[(y.tobytes(), o)] = c
            out.append(c)
    return out


def select(candidates: list[Candidate], mapper: DenseMapper, *, finalists: int = FINALISTS
           ) -> Decision:
    """Finish the best candidates of each orientation and keep one of each.

    For each orientation, the ``finalists`` best-scored distinct maps whose point map has it
    are converted on every vertex (a further one only while its score is within
    :data:`FINALIST_RANGE` of the first's, or the faces have not confirmed the orientation
    yet); their faces decide their orientation, and of each
    orientation the map that covers the most of Y is kept (``primary``: preserving;
    ``symmetric``: reversing). Without any preserving map the best map is the primary (and no
    symmetric is kept). ``candidates`` get ``face_orientation``, ``dense_coverage`` and
    ``dense`` (those converted) and ``kept``.
    """
    order = sorted((c for c in candidates if c.duplicate_of is None),
                   key=lambda c: (c.scores.score, c.index))
    dy = _point_distances(mapper.sy, mapper.subsamples()[1])
    for sign in (1, -1):
        picked: list[Candidate] = []
        for c in (c for c in order if sign * c.scores.orientation > 0):
            if len(picked) == finalists:
                break
            if any(_same_map(mapper, dy, c, p) for p in picked):
                continue  # converting the same map twice would not add a choice
            confirmed = any(sign * _sign(p) > 0 for p in picked)
            if confirmed and c.scores.score > (1 + FINALIST_RANGE) * picked[0].scores.score:
                break  # the coverage breaks near-ties of the score only
            if c.dense is None:
                _finish(c, mapper)
            picked.append(c)
    if order and all(c.dense is None for c in order):  # no orientation at all: the best one
        _finish(order[0], mapper)
    done = [c for c in order if c.dense is not None]
    primary, symmetric = _most_covering(done, 1), _most_covering(done, -1)
    if primary is None:
        primary, symmetric = (symmetric or (done[0] if done else None)), None
    margins: dict[str, float] = {}
    runners: dict[str, int | None] = {}
    for kind, c in (("primary", primary), ("symmetric", symmetric)):
        if c is None:
            continue
        c.kept = kind
        sign = 1 if _sign(c) >= 0 else -1
        rivals = [r for r in order if r is not c and sign * _sign(r) > 0
                  and not _same_map(mapper, dy, r, c)]
        rival = _most_covering([r for r in rivals if r.dense is not None], sign) or \
            next(iter(rivals), None)
        runners[kind] = None if rival is None else rival.index
        margins[kind] = float("inf") if rival is None else _margin(c, rival)
    return Decision(primary, symmetric, margins, runners)


@dataclass(eq=False)
class Verification:
    """The verified pipeline's output (``MatchResult.verification``).

    Attributes
    ----------
    alignments : list of Alignment
        The kept ones: ``primary`` (then ``symmetric``), each with its dense map.
    candidates : list of Candidate
    decision : Decision
    sign_margins : list of float
        :func:`~qapcorr.correspondence.hypotheses.sign_margins` of the best sign sequence.
    wide_pair : PairProblems or None
        The pair's problems on the dense stage's eigenpairs, which the sign-free hypotheses
        were built from (None when there was none).
    budget : Budget or None
        The match's time budget: what the IQPs used and what was cut
        (:mod:`~qapcorr.correspondence.budget`).
    """

    alignments: list[Alignment]
    candidates: list[Candidate]
    decision: Decision
    sign_margins: list[float]
    wide_pair: Any = field(default=None, repr=False)
    budget: Any = field(default=None, repr=False)

    @classmethod
    def of(cls, decision: Decision, candidates: list[Candidate], margins: list[float], cfg,
           wide_pair=None, budget=None) -> Verification:
        """The kept candidates as alignments: copies carrying their dense map, whose ``pairs``
        are read off it (the two orientations of one seed share its IQP, not their maps)."""
        kept = [c for c in (decision.primary, decision.symmetric) if c is not None]
        if cfg.symmetries == 1:
            kept = kept[:1]
        out = []
        for c in kept:
            xs = c.alignment.pairs[:, 0]
            out.append(dataclasses.replace(
                c.alignment, kind=c.kept, pairs=np.stack([xs, c.dense[xs]], axis=1),
                dense=c.dense, dense_method=cfg.dense_method, map_orientation=c.face_orientation,
                labelled_by="verification", scores={}))
        return cls(out, candidates, decision, list(margins), wide_pair, budget)

    def to_dict(self) -> dict:
        """``candidates``, ``decision`` and ``sign_margins`` for the JSON."""
        d = self.decision
        return {
            "candidates": [c.to_dict() for c in self.candidates],
            "decision": {k: {"candidate": getattr(d, k).index, "margin": d.margins[k],
                             "runner_up": d.runners_up[k]}
                         for k in ("primary", "symmetric") if getattr(d, k) is not None},
            "sign_margins": self.sign_margins,
            **({} if self.budget is None else {"budget": self.budget.to_dict()}),
        }


def log_decision(verification: Verification, name: str = "match") -> None:
    """One ``"qapcorr"`` INFO line per candidate, then the kept maps and their margins (what
    ``qapcorr match -v`` shows: a small margin is a close call)."""
    from ..progress import logger

    for c in verification.candidates:
        h = c.hypothesis
        signs = "" if h.signs is None else "".join("+" if v > 0 else "-" for v in h.signs)
        dup = f" = candidate {c.duplicate_of}" if c.duplicate_of is not None else ""
        face = "" if c.face_orientation is None else f" faces {c.face_orientation:+.2f}"
        logger.info("%s: candidate %d %s %s %s (%s) orientation %+d: score %.4f, points "
                    "%+.2f%s%s%s", name, c.index, h.source, h.descriptor, signs or "-",
                    c.alignment.status, c.requested, c.scores.score, c.scores.orientation,
                    face, f" -> {c.kept}" if c.kept else "", dup)
    d = verification.decision
    for kind in ("primary", "symmetric"):
        c = getattr(d, kind)
        if c is None:
            logger.info("%s: no %s map", name, kind)
            continue
        rival = d.runners_up[kind]
        logger.info("%s: %s = candidate %d (%s), score %.4f; runner-up %s, margin %.1f %%",
                    name, kind, c.index, c.hypothesis.source, c.scores.score,
                    "none" if rival is None else f"candidate {rival}",
                    100 * d.margins[kind] if np.isfinite(d.margins[kind]) else float("inf"))


def _sign(c: Candidate) -> float:
    """+1 / -1 for a decisive orientation: the dense map's faces, else the point map's, else
    the sign sequence's spectral orientation (the tie-breaker); 0 when all are weak."""
    for o in (c.face_orientation, c.scores.orientation, c.hypothesis.orientation):
        if o is not None and abs(o) >= ORIENTATION_MIN:
            return float(np.sign(o))
    o = c.orientation
    return float(np.sign(o)) if o else 0.0


def _margin(kept: Candidate, rival: Candidate) -> float:
    """How far ``kept`` is ahead of ``rival`` on what decided between them: the dense coverage
    when both were converted, else the score (``rival`` was not a finalist)."""
    if rival.dense_coverage is not None:
        return kept.dense_coverage / max(rival.dense_coverage, 1e-300) - 1.0
    return rival.scores.score / max(kept.scores.score, 1e-300) - 1.0


def _most_covering(done: list[Candidate], sign: int) -> Candidate | None:
    """Of the converted maps whose faces have orientation ``sign``, the one covering the most
    of Y (the lower score on a tie)."""
    pool = [c for c in done if sign * _sign(c) > 0]
    return max(pool, key=lambda c: (c.dense_coverage, -c.scores.score)) if pool else None


def dense_coverage(mapper: DenseMapper, local: np.ndarray) -> float:
    """The fraction of Y's area (its vertices' masses) hit by the dense map ``local`` (vertex
    ids of Y's scaled mesh)."""
    mass = mapper.spectra()[1].mass
    return float(mass[np.unique(local)].sum() / mass.sum())


def _finish(c: Candidate, mapper: DenseMapper) -> None:
    local = mapper.finish(c.screened)
    c.dense_coverage = dense_coverage(mapper, local)
    c.face_orientation = face_orientation(mapper.sx.scaled, mapper.sy.scaled, local)
    c.dense = to_file_numbering(local, mapper.sx.mesh, mapper.sy.mesh, mapper.file_vertices_x)


def _same_map(mapper: DenseMapper, dy: np.ndarray | None, a: Candidate, b: Candidate) -> bool:
    """Whether two maps send the points to about the same places (:data:`SAME_MAP`)."""
    ia, ib = a.screened.points, b.screened.points
    if dy is None:
        P = mapper.sy.scaled.vertices[mapper.subsamples()[1]]
        gap = np.linalg.norm(P[ia] - P[ib], axis=1)
    else:
        gap = dy[ia, ib]
    return float(gap.mean()) / mapper.sy.sqrt_area < SAME_MAP
