"""``auto``: the pick for each kind of problem, the recorded reason, the fallbacks, the CLI default.

The selection is tested through :func:`select_solver` with an availability predicate standing
for a missing backend (nothing is uninstalled or mocked); the runs check that the result names
its pick and carries the pick's own answer.
"""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

import qapcorr
from qapcorr.cli import main
from qapcorr.core.synthetic import shape_like_instance
from qapcorr.solvers import REGISTRY, get_solver
from qapcorr.solvers.auto import (
    BRUTE_MAX,
    FW_BEST,
    PRUNED_MAX,
    RULES,
    installed,
    select_solver,
)

from ..conftest import random_problem


def kb(n: int, seed: int = 0, constraints: str = "bijective", n_y: int | None = None):
    """A QAPLIB-like (b = 0) Koopmans-Beckmann problem."""
    rng = np.random.default_rng(seed)
    A = rng.integers(0, 10, (n, n)).astype(float)
    B = rng.integers(0, 10, (n_y or n, n_y or n)).astype(float)
    return qapcorr.QAPProblem.from_koopmans_beckmann(A, B, lam=1.0, constraints=constraints,
                                                     name=f"kb{n}")


def metric(n_x: int, n_y: int, constraints: str = "many-to-one"):
    rng = np.random.default_rng(0)
    X, Y = rng.random((n_x, 3)), rng.random((n_y, 3))
    D = lambda Z: np.linalg.norm(Z[:, None] - Z[None], axis=2)  # noqa: E731
    return qapcorr.QAPProblem.from_metric(D(X), D(Y), rng.random((n_x, n_y)), lam=0.3,
                                          constraints=constraints)


SHAPE = "pruned-milp" if installed("pruned-milp") else "scip"


# --------------------------------------------------------------------------- the picks
@pytest.mark.parametrize("make,time_limit,solver,rule", [
    (lambda: random_problem("lawler", "bijective", 6, 6, 0), None, "brute", "tiny"),
    (lambda: random_problem("metric", "many-to-one", 4, 6, 0), None, SHAPE, "shape"),
    (lambda: random_problem("koopmans-beckmann", "injective", 4, 6, 0), None, "brute", "tiny"),
    (lambda: kb(12), None, "tabu+bnb", "qaplib"),
    (lambda: kb(16), 10.0, "tabu+bnb", "qaplib"),
    (lambda: kb(17), None, "tabu+bnb", "qaplib"),
    (lambda: kb(30), 10.0, "tabu+bnb", "qaplib"),
    (lambda: metric(20, 40), None, SHAPE, "shape"),
    (lambda: shape_like_instance(20, 40, seed=0)[0], None, SHAPE, "shape"),
    (lambda: metric(12, 12, "bijective"), None, SHAPE, "shape"),
    (lambda: kb(8, constraints="many-to-one", n_y=16), None, SHAPE, "small"),
    (lambda: random_problem("lawler", "injective", 8, 12, 0), None, SHAPE, "small"),
    (lambda: metric(60, 120), None, "frank-wolfe", "large"),
], ids=["lawler-6x6", "metric-4x6", "kb-injective-4x6", "qaplib-12", "qaplib-16-limit",
        "qaplib-17-no-limit", "qaplib-30", "metric-20x40",
        "pipeline-20x40", "metric-bijective-12", "kb-many-to-one", "lawler-injective",
        "metric-60x120"])
def test_pick_for_each_kind_of_problem(make, time_limit, solver, rule):
    pick = select_solver(make(), time_limit=time_limit)
    assert (pick.solver, pick.rule) == (solver, rule)
    assert pick.exact == any(get_solver(part).exact for part in solver.split("+"))
    assert pick.reason.startswith(next(r.reason for r in RULES if r.name == rule))


def test_thresholds_are_where_the_table_says():
    assert select_solver(kb(9)).solver == "brute"  # 9! = 362,880 <= BRUTE_MAX
    assert 362_880 <= BRUTE_MAX < 3_628_800
    assert select_solver(kb(10)).solver == "tabu+bnb"
    big = metric(50, 100)  # the largest shape problem pruned-milp was measured to prove
    assert big.n_x * big.n_y == PRUNED_MAX and select_solver(big).rule == "shape"


def test_qaplib_fallbacks_bnb_alone_then_the_best_frank_wolfe_setting():
    no_tabu = select_solver(kb(20), available=lambda name: name != "tabu" and installed(name))
    assert (no_tabu.solver, no_tabu.rule) == ("bnb", "qaplib")
    assert no_tabu.passed_over[0].startswith("tabu+bnb (tabu (")
    neither = select_solver(kb(20), available=lambda n: n not in ("tabu", "bnb") and installed(n))
    assert (neither.solver, neither.options) == ("frank-wolfe", FW_BEST) and not neither.exact
    assert "tabu+bnb (tabu (not available: needs backend); bnb (not available: needs " \
        "backend))" in neither.passed_over


# --------------------------------------------------------------------------- fallbacks
def no_highspy(name: str) -> bool:
    """As if highspy were not installed."""
    return installed(name) and "highspy" not in REGISTRY[name].requires


def test_missing_backend_falls_back_and_says_so():
    p = metric(20, 40)
    pick = select_solver(p, available=no_highspy)
    assert pick.solver == "scip" and pick.rule == "shape"
    assert pick.passed_over[:2] == ("pruned-milp (not available: needs highspy)",
                                    "milp (not available: needs highspy)")
    assert "passed over: pruned-milp (not available: needs highspy)" in pick.reason


def test_no_exact_backend_falls_through_to_the_next_rule():
    p = metric(20, 40)
    pick = select_solver(p, available=lambda n: no_highspy(n) and n != "scip")
    assert (pick.solver, pick.rule) == ("frank-wolfe", "large") and not pick.exact
    assert len(pick.passed_over) == 3


def test_nothing_usable_is_an_error():
    with pytest.raises(RuntimeError, match="no usable solver"):
        select_solver(kb(5), available=lambda name: False)


def test_a_solver_that_does_not_take_the_problem_is_passed_over():
    # bnb is bijective Koopmans-Beckmann only: a custom rule offering it for a metric problem
    # moves on to the next candidate
    from qapcorr.solvers.auto import Rule

    rules = (Rule("try-bnb", lambda f: True, (("bnb", {}), ("brute", {})), "test"),)
    pick = select_solver(metric(3, 5), rules=rules)
    assert pick.solver == "brute"
    assert pick.passed_over == ("bnb (does not take metric/many-to-one)",)


# --------------------------------------------------------------------------- runs
def test_result_names_the_pick_and_records_why():
    p = random_problem("lawler", "many-to-one", 4, 6, 0)
    r = qapcorr.solve(p, "auto", seed=0)
    assert r.solver == "auto->brute"
    assert r.extra["auto"]["picked"] == "brute" and r.extra["auto"]["rule"] == "tiny"
    assert r.extra["auto"]["reason"] and r.extra["auto"]["exact"] is True
    assert r.status == "optimal"  # the pick is exact: its proof stands
    assert r.objective == qapcorr.solve(p, "brute").objective
    json.dumps(r.to_dict())  # the record is plain data


def test_solve_without_a_solver_runs_auto_and_says_what_ran():
    p = kb(6)
    r = qapcorr.solve(p)
    assert r.solver == "auto->brute" and r.extra["auto"]["rule"] == "tiny"
    assert r.status == "optimal" and r.objective == qapcorr.solve(p, "brute").objective
    shape = shape_like_instance(6, 12, seed=0)[0]
    r = qapcorr.solve(shape, seed=0)
    assert r.solver == f"auto->{SHAPE}" and r.extra["auto"]["picked"] == SHAPE
    assert r.extra["auto"]["rule"] == "shape" and r.status == "optimal"
    assert r.objective == pytest.approx(qapcorr.solve(shape, "brute").objective)


@pytest.mark.parametrize("time_limit", [60.0, None])
def test_portfolio_proves_and_says_who_did_what(time_limit):
    p = kb(10)
    r = qapcorr.solve(p, "auto", seed=0, time_limit=time_limit)
    a = r.extra["auto"]
    assert r.solver == "auto->tabu+bnb" and r.status == "optimal" and r.nodes >= 1
    assert r.objective == qapcorr.solve(p, "bnb", seed=0).objective
    assert r.bound == pytest.approx(r.objective) and a["bound_by"] == "bnb"
    assert a["incumbent_by"] in ("tabu", "bnb") and a["exact"] is True
    assert a["plan"] == "prove" and a["progress"] == pytest.approx(1.0)
    assert [(s["solver"], s["role"]) for s in a["stages"]] == [("tabu", "incumbent"),
                                                              ("bnb", "proof")]
    assert a["root_bound"] <= r.objective + 1e-9
    json.dumps(r.to_dict())


def test_portfolio_hands_the_time_back_to_tabu_when_no_proof_is_in_sight():
    # n = 16 random integers: bnb's progress after its probe projects the proof far beyond
    # the limit, so it gives up and tabu gets the rest; bnb's bound is kept. On a fresh
    # machine the first move to the compiled kernel compiles it (seconds of CPU, once), which
    # would use up the probe: compile it before the timed run.
    if importlib.util.find_spec("numba") is not None:
        from qapcorr.solvers import warm_up

        warm_up()
    p = kb(16)
    limit = 4.0
    r = qapcorr.solve(p, "auto", seed=0, time_limit=limit)
    a = r.extra["auto"]
    assert a["plan"] == "bound" and 0 < a["progress"] < 0.1
    assert [s["solver"] for s in a["stages"]] == ["tabu", "bnb", "tabu"]
    # bnb stopped after its probe, before the limit, and the rest went to tabu
    assert a["stages"][0]["time_s"] + a["stages"][1]["time_s"] < limit
    assert a["bound_by"] == "bnb" and a["incumbent_by"] == "tabu"
    assert r.bound == pytest.approx(a["stages"][1]["bound"]) and r.bound <= r.objective
    assert r.bound >= a["root_bound"] - 1e-9
    assert r.objective <= a["stages"][0]["objective"]  # the second tabu run starts from it
    assert r.status == "time_limit" and r.time_s < limit + 3.0


def test_portfolio_honours_a_short_time_limit():
    r = qapcorr.solve(kb(40), "auto", seed=0, time_limit=0.5)
    assert r.solver == "auto->tabu+bnb" and r.status in ("feasible", "time_limit")
    assert r.bound is None or r.bound <= r.objective
    assert r.time_s < 0.5 + 3.0


def test_registry_flags_are_what_auto_guarantees_on_every_problem():
    info = get_solver("auto")
    assert info.delegates and not info.exact and not info.gives_bound
    assert not any(s.delegates for s in qapcorr.list_solvers() if s.name != "auto")


def test_auto_takes_no_solver_options():
    with pytest.raises(ValueError, match="has no option 'restarts'"):
        qapcorr.solve(kb(5), "auto", restarts=3)


# --------------------------------------------------------------------------- the CLI
def test_cli_solve_defaults_to_auto(tmp_path, capsys):
    path = random_problem("koopmans-beckmann", "bijective", 5, 5, seed=1).save(tmp_path / "p.npz")
    assert main(["solve", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["solver"] == "auto->brute" and out["status"] == "optimal"


def test_cli_solve_help_names_the_default(capsys):
    with pytest.raises(SystemExit):
        main(["solve", "--help"])
    assert "default: auto" in capsys.readouterr().out
