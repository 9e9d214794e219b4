"""``bnb(workers=n)``: the subtrees below the root in joblib processes, the serial search's tree."""

from __future__ import annotations

import numpy as np
import pytest

import qapcorr
from qapcorr.io.qaplib import read_sln
from qapcorr.solvers import _bnb_parallel


@pytest.fixture
def nug12(qaplib_dir):
    p = qapcorr.read_qaplib(qaplib_dir / "nug12.dat")
    return p, read_sln(qaplib_dir / "nug12.sln")[2]


def test_two_workers_walk_the_serial_tree_from_an_optimal_incumbent(nug12):
    p, opt = nug12
    one = qapcorr.solve(p, "bnb", incumbent=opt, kernel="numpy")
    two = qapcorr.solve(p, "bnb", incumbent=opt, kernel="numpy", workers=2)
    assert one.status == two.status == "optimal"
    assert two.extra["workers"] == 2 and one.extra["workers"] == 1
    # the cut is the optimum everywhere, so the same nodes are bounded, in another order
    for key in ("sweeps", "pruned_inherited", "pruned_swept", "children", "fixed"):
        assert two.extra[key] == one.extra[key], key
    assert two.nodes == one.nodes
    assert two.objective == one.objective == 578 and two.bound == 578
    assert two.extra["progress"] == pytest.approx(1.0)


def test_the_frontier_holds_the_tasks_the_workers_share(nug12, monkeypatch):
    p, opt = nug12
    monkeypatch.setattr(_bnb_parallel, "TASKS_PER_WORKER", 2)
    few = qapcorr.solve(p, "bnb", incumbent=opt, kernel="numpy", workers=2)
    assert few.status == "optimal" and few.bound == 578
    assert few.nodes == qapcorr.solve(p, "bnb", incumbent=opt, kernel="numpy").nodes


def test_workers_find_the_optimum_from_a_worse_incumbent(nug12):
    p, opt = nug12
    start = np.roll(opt, 1)  # a feasible, far from optimal permutation
    assert p.objective(start) > 578
    r = qapcorr.solve(p, "bnb", incumbent=start, kernel="numpy", workers=2)
    assert r.status == "optimal" and r.objective == 578 and r.bound == 578
    assert p.objective(r.assignment) == 578


def test_a_time_limit_gives_the_open_bound(qaplib_dir):
    p = qapcorr.read_qaplib(qaplib_dir / "nug20.dat")
    opt = read_sln(qaplib_dir / "nug20.sln")
    r = qapcorr.solve(p, "bnb", incumbent=opt[2], kernel="numpy", workers=2, time_limit=3,
                      root_sweeps=20)
    assert r.status == "time_limit"
    assert r.objective == opt[1]
    assert np.isfinite(r.bound) and r.bound <= opt[1]
    assert 0 < r.extra["progress"] < 1


@pytest.mark.parametrize("opts, match", [
    ({"workers": 0}, "workers must be"), ({"workers": True}, "workers must be"),
    ({"workers": 1.5}, "workers must be"), ({"workers": -2}, "workers must be"),
    ({"workers": 2, "node_limit": 10}, "node_limit=None"),
    ({"workers": 2, "give_up": 1.0}, "give_up=None"),
    ({"workers": 2, "bound": "gl"}, "bound='hg'"),
])
def test_bad_worker_options_are_refused(nug12, opts, match):
    p, opt = nug12
    with pytest.raises(ValueError, match=match):
        qapcorr.solve(p, "bnb", incumbent=opt, **opts)


def test_every_core(nug12):
    import joblib

    p, opt = nug12
    r = qapcorr.solve(p, "bnb", incumbent=opt, kernel="numpy", workers=-1)
    assert r.extra["workers"] == joblib.cpu_count() and r.status == "optimal"
