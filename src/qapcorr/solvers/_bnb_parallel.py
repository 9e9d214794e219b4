"""``bnb(workers=n)``: the depth-first search below the root in ``n`` joblib processes.

The root's children are split, here, into a frontier of at least
:data:`TASKS_PER_WORKER` ``* n`` subtrees (always the open child with the largest share of
the tree, so the frontier stays even), and each subtree is searched depth-first by
:func:`._bnb_tree.descend` in a worker process, in the order the serial search would take them
(best child first), ``n`` at a time, the next one as soon as a worker is free. Each subtree
starts from the best incumbent known when it is sent; a worker's better incumbent lowers the
cut of the subtrees sent after it. With an optimal incumbent from the start the cut never
changes, so the nodes are those of the serial search, whatever the order.

Why processes and whole subtrees, not shared nodes: a node's reformulation is the large part of
its state (``k² (k-1)²`` couplings), while a subtree's search needs nothing from the others but
the incumbent, so a worker sends back a few numbers per subtree. Why joblib: it is the
package's process pool elsewhere (loky workers that are reused, nested calls kept serial).
"""

from __future__ import annotations

import copy
import time

import numpy as np

from ._bnb_tree import Tree, descend, visit

__all__ = ["descend_parallel", "TASKS_PER_WORKER"]

#: Subtrees per worker process in the frontier: enough that the largest subtree (whose size no
#: bound predicts) is a small part of a worker's share.
TASKS_PER_WORKER = 64
#: The counters a worker's search adds to the run's ``extra``.
_COUNTERS = ("sweeps", "bound_seconds", "fixed", "pruned_inherited", "pruned_swept",
             "children")


def _split(tree: Tree, stack: list, node_sweeps: int, fix: bool, stats: dict,
           want: int) -> None:
    """Expand the open child with the largest share until ``stack`` holds ``want`` (or none is
    left, or the time is up)."""
    cpu_start = time.process_time()
    while 0 < len(stack) < want and not tree.stop():
        top = max(range(len(stack)), key=lambda t: (stack[t][4], t))
        visit(tree, stack.pop(top), stack, node_sweeps, fix, stats, cpu_start)


def _subtree(tree: Tree, entry: tuple, incumbent: tuple, node_sweeps: int, fix: bool,
             deadline: float | None) -> dict:
    """One subtree's depth-first search (in a worker): its counters, best and open bounds."""
    tree.best, tree.upper = incumbent
    tree._set_cut()
    tree.nodes, tree.done, tree.status = 0, 0.0, "optimal"
    tree.start = time.perf_counter()
    tree.time_limit = None if deadline is None else deadline - time.time()
    stats = dict.fromkeys(_COUNTERS, 0)
    stats["bound_seconds"] = 0.0
    open_bounds = descend(tree, [entry], node_sweeps, fix, stats)
    return {"open": open_bounds, "best": tree.best, "upper": tree.upper, "nodes": tree.nodes,
            "done": tree.done, "status": tree.status, "stats": stats}


def descend_parallel(tree: Tree, stack: list, node_sweeps: int, fix: bool, stats: dict,
                     workers: int) -> list[float]:
    """:func:`._bnb_tree.descend` of the children on ``stack`` over ``workers`` processes;
    the tree's counters, incumbent and status gather theirs. Returns the open bounds."""
    from joblib import Parallel, delayed

    _split(tree, stack, node_sweeps, fix, stats, TASKS_PER_WORKER * workers)
    left = None if tree.time_limit is None else tree.time_limit - (time.perf_counter()
                                                                    - tree.start)
    deadline = None if left is None else time.time() + left
    tasks = stack[::-1]  # the serial search's order: the best child first
    stack.clear()
    # what a worker needs of the tree, without the frontier's states; the incumbent is read
    # when each subtree is sent (one tuple, so a half-updated pair is never sent)
    base = copy.copy(tree)
    base.marks, base.moved = [(0.0, 0.0)], None
    current = [(tree.best, tree.upper)]
    calls = (delayed(_subtree)(base, entry, current[0], node_sweeps, fix, deadline)
             for entry in tasks)
    open_bounds: list[float] = []
    for out in Parallel(n_jobs=workers, return_as="generator_unordered")(calls):
        tree.nodes += out["nodes"]
        tree.done += out["done"]
        open_bounds += out["open"]
        for key in _COUNTERS:
            stats[key] += out["stats"][key]
        if out["upper"] < tree.upper:
            tree.best, tree.upper = np.asarray(out["best"]), out["upper"]
            tree._set_cut()
            current[0] = (tree.best, tree.upper)
        if out["status"] != "optimal":
            tree.status = out["status"]
    return open_bounds
