"""``bnb``: a dedicated branch-and-bound for Koopmans--Beckmann problems (bijective), for
QAPLIB-like instances whose RLT-1 LP is too big or too weak.

Objective: ``Σ_i b[i, a_i] + λ Σ_{i,m} A[i,m] B[a_i, a_m]`` over permutations a.

Two bounds, chosen by ``bound=``:

``"hg"`` (default) -- the Hahn--Grant dual ascent on the RLT-1 dual (:mod:`._hg`): every node
holds a reformulation ``(const, L, C)`` of its problem with ``L, C ≥ 0``, so ``const`` bounds
every completion and ``const + L[i, j]`` every completion with point i on label j. The root
runs up to ``root_sweeps`` sweeps (the first one is the Gilmore--Lawler bound), a child starts
from its parent's reformulation (bound reuse: its first bound is its parent's plus ``L[i, j]``)
and runs up to ``node_sweeps`` more while they pay. The reduced costs prune children before
they are made and pick the branching: the free point -- or the free label -- with the fewest
surviving children.

``"gl"`` -- Gilmore--Lawler. At a node the points F are fixed (``i -> p_i``) and the points I
free over the free labels J; for a free point i on free label j everything involving F is
exact,

    L[i, j] = b[i,j] + λ A[i,i] B[j,j] + λ Σ_{m∈F} (A[i,m] B[j,p_m] + A[m,i] B[p_m,j]),

and the free-free pairs of row i, ``Σ_{m∈I, m≠i} A[i,m] B[j,a_m]``, are at least the minimal
scalar product of the row ``A[i, I∖i]`` with the row ``B[j, J∖j]`` (rearrangement inequality).
Every ordered free pair belongs to exactly one row, so ``const(F) + min_perm Σ_i (L + λ·G)[i,
a_i]`` -- one linear assignment problem -- is a lower bound on every completion (Gilmore 1962,
Lawler 1963). Branching on the free point with the largest flow, in a fixed order.

Both searches are depth-first and share: the incumbent from ``incumbent_solver`` (so most
subtrees are cut at once); integral data (every cost an integer) prune a node whose bound
exceeds ``incumbent - 1``; a node whose free points have no flow among themselves (or whose
free labels no distance) is solved exactly by its GL assignment -- the ``esc`` instances'
points without flow are never branched on; symmetries of the labels (``B``, ``b``) and of the
points (``A``, ``b``; interchangeable points without flow) explore one child per orbit of the
node's stabiliser (:mod:`._symmetry`).
"""

from __future__ import annotations

import bisect
import itertools
import time

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..core.pairwise import KoopmansBeckmann
from ..core.problem import QAPProblem
from ..core.result import GAP_TOL, SolverOutput
from ..registry import modules_available
from ._hg import HGState, NumpyKernel, order_key
from ._kernels import KERNELS, hg_kernel
from ._symmetry import automorphisms, null_points, transpositions

#: The heuristic that gives the starting incumbent unless ``incumbent_solver`` names another:
#: robust tabu search, whose incumbent is the optimum on every shared QAPLIB instance with
#: n <= 16 within its default budget (a better incumbent prunes more of the tree).
DEFAULT_INCUMBENT_SOLVER = "tabu"
#: Tabu moves per point for the incumbent (bounded further by a fifth of the time limit).
INCUMBENT_TABU_ITERATIONS = 1000
#: The default options of each incumbent heuristic.
INCUMBENT_OPTIONS = {"frank-wolfe": lambda n: {"restarts": 10},
                     "tabu": lambda n: {"iterations": INCUMBENT_TABU_ITERATIONS * n}}
#: The bounds ``bound=`` accepts.
BOUNDS = ("hg", "gl")
#: ``give_up``: the projected rest of the search may exceed the time left by this factor.
GIVE_UP_SLACK = 2.0
#: ``give_up`` without a time limit: the seconds the projected rest is measured against.
GIVE_UP_BUDGET = 3600.0
#: ``kernel="auto"``: the search starts with the numpy kernel and, when numba is installed,
#: moves to the compiled one once the search below the root has run this many seconds (the
#: first progress is too coarse to project from) and its recent progress
#: projects at least :data:`AUTO_NUMBA_REST_S` more (at the root, whose progress is unknown:
#: after twice this), so that a search shorter than loading numba and its cached kernels (about
#: 0.4 s of CPU) does not pay for it.
AUTO_NUMBA_AFTER_S = 0.3
#: See :data:`AUTO_NUMBA_AFTER_S`. The projection is the rest at the rate of the progress over
#: the last half of the search (:meth:`_Tree.recent_rest`): a tree whose symmetric children
#: are pruned at once at the start (esc16b's) reports most of its progress there, so the
#: overall rate would project almost nothing left.
AUTO_NUMBA_REST_S = 2.0
#: ``kernel="auto"``: whatever the projection, the move comes after this many seconds.
AUTO_NUMBA_BY_S = 3.0
#: Seconds of search between two of the progress marks :meth:`_Tree.recent_rest` reads.
PROGRESS_MARK_S = 0.02


def _gl_matrix(A, B, b, lam, fixed_i, fixed_j, free_i, free_j):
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


class _Tree:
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
        (``kernel="auto"``, :data:`AUTO_NUMBA_AFTER_S`; CPU seconds of this process, which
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
        _, M = _gl_matrix(self.A, self.B, self.b, self.lam, fixed_i, fixed_j, free_i, free_j)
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


def _search_hg(tree: _Tree, root_sweeps: int, node_sweeps: int, fix: bool,
               stats: dict) -> list[float]:
    """Depth-first search with Hahn--Grant bounds (with the tree's kernel: the numpy or the
    compiled moves); returns the open bounds at a stop."""
    n, e = tree.n, np.zeros(0, dtype=np.int64)
    if tree.leaf(e, e, np.arange(n), np.arange(n)):
        return []
    free = np.arange(n)
    root = tree.kernel.state.initial(tree.A, tree.B, tree.b, tree.lam, e, e, free, free)
    t0 = time.perf_counter()
    bound = stats["root_bound_gl"] = root.sweep()
    mark = bound  # the bound 10 sweeps ago: stop when they gained < 0.5% of the gap
    while root.sweeps < root_sweeps and bound < tree.cut and not tree.stop():
        if fix:
            stats["fixed"] += root.forbid(tree.cut)
        root = tree.upgrade(root)
        bound = root.sweep()
        if root.sweeps % 10 == 0:
            if bound - mark < 0.005 * (tree.cut - bound):
                break
            mark = bound
    stats["root_bound"], stats["root_sweeps"] = bound, root.sweeps
    t1 = time.perf_counter()
    stats["bound_seconds"] += t1 - t0
    stats["root_seconds"] = t1 - t0
    cpu = time.process_time()
    try:
        return _descend(tree, root, node_sweeps, fix, stats)
    finally:
        stats["search_seconds"] = time.perf_counter() - t1
        stats["search_cpu_seconds"] = time.process_time() - cpu


def _descend(tree: _Tree, root: HGState, node_sweeps: int, fix: bool,
             stats: dict) -> list[float]:
    """The depth-first search below the root; returns the open bounds at a stop."""
    n, e = tree.n, np.zeros(0, dtype=np.int64)
    # stack entries: (child bound, parent node, local point, local label, share of the tree)
    stack: list = []
    node = (root, e, e, np.arange(n), np.arange(n))
    tree.nodes = 1
    _branch(tree, node, stack, fix, stats, 1.0)
    start, cpu_start = time.perf_counter(), time.process_time()
    while stack:
        cbound, parent, li, lj, share = stack.pop()
        if cbound >= tree.cut:
            tree.done += share
            continue
        if tree.stop() or tree.hopeless(start):
            return [cbound] + [s[0] for s in stack]
        tree.nodes += 1
        state, fixed_i, fixed_j, free_i, free_j = parent
        state = tree.upgrade(state, cpu_start)
        fi, fj = np.append(fixed_i, free_i[li]), np.append(fixed_j, free_j[lj])
        free_i, free_j = np.delete(free_i, li), np.delete(free_j, lj)
        if tree.leaf(fi, fj, free_i, free_j):
            tree.done += share
            continue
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
            continue
        _branch(tree, (child, fi, fj, free_i, free_j), stack, fix, stats, share)
    return []


def _branch(tree: _Tree, node, stack: list, fix: bool, stats: dict, share: float) -> None:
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


def _search_gl(tree: _Tree, stats: dict) -> list[float]:
    """Depth-first search with Gilmore--Lawler bounds; returns the open bounds at a stop."""
    A = tree.A
    order = np.argsort(-(np.abs(A).sum(axis=0) + np.abs(A).sum(axis=1)), kind="stable")
    stats["order"] = order.tolist()
    stack: list = [(-np.inf, np.zeros(0, dtype=np.int64))]
    n = tree.n
    while stack:
        parent_bound, labels = stack.pop()
        if parent_bound >= tree.cut:
            continue
        if tree.stop():
            return [parent_bound] + [s[0] for s in stack]
        tree.nodes += 1
        depth = labels.size
        fixed_i, free_i = order[:depth], order[depth:]
        used = np.zeros(n, bool)
        used[labels] = True
        free_j = np.flatnonzero(~used)
        if tree.leaf(fixed_i, labels, free_i, free_j):
            continue
        t0 = time.perf_counter()
        const, M = _gl_matrix(A, tree.B, tree.b, tree.lam, fixed_i, labels, free_i, free_j)
        r, c = linear_sum_assignment(M)
        bound = const + float(M[r, c].sum())
        stats["bound_seconds"] += time.perf_counter() - t0
        if depth == 0:
            stats["root_bound"] = stats["root_bound_gl"] = bound
        if bound >= tree.cut:
            continue
        tree.offer(tree.full(fixed_i, labels, free_i, free_j, c[np.argsort(r)]))
        # Branch on the next point in `order` (row 0 of M), one label per orbit, the
        # cheapest labels first (pushed last).
        classes = tree.classes(tree.label_auts, labels, free_j)
        row = M[0]
        seen = set()
        for jj in np.argsort(row, kind="stable"):
            if classes[jj] not in seen:
                seen.add(classes[jj])
                stack.append((bound, np.append(labels, free_j[jj])))
        stack[len(stack) - len(seen):] = stack[len(stack) - len(seen):][::-1]
    return []


def solve_bnb(problem: QAPProblem, *, time_limit=None, seed=None, bound: str = "hg",
              incumbent=None, incumbent_solver: str | None = None,
              incumbent_options: dict | None = None, node_limit: int | None = None,
              root_sweeps: int = 300, node_sweeps: int = 8,
              symmetry: bool = True, fix: bool = True, kernel: str = "auto",
              give_up: float | None = None) -> SolverOutput:
    """Depth-first branch-and-bound with Hahn--Grant (RLT-1 dual ascent) or GL bounds.

    Parameters
    ----------
    bound : {"hg", "gl"}
        The bound at every node (see the module docstring); ``extra["bound"]`` says which.
    incumbent : array_like, optional
        A starting feasible permutation (else ``incumbent_solver`` computes one).
    incumbent_solver : str, optional
        Registered heuristic for the starting incumbent (default
        :data:`DEFAULT_INCUMBENT_SOLVER`), given 20% of the time limit.
    incumbent_options : dict, optional
        Its options (default: :data:`INCUMBENT_OPTIONS`, e.g. 1000 moves per point for ``tabu``).
    node_limit : int, optional
        Stop after this many nodes (status ``node_limit``).
    root_sweeps, node_sweeps : int
        Most dual-ascent sweeps at the root and at another node (``hg``); a node stops
        sweeping early when it is pruned or the last sweep gained little.
    symmetry : bool
        Explore one child per orbit of the symmetries of the labels and of the points.
    fix : bool
        ``hg``: forbid, within a subtree, the pairs whose reduced cost already reaches the
        incumbent (reduced-cost fixing; later sweeps then bound higher).
    kernel : {"auto", "numba", "numpy"}
        ``hg``: the dual ascent compiled with numba (the ``fast`` extra) or in numpy; both give
        the same bounds to round-off, so the same tree. ``"auto"``: numpy, then numba (when
        installed) once the search's recent progress projects enough left
        (:data:`AUTO_NUMBA_AFTER_S`); ``extra["kernel"]`` says which ran last,
        ``extra["kernel_moved"]`` when the move came.
    give_up : float, optional
        ``hg``: after this many seconds of search (below the root), stop as soon as the search's
        progress projects its rest beyond the time left (without a limit:
        :data:`GIVE_UP_BUDGET`) by more than :data:`GIVE_UP_SLACK`; the status is then
        ``time_limit`` with the bound so far and ``extra["gave_up"]``. The progress is the
        share of the tree done, each child counting ``1/k`` of its parent (``k`` free points)
        and a pruned child done at once; ``extra["progress"]`` reports it.

    Returns
    -------
    SolverOutput
        ``extra``: ``bound``, ``root_bound`` and ``root_bound_gl`` (the GL value at the root;
        with ``fix`` the root bound holds for the completions cheaper than the incumbent, so it
        can exceed the optimum when the incumbent is optimal: ``fix=False`` gives the plain
        dual-ascent value),
        ``root_sweeps``, ``sweeps`` (all nodes), ``bound_seconds`` (time in bounding),
        ``root_seconds`` and ``search_seconds`` (the root's sweeps; the search below it;
        ``search_cpu_seconds``: its CPU time),
        ``kernel`` (``hg``: which dual ascent ran), ``kernel_moved`` (``kernel="auto"``:
        ``cpu_seconds``, ``nodes`` and ``progress`` at the move to numba, else None),
        ``label_symmetries``/``point_symmetries`` (automorphisms found), ``null_points``,
        ``nodes_per_s`` and, for ``hg``, nodes pruned by their inherited bound or after
        sweeping, children pushed, ``progress`` and ``gave_up`` (see ``give_up``).
    """
    if not isinstance(problem.pairwise, KoopmansBeckmann):
        raise ValueError("bnb needs the Koopmans-Beckmann form (A, B)")
    if bound not in BOUNDS:
        raise ValueError(f"bnb bound must be one of {BOUNDS}, got {bound!r}")
    if kernel not in KERNELS:
        raise ValueError(f"bnb kernel must be one of {KERNELS}, got {kernel!r}")
    # kernel="auto" with numba installed starts in numpy (numba is imported when it pays)
    lazy = bound == "hg" and kernel == "auto" and modules_available(["numba"])
    kern = NumpyKernel if lazy or bound != "hg" else hg_kernel(kernel)
    for name, v in (("root_sweeps", root_sweeps), ("node_sweeps", node_sweeps)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
    if give_up is not None and (isinstance(give_up, bool)
                                or not isinstance(give_up, int | float | np.number)
                                or not give_up >= 0):
        raise ValueError(f"give_up must be a number of seconds >= 0 or None, got {give_up!r}")
    start = time.perf_counter()
    if incumbent is None:
        from .base import find_incumbent

        solver = incumbent_solver or DEFAULT_INCUMBENT_SOLVER
        opts = incumbent_options if incumbent_options is not None else (
            INCUMBENT_OPTIONS[solver](problem.n_x) if solver in INCUMBENT_OPTIONS else {})
        budget = None if time_limit is None else 0.2 * time_limit
        best = find_incumbent(problem, solver=solver, seed=seed, time_limit=budget,
                              options=opts)
    else:
        best = problem.check_assignment(incumbent)
    tree = _Tree(problem, best, time_limit, node_limit, bool(symmetry), start, kern)
    tree.give_up = None if give_up is None else float(give_up)
    if lazy:
        tree.kernel, tree.upgrade_at = NumpyKernel, AUTO_NUMBA_AFTER_S
    stats = {"bound": bound, "sweeps": 0, "bound_seconds": 0.0, "root_bound": None,
             "root_bound_gl": None, "label_symmetries": int(tree.label_auts.shape[0]),
             "point_symmetries": int(tree.point_auts.shape[0]),
             "null_points": int(tree.null.sum()), "integral": tree.integral}
    if bound == "hg":
        stats.update(pruned_inherited=0, pruned_swept=0, children=0, root_sweeps=0, fixed=0)
        open_bounds = _search_hg(tree, root_sweeps, node_sweeps, bool(fix), stats)
        stats["kernel"], stats["kernel_moved"] = tree.kernel.name, tree.moved
    else:
        open_bounds = _search_gl(tree, stats)
    elapsed = time.perf_counter() - start
    stats["nodes_per_s"] = tree.nodes / max(elapsed, 1e-9)
    if bound == "hg":
        stats["progress"], stats["gave_up"] = min(1.0, tree.done), tree.gave_up
    return SolverOutput(tree.best, tree.final_bound(open_bounds), tree.status, tree.nodes,
                        stats)
