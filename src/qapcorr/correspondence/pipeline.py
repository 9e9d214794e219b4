"""The paper's pipeline end to end: two meshes in, one alignment per symmetry out.

Stages (each a module of :mod:`qapcorr.shapes` or of this package, so any one can be run alone):

1. load and validate the meshes, move their spikes back onto the surface (``despike=True``,
   the default; :mod:`qapcorr.shapes.spikes`), scale both to unit area (``scale="area"``, the
   default), to unit geodesic diameter (``scale="diameter"``, the paper's choice) or to unit
   mean geodesic distance between the coarse samples (``scale="mean-distance"``);
2. Laplace--Beltrami eigenpairs (:func:`qapcorr.shapes.spectral.spectrum`);
3. farthest-point sampling in heat-method geodesic distance, ``N₁`` coarse samples per shape; the
   matching samples are the first ``n_x`` (``n_y``) of them (FPS is greedy, so they are exactly
   the ``n``-sample FPS);
4. sign sequences from the coarse samples (:mod:`~qapcorr.correspondence.sequences`, Sec. 5.3);
5. for each kept sign sequence one problem from the pair's problems
   (:class:`~qapcorr.correspondence.pair.PairProblems`: ``b`` the L2 distance of the
   sign-corrected eigenfunctions (Eq. 9), ``C = |D_X - D_Y|`` (Eq. 10), both max-normalised
   (Eq. 11)), solved with :func:`qapcorr.solve`;
6. (``refine=True``, the default; not in the paper) each matched y moved from its sample to the
   nearby vertex of Y that lowers the same objective on vertices
   (:mod:`~qapcorr.correspondence.refine`);
7. (``dense=True``; not in the paper) each alignment extended to every vertex of X
   (:mod:`~qapcorr.correspondence.dense`).

The alignments come out as ``primary`` then ``symmetric``: the orientation test of
:func:`~qapcorr.correspondence.orientation.orientation_score` (which uses the face winding) puts the
orientation-preserving sign sequence first. Intrinsically the direct and the mirrored map are
equally good, so this is the only thing that tells them apart; it needs both meshes to have
consistent (e.g. outward) winding.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..progress import Stages
from ..shapes.mesh import Mesh, from_original_ids, to_original_ids
from ..shapes.prepare import ShapeData, as_mesh, prepare_shapes
from .config import MatchConfig
from .labels import map_score, relabel
from .pair import PairProblems, eigenpairs_needed
from .refine import Fields, VertexLevel
from .results import Alignment, MatchResult
from .sequences import SignChoice, choose_sequences
from .signs import SignEstimate

if TYPE_CHECKING:
    from .hypotheses import Hypothesis
    from .verify import Verification

__all__ = ["match_shapes", "prepare_pair", "sign_stage", "solve_choice", "dense_maps",
           "verified_alignments", "sign_margins_of"]


def match_shapes(X, Y, config: MatchConfig | None = None, **overrides) -> MatchResult:
    """Correspondence between two approximately isometric shapes (the paper's method).

    Parameters
    ----------
    X, Y : str, Path or mesh
        Paths to .off/.obj/.ply files, :class:`~qapcorr.shapes.mesh.Mesh` objects or anything
        with ``vertices`` and ``faces`` (e.g. a ``trimesh.Trimesh``).
    config : MatchConfig, optional
        Every setting (:class:`~qapcorr.correspondence.config.MatchConfig`; its docstring lists
        them by stage). Default: the defaults.
    **overrides
        Settings that replace the config's, e.g. ``lam=0.2, time_limit=60``.

    Returns
    -------
    MatchResult
        ``primary`` first, then ``symmetric`` (see the module docstring).

    Raises
    ------
    ValueError, TypeError
        A bad setting (before any expensive stage), or too many samples for a mesh.
    RuntimeError
        A solver found no feasible assignment.

    Examples
    --------
    >>> import qapcorr
    >>> from qapcorr.commands.demo import demo_paths
    >>> r = qapcorr.match_shapes(*demo_paths(), n_x=8, n_y=16, time_limit=30)
    >>> r.primary.kind, r.primary.pairs.shape, r.primary.status
    ('primary', (8, 2), 'optimal')
    """
    cfg = MatchConfig.resolve(config, **overrides)
    st = Stages("match", progress=cfg.progress)
    try:
        with st.stage("load"):
            mx, my = as_mesh(X, "X"), as_mesh(Y, "Y")
            if cfg.despike:
                mx, my = _despiked(mx), _despiked(my)
        check_sample_counts(mx, my, cfg)
        with st.stage("prepare", label="stages 1-3 (LBO, geodesics, FPS)"):
            sx, sy = prepare_pair(mx, my, cfg)
        for key in ("lbo", "geodesics", "sampling", "cache"):
            if key in sx.timings or key in sy.timings:
                st.add(key, sx.timings.get(key, 0.0) + sy.timings.get(key, 0.0))
        with st.stage("signs", label="sign sequences"):
            estimate, choices = sign_stage(sx, sy, cfg)
        with st.stage("geodesics", label="sample distances"):
            pair = PairProblems.from_shapes(sx, sy, n_x=cfg.n_x, n_y=cfg.n_y, k=cfg.k,
                                            metric=cfg.metric)
        st.timings["iqp"], st.timings["refine"] = [], []
        vertex_level = None
        if cfg.refine:
            with st.stage("refine", append=True, label="refinement setup"):
                vertex_level = VertexLevel.of(sx, sy, cfg.n_x, cfg.n_y)
        st.timings["dense"] = []
        verified = None
        if cfg.verify:
            verified = verified_alignments(pair, estimate, choices, sx, sy, cfg, st,
                                           vertex_level, mx, my, X)
            alignments = verified.alignments
        else:
            alignments = [solve_choice(pair, c, cfg, st, vertex_level, rank, mx, my)
                          for rank, c in enumerate(choices)]
        if cfg.refine and alignments:  # the setup counts in the first alignment's time
            setup = st.timings["refine"].pop(0)
            st.timings["refine"][0] += setup
        if cfg.dense and not cfg.verify:
            dense_maps(alignments, sx, sy, cfg, st, X)
        if not cfg.verify:
            with st.stage("labels", label="orientation of the maps"):
                alignments = relabel(alignments, [
                    map_score(sx, sy, a, None if a.dense is not None
                              else _fields(a, sy, vertex_level)) for a in alignments])
    finally:
        timings = st.close()
    params = {**cfg.params(), "x": mx.name, "y": my.name}
    return MatchResult(alignments, timings, sx, sy, to_original_ids(mx, pair.samples_x),
                       to_original_ids(my, pair.samples_y), estimate, params, pair,
                       vertex_level, verification=verified)


def check_sample_counts(mx: Mesh, my: Mesh, cfg: MatchConfig) -> None:
    """``ValueError`` when a shape has fewer vertices than matching samples."""
    for name, m, n in (("n_x", mx, cfg.n_x), ("n_y", my, cfg.n_y)):
        if n > m.n_vertices:
            raise ValueError(f"{name}={n} exceeds the {m.n_vertices} vertices of {m.name}")


def sign_stage(sx: ShapeData, sy: ShapeData, cfg: MatchConfig, *, signed: bool | None = None
               ) -> tuple[SignEstimate | None, list[SignChoice]]:
    """Stage 4 for ``cfg``: :func:`~qapcorr.correspondence.sequences.choose_sequences` with the
    config's settings (``signed``: default, whether ``cfg.descriptor`` depends on the signs)."""
    return choose_sequences(
        sx, sy, k=cfg.k, signed=_signed(cfg.descriptor) if signed is None else signed,
        n_clusters=cfg.n_clusters, symmetries=cfg.symmetries, seed=cfg.seed,
        sign_rank=cfg.sign_rank, switch_gap=cfg.switch_gap)


def prepare_pair(mx: Mesh, my: Mesh, cfg: MatchConfig) -> tuple[ShapeData, ShapeData]:
    """Stages 1--3 of both shapes for ``cfg`` (:func:`~qapcorr.shapes.prepare.prepare_shapes`).

    The coarse samples are the matching samples' superset: ``n_coarse`` of them when the
    descriptor needs sign sequences or the maps are verified (their scores are measured on the
    coarse samples), else just the matching ones.
    """
    n_eigs = eigenpairs_needed(cfg.descriptor, cfg.k, cfg.metric)
    # Independent draws for the two start vertices: identical triangulations (TOSCA poses)
    # with the same start would give near-identical samples and an unrealistically easy problem.
    starts = np.random.default_rng(cfg.seed).integers(0, [mx.n_vertices, my.n_vertices])
    coarse = _signed(cfg.descriptor) or cfg.verify
    n_cx = max(cfg.n_x, cfg.n_coarse) if coarse else cfg.n_x
    n_cy = max(cfg.n_y, cfg.n_coarse) if coarse else cfg.n_y
    common = dict(n_eigs=n_eigs, laplacian=cfg.laplacian, scale=cfg.scale, seed=cfg.seed)
    return prepare_shapes(mx, my, dict(common, n_samples=n_cx, start=int(starts[0])),
                          dict(common, n_samples=n_cy, start=int(starts[1])),
                          workers=cfg.workers, cache=cfg.cache)


def solve_choice(pair: PairProblems, choice: SignChoice | Hypothesis, cfg: MatchConfig,
                 st: Stages, vertex_level: VertexLevel | None, rank: int, mx: Mesh, my: Mesh,
                 *, time_limit: float | None | str = "config", kind: str | None = None
                 ) -> Alignment:
    """Stage 5 (and 6) for one sign sequence or hypothesis: its IQP, solved, then refined.

    ``choice`` gives the signs, the order and (a :class:`~.hypotheses.Hypothesis`) the
    descriptor; ``pair`` must have the eigenpairs that descriptor needs. ``time_limit``:
    seconds for the IQP (default: the config's); ``kind``: the alignment's label (default: the
    choice's).
    """
    from ..solvers import solve

    descriptor = getattr(choice, "descriptor", cfg.descriptor)
    kind = kind or getattr(choice, "kind", "candidate")
    tl = cfg.time_limit if time_limit == "config" else time_limit
    label = f"IQP {rank + 1} ({kind})"
    with st.stage("iqp", append=True, label=label):
        prob = pair.problem(choice.signs, descriptor, cfg.lam, cfg.variant,
                            cfg.constraints, name=f"{pair.name}#{rank}", perm=choice.perm)
        res = solve(prob, cfg.solver, time_limit=tl, seed=cfg.seed,
                    **(cfg.solver_options or {}))
    if res.assignment is None:
        raise RuntimeError(f"solver {cfg.solver!r} found no feasible assignment "
                           f"(status {res.status})")
    a = np.asarray(res.assignment, dtype=np.int64)
    iy = pair.samples_y
    pairs = np.stack([to_original_ids(mx, pair.samples_x), to_original_ids(my, iy[a])], axis=1)
    ref = None
    if vertex_level is not None:
        with st.stage("refine", append=True, label=f"refinement {rank + 1}"):
            FX, FY = pair.features(choice.signs, descriptor, choice.perm)
            lam = 0.0 if cfg.variant == "linear" else cfg.lam
            if cfg.variant == "quadratic":  # b = 0: descriptors that never differ
                FX, FY = np.zeros((len(FX), 1)), np.zeros((len(FY), 1))
            ref = vertex_level.refine(iy[a], FX, FY, prob.scale_b, lam=lam,
                                      radius=cfg.refine_radius,
                                      exclusive=cfg.constraints != "many-to-one")
    final = pairs if ref is None else np.stack(
        [pairs[:, 0], to_original_ids(my, ref.vertices)], axis=1)
    return Alignment(
        kind=kind, signs=choice.signs, support=choice.support, pairs=final,
        assignment=a, dis_l=float(res.dis_l), dis_q=float(res.dis_q), dis=float(res.objective),
        status=res.status, gap=res.gap, time_s=res.time_s, orientation=choice.orientation,
        result=res, pairs_iqp=pairs, refinement=ref, perm=choice.perm,
        descriptor=None if descriptor == cfg.descriptor else descriptor)


def verified_alignments(pair: PairProblems, estimate: SignEstimate | None,
                        choices: list[SignChoice], sx: ShapeData, sy: ShapeData,
                        cfg: MatchConfig, st: Stages, vertex_level: VertexLevel | None,
                        mx: Mesh, my: Mesh, source_x=None) -> Verification:
    """Stages 5--7 with hypotheses: one IQP each, their dense maps scored, two kept.

    The sign stage's own sequences get ``cfg.time_limit`` per IQP, the other hypotheses
    ``cfg.hypothesis_time_limit`` (:mod:`~qapcorr.correspondence.hypotheses`); every IQP's seed
    is extended with each orientation of the dense method and scored on the coarse samples,
    and :func:`~qapcorr.correspondence.verify.select` keeps the primary and the symmetric
    alignment (:mod:`~qapcorr.correspondence.verify`).
    """
    from .budget import Budget
    from .dense import DenseMapper
    from .hypotheses import generate
    from .verify import Verification, log_decision, screen_candidates, select

    mapper = DenseMapper.of(sx, sy, cfg, source_x)
    with st.stage("hypotheses", label="map hypotheses"):
        margins = sign_margins_of(estimate, sx, sy, cfg.k) if estimate is not None else []
        hyps = generate(estimate, choices, margins, descriptor=cfg.descriptor)
    budget = Budget(cfg.time_budget, st.started)
    budget.open_iqps()
    own = len(choices) if estimate is not None else 1
    extra_limit = _min_limit(cfg.time_limit, cfg.hypothesis_time_limit)
    solved, aligns, wide = [], [], None
    for rank, h in enumerate(hyps):
        tl = budget.iqp_limit(cfg.time_limit if rank < own else extra_limit, len(hyps) - rank)
        if tl is False and solved:  # out of time: the rest are cut, not shortened
            budget.cut.extend({"stage": "iqp", **g.to_dict()} for g in hyps[rank:])
            break
        if h.descriptor != cfg.descriptor and wide is None:  # kernel signatures: more pairs
            wide = pair.with_spectra(*mapper.spectra())
        hp = pair if h.descriptor == cfg.descriptor else wide
        a = solve_choice(hp, h, cfg, st, vertex_level, rank, mx, my,
                         time_limit=_MIN_FIRST if tl is False else tl, kind="candidate")
        budget.spend_iqp(a.time_s)
        solved.append(h)
        aligns.append(a)
    with st.stage("verify", label=f"dense maps of {len(solved)} hypotheses"):
        # the sign stage's own hypotheses and the sign-free route are always extended
        always = own + any(h.source == "sign-free" for h in solved[:own + 1])
        candidates = screen_candidates(solved, aligns, mapper, budget=budget,
                                       always=min(always, len(solved)))
        decision = select(candidates, mapper)
    _add_mapper_timings(st, mapper)
    out = Verification.of(decision, candidates, margins, cfg, wide, budget)
    log_decision(out, st.name)
    return out


#: The first IQP's limit when the budget has nothing left for it (a match needs one map).
_MIN_FIRST = 1.0


def sign_margins_of(estimate: SignEstimate, sx: ShapeData, sy: ShapeData, k: int
                    ) -> list[float]:
    """:func:`~qapcorr.correspondence.hypotheses.sign_margins` on the coarse samples the sign
    stage used (Y's eigenfunctions in the estimate's order)."""
    from ..shapes.distances import symmetrized
    from .hypotheses import sign_margins
    from .switching import apply_perm

    cx, cy = sx.samples.indices, sy.samples.indices
    PY = apply_perm(sy.spectrum.evecs[cy, 1:k + 1], estimate.perm)
    return sign_margins(estimate, sx.spectrum.evecs[cx, 1:k + 1], PY,
                        symmetrized(sx.samples.distances[:, cx]),
                        symmetrized(sy.samples.distances[:, cy]))


def _min_limit(a: float | None, b: float | None) -> float | None:
    return b if a is None else a if b is None else min(a, b)


def _fields(a: Alignment, sy: ShapeData, vertex_level: VertexLevel | None):
    """Distances from an alignment's matched points on Y, reusing the refinement's fields."""
    if vertex_level is None:
        return None
    fields = Fields(vertex_level.field, vertex_level.known)
    return np.stack([fields(v) for v in from_original_ids(sy.mesh, a.pairs[:, 1])])


def dense_maps(alignments: list[Alignment], sx: ShapeData, sy: ShapeData, cfg: MatchConfig,
               st: Stages, source_x=None) -> None:
    """Stage 7: ``a.dense`` for every alignment, timed per alignment as ``dense``."""
    from .dense import DenseMapper

    mapper = DenseMapper.of(sx, sy, cfg, source_x)
    for a in alignments:
        with st.stage("dense", append=True, label=f"dense map ({a.kind})"):
            a.dense = mapper.map(from_original_ids(sy.mesh, a.pairs[:, 1]))
            a.dense_method = cfg.dense_method
    _add_mapper_timings(st, mapper)


def _add_mapper_timings(st: Stages, mapper) -> None:
    """The dense stage's own parts: its eigenpairs (``dense_lbo``) and, for ``"shells"``, the
    alignments (``dense_shells``)."""
    st.add("dense_lbo", mapper.timings.get("lbo", 0.0))
    if "shells" in mapper.timings:
        st.add("dense_shells", mapper.timings["shells"])
    if mapper.shells_refused:
        from ..progress import logger

        logger.info("%s: %d shell alignments refused (they turned faces over); their "
                    "oriented maps kept", st.name, mapper.shells_refused)


def _despiked(mesh: Mesh) -> Mesh:
    """:func:`~qapcorr.shapes.spikes.despike`, with a note on the ``"qapcorr"`` logger."""
    from ..progress import logger
    from ..shapes.spikes import despike

    out, moved = despike(mesh)
    if moved:
        logger.info("%s: moved %d spike vertices to their neighbours' centroid", mesh.name,
                    moved)
    return out


def _signed(descriptor: str) -> bool:
    from ..shapes.descriptors import get_descriptor

    return get_descriptor(descriptor).signed
