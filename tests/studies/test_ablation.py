"""The cost ablation (Table 3) on the bundled wolf pair: ordering, CLI, bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from qapcorr.cli import main
from qapcorr.correspondence.pipeline import match_shapes
from qapcorr.data import HERE
from qapcorr.studies.ablation import primary_problems, run_ablation
from qapcorr.studies.ablation_table import VARIANTS

WOLF0, WOLF1 = HERE / "wolf0.off", HERE / "wolf1.off"
# Small enough that the exact solver proves every variant optimal (Dis_q alone is the hard one).
N_X, N_Y = 10, 20
N_COARSE = 400  # coarse samples of the sign estimation (default 1000; the same signs, faster)


@pytest.fixture(scope="module")
def setup():
    return primary_problems(WOLF0, WOLF1, n_x=N_X, n_y=N_Y, lam=0.3, seed=0,
                            n_coarse=N_COARSE)


@pytest.fixture(scope="module")
def table(setup):
    return run_ablation(setup=setup, gt="identity", solvers=["pruned-milp", "frank-wolfe"],
                        time_limit=40)


@pytest.fixture(scope="module")
def pipeline_run(setup):
    """The pipeline with the setup's own settings (a cheap solver: only its problems matter)."""
    return match_shapes(WOLF0, WOLF1, setup.config, solver="local-search", refine=False)


def test_setup_is_the_pipelines_primary_problem(setup, pipeline_run):
    prim = pipeline_run.primary
    assert setup.signs == prim.signs
    # the same pair object builds both: the setup's problem scores the pipeline's own
    # assignment exactly as the pipeline did
    assert np.isclose(setup.problem.objective(prim.assignment), prim.dis)
    assert np.array_equal(setup.problem.b, pipeline_run.pair.problem(prim.signs).b)
    assert np.allclose(setup.problem_abs.pairwise.dense(), setup.problem.pairwise.dense())
    assert not np.allclose(setup.problem_abs.b, setup.problem.b)


def test_exact_ordering(setup, table):
    rows = table.for_solver("pruned-milp")
    assert set(rows) == set(VARIANTS)
    assert all(r.status == "optimal" for r in rows.values()), {v: r.status for v, r in
                                                               rows.items()}
    tol = 1e-9
    for v, r in rows.items():
        assert rows["Dis"].dis <= r.dis + tol, v
        assert rows["Dis_l"].dis_l <= r.dis_l + tol, v
        assert rows["Dis_q"].dis_q <= r.dis_q + tol, v
    # the paper's headline: distortion alone is the worst in Dis
    assert rows["Dis_q"].dis == max(r.dis for r in rows.values())
    # every row is measured on a reference (combined eig) problem: the frame's
    refs = setup.references("best")
    assert set(refs) == {"primary", "symmetric"}
    for r in table.rows:
        assert np.allclose((r.dis_l, r.dis_q, r.dis), refs[r.frame].evaluate(r.assignment))
        assert np.allclose(r.primary_measures, setup.problem.evaluate(r.assignment))
        if r.variant in ("Dis_q", "abs"):  # sign-free: measured where it fits best
            assert r.dis <= min(p.objective(r.assignment) for p in refs.values()) + 1e-12
    errors = [r.error for r in table.rows if r.frame == "primary"]
    assert errors and table.sampling_floor <= min(errors)
    # no mirrored ground truth was given: mirrored rows are not scored
    assert all(r.error is None for r in table.rows if r.frame == "symmetric")


def test_primary_frame_measures_everything_with_the_primary_signs(setup):
    t = run_ablation(setup=setup, gt="identity", solvers=["frank-wolfe"], frames="primary")
    for r in t.rows:
        assert r.frame == "primary"
        assert np.allclose((r.dis_l, r.dis_q, r.dis), setup.problem.evaluate(r.assignment))
    assert t.params["frames"] == "primary"
    with pytest.raises(ValueError, match="frames must be one of"):
        run_ablation(setup=setup, solvers=["frank-wolfe"], frames="mirror")


def test_symmetric_setup_problem(setup, pipeline_run):
    sym = pipeline_run.symmetric
    assert setup.signs_sym == sym.signs and setup.signs_sym != setup.signs
    assert np.isclose(setup.problem_sym.objective(sym.assignment), sym.dis)
    assert np.allclose(setup.variant("Dis", frame="symmetric").b, setup.problem_sym.b)
    with pytest.raises(ValueError, match="no 'other' frame"):
        setup.variant("Dis", frame="other")


def test_relaxation_is_never_better_than_exact(table):
    exact, fw = table.for_solver("pruned-milp"), table.for_solver("frank-wolfe")
    tol = 1e-9
    assert fw["Dis"].dis >= exact["Dis"].dis - tol
    assert fw["Dis_l"].dis_l >= exact["Dis_l"].dis_l - tol
    assert fw["Dis_q"].dis_q >= exact["Dis_q"].dis_q - tol


def test_markdown_lists_every_row(table):
    md = table.to_markdown()
    lines = [ln for ln in md.splitlines() if ln.startswith("| pruned-milp")
             or ln.startswith("| frank-wolfe")]
    assert len(lines) == len(table.rows) == 2 * len(VARIANTS)
    assert "Sampling floor" in md
    # nine cells per row: the |φ| label's pipes are escaped
    import re

    assert all(len(re.split(r"(?<!\\)\|", ln)) == 11 for ln in lines)


@pytest.mark.slow
def test_cli_json():
    out = subprocess.run(
        [sys.executable, "-m", "qapcorr", "ablation", str(WOLF0), str(WOLF1), "--gt",
         "identity", "--solvers", "pruned-milp", "--n-x", "8", "--n-y", "16", "--time-limit",
         "30", "--n-coarse", str(N_COARSE), "--frames", "primary", "--json"],
        capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert [r["variant"] for r in d["rows"]] == list(VARIANTS)
    dis = {r["variant"]: r["Dis"] for r in d["rows"]}
    assert dis["Dis"] <= min(dis.values()) + 1e-9
    # all measured with the primary signs, so all scored against the direct ground truth
    assert all(r["frame"] == "primary" and r["error"] is not None for r in d["rows"])
    assert d["params"]["n_x"] == 8 and d["params"]["solvers"] == ["pruned-milp"]


def test_cli_bad_argument_subprocess():
    out = subprocess.run([sys.executable, "-m", "qapcorr", "ablation", str(WOLF0), str(WOLF1),
                          "--solvers", "no-such-solver"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert "no-such-solver" in out.stderr and out.stdout == ""


@pytest.mark.parametrize("extra", [["--n-x", "0"], ["--gt", "a.vts"], ["--time-limit", "-1"],
                                   ["--solvers", ","], ["--lam", "-0.5"],
                                   ["--out", "/no/such/dir/t.md"]])
def test_cli_bad_argument(extra, capsys):
    assert main(["ablation", str(WOLF0), str(WOLF1), *extra]) == 2
    err = capsys.readouterr()
    assert len(err.err.strip().splitlines()) == 1, err.err
    assert err.out == ""


@pytest.mark.slow
def test_table3_ordering_on_the_shared_cat_pair():
    """Table 3's ordering with every minimiser proven: tosca_r5k cat0 -> cat1 at 10 × 20.

    (At 20 × 40 the Dis_q-only IQP is not proven within minutes -- the RLT-1 bound of a pure
    distortion problem is near zero -- and its incumbent is no evidence either way.)
    """
    from pathlib import Path

    root = Path(__file__).resolve().parents[3] / "shared" / "data" / "meshes" / "tosca_r5k"
    if not (root / "cat0.off").is_file():
        pytest.skip(f"shared tosca_r5k data not found under {root}")
    c = root / "corres"
    t = run_ablation(root / "cat0.off", root / "cat1.off", f"{c / 'cat0.vts'},{c / 'cat1.vts'}",
                     sym_gt=f"{c / 'cat0.vts'},{c / 'cat1.sym.vts'}", solvers=["pruned-milp"],
                     n_x=10, n_y=20, time_limit=600)
    rows = t.for_solver("pruned-milp")
    assert all(r.status == "optimal" for r in rows.values()), {v: r.status for v, r in
                                                               rows.items()}
    dis = {v: r.dis for v, r in rows.items()}
    assert dis["Dis"] == min(dis.values())
    assert dis["Dis_q"] == max(dis.values())
    errors = {v: r.error for v, r in rows.items()}
    assert all(e is not None for e in errors.values())
    assert errors["Dis_q"] == max(errors.values())
