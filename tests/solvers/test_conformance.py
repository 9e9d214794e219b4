"""The conformance suite every registered solver must pass unchanged.

For each solver in the registry, each constraint set and each pairwise form, on seeded random
instances (bijective 6x6, many-to-one 4x6, injective 4x6):

* the assignment is feasible and the reported objective is the problem's own recomputation;
* a reported bound is <= the brute-force optimum (and <= the objective);
* "optimal" only with a closed gap;
* exact solvers reach the brute-force optimum.

A new solver is registered in ``qapcorr.solvers`` and is picked up here with no edit.
"""

from __future__ import annotations

import numpy as np
import pytest

import qapcorr
from qapcorr.core.result import GAP_TOL

from ..conftest import FORMS, SIZES, random_problem

SOLVERS = [s.name for s in qapcorr.list_solvers()]
SEEDS = [0, 1]


def _instances():
    for cons, n_x, n_y in SIZES:
        for form in FORMS:
            for seed in SEEDS:
                yield pytest.param(form, cons, n_x, n_y, seed, id=f"{form}-{cons}-{seed}")


_BRUTE: dict = {}


def brute_optimum(problem) -> float:
    key = problem.name + problem.constraints.name
    if key not in _BRUTE:
        _BRUTE[key] = qapcorr.solve(problem, "brute").objective
    return _BRUTE[key]


class SolverConformance:
    """Checks shared by every solver; subclasses only say which solver."""

    solver: str = ""

    @pytest.mark.parametrize("form,cons,n_x,n_y,seed", list(_instances()))
    def test_instance(self, form, cons, n_x, n_y, seed):
        info = qapcorr.solvers.get_solver(self.solver)
        if cons not in info.constraints or form not in info.forms:
            pytest.skip(f"{self.solver} does not declare support for {form}/{cons}")
        p = random_problem(form, cons, n_x, n_y, seed)
        r = qapcorr.solve(p, self.solver, seed=0, time_limit=60)
        opt = brute_optimum(p)
        assert r.assignment is not None
        assert p.constraints.is_feasible(r.assignment, n_y)
        dl, dq, dis = p.evaluate(r.assignment)
        assert r.objective == pytest.approx(dis, rel=1e-12, abs=1e-12)
        assert (r.dis_l, r.dis_q) == pytest.approx((dl, dq), rel=1e-12, abs=1e-12)
        assert r.objective >= opt - 1e-9 * max(1, abs(opt))
        if r.bound is not None:
            assert r.bound <= opt + 1e-6 * max(1, abs(opt))
            assert r.bound <= r.objective
        if r.status == "optimal":
            assert r.gap is not None and r.gap <= GAP_TOL + 1e-12
        if info.exact:
            assert r.status == "optimal"
            assert r.objective == pytest.approx(opt, rel=1e-7, abs=1e-9)


# One class per registered solver, generated so that new solvers need no edit here.
for _name in SOLVERS:
    _cls = type(f"TestConformance_{_name.replace('-', '_')}", (SolverConformance,),
                {"solver": _name})
    globals()[_cls.__name__] = _cls


def test_every_solver_is_covered():
    covered = {v.solver for k, v in globals().items() if k.startswith("TestConformance_")}
    assert covered == set(SOLVERS)


@pytest.mark.parametrize("solver", [
    s.name for s in qapcorr.list_solvers()
    if s.exact and "metric" in s.forms and "many-to-one" in s.constraints])
def test_permuting_points_permutes_answer(solver):
    """Relabelling X and Y leaves the optimum value unchanged and maps the assignment."""
    p = random_problem("metric", "many-to-one", 4, 6, seed=7)
    rng = np.random.default_rng(3)
    px, py = rng.permutation(4), rng.permutation(6)
    q = p.permuted(px, py)
    r1, r2 = qapcorr.solve(p, solver), qapcorr.solve(q, solver)
    assert r1.objective == pytest.approx(r2.objective, rel=1e-7)
    # the permuted answer, mapped back, is optimal for the original problem
    back = np.empty(4, dtype=int)
    back[px] = py[r2.assignment]
    assert p.objective(back) == pytest.approx(r1.objective, rel=1e-7)
