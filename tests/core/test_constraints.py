"""Constraint sets: feasibility, rows, oracle, rounding, enumeration."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from qapcorr.core.constraints import CONSTRAINT_SETS, get_constraints

SIZES = {"bijective": (4, 4), "many-to-one": (3, 4), "injective": (3, 4)}


@pytest.mark.parametrize("name", list(CONSTRAINT_SETS))
def test_enumeration_is_exactly_the_feasible_set(name):
    cons = get_constraints(name)
    n_x, n_y = SIZES[name]
    listed = set(cons.enumerate(n_x, n_y))
    assert len(listed) == cons.count(n_x, n_y)
    every = set(itertools.product(range(n_y), repeat=n_x))
    assert listed == {a for a in every if cons.is_feasible(np.array(a), n_y)}


@pytest.mark.parametrize("name", list(CONSTRAINT_SETS))
def test_linear_rows_describe_the_feasible_set(name):
    cons = get_constraints(name)
    n_x, n_y = SIZES[name]
    rows = cons.linear_rows(n_x, n_y)
    for a in itertools.product(range(n_y), repeat=n_x):
        x = np.zeros((n_x, n_y))
        x[np.arange(n_x), a] = 1
        x = x.ravel()
        ok = np.allclose(rows.A_eq @ x, rows.b_eq) and np.all(rows.A_ub @ x <= rows.b_ub + 1e-12)
        assert ok == cons.is_feasible(np.array(a), n_y)


@pytest.mark.parametrize("name", list(CONSTRAINT_SETS))
def test_lmo_is_the_best_vertex(name):
    cons = get_constraints(name)
    n_x, n_y = SIZES[name]
    G = np.random.default_rng(0).normal(size=(n_x, n_y))
    S = cons.lmo(G)
    best = min(G[np.arange(n_x), list(a)].sum() for a in cons.enumerate(n_x, n_y))
    assert (G * S).sum() == pytest.approx(best)
    assert cons.is_feasible(np.argmax(S, axis=1), n_y)


@pytest.mark.parametrize("name", list(CONSTRAINT_SETS))
def test_round_recovers_vertices_and_is_feasible(name):
    cons = get_constraints(name)
    n_x, n_y = SIZES[name]
    rng = np.random.default_rng(1)
    for a in itertools.islice(cons.enumerate(n_x, n_y), 10):
        X = np.zeros((n_x, n_y))
        X[np.arange(n_x), a] = 1
        noisy = 0.8 * X + 0.1 * rng.random((n_x, n_y))
        assert tuple(cons.round(noisy)) == tuple(a)
    assert cons.is_feasible(cons.round(rng.random((n_x, n_y))), n_y)


def test_unknown_set_suggests_closest():
    with pytest.raises(ValueError, match="did you mean 'many-to-one'"):
        get_constraints("many-to-on")
    with pytest.raises(TypeError):
        get_constraints(3)
