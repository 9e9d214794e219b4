"""Result round trips and the finalisation rules (recomputed objective, honest status)."""

from __future__ import annotations

import numpy as np
import pytest

from qapcorr.core.result import Result, SolverOutput
from qapcorr.solvers import finalize

from ..conftest import random_problem


def test_json_roundtrip():
    p = random_problem("metric", "many-to-one", 4, 6, seed=0)
    out = SolverOutput(np.array([0, 1, 2, 3]), bound=0.0, status="feasible", nodes=3)
    r = finalize(p, out, "x", 0.5, {"time_limit": None})
    back = Result.from_json(r.to_json())
    assert np.array_equal(back.assignment, r.assignment)
    assert back.objective == r.objective and back.status == r.status


def test_optimal_claim_without_closed_gap_is_downgraded():
    p = random_problem("metric", "many-to-one", 4, 6, seed=0)
    obj = p.objective([0, 1, 2, 3])
    r = finalize(p, SolverOutput(np.array([0, 1, 2, 3]), obj * 0.5, "optimal"), "x", 0.1, {})
    assert r.status == "feasible" and r.extra["claimed_optimal"]
    r = finalize(p, SolverOutput(np.array([0, 1, 2, 3]), None, "optimal"), "x", 0.1, {})
    assert r.status == "feasible"


def test_time_limit_keeps_incumbent_and_bound():
    p = random_problem("metric", "many-to-one", 4, 6, seed=0)
    obj = p.objective([0, 1, 2, 3])
    r = finalize(p, SolverOutput(np.array([0, 1, 2, 3]), obj - 1, "time_limit"), "x", 1.0, {})
    assert r.status == "time_limit" and r.bound == obj - 1 and r.gap > 0


def test_bound_above_objective_is_an_error():
    p = random_problem("metric", "many-to-one", 4, 6, seed=0)
    obj = p.objective([0, 1, 2, 3])
    with pytest.raises(RuntimeError, match="above objective"):
        finalize(p, SolverOutput(np.array([0, 1, 2, 3]), obj + 1, "optimal"), "x", 1.0, {})


def test_infeasible_assignment_from_solver_is_rejected():
    p = random_problem("metric", "injective", 4, 6, seed=0)
    with pytest.raises(ValueError, match="not feasible"):
        finalize(p, SolverOutput(np.array([0, 0, 1, 2]), None, "feasible"), "x", 1.0, {})
