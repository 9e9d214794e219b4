"""Limits: time limits, the memory budget, and Ctrl-C.

* Every exact solver honours ``time_limit``: on a hard instance a 1 s limit returns status
  ``time_limit`` with whatever incumbent and bound exist (checked when present), within the
  limit plus the model-building time plus a generous 5 s. The overhead measured is printed
  (``pytest -s``) rather than asserted tightly.
* ``max_memory`` reaches the solvers that build the dense Q (``cvxpy``), which refuse before
  allocating it; the others ignore it.
* Ctrl-C during ``qapcorr solve`` prints the incumbent so far and exits 130.
"""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import sys
import threading
import time
import tracemalloc

import numpy as np
import pytest

import qapcorr
from qapcorr.io.qaplib import read_qaplib

from ..conftest import QAPLIB, default_sigint, random_problem, require

# Every case here waits for a limit, a signal or a subprocess: the slow tier.
pytestmark = pytest.mark.slow

EXACT = [s.name for s in qapcorr.list_solvers() if s.exact]
#: Slack, on top of the limit and the model building, that a limited run may take.
SLACK_S = 5.0


def hard_instance(name: str):
    """A problem no exact solver proves in 1 s (brute force gets its own, smaller one)."""
    if name == "tai15a":  # bnb proves nug12 in about 1 s now, tai15a in about 40 s
        return read_qaplib(require(QAPLIB / "tai15a.dat"))
    if name == "synthetic":  # 12x24 metric distortion with no linear term: all in the search
        p = random_problem("metric", "many-to-one", 12, 24, seed=0)
        return p.with_(b=np.zeros(p.shape), name="synthetic-12x24-b0")
    raise ValueError(name)


def _timed(problem, solver, time_limit):
    start = time.perf_counter()
    try:
        result = qapcorr.solve(problem, solver, time_limit=time_limit, seed=0)
    except RuntimeError as exc:  # a solver failure: reported by the caller
        result = exc
    return result, time.perf_counter() - start


def _check_limited_result(p, r):
    assert r.status == "time_limit", r.summary()
    if r.assignment is not None:
        assert p.constraints.is_feasible(r.assignment, p.n_y)
        assert r.objective == p.objective(r.assignment)
    if r.bound is not None:
        assert r.objective is None or r.bound <= r.objective
    if r.bound is not None and r.objective is not None:
        assert r.gap == pytest.approx(max(0.0, (r.objective - r.bound) / abs(r.objective)))


@pytest.mark.parametrize("instance", ["tai15a", "synthetic"])
@pytest.mark.parametrize("solver", [s for s in EXACT if s != "brute"])
def test_time_limit_returns_status_incumbent_and_bound(solver, instance):
    p = hard_instance(instance)
    info = qapcorr.solvers.get_solver(solver)
    if p.constraints.name not in info.constraints or p.pairwise.form not in info.forms:
        pytest.skip(f"{solver} does not take {p.pairwise.form}/{p.constraints.name} problems")
    # The same call with a tiny limit costs the model building and little else.
    _, build_s = _timed(p, solver, 0.01)
    r, wall_s = _timed(p, solver, 1.0)
    assert not isinstance(r, Exception), r
    _check_limited_result(p, r)
    print(f"{solver}/{instance}: wall {wall_s:.2f} s for a 1 s limit (build ~{build_s:.2f} s), "
          f"objective {r.objective}, bound {r.bound}")
    assert wall_s <= 1.0 + build_s + SLACK_S, (wall_s, build_s)


def test_brute_time_limit_returns_incumbent_without_bound():
    """A cut-short enumeration keeps its best assignment but proves nothing."""
    p = random_problem("metric", "bijective", 10, 10, seed=0)  # 3.6M permutations: ~5-10 s
    r, wall_s = _timed(p, "brute", 1.0)
    _check_limited_result(p, r)
    assert r.assignment is not None and r.bound is None and r.extra["enumerated"] > 0
    print(f"brute: wall {wall_s:.2f} s for a 1 s limit, enumerated {r.extra['enumerated']}")
    assert wall_s <= 1.0 + SLACK_S


def test_cvxpy_time_limit_without_incumbent():
    """SCIP stopped by the limit before any incumbent: a status, not cvxpy's SolverError.

    ``mineig``: the SDP modes round the SDP's solution to an incumbent before SCIP starts;
    ``prune=False``: the pruning starts from an incumbent."""
    p = hard_instance("synthetic")
    r = qapcorr.solve(p, "cvxpy", time_limit=0.01, convexify="mineig", prune=False)
    assert r.status == "time_limit" and r.assignment is None


def test_seeded_exact_runs_are_deterministic():
    p = random_problem("metric", "many-to-one", 4, 6, seed=3)
    a = [qapcorr.solve(p, "milp", seed=5).assignment for _ in range(2)]
    assert np.array_equal(a[0], a[1])


# --------------------------------------------------------------------------- memory budget
def test_max_memory_refuses_before_allocating():
    """cvxpy needs the dense Q; above the budget it refuses without allocating it."""
    p = random_problem("metric", "many-to-one", 30, 60, seed=0)  # dense Q: 25.9 MB
    need = p.pairwise.dense_nbytes()
    pytest.importorskip("cvxpy")  # imported before tracing: its import is not the point
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"dense Q for 30x60 needs 24\.7 MiB, above the "
                           r"memory budget of 1\.0 MiB"):
            qapcorr.solve(p, "cvxpy", max_memory=2**20)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < need / 4, peak


def test_default_memory_budget_refuses_huge_dense_q():
    p = random_problem("metric", "many-to-one", 100, 200, seed=0)  # dense Q: 3.2 GB > 2 GiB
    with pytest.raises(ValueError, match="above the memory budget of 2048.0 MiB"):
        qapcorr.solve(p, "cvxpy")


def test_max_memory_is_the_budget_the_solver_uses():
    """Just above the need solves; just below refuses: the value itself reaches cvxpy."""
    p = random_problem("koopmans-beckmann", "bijective", 4, 4, seed=1)
    need = p.pairwise.dense_nbytes()
    r = qapcorr.solve(p, "cvxpy", max_memory=need)
    assert r.status == "optimal" and r.options["max_memory"] == need
    with pytest.raises(ValueError, match="above the memory budget"):
        qapcorr.solve(p, "cvxpy", max_memory=need - 1)


def test_max_memory_is_ignored_by_solvers_without_dense_q():
    p = random_problem("koopmans-beckmann", "bijective", 4, 4, seed=1)
    r = qapcorr.solve(p, "milp", max_memory=1)
    assert r.status == "optimal" and "max_memory" not in r.options


def test_max_memory_from_the_cli(tmp_path):
    path = random_problem("koopmans-beckmann", "bijective", 4, 4, seed=1).save(tmp_path / "p.npz")
    ok = subprocess.run([sys.executable, "-m", "qapcorr", "solve", str(path), "--solver",
                         "cvxpy", "--max-memory", "1M", "--json"], capture_output=True,
                        text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["status"] == "optimal"


# --------------------------------------------------------------------------- Ctrl-C
#: A log line that shows an incumbent: SCIP's table with a numeric primal bound; a HiGHS row
#: whose first column is the letter of the heuristic that found a solution.
INCUMBENT_LINE = {
    "scip": re.compile(r"\|\s*[-+0-9.e]+\s*\|\s*[-+]?[0-9.]+e[-+][0-9]+\s*\|[^|]*\|[^|]*$"),
    "milp": re.compile(r"^\s*[A-Za-z]\s+\d+\s+\d+\s+\d+\s+[0-9.]+%"),
}
INCUMBENT_LINE["cvxpy"] = INCUMBENT_LINE["scip"]  # cvxpy's SCIP prints SCIP's own table


@pytest.mark.parametrize("solver", ["scip", "milp", "cvxpy"])
def test_ctrl_c_prints_incumbent_and_exits_130(solver, tmp_path):
    path = require(QAPLIB / "nug12.dat") if QAPLIB.exists() else None
    if path is None:
        path = hard_instance("synthetic").save(tmp_path / "hard.npz")
    out = tmp_path / "r.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "qapcorr", "solve", str(path), "--solver", solver,
         "-o", "verbose=true", "--out", str(out)]
        # SCIP's Ctrl-C inside cvxpy: mineig skips the SDP, whose solver (SCS) swallows a
        # SIGINT itself (docs/limits.md)
        + (["-o", "convexify=mineig"] if solver == "cvxpy" else []),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=default_sigint)
    lines: list[str] = []
    seen = threading.Event()

    def read_stdout():
        for line in proc.stdout:
            lines.append(line)
            if INCUMBENT_LINE[solver].search(line):
                seen.set()

    reader = threading.Thread(target=read_stdout, daemon=True)
    reader.start()
    try:
        seen.wait(120)  # the solver is searching and has an incumbent (or 2 min went by)
        time.sleep(2.0)
        proc.send_signal(signal.SIGINT)
        sent = time.perf_counter()
        proc.wait(timeout=120)  # stderr holds a line or two: the pipe cannot fill up
        latency = time.perf_counter() - sent
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
        reader.join(10)
    print(f"{solver}: exit {latency:.2f} s after SIGINT (incumbent seen: {seen.is_set()})")
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    result = json.loads(out.read_text())
    assert result["status"] == "interrupted"
    stdout = "".join(lines)
    assert f"{solver}: interrupted" in stdout
    if seen.is_set():
        assert result["objective"] is not None and result["assignment"] is not None
        objective = f"{result['objective']:.10g}"
        assert f"interrupted; incumbent objective {objective}" in err
        assert "assignment (0-based): " + " ".join(map(str, result["assignment"])) in stdout
        p = read_qaplib(path) if path.suffix == ".dat" else qapcorr.QAPProblem.load(path)
        assert math.isclose(p.objective(result["assignment"]), result["objective"])
    else:  # pragma: no cover - the solvers find one within seconds
        assert "interrupted; no incumbent was found" in err


def test_highs_watchdog_cancels_a_solve_that_ignores_its_limit():
    """HiGHS is told 10⁴ s but the caller 0.5 s: the watchdog cancels it, status time_limit.

    (This is how a solve that overruns HiGHS's own ``time_limit`` is stopped.) The call waits
    for HiGHS to stop, so no solve is left running behind the caller.
    """
    from qapcorr.solvers._backends import run_highs
    from qapcorr.solvers._rlt import build_rlt

    # metric distortion, no linear term: quick LPs, a long branch-and-bound (HiGHS looks at
    # interrupts between nodes)
    model = build_rlt(hard_instance("synthetic"))
    t0 = time.perf_counter()
    out = run_highs(model, integral=True, time_limit=0.5, gap=1e-9, seed=0,
                    options={"time_limit": 1e4})
    took = time.perf_counter() - t0
    print(f"watchdog: returned after {took:.1f} s, raw status {out.raw_status!r}")
    assert out.status == "time_limit"
    if out.z is not None and out.bound is not None:
        assert out.bound <= out.objective + 1e-6
    assert not any(t.name == "qapcorr-highs-solve" and t.is_alive()
                   for t in threading.enumerate())
