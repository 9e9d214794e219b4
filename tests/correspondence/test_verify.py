"""Map hypotheses and their verification: the scores, the labelling rule, the JSON and -v."""

from __future__ import annotations

import dataclasses
import json
import logging
import math

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from qapcorr.commands.demo import demo_paths
from qapcorr.correspondence.config import MatchConfig
from qapcorr.correspondence.dense import DenseMapper, Screened
from qapcorr.correspondence.evaluation import evaluate_match
from qapcorr.correspondence.hypotheses import (
    FLIP_MARGIN,
    SOURCES,
    Hypothesis,
    generate,
    sign_margins,
)
from qapcorr.correspondence.pipeline import match_shapes, solve_choice
from qapcorr.correspondence.verify import (
    FINALIST_RANGE,
    Candidate,
    MapScores,
    score_points,
    screen_candidates,
    select,
)
from qapcorr.progress import Stages
from qapcorr.shapes.mesh import from_original_ids, make_mesh
from qapcorr.shapes.prepare import prepare_shape

# the bundled wolves, small: 10 x 20 samples, 200 coarse samples, 40 dense eigenpairs
SMALL = dict(n_x=10, n_y=20, n_coarse=200, n_clusters=10, dense_k=40, shells_k=60, time_limit=30)


@pytest.fixture(scope="module")
def wolves():
    r = match_shapes(*demo_paths(), **SMALL)
    evaluate_match(r, "identity")
    return r


def test_verified_match_keeps_the_right_maps(wolves):
    r = wolves
    assert [a.kind for a in r.alignments] == ["primary", "symmetric"]
    p, s = r.primary, r.symmetric
    # the identity truth: the primary is the direct map, the symmetric its mirror
    assert p.scores["geodesic_error"] < 0.05 < s.scores["geodesic_error"]
    assert p.map_orientation > 0.5 and s.map_orientation < -0.5
    assert p.labelled_by == s.labelled_by == "verification"
    assert p.dense is not None and p.dense.shape == (r.x.mesh.n_original,)
    kept = [c for c in r.candidates if c.kept]
    assert sorted(c.kept for c in kept) == ["primary", "symmetric"]
    assert {c.hypothesis.source for c in r.candidates} <= set(SOURCES)
    assert any(c.hypothesis.source == "sign-free" for c in r.candidates)
    # the kept ones cover the most of Y among the converted maps of their orientation
    prim = next(c for c in kept if c.kept == "primary")
    pres = [c for c in r.candidates if c.duplicate_of is None and c.face_orientation
            and c.face_orientation > 0]
    assert prim.dense_coverage == max(c.dense_coverage for c in pres)
    assert 0.3 < prim.dense_coverage <= 1.0


def test_a_forced_wrong_sign_is_rejected(wolves):
    """The best sign sequence with its most firmly determined sign flipped: a proven optimum
    of the wrong problem. Its dense maps score worse than the right one's, so the verification
    keeps the right one whatever order they come in. The descriptor term alone (``variant=
    "linear"``) so that the wrong sign shows in the seed: on the near-isometric wolves the
    geodesic term would override one sign."""
    r = wolves
    own = next(c.hypothesis for c in r.candidates
               if c.hypothesis.detail == "kept by the sign stage (primary)")
    right = Hypothesis("signs", "eig", own.signs, own.perm)
    i = int(np.argmax(r.verification.sign_margins))
    wrong_signs = list(right.signs)
    wrong_signs[i] = -wrong_signs[i]
    wrong = Hypothesis("flip", "eig", tuple(wrong_signs), right.perm,
                       detail=f"forced wrong sign {i + 1}")
    cfg = MatchConfig(**SMALL, variant="linear")
    st = Stages("test", progress=False)
    st.timings["iqp"], st.timings["refine"] = [], []
    aligns = [solve_choice(r.pair, h, cfg, st, None, j, r.x.mesh, r.y.mesh, kind="candidate")
              for j, h in enumerate((wrong, right))]
    assert all(a.status == "optimal" for a in aligns)  # both proven: the IQP cannot tell
    # the wrong seed is wrong: its samples land far from their true (identity) images
    err = [np.mean([r.y.heat.from_vertex(int(t))[int(v)] for t, v in a.pairs]) for a in aligns]
    assert err[0] > 2 * err[1]
    mapper = DenseMapper.of(r.x, r.y, cfg)
    cands = screen_candidates([wrong, right], aligns, mapper)
    best_wrong = min(c.scores.score for c in cands if c.hypothesis is wrong)
    best_right = min(c.scores.score for c in cands if c.hypothesis is right)
    assert best_right < best_wrong
    d = select(cands, mapper)
    assert d.primary.hypothesis is right
    assert d.margins["primary"] > 0


def test_sign_margins_and_flips(wolves):
    r = wolves
    m = r.verification.sign_margins
    assert len(m) == r.params["k"] and all(math.isfinite(v) for v in m)
    est = r.signs
    best = est.candidates[0]
    # margin i is the relative rise of the coarse distortion when sign i is flipped
    by = {c.signs: c.distortion for c in est.candidates}
    for i, v in enumerate(m):
        f = list(best.signs)
        f[i] = -f[i]
        assert v == pytest.approx(by[tuple(f)] / best.distortion - 1.0)
    # every weak sign gives a flip hypothesis; a firm one does not
    hyps = generate(est, [], m, descriptor="eig", sign_free=False)
    flips = {h.signs for h in hyps if h.source == "flip"}
    for i, v in enumerate(m):
        f = list(best.signs)
        f[i] = -f[i]
        assert (tuple(f) in flips) == (v < FLIP_MARGIN and tuple(f) not in
                                        {h.signs for h in hyps if h.source == "signs"})


def test_sign_margins_recompute_what_the_estimate_lacks(wolves):
    est = r_est = wolves.signs
    sx, sy, k = wolves.x, wolves.y, wolves.params["k"]
    cx, cy = sx.samples.indices, sy.samples.indices
    from qapcorr.shapes.distances import symmetrized

    args = (sx.spectrum.evecs[cx, 1:k + 1], sy.spectrum.evecs[cy, 1:k + 1],
            symmetrized(sx.samples.distances[:, cx]), symmetrized(sy.samples.distances[:, cy]))
    import dataclasses

    only_best = dataclasses.replace(est, candidates=est.candidates[:1])
    assert sign_margins(only_best, *args) == pytest.approx(sign_margins(r_est, *args))


def test_json_and_verbose_log(wolves, caplog):
    d = json.loads(json.dumps(wolves.to_dict(), default=float))
    assert {"candidates", "decision", "sign_margins"} <= set(d)
    c = d["candidates"][0]
    for key in ("source", "descriptor", "signs", "status", "score", "scores", "requested",
                "face_orientation", "kept", "duplicate_of", "detail"):
        assert key in c
    assert {x["kept"] for x in d["candidates"]} >= {"primary", "symmetric"}
    prim = d["decision"]["primary"]
    assert d["candidates"][prim["candidate"]]["kept"] == "primary"
    assert prim["margin"] > 0
    from qapcorr.correspondence.verify import log_decision

    with caplog.at_level(logging.INFO, logger="qapcorr"):
        log_decision(wolves.verification, "t")
    text = caplog.text
    assert "primary = candidate" in text and "margin" in text and "runner-up" in text


def test_verify_false_is_the_papers_pipeline():
    r = match_shapes(*demo_paths(), verify=False, **SMALL)
    assert r.verification is None and r.candidates == []
    assert r.primary.labelled_by in ("spectrum", "map")
    assert "candidates" not in r.to_dict()


# ---------------------------------------------------------------- the labelling rule alone
@pytest.fixture(scope="module")
def sphere():
    """A sphere symmetric under x -> -x, with its reflection as a vertex map."""
    m = trimesh.creation.icosphere(subdivisions=3)
    mesh = make_mesh(np.asarray(m.vertices), np.asarray(m.faces), "sphere")
    V = mesh.vertices
    mirror = cKDTree(V).query(V * np.array([-1.0, 1.0, 1.0]))[1]
    assert np.allclose(V[mirror], V * [-1, 1, 1], atol=1e-9)
    s = prepare_shape(mesh, n_samples=60, n_eigs=31, cache=False)
    return s, mirror


def _candidates(s, mirror, specs):
    """identity (+), mirror (-), identity again, each with a made-up score."""
    mapper = DenseMapper(s, s, 10, "landmarks", 30, 20)
    ident = np.arange(s.mesh.n_vertices)
    hyp = Hypothesis("signs", "eig", None)
    out = []
    for i, (full, score, point_orientation) in enumerate(specs):
        m = ident if full == "id" else mirror
        out.append(Candidate(i, hyp, None, 0, MapScores(score, 1.0, 0.0, point_orientation),
                             Screened(None, mapper.points(m), 0, m)))
    return mapper, out


def test_labelling_rule_best_of_each_orientation(sphere):
    s, mirror = sphere
    mapper, cands = _candidates(s, mirror, [("mirror", 0.1, -0.9), ("id", 0.3, 0.9),
                                            ("id", 0.2, 0.9), ("mirror", 0.4, -0.9)])
    d = select(cands, mapper)
    # the lowest score of each face orientation, whatever the order
    assert d.primary.index == 2 and d.symmetric.index == 0
    assert d.primary.face_orientation > 0.9 and d.symmetric.face_orientation < -0.9
    # margins: to the best *different* map of the same orientation; candidates 1 and 2 are
    # the same map, so the primary has no rival, the symmetric neither (3 equals 0)
    assert d.margins["primary"] == math.inf and d.margins["symmetric"] == math.inf


def test_labelling_rule_coverage_decides_between_finalists(sphere):
    """Of two preserving finalists the one covering more of Y is kept, even when its score is
    the worse: a squeeze of the sphere towards a pole keeps the orientation but leaves part
    of the sphere without a preimage."""
    s, mirror = sphere
    V = s.mesh.vertices
    W = V + np.array([0.0, 0.0, 0.8])
    squeeze = cKDTree(V).query(W / np.linalg.norm(W, axis=1, keepdims=True))[1]
    mapper, cands = _candidates(s, mirror, [("id", 0.2, 0.9), ("mirror", 0.3, -0.9)])
    hyp = cands[0].hypothesis
    cands.insert(0, Candidate(2, hyp, None, 0, MapScores(0.18, 1.0, 0.0, 0.9),
                              Screened(None, mapper.points(squeeze), 0, squeeze)))
    d = select(cands, mapper)
    assert cands[0].face_orientation > 0.2  # a preserving map, converted as a finalist
    assert cands[0].dense_coverage < cands[1].dense_coverage == pytest.approx(1.0)
    assert d.primary.index == 0 and d.symmetric.index == 1  # the identity, not the squeeze
    assert d.runners_up["primary"] == 2
    assert d.margins["primary"] == pytest.approx(1.0 / cands[0].dense_coverage - 1.0)
    # a second finalist far behind in score is not converted: the squeeze stays
    far = [dataclasses.replace(c, scores=dataclasses.replace(c.scores, commutativity=score),
                               dense=None, face_orientation=None, dense_coverage=None)
           for c, score in zip(cands, (0.1, 0.2, 0.3), strict=True)]
    d = select(far, mapper)
    assert far[0].scores.score * (1 + FINALIST_RANGE) < far[1].scores.score
    assert d.primary.index == 2 and far[1].dense is None


def test_labelling_rule_face_orientation_over_the_point_maps(sphere):
    """The point map's orientation picks the finalists; the dense map's faces decide."""
    s, mirror = sphere
    # the mirror's point orientation is (wrongly) positive: its faces still say reversing
    mapper, cands = _candidates(s, mirror, [("mirror", 0.1, 0.9), ("id", 0.3, 0.9)])
    d = select(cands, mapper)
    assert d.primary.index == 1 and d.symmetric.index == 0


def test_labelling_rule_without_a_preserving_map(sphere):
    s, mirror = sphere
    mapper, cands = _candidates(s, mirror, [("mirror", 0.2, -0.9), ("mirror", 0.1, -0.9)])
    d = select(cands, mapper)
    assert d.primary.index == 1 and d.symmetric is None


def test_scores_of_the_identity_and_a_scramble(sphere):
    s, _ = sphere
    px = py = s.samples.indices
    specs = (s.spectrum, s.spectrum)
    ident = score_points(s, s, px, py, np.arange(len(px)), specs, k=20)
    assert ident.commutativity == pytest.approx(0.0, abs=1e-9)
    assert ident.coverage == 1.0 and ident.distortion == pytest.approx(0.0, abs=1e-12)
    assert ident.orientation == 1.0
    perm = np.random.default_rng(0).permutation(len(px))
    scrambled = score_points(s, s, px, py, perm, specs, k=20)
    assert scrambled.commutativity > 0.3 and scrambled.distortion > 0.3
    assert scrambled.score > ident.score
    collapsed = score_points(s, s, px, py, np.zeros(len(px), dtype=np.int64), specs, k=20)
    assert collapsed.coverage == 1 / len(py)


def test_verify_settings_are_checked():
    with pytest.raises(TypeError, match="verify"):
        MatchConfig(verify=1)
    with pytest.raises(ValueError, match="hypothesis_time_limit must be > 0"):
        MatchConfig(hypothesis_time_limit=0)
    with pytest.raises(TypeError, match="time_budget must be a number"):
        MatchConfig(time_budget="1 min")
    assert MatchConfig(time_budget=float("inf")).time_budget is None
    with pytest.raises(ValueError, match="dense_k"):
        MatchConfig(dense_method="oriented", dense_k=8)


def test_a_duplicate_seed_is_not_extended_twice(wolves):
    r = wolves
    cfg = MatchConfig(**SMALL)
    h = r.candidates[0].hypothesis
    a = r.candidates[0].alignment
    mapper = DenseMapper.of(r.x, r.y, cfg)
    cands = screen_candidates([h, h], [a, a], mapper)
    n = len(mapper.orientations)
    assert [c.duplicate_of for c in cands] == [None] * n + list(range(n))
    assert all(cands[i + n].scores is cands[i].scores for i in range(n))
    y = from_original_ids(r.y.mesh, a.pairs[:, 1])
    assert np.array_equal(cands[0].screened.points, mapper.screen(y, orientation=1).points)


def test_a_short_budget_cuts_hypotheses_not_the_match():
    r = match_shapes(*demo_paths(), time_budget=1.0, **SMALL)
    b = r.verification.budget
    assert b.cut and r.primary is not None and r.primary.dense is not None
    solved = {(c.hypothesis.source, c.hypothesis.descriptor, c.hypothesis.signs)
              for c in r.candidates}
    for cut in b.cut:
        key = (cut["source"], cut["descriptor"], None if cut["signs"] is None
               else tuple(cut["signs"]))
        assert cut["stage"] in ("iqp", "verify")
        assert cut["stage"] == "verify" or key not in solved
    d = json.loads(json.dumps(r.to_dict(), default=float))["budget"]
    assert d["seconds"] == 1.0 and d["over"] and len(d["cut"]) == len(b.cut)
    # without a budget nothing is cut
    full = match_shapes(*demo_paths(), time_budget=None, **SMALL)
    assert full.verification.budget.cut == [] and full.to_dict()["budget"]["seconds"] is None


def test_budget_shares_the_iqp_allowance():
    from qapcorr.correspondence.budget import IQP_SHARE, MIN_IQP, Budget

    b = Budget(None, 0.0)
    b.open_iqps()
    assert b.iqp_allowance is None and b.iqp_limit(10.0, 3) == 10.0 and b.iqp_limit(None, 3) is None
    import time

    b = Budget(40.0, time.perf_counter())
    b.open_iqps()
    assert b.iqp_allowance == pytest.approx(IQP_SHARE * 40.0, rel=0.01)
    # an even share of what is left, capped by the IQP's own limit
    assert b.iqp_limit(100.0, 5) == pytest.approx(b.iqp_allowance / 5)
    assert b.iqp_limit(0.5, 5) == 0.5
    b.spend_iqp(b.iqp_allowance - MIN_IQP / 2)  # a long IQP used it up: the rest are cut
    assert b.iqp_limit(10.0, 2) is False
    assert b.can_extend(0.1, 2, 4) and not b.can_extend(100.0, 2, 4)
