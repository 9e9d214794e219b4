"""The pipeline end to end (match_shapes, evaluation, CLI commands)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from qapcorr.correspondence.evaluation import evaluate_match
from qapcorr.correspondence.pipeline import match_shapes

BUNDLED = Path(__file__).resolve().parents[2] / "src" / "qapcorr" / "data"
SHARED = Path(__file__).resolve().parents[3] / "shared" / "data" / "meshes"


def _shared_pair(a: str, b: str) -> tuple[Path, Path]:
    x, y = SHARED / "tosca" / f"{a}.off", SHARED / "tosca" / f"{b}.off"
    if not (x.is_file() and y.is_file()):
        pytest.skip(f"shared TOSCA data not found under {SHARED}")
    return x, y


@pytest.fixture(scope="module")
def wolf_result():
    x, y = _shared_pair("wolf0", "wolf1")
    return match_shapes(x, y)


@pytest.mark.slow
def test_wolf_pair_end_to_end(wolf_result):
    r = wolf_result
    floor = evaluate_match(r, "identity")["sampling_floor"]
    prim, sym = r.primary, r.symmetric
    assert prim.kind == "primary" and sym is not None
    assert prim.scores["geodesic_error"] <= 0.05
    # the IQP's own pairs cannot beat the sampling floor; the refined ones can and do here
    iqp_err = _error(r, prim.pairs_iqp)
    assert floor <= iqp_err
    assert prim.scores["geodesic_error"] < iqp_err
    assert prim.refinement is not None and prim.refinement.dis <= prim.refinement.dis_initial
    assert prim.refinement.dis_initial == pytest.approx(prim.dis, rel=0.05)
    assert 0 < prim.scores["geodesic_error_pct_diameter"] < 5
    # the symmetric alignment is the mirror image: far from the direct ground truth
    assert sym.scores["geodesic_error"] > 0.2
    assert prim.map_orientation > 0.5 > -0.5 > sym.map_orientation
    assert prim.labelled_by == sym.labelled_by == "verification"
    assert prim.status == "optimal" and prim.pairs.shape == (20, 2)
    np.testing.assert_array_equal(prim.pairs[:, 0], r.samples_x)
    np.testing.assert_array_equal(prim.pairs_iqp[:, 0], r.samples_x)
    assert set(prim.pairs_iqp[:, 1]) <= set(r.samples_y.tolist())
    assert prim.dis == pytest.approx(prim.dis_l + 0.3 * prim.dis_q)
    for key in ("lbo", "geodesics", "sampling", "signs", "iqp", "refine", "total"):
        assert key in r.timings
    assert len(r.timings["iqp"]) == len({c.hypothesis for c in r.candidates}) >= 2
    d = r.to_dict()
    json.dumps(d)
    assert d["alignments"][0]["kind"] == "primary"
    assert set(d["alignments"][0]["refinement"]) >= {"dis", "dis_initial", "moved", "sweeps"}


def test_vertex_objective_is_the_refinement_objective(wolf_result):
    from qapcorr.shapes.mesh import to_original_ids

    r = wolf_result
    for a in r.alignments:  # verified: the refined seed (its pairs are its dense map's)
        got = r.vertex_objective(to_original_ids(r.y.mesh, a.refinement.vertices), a)
        assert got["dis"] == pytest.approx(a.refinement.dis, rel=1e-9)
        assert got["dis_q"] == pytest.approx(a.refinement.dis_q, rel=1e-9)
        assert got["dis"] == pytest.approx(got["dis_l"] + 0.3 * got["dis_q"])
        start = r.vertex_objective(a.pairs_iqp[:, 1], a)["dis"]
        assert start == pytest.approx(a.refinement.dis_initial, rel=1e-9)
    # the identity map of the wolf (near-isometric poses) has zero descriptor cost only with
    # the right signs: not the mirrored sequence's
    truth = r.samples_x
    mirror = next(c.alignment for c in r.candidates
                  if c.hypothesis.detail == "kept by the sign stage (symmetric)")
    direct = next(c.alignment for c in r.candidates
                  if c.hypothesis.detail == "kept by the sign stage (primary)")
    assert r.vertex_objective(truth, direct)["dis_l"] < r.vertex_objective(truth, mirror)["dis_l"]
    # refining from the truth (a perfect IQP) lowers the objective and stays near the truth
    ref = r.refine_from(truth, direct)
    assert ref.dis <= r.vertex_objective(truth, direct)["dis"] + 1e-12
    assert ref.dis_initial == pytest.approx(r.vertex_objective(truth, direct)["dis"], rel=1e-9)

    assert _error(r, np.stack([truth, to_original_ids(r.y.mesh, ref.vertices)], 1)) < 0.02
    with pytest.raises(ValueError, match="radius"):
        r.refine_from(truth, radius=0)
    with pytest.raises(ValueError, match="20 integer vertex ids"):
        r.vertex_objective(truth[:5])
    with pytest.raises(ValueError, match="outside"):
        r.vertex_objective(np.full(20, 10**7))


def _error(r, pairs) -> float:
    """Eq. 30 error of ``pairs`` (file ids) against the identity ground truth."""
    from qapcorr.correspondence.evaluation import GroundTruth, pair_errors
    from qapcorr.shapes.mesh import from_original_ids

    rows = np.asarray(r.x.samples.distances[: r.params["n_x"]], dtype=float)
    e = pair_errors(rows, from_original_ids(r.y.mesh, pairs[:, 1]),
                    GroundTruth.identity(r.x.mesh, r.y.mesh))
    return float(np.nanmean(e)) / r.x.sqrt_area


def test_refinement_off_keeps_the_iqp_pairs():
    r = match_shapes(BUNDLED / "wolf0.off", BUNDLED / "wolf1.off", n_x=8, n_y=16,
                     descriptor="abs", refine=False, verify=False)
    a = r.primary
    assert a.refinement is None and a.pairs is a.pairs_iqp
    assert "refinement" not in a.to_dict() and r.timings["refine"] == []
    floor = evaluate_match(r, "identity")["sampling_floor"]
    assert a.scores["geodesic_error"] >= floor
    assert a.scores["geodesic_error"] == pytest.approx(_error(r, a.pairs))


def test_default_solver_is_auto_and_runs_pruned_milp():
    # The pipeline's default solver is auto; on the pipeline's IQPs (metric distortion,
    # many-to-one) its "shape" rule picks pruned-milp, the solver the pipeline named before:
    # the same pairs, objective and status as naming it. 4 x 8: few enough assignments (8^4)
    # that auto would enumerate them on any other kind of problem.
    kw = dict(n_x=4, n_y=8, n_coarse=150, n_clusters=10, refine=False)
    auto = match_shapes(BUNDLED / "wolf0.off", BUNDLED / "wolf1.off", **kw)
    named = match_shapes(BUNDLED / "wolf0.off", BUNDLED / "wolf1.off", solver="pruned-milp",
                         **kw)
    assert auto.params["solver"] == "auto"
    for a, b in zip(auto.alignments, named.alignments, strict=True):
        assert a.result.solver == "auto->pruned-milp" and b.result.solver == "pruned-milp"
        assert a.result.extra["auto"]["rule"] == "shape"
        np.testing.assert_array_equal(a.pairs, b.pairs)
        assert (a.dis, a.status) == (b.dis, b.status)


@pytest.mark.slow
def test_two_workers_give_the_serial_result():
    # cache=False: a cached Y would not be sent to the worker at all
    kw = dict(n_x=8, n_y=16, n_coarse=150, n_clusters=10, seed=3, cache=False)
    serial = match_shapes(BUNDLED / "wolf0.off", BUNDLED / "wolf1.off", workers=1, **kw)
    parallel = match_shapes(BUNDLED / "wolf0.off", BUNDLED / "wolf1.off", workers=2, **kw)
    np.testing.assert_array_equal(parallel.y.samples.indices, serial.y.samples.indices)
    np.testing.assert_array_equal(parallel.y.samples.distances, serial.y.samples.distances)
    np.testing.assert_array_equal(parallel.y.spectrum.evecs, serial.y.spectrum.evecs)
    assert [a.signs for a in parallel.alignments] == [a.signs for a in serial.alignments]
    for a, b in zip(parallel.alignments, serial.alignments, strict=True):
        np.testing.assert_array_equal(a.pairs, b.pairs)
    # the rebuilt heat solver of Y is the child's
    v = int(serial.y.samples.indices[0])
    np.testing.assert_allclose(parallel.y.heat.from_vertex(v), serial.y.samples.distances[0],
                               rtol=1e-6, atol=1e-9)
    assert parallel.timings["prepare"] > 0


def test_scale_normalisations_share_the_samples():
    from qapcorr.shapes.prepare import as_mesh, prepare_shape

    m = as_mesh(BUNDLED / "wolf0.off")
    opts = dict(n_samples=60, n_eigs=5, start=7)
    area = prepare_shape(m, scale="area", **opts)
    md = prepare_shape(m, scale="mean-distance", **opts)
    np.testing.assert_array_equal(md.samples.indices, area.samples.indices)
    block = md.samples.distances[:, md.samples.indices].astype(float)
    assert block.sum() / (60 * 59) == pytest.approx(1.0, rel=1e-5)
    c = md.factor / area.factor  # coordinates, distances scale by c; eigenvalues by 1/c^2
    np.testing.assert_allclose(md.samples.distances, area.samples.distances * c, rtol=1e-5,
                               atol=1e-6)
    np.testing.assert_allclose(md.spectrum.evals[1:], area.spectrum.evals[1:] / c ** 2,
                               rtol=1e-6)
    v = int(md.samples.indices[3])
    np.testing.assert_allclose(md.heat.from_vertex(v), md.samples.distances[3], rtol=1e-5,
                               atol=1e-6)
    assert md.sqrt_area == pytest.approx(c)


@pytest.mark.slow
def test_child_process_errors_and_unguarded_scripts(tmp_path):
    from qapcorr.shapes.prepare import as_mesh, prepare_shapes

    m = as_mesh(BUNDLED / "wolf0.off")
    ok = dict(n_samples=20, n_eigs=4)
    with pytest.raises(RuntimeError, match="child process failed: ValueError: scale must be"):
        # cache=False: with X found in the cache, Y would be prepared here, not in a worker
        prepare_shapes(m, m, ok, dict(ok, scale="volume"), workers=2, cache=False)
    # a script without a __main__ guard: the child must not re-run it
    script = tmp_path / "unguarded.py"
    script.write_text(
        "from qapcorr.shapes.prepare import as_mesh, prepare_shapes\n"
        f"m = as_mesh({str(BUNDLED / 'wolf0.off')!r})\n"
        "x, y = prepare_shapes(m, m, dict(n_samples=10, n_eigs=3), dict(n_samples=10, n_eigs=3),"
        " workers=2, cache=False)\n"
        "print('ok', list(x.samples.indices) == list(y.samples.indices))\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["ok", "True"]


def test_sign_free_descriptor_and_input_objects():
    tm = trimesh.load(BUNDLED / "wolf0.off", process=False)
    r = match_shapes(tm, BUNDLED / "wolf1.off", n_x=8, n_y=16, descriptor="abs", seed=1)
    # one hypothesis (no signs to estimate), extended with both orientations
    assert {c.hypothesis.source for c in r.candidates} == {"signs"}
    assert 1 <= len(r.alignments) <= 2 and r.primary.signs is None and r.signs is None
    assert r.primary.pairs.shape == (8, 2)


@pytest.mark.parametrize("kwargs,exc,match", [
    (dict(solver="nope"), ValueError, "unknown solver"),
    (dict(descriptor="sift"), ValueError, "unknown descriptor"),
    (dict(metric="manhattan"), ValueError, "unknown metric"),
    (dict(n_x=0), ValueError, "n_x must be"),
    (dict(n_x=2.5), TypeError, "n_x must be an integer"),
    (dict(constraints="bijective"), ValueError, "n_x == n_y"),
    (dict(n_x=10_000, n_y=10_000), ValueError, "exceeds"),
    (dict(refine="yes"), TypeError, "refine must be a bool"),
    (dict(refine_radius=0), ValueError, "refine_radius must be"),
    (dict(workers=3), ValueError, "workers must be None, 1 or 2"),
    (dict(scale="volume"), ValueError, "scale must be one of 'area', 'diameter'"),
    (dict(workers=0), ValueError, "workers must be >= 1"),
    (dict(workers=2.0), TypeError, "workers must be an integer"),
])
def test_bad_arguments(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        match_shapes(BUNDLED / "wolf0.off", BUNDLED / "wolf1.off", **kwargs)


def test_missing_mesh_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        match_shapes(tmp_path / "a.off", BUNDLED / "wolf1.off")
    with pytest.raises(TypeError, match="path or a mesh"):
        match_shapes(42, BUNDLED / "wolf1.off")


def _cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "qapcorr", *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.slow
def test_cli_match_json(tmp_path):
    # a sign-free descriptor keeps this run short (no coarse sampling or sign estimation)
    p = _cli("match", str(BUNDLED / "wolf0.off"), str(BUNDLED / "wolf1.off"), "--gt",
             "identity", "--json", "--descriptor", "abs", "--n-x", "10", "--n-y", "20")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert [a["kind"] for a in out["alignments"]] == ["primary"]
    a = out["alignments"][0]
    for key in ("signs", "support", "pairs", "dis_l", "dis_q", "dis", "status", "gap",
                "time_s", "geodesic_error", "geodesic_error_pct_diameter"):
        assert key in a
    assert len(a["pairs"]) == 10 and a["status"] == "optimal"
    assert set(out["timings"]) >= {"lbo", "geodesics", "sampling", "signs", "iqp", "refine"}
    assert len(a["pairs_iqp"]) == 10 and a["refinement"]["dis"] <= a["refinement"]["dis_initial"]
    p = _cli("match", str(BUNDLED / "wolf0.off"), str(BUNDLED / "wolf1.off"), "--gt",
             "identity", "--json", "--descriptor", "abs", "--n-x", "10", "--n-y", "20",
             "--no-refine", "--workers", "2", "--scale", "diameter")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    a = out["alignments"][0]
    assert "refinement" not in a and out["sampling_floor"] <= a["geodesic_error"]
    assert out["params"]["workers"] == 2 and out["params"]["scale"] == "diameter"


@pytest.mark.slow
def test_cli_demo_json_and_plot(tmp_path):
    png = tmp_path / "demo.png"
    p = _cli("demo", "--json", "--plot", str(png))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    kinds = [a["kind"] for a in out["alignments"]]
    assert kinds[:2] == ["primary", "symmetric"]
    assert out["alignments"][0]["geodesic_error"] <= 0.05
    assert png.is_file() and png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_cli_bad_input(tmp_path):
    bad = _cli("match", str(tmp_path / "none.off"), str(BUNDLED / "wolf1.off"))
    assert bad.returncode == 2 and "none.off" in bad.stderr
    bad = _cli("match", str(BUNDLED / "wolf0.off"), str(BUNDLED / "wolf1.off"), "--gt",
               "a.vts")
    assert bad.returncode == 2 and "X.vts,Y.vts" in bad.stderr


@pytest.mark.slow
def test_plot_match_panels_and_lines(tmp_path):
    from qapcorr.viz.plotting import plot_match, save_match_figure

    r = match_shapes(BUNDLED / "wolf0.off", BUNDLED / "wolf1.off", n_x=8, n_y=16,
                     descriptor="abs", verify=False)  # one alignment, no dense map
    fig = plot_match(r)
    assert len(fig.axes) == len(r.alignments) == 1
    ax = fig.axes[0]
    assert len(ax.lines) == 8  # one segment per match
    # every segment starts on X's side and ends on Y's, which sits to the right with a gap
    xs = np.array([ln.get_xdata() for ln in ax.lines])
    assert np.all(xs[:, 1] > xs[:, 0]) and xs[:, 1].min() > xs[:, 0].max()
    assert save_match_figure(r, tmp_path / "m.svg").read_text().lstrip().startswith("<?xml")
    with pytest.raises(FileNotFoundError, match="no such directory"):
        save_match_figure(r, tmp_path / "missing" / "m.png")
