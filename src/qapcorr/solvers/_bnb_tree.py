"""``bnb``'s depth-first Hahn--Grant search: the tree it walks and the step at one node.

:class:`Tree` holds what every search shares (data, incumbent, pruning rule, leaves,
symmetries, clock, progress); :func:`descend` walks a stack of children depth-first with
:func:`visit` (bound one child, push its own) and :func:`branch` (choose a row or column and
push its surviving children). :mod:`.bnb` runs it from the root in this process and
:mod:`._bnb_parallel` from a frontier of subtrees in several.
"""

from __future__ import annotations

import bisect
import itertools
import time

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..core.result import GAP_TOL
from ._hg import HGState, NumpyKernel, order_key
from ._kernels import hg_kernel
from ._symmetry import automorphisms, null_points, transpositions

#: ``give_up``: the projected rest of the search may exceed the time left by this factor.
GIVE_UP_SLACK = 2.0
#: ``give_up`` without a time limit: the seconds the projected rest is measured against.
GIVE_UP_BUDGET = 3600.0
#: ``kernel="auto"`` (see ``bnb.AUTO_NUMBA_AFTER_S``): the move needs a projected rest of at
#: least this many seconds. The projection is the rest at the rate of the progress over
#: the last half of the search (:meth:`Tree.recent_rest`): a tree whose symmetric children
#: are pruned at once at the start (esc16b's) reports most of its progress there, so the
#: overall rate would project almost nothing left.
AUTO_NUMBA_REST_S = 2.0
#: ``kernel="auto"``: whatever the projection, the move comes after this many seconds.
AUTO_NUMBA_BY_S = 3.0
#: Seconds of search between two of the progress marks :meth:`Tree.recent_rest` reads.
PROGRESS_MARK_S = 0.02


def gl_matrix(A, B, b, lam, fixed_i, fixed_j, free_i, free_j):
    """``(const, M)``: the node's constant and the GL cost matrix over free points x labels."""
    const = 0.0
    if fixed_i.size:
        const = float(b[fixed_i, fixed_j].sum()
                      + lam * (A[np.ix_(fixed_i, fixed_i)] * B[np.ix_(fixed_j, fixed_j)]).sum())
    M = b[np.ix_(free_i, free_j)] + lam * np.outer(A[free_i, free_i], B[free_j, free_j])
    if fixed_i.size:
        M += lam * (A[np.ix_(free_i, fixed_i)] @ B[np.ix_(free_j, fixed_j)].T
                    + A[np.ix_(fixed_i, free_i)].T @ B[np.ix_(fixed_j, free_j)])
    k = free_i.size
    if k > 1:
        off = ~np.eye(k, dtype=bool)
        Ar = np.sort(A[np.ix_(free_i, free_i)][off].reshape(k, k - 1), axis=1)
        Br = -np.sort(-B[np.ix_(free_j, free_j)][off].reshape(k, k - 1), axis=1)
        M += lam * (Ar @ Br.T)
    return const, M


class Tree:
    """What both searches share: data, incumbent, pruning rule, leaves, symmetries, clock."""

    def __init__(self, problem, best, time_limit, node_limit, symmetry, start,
                 kernel=NumpyKernel):
        self.kernel = kernel
        self.problem, self.A, self.B = problem, problem.pairwise.A, problem.pairwise.B
        self.b, self.lam = problem.b, problem.lam
        self.n = problem.n_x
        self.start, self.time_limit, self.node_limit = start, time_limit, node_limit
        self.best, self.upper = best, problem.objective(best)
        self.scale = max(1.0, abs(self.upper))  # of the bounds, for ordering ties
        vals = np.concatenate([self.b.ravel(), (self.lam * self.A).ravel(), self.B.ravel()])
        self.integral = bool(np.all(vals == np.round(vals)) and np.abs(vals).max(initial=0) < 2**40)
        self._set_cut()
        off = ~np.eye(self.n, dtype=bool)
        self.flow = ((self.A != 0) | (self.A.T != 0)) & off
        self.dist = ((self.B != 0) | (self.B.T != 0)) & off
        self.null = null_points(self.A)
        if symmetry:
            self.label_auts = np.unique(np.concatenate(
                [automorphisms(self.B, self.b), transpositions(self.B, self.b)]), axis=0)
            self.point_auts = np.unique(np.concatenate(
                [automorphisms(self.A, self.b.T, distinct=self.null),
                 transpositions(self.A, self.b.T)]), axis=0)
        else:
            self.label_auts = self.point_auts = np.arange(self.n)[None, :]
        self.nodes = 0
        self.status = "optimal"
        self.done = 0.0  # the share of the tree searched (each child: its parent's / k)
        self.upgrade_at: float | None = None  # kernel="auto": when to move to numba
        self.marks: list[tuple[float, float]] = [(0.0, 0.0)]  # (search CPU s, done)
        self.moved: dict | None = None  # kernel="auto": when it moved to numba
        self.cpu_start = time.process_time()
        self.give_up: float | None = None
        self.gave_up = False

    def _set_cut(self):
        """Prune a node whose bound is ``>= cut``."""
        slack = GAP_TOL * max(1.0, abs(self.upper))
        if self.integral:
            slack = max(slack, 1.0 - 1e-9 * max(1.0, abs(self.upper)) - 1e-7)
        self.cut = self.upper - slack

    def offer(self, a: np.ndarray) -> None:
        if self.kernel.value is not None and (
                self.kernel.value(self.A, self.B, self.b, self.lam, a) - self.upper
                > 1e-9 * self.scale):
            return  # clearly no better: the exact value is not needed
        v = self.problem.objective(a)
        if v < self.upper:
            self.best, self.upper = a.copy(), v
            self._set_cut()

    def full(self, fixed_i, fixed_j, free_i, free_j, cols) -> np.ndarray:
        a = np.empty(self.n, dtype=np.int64)
        a[fixed_i] = fixed_j
        a[free_i] = free_j[cols]
        return a

    def stop(self) -> bool:
        """True (and the status set) when the time or node limit is reached."""
        if self.time_limit is not None and time.perf_counter() - self.start > self.time_limit:
            self.status = "time_limit"
        elif self.node_limit is not None and self.nodes >= self.node_limit:
            self.status = "node_limit"
        else:
            return False
        return True

    def recent_rest(self, search: float) -> float:
        """The search's rest in CPU seconds at the rate of its progress over the last half of
        its ``search`` CPU seconds so far (inf when it made none); records a progress mark
        every :data:`PROGRESS_MARK_S`."""
        if search - self.marks[-1][0] >= PROGRESS_MARK_S:
            self.marks.append((search, self.done))
        k = bisect.bisect_right(self.marks, (0.5 * search, np.inf)) - 1
        t, d = self.marks[k]
        gained = self.done - d
        if gained <= 0.0 or search <= t:
            return np.inf
        return (1.0 - self.done) * (search - t) / gained

    def upgrade(self, state: HGState, search_cpu: float | None = None) -> HGState:
        """``state`` in the tree's kernel, after moving to the compiled kernel when the
        search has run ``upgrade_at`` seconds and is projected to run long enough
        (``kernel="auto"``, ``bnb.AUTO_NUMBA_AFTER_S``; CPU seconds of this process, which
        other jobs on the machine do not stretch); ``search_cpu``: the search's start, None
        at the root."""
        if self.upgrade_at is not None:
            now = time.process_time()
            spent = now - self.cpu_start
            if search_cpu is None:
                move = spent >= 2 * self.upgrade_at
            else:
                search = now - search_cpu
                rest = self.recent_rest(search)  # also records the marks
                move = spent >= AUTO_NUMBA_BY_S or (search >= self.upgrade_at
                                                    and rest >= AUTO_NUMBA_REST_S)
            if move:
                self.kernel, self.upgrade_at = hg_kernel("numba"), None
                self.moved = {"cpu_seconds": spent, "nodes": self.nodes,
                              "progress": min(1.0, self.done)}
        if type(state) is self.kernel.state:
            return state
        return self.kernel.state.of(state)

    def hopeless(self, search_start: float) -> bool:
        """True (status ``time_limit``, ``gave_up``) when ``give_up`` seconds of search have
        passed and the rate of progress so far projects the rest beyond the time left (without
        a limit: :data:`GIVE_UP_BUDGET`) by more than :data:`GIVE_UP_SLACK` (checked every 64
        nodes)."""
        if self.give_up is None or self.nodes % 64:
            return False
        now = time.perf_counter()
        spent = now - search_start
        if spent < self.give_up:
            return False
        rest = spent * (1.0 - self.done) / max(self.done, 1e-12)
        left = (GIVE_UP_BUDGET if self.time_limit is None else self.time_limit) - (now - self.start)
        if rest <= GIVE_UP_SLACK * left:
            return False
        self.status, self.gave_up = "time_limit", True
        return True

    def leaf(self, fixed_i, fixed_j, free_i, free_j) -> bool:
        """Solve the node outright when it is small or exact; True when it did."""
        k = free_i.size
        if k <= 3:
            for perm in itertools.permutations(range(k)):
                self.offer(self.full(fixed_i, fixed_j, free_i, free_j, np.array(perm, int)))
            return True
        if self.kernel.interacts(self.flow, self.dist, free_i, free_j):
            return False
        # no interaction among the free points: the GL matrix is exact (its G term is 0)
        _, M = gl_matrix(self.A, self.B, self.b, self.lam, fixed_i, fixed_j, free_i, free_j)
        _, c = linear_sum_assignment(M)
        self.offer(self.full(fixed_i, fixed_j, free_i, free_j, c))
        return True

    def classes(self, auts, fixed, free) -> np.ndarray:
        """For each index of ``free``: the orbit representative under the stabiliser."""
        if auts.shape[0] <= 1:
            return free
        return self.kernel.orbits(auts, fixed)[free]

    def final_bound(self, open_bounds: list[float]) -> float:
        if self.status == "optimal" or not open_bounds:
            return self.upper
        bound = min(self.upper, min(open_bounds))
        if self.integral and np.isfinite(bound):
            bound = float(np.ceil(bound - 1e-9 * max(1.0, abs(bound)) - 1e-7))
        return bound


def descend(tree: Tree, stack: list, node_sweeps: int, fix: bool, stats: dict) -> list[float]:
    """The depth-first search of the children on ``stack`` (entries: child bound, parent node,
    local point, local label, share of the tree; the next one last); returns the open bounds
    at a stop."""
    start, cpu_start = time.perf_counter(), time.process_time()
    while stack:
        entry = stack.pop()
        if entry[0] < tree.cut and (tree.stop() or tree.hopeless(start)):
            return [entry[0]] + [s[0] for s in stack]
        visit(tree, entry, stack, node_sweeps, fix, stats, cpu_start)
    return []


def visit(tree: Tree, entry: tuple, stack: list, node_sweeps: int, fix: bool, stats: dict,
          cpu_start: float) -> None:
    """Bound the child ``entry`` and push its surviving children; or close it (its share done)
    when its bound reaches the cut or it is a leaf. ``cpu_start``: the search's start (CPU s,
    for ``kernel="auto"``)."""
    cbound, parent, li, lj, share = entry
    if cbound >= tree.cut:
        tree.done += share
        return
    tree.nodes += 1
    state, fixed_i, fixed_j, free_i, free_j = parent
    state = tree.upgrade(state, cpu_start)
    # concatenate, not np.append / np.delete: their argument handling costs more than the copy
    fi = np.concatenate((fixed_i, free_i[li:li + 1]))
    fj = np.concatenate((fixed_j, free_j[lj:lj + 1]))
    free_i = np.concatenate((free_i[:li], free_i[li + 1:]))
    free_j = np.concatenate((free_j[:lj], free_j[lj + 1:]))
    if tree.leaf(fi, fj, free_i, free_j):
        tree.done += share
        return
    t0 = time.perf_counter()
    child = state.child(li, lj)
    bound, cols = child.leader()
    if bound < tree.cut:
        tree.offer(tree.full(fi, fj, free_i, free_j, cols))
    bound, swept, fixed = child.tighten(bound, tree.cut, node_sweeps, fix)
    stats["fixed"] += fixed
    stats["sweeps"] += swept
    stats["bound_seconds"] += time.perf_counter() - t0
    if bound >= tree.cut:
        stats["pruned_inherited" if swept == 0 else "pruned_swept"] += 1
        tree.done += share
        return
    branch(tree, (child, fi, fj, free_i, free_j), stack, fix, stats, share)


def branch(tree: Tree, node, stack: list, fix: bool, stats: dict, share: float) -> None:
    """Push the surviving children of ``node`` (best last): the row or column with fewest.

    ``share``: the node's share of the tree, split evenly over the row's (column's) children;
    the shares of those pruned here are done at once."""
    state, fixed_i, fixed_j, free_i, free_j = node
    t0 = time.perf_counter()
    cb, fixed = state.branch_bounds(tree.cut, fix)
    stats["fixed"] += fixed
    stats["bound_seconds"] += time.perf_counter() - t0
    key = order_key(cb, tree.scale)
    survivors = tree.kernel.survivors
    rows, rcount = survivors(cb, tree.cut, tree.classes(tree.label_auts, fixed_j, free_j), key)
    cols, ccount = survivors(cb.T, tree.cut, tree.classes(tree.point_auts, fixed_i, free_i),
                             key.T)
    rcount = np.where(tree.null[free_i], np.iinfo(np.int64).max, rcount)
    r, c = int(np.argmin(rcount)), int(np.argmin(ccount))
    if rcount[r] <= ccount[c]:
        kids = [(key[r, j], cb[r, j], r, j) for j in np.flatnonzero(rows[r])]
    else:
        kids = [(key[i, c], cb[i, c], i, c) for i in np.flatnonzero(cols[c])]
    stats["children"] += len(kids)
    kids.sort(key=lambda t: -t[0])
    part = share / free_i.size
    tree.done += share - part * len(kids)
    stack.extend((float(v), node, int(i), int(j), part) for _, v, i, j in kids)


