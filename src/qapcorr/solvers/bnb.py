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

import time

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..core.pairwise import KoopmansBeckmann
from ..core.problem import QAPProblem
from ..core.result import SolverOutput
from ..registry import modules_available
from ._bnb_parallel import descend_parallel
from ._bnb_tree import Tree, branch, descend, gl_matrix
from ._hg import NumpyKernel
from ._kernels import KERNELS, hg_kernel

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
#: ``kernel="auto"``: the search starts with the numpy kernel and, when numba is installed,
#: moves to the compiled one once the search below the root has run this many seconds (the
#: first progress is too coarse to project from) and its recent progress
#: projects at least ``_bnb_tree.AUTO_NUMBA_REST_S`` more (at the root, whose progress is unknown:
#: after twice this), so that a search shorter than loading numba and its cached kernels (about
#: 0.4 s of CPU) does not pay for it.
AUTO_NUMBA_AFTER_S = 0.3


def _search_hg(tree: Tree, root_sweeps: int, node_sweeps: int, fix: bool, stats: dict,
               workers: int) -> list[float]:
    """Depth-first search with Hahn--Grant bounds (with the tree's kernel: the numpy or the
    compiled moves; below the root in ``workers`` processes when more than 1); returns the
    open bounds at a stop."""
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
        stack: list = []
        tree.nodes = 1
        branch(tree, (root, e, e, free, free), stack, fix, stats, 1.0)
        if workers > 1:
            return descend_parallel(tree, stack, node_sweeps, fix, stats, workers)
        return descend(tree, stack, node_sweeps, fix, stats)
    finally:
        stats["search_seconds"] = time.perf_counter() - t1
        stats["search_cpu_seconds"] = time.process_time() - cpu


def _search_gl(tree: Tree, stats: dict) -> list[float]:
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
        const, M = gl_matrix(A, tree.B, tree.b, tree.lam, fixed_i, labels, free_i, free_j)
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


def _check_options(problem, bound, kernel, root_sweeps, node_sweeps, give_up, workers,
                   node_limit) -> int:
    """``ValueError`` for an option ``bnb`` cannot run with; the number of worker processes."""
    if not isinstance(problem.pairwise, KoopmansBeckmann):
        raise ValueError("bnb needs the Koopmans-Beckmann form (A, B)")
    if bound not in BOUNDS:
        raise ValueError(f"bnb bound must be one of {BOUNDS}, got {bound!r}")
    if kernel not in KERNELS:
        raise ValueError(f"bnb kernel must be one of {KERNELS}, got {kernel!r}")
    for name, v in (("root_sweeps", root_sweeps), ("node_sweeps", node_sweeps)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
    if give_up is not None and (isinstance(give_up, bool)
                                or not isinstance(give_up, int | float | np.number)
                                or not give_up >= 0):
        raise ValueError(f"give_up must be a number of seconds >= 0 or None, got {give_up!r}")
    if (isinstance(workers, bool) or not isinstance(workers, int | np.integer)
            or not (workers >= 1 or workers == -1)):
        raise ValueError(f"workers must be an integer >= 1 or -1 (one per core), got {workers!r}")
    if workers == -1:
        import joblib

        workers = joblib.cpu_count()
    if workers > 1:
        for name, v, why in (("bound", bound != "hg", "'hg'"),
                             ("node_limit", node_limit is not None, "None"),
                             ("give_up", give_up is not None, "None")):
            if v:
                raise ValueError(f"bnb with workers > 1 needs {name}={why}")
    return int(workers)


def solve_bnb(problem: QAPProblem, *, time_limit=None, seed=None, bound: str = "hg",
              incumbent=None, incumbent_solver: str | None = None,
              incumbent_options: dict | None = None, node_limit: int | None = None,
              root_sweeps: int = 300, node_sweeps: int = 8,
              symmetry: bool = True, fix: bool = True, kernel: str = "auto",
              give_up: float | None = None, workers: int = 1) -> SolverOutput:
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
        ``_bnb_tree.GIVE_UP_BUDGET``) by more than ``_bnb_tree.GIVE_UP_SLACK``; the status is then
        ``time_limit`` with the bound so far and ``extra["gave_up"]``. The progress is the
        share of the tree done, each child counting ``1/k`` of its parent (``k`` free points)
        and a pruned child done at once; ``extra["progress"]`` reports it.
    workers : int
        ``hg``: search the subtrees below the root in this many joblib processes (-1: one per
        core; see :mod:`._bnb_parallel`), each with the compiled kernel when numba is
        installed (``kernel="auto"``). The nodes are those of one process when the starting
        incumbent is optimal (the cut is then the same everywhere); a better incumbent found
        in one subtree reaches the subtrees started after it. Not with ``node_limit`` or
        ``give_up``. ``extra["workers"]`` says how many ran.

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
    workers = _check_options(problem, bound, kernel, root_sweeps, node_sweeps, give_up,
                             workers, node_limit)
    # kernel="auto" with numba installed starts in numpy (numba is imported when it pays),
    # except in worker processes: a search split over them is a long one
    lazy = bound == "hg" and kernel == "auto" and workers == 1 and modules_available(["numba"])
    kern = NumpyKernel if lazy or bound != "hg" else hg_kernel(kernel)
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
    tree = Tree(problem, best, time_limit, node_limit, bool(symmetry), start, kern)
    tree.give_up = None if give_up is None else float(give_up)
    if lazy:
        tree.kernel, tree.upgrade_at = NumpyKernel, AUTO_NUMBA_AFTER_S
    stats = {"bound": bound, "sweeps": 0, "bound_seconds": 0.0, "root_bound": None,
             "root_bound_gl": None, "label_symmetries": int(tree.label_auts.shape[0]),
             "point_symmetries": int(tree.point_auts.shape[0]),
             "null_points": int(tree.null.sum()), "integral": tree.integral}
    if bound == "hg":
        stats.update(pruned_inherited=0, pruned_swept=0, children=0, root_sweeps=0, fixed=0)
        open_bounds = _search_hg(tree, root_sweeps, node_sweeps, bool(fix), stats, workers)
        stats["workers"] = workers
        stats["kernel"], stats["kernel_moved"] = tree.kernel.name, tree.moved
    else:
        open_bounds = _search_gl(tree, stats)
    elapsed = time.perf_counter() - start
    stats["nodes_per_s"] = tree.nodes / max(elapsed, 1e-9)
    if bound == "hg":
        stats["progress"], stats["gave_up"] = min(1.0, tree.done), tree.gave_up
    return SolverOutput(tree.best, tree.final_bound(open_bounds), tree.status, tree.nodes,
                        stats)
