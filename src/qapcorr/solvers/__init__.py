"""The solver registry and the one entry point :func:`solve`.

A solver is a function ``solve_NAME(problem, *, time_limit, seed, **options) -> SolverOutput``
plus a :class:`SolverInfo` saying what it can do. :func:`solve` looks the name up, checks the
capabilities, runs it, and builds the :class:`~qapcorr.core.result.Result` -- recomputing the
objective from the assignment and granting ``optimal`` only when the gap is closed
(:func:`finalize`; the machinery is in :mod:`qapcorr.solvers.base`).

Adding a solver: write ``solvers/NAME.py`` with the function, then one :func:`register` call
below. The conformance suite (``tests/solvers/test_conformance.py``) runs it unchanged.
"""

from ._warm import warm_up
from .base import (
    REGISTRY,
    SolverInfo,
    finalize,
    find_incumbent,
    get_solver,
    list_solvers,
    register,
    solve,
)

__all__ = ["SolverInfo", "register", "solve", "finalize", "list_solvers", "get_solver",
           "REGISTRY", "find_incumbent", "warm_up"]

# --------------------------------------------------------------------------- registry
register(SolverInfo(
    name="brute", target=".brute:solve_brute", exact=True, gives_bound=True,
    description="exhaustive enumeration (tiny instances; the test oracle)",
))
register(SolverInfo(
    name="scip", target=".scip:solve_scip", exact=True, gives_bound=True,
    requires=("pyscipopt",),
    description="nonconvex MIQP in SCIP via pyscipopt (the paper's approach)",
))
register(SolverInfo(
    name="cvxpy", target=".cvxpy:solve_cvxpy", exact=True, gives_bound=True,
    requires=("cvxpy",),
    description="convexified MIQP through cvxpy (MIQCR from the SDP dual by default), SCIP",
))
register(SolverInfo(
    name="milp", target=".milp:solve_milp", exact=True, gives_bound=True,
    requires=("highspy",),
    description="RLT-1 / Adams-Johnson linearisation as a MILP (HiGHS; SCIP optional)",
))
register(SolverInfo(
    name="spectral", target=".spectral:solve_spectral", exact=False, gives_bound=False,
    description="Leordeanu-Hebert spectral matching (leading eigenvector), rounded, local search",
))
register(SolverInfo(
    name="frank-wolfe", target=".frank_wolfe:solve_frank_wolfe", exact=False,
    gives_bound=False, randomized=True,
    description="Frank-Wolfe on the polytope relaxation (FAQ if bijective), rounded, local search",
))
register(SolverInfo(
    name="lp", target=".lp:solve_lp", exact=False, gives_bound=True,
    requires=("highspy",),
    description="RLT-1 LP relaxation (HiGHS): proven bound, rounded x, local search",
))
register(SolverInfo(
    name="sdp", target=".sdp:solve_sdp", exact=False, gives_bound=True,
    requires=("cvxpy",),
    description="Shor SDP relaxation with forced zeros (cvxpy; certified bound), rounded, local"
                " search",
))
register(SolverInfo(
    name="local-search", target=".local_search:solve_local_search", exact=False,
    gives_bound=False, randomized=True,
    description="best-improvement swaps/reassignments from a given or cheap start (+ restarts)",
))
register(SolverInfo(
    name="pruned-milp", target=".milp:solve_milp", exact=True, gives_bound=True,
    randomized=True, defaults={"prune": True}, requires=("highspy",),
    description="milp after proven label pruning (min-sum diffusion dual bound vs incumbent)",
))
register(SolverInfo(
    name="bnb", target=".bnb:solve_bnb", exact=True, gives_bound=True, randomized=True,
    constraints=frozenset({"bijective"}), forms=frozenset({"koopmans-beckmann"}),
    description="depth-first branch-and-bound, Hahn-Grant RLT-1 dual ascent (or GL) bounds",
))
register(SolverInfo(
    name="tabu", target=".tabu:solve_tabu", exact=False, gives_bound=False, randomized=True,
    description="Taillard's robust tabu search (swaps; reassignments when not bijective)",
))
register(SolverInfo(
    name="auto", target=".auto:solve_auto", exact=False, gives_bound=False, randomized=True,
    delegates=True,
    description="picks a solver from the form, constraint set and size (rules: solvers/auto.py);"
                " exact when its pick is",
))
