"""The Gilmore-Lawler branch-and-bound: proofs checked against brute force and QAPLIB optima."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import qapcorr
from qapcorr.solvers.bnb import _gl_matrix

from ..conftest import random_problem


@pytest.mark.parametrize("seed", range(6))
def test_bnb_equals_brute(seed):
    p = random_problem("koopmans-beckmann", "bijective", 6, 6, seed)
    r = qapcorr.solve(p, "bnb", seed=0)
    assert r.status == "optimal"
    assert r.objective == pytest.approx(qapcorr.solve(p, "brute").objective, rel=1e-12)


def test_gl_root_bound_is_below_every_permutation():
    p = random_problem("koopmans-beckmann", "bijective", 6, 6, seed=3)
    A, B = p.pairwise.A, p.pairwise.B
    const, M = _gl_matrix(A, B, p.b, p.lam, np.zeros(0, int), np.zeros(0, int),
                          np.arange(6), np.arange(6))
    from scipy.optimize import linear_sum_assignment

    r, c = linear_sum_assignment(M)
    bound = const + M[r, c].sum()
    assert bound <= qapcorr.solve(p, "brute").objective + 1e-9


def test_node_limit_is_a_status_with_bound(qaplib_dir):
    p = qapcorr.read_qaplib(qaplib_dir / "nug12.dat")
    r = qapcorr.solve(p, "bnb", node_limit=50, incumbent=np.arange(12))
    assert r.status == "node_limit" and r.bound <= r.objective


@pytest.mark.parametrize("name", ["chr12a", "chr12c", "had12", "scr12", "tai12a"])
@pytest.mark.slow
def test_bnb_proves_qaplib_optimum(qaplib_dir, name):
    with open(qaplib_dir / "optima.csv", newline="") as fh:
        optimum = {row["name"]: float(row["optimum"]) for row in csv.DictReader(fh)}[name]
    r = qapcorr.solve(qapcorr.read_qaplib(qaplib_dir / f"{name}.dat"), "bnb", seed=0,
                      time_limit=300)
    assert r.status == "optimal" and r.objective == optimum
