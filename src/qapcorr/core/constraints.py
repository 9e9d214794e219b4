"""Constraint sets: which assignments are feasible.

An assignment is an integer vector ``a`` of length ``n_x``: x_i is matched to y_{a_i}. Every set
here makes each x match exactly one y, so this vector is always enough; the sets differ in how
often a y may be used:

========================  ==========================  =====================
name                      rule                        sizes
========================  ==========================  =====================
``bijective`` (Eq. 7)     each y exactly once         ``n_x == n_y``
``many-to-one`` (Eq. 8)   each y any number of times  any
``injective``             each y at most once         ``n_x <= n_y``
========================  ==========================  =====================

Each set answers the four questions every solver needs -- is an assignment feasible, what are
its linear rows over the ``n_x * n_y`` binaries (row-major, index ``i * n_y + j``), which vertex
of its polytope minimises a linear cost (the Frank--Wolfe oracle), and which feasible assignment
is nearest to a fractional matrix (rounding) -- so no solver branches on the set's name.
"""

from __future__ import annotations

import itertools
import math
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linear_sum_assignment

from ..registry import Registry

__all__ = [
    "ConstraintSet",
    "Bijective",
    "ManyToOne",
    "Injective",
    "LinearRows",
    "get_constraints",
    "CONSTRAINT_SETS",
]


@dataclass(frozen=True)
class LinearRows:
    """``A_eq x == b_eq`` and ``A_ub x <= b_ub`` over the row-major binaries ``x = vec(P)``."""

    A_eq: sp.csr_matrix
    b_eq: np.ndarray
    A_ub: sp.csr_matrix
    b_ub: np.ndarray


def _row_sum_matrix(n_x: int, n_y: int) -> sp.csr_matrix:
    """Rows ``sum_j P[i, j]`` for each i."""
    return sp.kron(sp.eye(n_x), np.ones((1, n_y)), format="csr")


def _col_sum_matrix(n_x: int, n_y: int) -> sp.csr_matrix:
    """Rows ``sum_i P[i, j]`` for each j."""
    return sp.kron(np.ones((1, n_x)), sp.eye(n_y), format="csr")


class ConstraintSet(ABC):
    """The common interface of the constraint sets."""

    #: Registry name ("bijective", "many-to-one", "injective").
    name: str = ""
    #: How many times a y may be used: "eq" (exactly once), "le" (at most once) or None (any).
    column_rule: str | None = None

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    def __eq__(self, other) -> bool:
        return isinstance(other, ConstraintSet) and other.name == self.name

    def __hash__(self) -> int:
        return hash(self.name)

    @abstractmethod
    def check_shape(self, n_x: int, n_y: int) -> None:
        """Raise ``ValueError`` when the set admits no assignment of this size."""

    def is_feasible(self, assignment, n_y: int) -> bool:
        """True when ``assignment`` (length n_x, values in ``0..n_y-1``) obeys the set."""
        a = np.asarray(assignment)
        if a.ndim != 1 or not np.issubdtype(a.dtype, np.integer):
            return False
        if a.size and (a.min() < 0 or a.max() >= n_y):
            return False
        counts = np.bincount(a, minlength=n_y)
        if self.column_rule == "eq":
            return bool(np.all(counts == 1))
        if self.column_rule == "le":
            return bool(np.all(counts <= 1))
        return True

    def linear_rows(self, n_x: int, n_y: int) -> LinearRows:
        """The set's linear rows over ``x = vec(P)`` (row-major), for MILP/MIQP models."""
        rows = _row_sum_matrix(n_x, n_y)
        empty = sp.csr_matrix((0, n_x * n_y))
        if self.column_rule == "eq":
            return LinearRows(
                sp.vstack([rows, _col_sum_matrix(n_x, n_y)], format="csr"),
                np.ones(n_x + n_y),
                empty,
                np.zeros(0),
            )
        if self.column_rule == "le":
            return LinearRows(rows, np.ones(n_x), _col_sum_matrix(n_x, n_y), np.ones(n_y))
        return LinearRows(rows, np.ones(n_x), empty, np.zeros(0))

    @abstractmethod
    def lmo(self, G: np.ndarray) -> np.ndarray:
        """A 0/1 matrix minimising ``<G, P>`` over the set's polytope (a vertex)."""

    @abstractmethod
    def round(self, P: np.ndarray) -> np.ndarray:
        """The feasible assignment maximising ``<P, X>`` over the set's vertices X."""

    @abstractmethod
    def count(self, n_x: int, n_y: int) -> int:
        """How many feasible assignments there are."""

    @abstractmethod
    def enumerate(self, n_x: int, n_y: int) -> Iterator[tuple[int, ...]]:
        """Every feasible assignment (for the brute-force oracle)."""

    def barycenter(self, n_x: int, n_y: int) -> np.ndarray:
        """The centre of the polytope: the uninformed starting point of a relaxation."""
        return np.full((n_x, n_y), 1.0 / n_y)


def _assignment_to_matrix(a: np.ndarray, n_y: int) -> np.ndarray:
    X = np.zeros((a.size, n_y))
    X[np.arange(a.size), a] = 1.0
    return X


class _PermutationLike(ConstraintSet):
    """Shared arithmetic of the sets in which each y is used at most once."""

    def lmo(self, G):
        rows, cols = linear_sum_assignment(G)
        return _assignment_to_matrix(cols[np.argsort(rows)], G.shape[1])

    def round(self, P):
        rows, cols = linear_sum_assignment(P, maximize=True)
        return cols[np.argsort(rows)].astype(np.int64)

    def count(self, n_x, n_y):
        return math.perm(n_y, n_x)

    def enumerate(self, n_x, n_y):
        return itertools.permutations(range(n_y), n_x)


class Bijective(_PermutationLike):
    """Each x matches one y and each y one x (Eq. 7): a permutation, ``n_x == n_y``."""

    name = "bijective"
    column_rule = "eq"

    def check_shape(self, n_x, n_y):
        if n_x != n_y:
            raise ValueError(f"bijective constraints need n_x == n_y, got n_x={n_x}, n_y={n_y}")


class Injective(_PermutationLike):
    """Each x matches one y, each y at most one x: ``n_x <= n_y``."""

    name = "injective"
    column_rule = "le"

    def check_shape(self, n_x, n_y):
        if n_x > n_y:
            raise ValueError(f"injective constraints need n_x <= n_y, got n_x={n_x}, n_y={n_y}")

    def barycenter(self, n_x, n_y):
        # Row sums 1 and column sums n_x / n_y <= 1: the centre of the injective polytope.
        return np.full((n_x, n_y), 1.0 / n_y)


class ManyToOne(ConstraintSet):
    """Each x matches exactly one y; a y may take several x (Eq. 8)."""

    name = "many-to-one"
    column_rule = None

    def check_shape(self, n_x, n_y):
        if n_x < 1 or n_y < 1:
            raise ValueError(f"many-to-one constraints need n_x, n_y >= 1, got {n_x}, {n_y}")

    def lmo(self, G):
        return _assignment_to_matrix(np.argmin(G, axis=1), G.shape[1])

    def round(self, P):
        return np.argmax(P, axis=1).astype(np.int64)

    def count(self, n_x, n_y):
        return n_y**n_x

    def enumerate(self, n_x, n_y):
        return itertools.product(range(n_y), repeat=n_x)


#: name -> constraint-set class. Names are case-insensitive for :func:`get_constraints`, which
#: also takes the spellings users type for them (``many_to_one``, ``permutation``...).
CONSTRAINT_SETS: Registry[type[ConstraintSet]] = Registry("constraint set", casefold=True)
for _cls in (Bijective, ManyToOne, Injective):
    CONSTRAINT_SETS.register(_cls.name, _cls)
for _alias, _name in (("many_to_one", "many-to-one"), ("manytoone", "many-to-one"),
                      ("permutation", "bijective")):
    CONSTRAINT_SETS.alias(_alias, _name)
del _cls, _alias, _name


def get_constraints(spec: str | ConstraintSet) -> ConstraintSet:
    """The constraint set named ``spec`` (or ``spec`` itself when it already is one).

    Parameters
    ----------
    spec : str or ConstraintSet
        A registered name or alias, in any case.

    Returns
    -------
    ConstraintSet
        A fresh instance of the registered class.

    Raises
    ------
    TypeError
        ``spec`` is neither a name nor a ConstraintSet.
    ValueError
        Unknown name; the message suggests the closest one and lists the known sets.
    """
    if isinstance(spec, ConstraintSet):
        return spec
    if not isinstance(spec, str):
        raise TypeError(f"constraints must be a name or a ConstraintSet, got {type(spec).__name__}")
    return CONSTRAINT_SETS.get(spec)()
