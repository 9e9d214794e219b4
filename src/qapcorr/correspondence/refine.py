"""Vertex-level refinement of a sampled correspondence.

The IQP matches ``n_x`` samples of X to ``n_y`` samples of Y, so no matched point can be closer
to its true image than the nearest Y *sample* (the "sampling floor" of
:func:`~qapcorr.correspondence.evaluation.sampling_floor`: 0.04--0.055 √area on the TOSCA
cats and michaels at 20 × 40). Refinement keeps the x samples and the region each one was sent
to, and moves each matched y to the vertex of Y near it that lowers the same objective (Eq. 11)
evaluated on vertices instead of samples:

.. math::

    \\mathrm{Dis}(y_1..y_n) = \\sum_i \\frac{\\lVert f(x_i) - f(y_i)\\rVert}{s_b}
        + \\lambda \\sum_{i \\ne m} \\frac{|d_X(x_i, x_m) - d_Y(y_i, y_m)|}{s_q},

with the IQP's normalising constants ``s_b``, ``s_q``. It is coordinate descent: one point at a
time, over the vertices of Y within ``radius`` of the point's IQP image (the anchor), with the
other points fixed; a sweep visits every point; it stops when a sweep moves nothing. Anchoring the
search to the IQP image (not to the current position) is what keeps a point from drifting, sweep
after sweep, onto the symmetric side of the shape: the IQP decides *where*, refinement *exactly
where*.

``relocate=True`` adds a second phase without anchors: each point in turn may move to *any*
vertex of Y, given all the others. It lowers the objective further and repairs a single point
sent to the wrong region, but on strongly non-isometric pairs (TOSCA cats, michael2) the lower
objective is often not a lower error, so the pipeline leaves it off (``MatchResult.refine_from``
exposes it; ``benchmarks/shapes.py`` measures it).

Distances ``d_Y(v, y_m)`` come from one geodesic field per distinct current image (the FPS rows
already hold the fields of the samples; a moved point costs one more solve).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.pairwise import MetricDistortion
from ..core.problem import DEFAULT_LAM
from ..shapes.distances import symmetrized
from ..shapes.prepare import ShapeData

__all__ = ["RefineResult", "refine_matches", "distortion", "Fields", "VertexLevel"]


@dataclass(eq=False)
class RefineResult:
    """Output of :func:`refine_matches`.

    Attributes
    ----------
    vertices : ndarray of int64, shape (n_x,)
        Refined image of each x (vertex ids of Y).
    dis_l, dis_q, dis : float
        ``Dis_l``, ``Dis_q`` and ``Dis = Dis_l + λ·Dis_q`` at ``vertices`` (normalised as the
        IQP's; ``d_Y`` symmetrised).
    dis_initial : float
        The same objective at the initial vertices.
    sweeps : int
        Sweeps run, both phases together with ``relocate`` (the last of each phase moved nothing
        unless ``max_sweeps`` was reached).
    moved : int
        Points whose image changed.
    """

    vertices: np.ndarray
    dis_l: float
    dis_q: float
    dis: float
    dis_initial: float
    sweeps: int
    moved: int

    def to_dict(self) -> dict:
        return dict(dis_l=self.dis_l, dis_q=self.dis_q, dis=self.dis,
                    dis_initial=self.dis_initial, sweeps=self.sweeps, moved=self.moved)


class Fields:
    """Geodesic fields on Y, computed once per vertex (``known`` rows first), as ``dtype``."""

    def __init__(self, field: Callable[[int], np.ndarray], known: dict[int, np.ndarray],
                 dtype=np.float64):
        self._field = field
        self._known = known  # converted on first use: it may hold every FPS row of Y
        self._dtype = dtype
        self._cache: dict[int, np.ndarray] = {}

    def __call__(self, v: int) -> np.ndarray:
        v = int(v)
        if v not in self._cache:
            d = self._known.get(v)
            self._cache[v] = np.asarray(self._field(v) if d is None else d, dtype=self._dtype)
        return self._cache[v]


def distortion(DX, FX, FY, vertices, fields, *, scale_b: float,
               scale_q: float) -> tuple[float, float]:
    """``(Dis_l, Dis_q)`` of the map ``x_i -> vertices[i]`` (vertex-level Eq. 11).

    Both are normalised as the IQP's (``Dis = Dis_l + λ·Dis_q``, as in
    :meth:`qapcorr.core.problem.QAPProblem.evaluate`).

    ``fields(v)`` returns the geodesic distances from vertex ``v`` of Y to all vertices;
    ``d_Y(u, v)`` is taken as the mean of the two fields' values (heat-method fields are not
    exactly symmetric).
    """
    v = np.asarray(vertices, dtype=np.int64)
    dl = float(np.linalg.norm(FX - FY[v], axis=1).sum()) / scale_b
    G = np.stack([fields(int(u))[v] for u in v])
    G = 0.5 * (G + G.T)
    dq = float(np.abs(DX - G).sum()) / scale_q
    return dl, dq


def refine_matches(y_init, DX, FX, FY, field: Callable[[int], np.ndarray], *, radius: float,
                   lam: float = DEFAULT_LAM, scale_b: float = 1.0, scale_q: float = 1.0,
                   known_fields: dict[int, np.ndarray] | None = None, exclusive: bool = False,
                   max_sweeps: int = 10, relocate: bool = False) -> RefineResult:
    """Move each matched y to the nearby vertex that lowers the vertex-level objective.

    Parameters
    ----------
    y_init : array_like of int, shape (n_x,)
        Initial image of each x sample (vertex ids of Y), e.g. the IQP's matched samples.
    DX : ndarray, shape (n_x, n_x)
        Distances between the x samples (symmetric, zero diagonal).
    FX : ndarray, shape (n_x, d)
        Descriptors of the x samples.
    FY : ndarray, shape (n_vertices_y, d)
        Descriptors of every vertex of Y (same signs as used for the IQP).
    field : callable
        ``field(v)`` -> geodesic distances from vertex ``v`` of Y to all its vertices, in the
        units of ``DX``.
    radius : float
        Search radius around each initial image (e.g. the covering radius of Y's samples).
    lam, scale_b, scale_q : float
        λ and the normalising constants of the IQP (``problem.scale_b``, ``problem.scale_q``).
    known_fields : dict, optional
        Fields already computed (vertex -> row), e.g. the FPS rows.
    exclusive : bool
        Keep the images distinct (injective and bijective constraint sets).
    max_sweeps : int
        Upper bound on the sweeps of each phase.
    relocate : bool
        After the anchored descent stops, go on with sweeps whose candidates are *all* vertices
        of Y: a point moves to another region only when that lowers the objective with every
        other point fixed. One point at a time cannot carry the map en bloc to its mirror (the
        other points' distances pin each one down), so the anchors are no longer needed; it
        repairs single points the IQP sent to the wrong sample.

    Returns
    -------
    RefineResult

    Raises
    ------
    ValueError
        Inconsistent shapes, a non-positive radius or scale.
    """
    y0 = np.asarray(y_init, dtype=np.int64)
    DX = np.asarray(DX, dtype=np.float64)
    FX = np.asarray(FX, dtype=np.float64)
    FY = np.asarray(FY, dtype=np.float64)
    n = y0.size
    if DX.shape != (n, n):
        raise ValueError(f"DX must be ({n}, {n}) for {n} initial images, got {DX.shape}")
    if FX.ndim != 2 or FX.shape[0] != n or FY.ndim != 2 or FY.shape[1] != FX.shape[1]:
        raise ValueError(f"FX (n_x, d) and FY (n_vertices, d) disagree: {FX.shape} vs "
                         f"{FY.shape}")
    if n and (y0.min() < 0 or y0.max() >= FY.shape[0]):
        raise ValueError(f"initial images must be vertex ids in 0..{FY.shape[0] - 1}")
    if not radius > 0 or not scale_b > 0 or not scale_q > 0:
        raise ValueError(f"radius, scale_b and scale_q must be > 0, got {radius}, {scale_b}, "
                         f"{scale_q}")
    if isinstance(max_sweeps, bool) or not isinstance(max_sweeps, int | np.integer) \
            or max_sweeps < 0:
        raise ValueError(f"max_sweeps must be a non-negative integer, got {max_sweeps!r}")
    if not isinstance(relocate, bool | np.bool_):
        raise TypeError(f"relocate must be a bool, got {type(relocate).__name__}")
    fields = Fields(field, known_fields or {})
    # Candidate sets are fixed by the anchors; their descriptor costs with them.
    balls = [np.flatnonzero(fields(int(v)) <= radius) for v in y0]
    lin = [np.linalg.norm(FY[ball] - FX[i], axis=1) / scale_b for i, ball in enumerate(balls)]
    w = 2.0 * lam / scale_q  # y_i appears in the pairs (i, m) and (m, i)
    cur = y0.copy()
    sweeps = _descend(cur, balls, lin, DX, fields, w, exclusive, max_sweeps)
    if relocate:
        everything = np.arange(FY.shape[0])
        lin_all = [np.linalg.norm(FY - FX[i], axis=1) / scale_b for i in range(n)]
        sweeps += _descend(cur, [everything] * n, lin_all, DX, fields, w, exclusive,
                           max_sweeps)
    kw = dict(scale_b=scale_b, scale_q=scale_q)
    dl0, dq0 = distortion(DX, FX, FY, y0, fields, **kw)
    dl, dq = distortion(DX, FX, FY, cur, fields, **kw)
    if dl + lam * dq > dl0 + lam * dq0:
        # Local costs use one-sided heat fields; keep the start if the symmetrised objective
        # says the moves did not pay.
        cur, dl, dq = y0.copy(), dl0, dq0
    return RefineResult(cur, dl, dq, dl + lam * dq, dl0 + lam * dq0, sweeps,
                        int((cur != y0).sum()))


def _descend(cur: np.ndarray, cands, lin, DX, fields: Fields, w: float, exclusive: bool,
             max_sweeps: int) -> int:
    """Coordinate descent in place: point ``i`` moves within ``cands[i]`` (costs ``lin[i]``)."""
    n = cur.size
    sweeps = 0
    for sweeps in range(1, max_sweeps + 1):  # noqa: B007 -- sweeps is reported
        changed = False
        for i in range(n):
            others = np.delete(np.arange(n), i)
            ball = cands[i]
            F = np.stack([fields(int(cur[m]))[ball] for m in others]) if others.size else \
                np.zeros((0, ball.size))
            cost = lin[i] + w * np.abs(DX[i, others][:, None] - F).sum(axis=0)
            if exclusive:
                cost[np.isin(ball, cur[others])] = np.inf
            here = np.flatnonzero(ball == cur[i])
            j = int(np.argmin(cost))
            # move only on a strict improvement, so ties never make it cycle
            if here.size and not cost[j] < cost[here[0]]:
                continue
            if ball[j] != cur[i]:
                cur[i] = ball[j]
                changed = True
        if not changed:
            break
    return sweeps


@dataclass(eq=False)
class VertexLevel:
    """Eq. 11 on vertices of Y for one pair: what refinement and
    :meth:`~qapcorr.correspondence.results.MatchResult.vertex_objective` share.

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
    def of(cls, sx: ShapeData, sy: ShapeData, n_x: int, n_y: int) -> VertexLevel:
        ix, iy = sx.samples.indices[:n_x], sy.samples.indices[:n_y]
        DX = symmetrized(sx.samples.distances[:n_x][:, ix])
        DY = symmetrized(sy.samples.distances[:n_y][:, iy])
        return cls(DX, sy.distance_rows(), sy.heat.from_vertex,
                   MetricDistortion(DX, DY, "l1").max_abs(), sy.samples.covering_radius(n_y))

    def refine(self, y0, FX, FYall, scale_b: float, *, lam: float, radius: float,
               exclusive: bool, relocate: bool = False) -> RefineResult:
        """:func:`refine_matches` with ``radius`` in covering radii."""
        return refine_matches(y0, self.DX, FX, FYall, self.field, radius=radius * self.cover,
                              lam=lam, scale_b=scale_b, scale_q=self.scale_q,
                              known_fields=self.known, exclusive=exclusive, relocate=relocate)

    def objective(self, vertices, FX, FYall, scale_b: float) -> tuple[float, float]:
        """``(Dis_l, Dis_q)`` of ``x_i -> vertices[i]`` (:func:`distortion`)."""
        return distortion(self.DX, FX, FYall, vertices, Fields(self.field, self.known),
                          scale_b=scale_b, scale_q=self.scale_q)


