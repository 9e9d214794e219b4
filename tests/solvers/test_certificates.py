"""Certificates: every ``optimal`` an exact solver reports is re-checked independently.

For each registered exact solver, on hypothesis-drawn small instances of every pairwise form and
constraint set it supports, the result must be a proof that holds up without trusting the
package: the assignment is feasible (checked here from the definitions), its objective is
recomputed from the raw arrays through the dense tensor built here with ``einsum`` (not the
package's ``evaluate`` or ``dense``), the bound is ``<=`` the objective and closes the gap, and
the value equals this file's own brute force. Relabelling the points of X and Y (built from
permuted raw arrays) leaves the optimum unchanged and maps the answer.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qapcorr
from qapcorr import QAPProblem
from qapcorr.core.result import GAP_TOL

EXACT = [s for s in qapcorr.list_solvers() if s.exact]
SETTINGS = settings(max_examples=40, deadline=None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------- the instance
class Instance:
    """Raw arrays of a problem, and the problem the package builds from them."""

    def __init__(self, form, constraints, n_x, n_y, lam, seed, kind, loss, normalize):
        rng = np.random.default_rng(seed)

        def draw(*shape):
            if kind == "int":  # small integers, negative ones included
                return rng.integers(-5, 6, shape).astype(float)
            return rng.random(shape)

        self.args = (form, constraints, n_x, n_y, lam, loss, normalize)
        self.label = (f"Instance({form!r}, {constraints!r}, {n_x}, {n_y}, lam={lam}, "
                      f"seed={seed}, kind={kind!r}, loss={loss!r}, normalize={normalize})")
        self.b = draw(n_x, n_y)
        if form == "lawler":
            self.raw = {"C": draw(n_x, n_y, n_x, n_y)}
        elif form == "koopmans-beckmann":
            self.raw = {"A": draw(n_x, n_x), "B": draw(n_y, n_y)}
        else:
            X, Y = rng.random((n_x, 2)), rng.random((n_y, 2)) * 1.5
            self.raw = {"DX": np.sqrt(((X[:, None] - X[None]) ** 2).sum(-1)),
                        "DY": np.sqrt(((Y[:, None] - Y[None]) ** 2).sum(-1))}

    def __repr__(self) -> str:
        return self.label

    def permuted(self, px, py) -> Instance:
        """The same instance with new point ``i`` of X being old ``px[i]`` (same for Y)."""
        other = object.__new__(Instance)
        other.args = self.args
        other.label = f"{self.label}.permuted({list(px)}, {list(py)})"
        other.b = self.b[np.ix_(px, py)]
        perm = {"C": lambda C: C[np.ix_(px, py, px, py)], "A": lambda A: A[np.ix_(px, px)],
                "B": lambda B: B[np.ix_(py, py)], "DX": lambda D: D[np.ix_(px, px)],
                "DY": lambda D: D[np.ix_(py, py)]}
        other.raw = {k: perm[k](v) for k, v in self.raw.items()}
        return other

    def problem(self) -> QAPProblem:
        form, cons, _, _, lam, loss, normalize = self.args
        if form == "lawler":
            return QAPProblem.from_lawler(self.raw["C"], self.b, lam=lam, constraints=cons)
        if form == "koopmans-beckmann":
            return QAPProblem.from_koopmans_beckmann(self.raw["A"], self.raw["B"], self.b,
                                                     lam=lam, constraints=cons)
        return QAPProblem.from_metric(self.raw["DX"], self.raw["DY"], self.b, lam=lam, loss=loss,
                                      constraints=cons, normalize=normalize)

    # ---- this file's own arithmetic
    def tensor_and_b(self) -> tuple[np.ndarray, np.ndarray]:
        """``C[i, j, m, n]`` and ``b`` from the raw arrays, as the definitions say."""
        form, _, _, _, _, loss, normalize = self.args
        b = self.b
        if form == "lawler":
            C = self.raw["C"]
        elif form == "koopmans-beckmann":
            C = np.einsum("im,jn->ijmn", self.raw["A"], self.raw["B"])
        else:
            diff = self.raw["DX"][:, None, :, None] - self.raw["DY"][None, :, None, :]
            C = np.abs(diff) if loss == "l1" else diff**2
            if normalize:  # the paper's "normalized by their maximal values"
                C = C / C.max() if C.max() > 0 else C
                b = b / np.abs(b).max() if np.abs(b).max() > 0 else b
        return C, b

    def objective(self, a) -> tuple[float, float, float]:
        """``(Dis_l, Dis_q, Dis)`` of an assignment, through the dense tensor."""
        C, b = self.tensor_and_b()
        n_x, n_y = b.shape
        P = np.zeros((n_x, n_y))
        P[np.arange(n_x), np.asarray(a)] = 1.0
        dl = float(np.einsum("ij,ij->", b, P))
        dq = float(np.einsum("ij,ijmn,mn->", P, C, P))
        return dl, dq, dl + self.args[4] * dq

    def feasible(self, a) -> bool:
        _, cons, n_x, n_y, *_ = self.args
        a = [int(v) for v in a]
        if len(a) != n_x or any(not 0 <= v < n_y for v in a):
            return False
        if cons == "bijective":
            return sorted(a) == list(range(n_y))
        if cons == "injective":
            return len(set(a)) == n_x
        return True

    def brute_force(self) -> tuple[float, list[tuple[int, ...]]]:
        """The optimum and every assignment reaching it (to round-off)."""
        _, _, n_x, n_y, *_ = self.args
        every = [a for a in itertools.product(range(n_y), repeat=n_x) if self.feasible(a)]
        values = np.array([self.objective(a)[2] for a in every])
        best = float(values.min())
        tol = 1e-9 * max(1.0, abs(best))
        return best, [a for a, v in zip(every, values, strict=True) if v <= best + tol]


@st.composite
def instances(draw, info):
    """A small instance of a form and constraint set ``info`` supports."""
    form = draw(st.sampled_from(sorted(info.forms)))
    cons = draw(st.sampled_from(sorted(info.constraints)))
    if cons == "bijective":
        n_x = n_y = draw(st.integers(2, 4))
    elif cons == "injective":
        n_x = draw(st.integers(1, 3))
        n_y = draw(st.integers(n_x, 4))
    else:
        n_x, n_y = draw(st.integers(1, 3)), draw(st.integers(1, 4))
    lam = draw(st.sampled_from([0.0, 0.3, 1.0, 2.5]))
    return Instance(form, cons, n_x, n_y, lam, seed=draw(st.integers(0, 2**31 - 1)),
                    kind=draw(st.sampled_from(["float", "int"])),
                    loss=draw(st.sampled_from(["l1", "l2"])), normalize=draw(st.booleans()))


def term_scale(inst: Instance) -> float:
    """The magnitude of the terms an objective sums: the scale of its round-off."""
    C, b = inst.tensor_and_b()
    n_x = b.shape[0]
    return max(1.0, np.abs(b).max() * n_x + inst.args[4] * np.abs(C).max() * n_x**2)


def check_certificate(inst: Instance, r) -> float:
    """Re-check an exact solver's result against this file's arithmetic; return the optimum.

    An ``optimal`` result must be a full certificate. The one other outcome accepted on these
    tiny unlimited instances is the solver claiming optimality with a gap that is round-off
    (``extra["claimed_optimal"]``, see :func:`test_zero_optimum_with_round_off_bound`), and then
    the value must still be the optimum.
    """
    assert r.assignment is not None and inst.feasible(r.assignment)
    dl, dq, dis = inst.objective(r.assignment)
    assert r.objective == pytest.approx(dis, rel=1e-9, abs=1e-9)
    assert (r.dis_l, r.dis_q) == pytest.approx((dl, dq), rel=1e-9, abs=1e-9)
    assert r.bound is not None and r.bound <= r.objective
    assert r.gap is not None
    if r.status == "optimal":
        # qapcorr.solve's rule: relative gap, or an absolute one at the round-off of the terms
        assert r.gap <= GAP_TOL or r.objective - r.bound <= 1e-9 * term_scale(inst)
    else:
        assert r.extra.get("claimed_optimal"), r.summary()  # exact means proven here
        assert r.objective - r.bound <= 1e-8 * term_scale(inst), r.summary()
    best, _ = inst.brute_force()
    assert r.objective == pytest.approx(best, rel=1e-7, abs=1e-9)
    assert r.bound <= best + 1e-6 * max(1.0, abs(best))
    return best


def test_epigraph_tolerance_does_not_leave_a_gap():
    """Found by the property test below: SCIP's default feasibility tolerance on cvxpy's
    epigraph left a 2.5e-6 relative gap behind SCIP's "optimal"."""
    inst = Instance("lawler", "bijective", 3, 3, lam=2.5, seed=1083, kind="float", loss="l1",
                    normalize=False).permuted(np.array([2, 1, 0]), np.array([2, 1, 0]))
    r = qapcorr.solve(inst.problem(), "cvxpy", seed=0)
    assert r.status == "optimal", r.summary()
    check_certificate(inst, r)


def test_zero_optimum_with_round_off_bound():
    """Found by the property test below: a proven optimum of 0 must be reported optimal."""
    inst = Instance("lawler", "injective", 2, 2, lam=1.0, seed=0, kind="int", loss="l1",
                    normalize=False)
    r = qapcorr.solve(inst.problem(), "cvxpy", seed=0)
    assert r.objective == inst.brute_force()[0] == 0.0
    assert r.status == "optimal", r.summary()


@pytest.mark.parametrize("info", EXACT, ids=[s.name for s in EXACT])
@SETTINGS
@given(data=st.data())
def test_optimal_is_a_certificate_and_survives_relabelling(info, data):
    inst = data.draw(instances(info), label="instance")
    r = qapcorr.solve(inst.problem(), info.name, seed=0, time_limit=120)
    best = check_certificate(inst, r)

    n_x, n_y = inst.b.shape
    px = np.array(data.draw(st.permutations(range(n_x)), label="perm_x"))
    py = np.array(data.draw(st.permutations(range(n_y)), label="perm_y"))
    moved = inst.permuted(px, py)
    r2 = qapcorr.solve(moved.problem(), info.name, seed=0, time_limit=120)
    assert check_certificate(moved, r2) == pytest.approx(best, rel=1e-7, abs=1e-9)
    # The relabelled answer, mapped back, is an optimum of the original problem; when the
    # optimum is unique it is the original answer itself.
    back = np.empty(n_x, dtype=int)
    back[px] = py[r2.assignment]
    assert inst.objective(back)[2] == pytest.approx(best, rel=1e-7, abs=1e-9)
    _, argmins = inst.brute_force()
    if len(argmins) == 1:
        assert tuple(back) == argmins[0] == tuple(r.assignment)


def test_certificate_check_rejects_a_wrong_claim():
    """The checker itself can fail: a non-optimal assignment dressed as optimal is caught."""
    inst = Instance("koopmans-beckmann", "bijective", 4, 4, 1.0, seed=3, kind="int",
                    loss="l1", normalize=False)
    r = qapcorr.solve(inst.problem(), "brute")
    best, argmins = inst.brute_force()
    worse = next(a for a in itertools.permutations(range(4)) if a not in argmins)
    r.assignment = np.array(worse)
    r.dis_l, r.dis_q, r.objective = inst.objective(worse)
    with pytest.raises(AssertionError):
        check_certificate(inst, r)
