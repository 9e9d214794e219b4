"""The solver registry's machinery and the one entry point :func:`solve`.

A solver is a function ``solve_NAME(problem, *, time_limit, seed, **options) -> SolverOutput``
plus a :class:`SolverInfo` saying what it can do. :func:`solve` looks the name up, checks the
capabilities, runs it, and builds the :class:`~qapcorr.core.result.Result` -- recomputing the
objective from the assignment and granting ``optimal`` only when the gap is closed.

The entries are registered in :mod:`qapcorr.solvers` (the package's ``__init__``); solver
modules that need another solver's help (an incumbent for a warm start) ask this module
(:func:`find_incumbent`), never the package, so the imports flow one way.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..core.checks import check_time_limit
from ..core.problem import QAPProblem
from ..core.result import GAP_TOL, STATUSES, Result, SolverOutput, relative_gap
from ..registry import Registry, did_you_mean, modules_available

__all__ = ["SolverInfo", "register", "solve", "finalize", "list_solvers", "get_solver", "REGISTRY",
           "find_incumbent"]

ALL_CONSTRAINTS = frozenset({"bijective", "many-to-one", "injective"})
ALL_FORMS = frozenset({"lawler", "koopmans-beckmann", "metric"})


@dataclass(frozen=True)
class SolverInfo:
    """What a registered solver can do.

    Attributes
    ----------
    name : str
        Registry name (``qapcorr.solve(problem, solver=name)``).
    target : str
        ``"module:function"``, imported on first use (so a missing optional backend only
        matters when that solver is asked for).
    exact : bool
        True when, given time, it proves optimality.
    gives_bound : bool
        True when it reports a proven lower bound.
    constraints, forms : frozenset of str
        The constraint sets and pairwise forms it accepts.
    randomized : bool
        True when ``seed`` changes what it does.
    description : str
        One line for ``qapcorr solvers``.
    defaults : dict
        Options the registry passes unless the caller overrides them.
    requires : tuple of str
        Modules the backend imports (optional dependencies): :meth:`is_available` checks them.
    delegates : bool
        True when it only chooses another registered solver per problem and runs it
        (``auto``): ``exact`` and ``gives_bound`` then state what it guarantees on *every*
        problem, and each result says what its pick proved.
    """

    name: str
    target: str
    exact: bool
    gives_bound: bool
    description: str
    constraints: frozenset[str] = ALL_CONSTRAINTS
    forms: frozenset[str] = ALL_FORMS
    randomized: bool = False
    defaults: dict = field(default_factory=dict)
    requires: tuple[str, ...] = ()
    delegates: bool = False

    def is_available(self) -> bool:
        """True when the backend's modules are installed (found, not imported)."""
        return modules_available(self.requires)

    def load(self) -> Callable[..., SolverOutput]:
        module, func = self.target.split(":")
        return getattr(importlib.import_module(module, __package__), func)


REGISTRY: Registry[SolverInfo] = Registry("solver")


def register(info: SolverInfo) -> SolverInfo:
    """Add a solver to the registry (a later entry with the same name replaces it)."""
    return REGISTRY.register(info.name, info)


def list_solvers() -> list[SolverInfo]:
    """The registered solvers, exact ones first."""
    return sorted(REGISTRY.values(), key=lambda s: (not s.exact, s.name))


def get_solver(name: str) -> SolverInfo:
    """The registry entry for ``name``; ``ValueError`` naming the closest entry otherwise."""
    return REGISTRY.get(name)


def solve(problem: QAPProblem, solver: str = "auto", *, time_limit: float | None = None,
          seed: int | None = None, preset: str | None = None, max_memory: float | None = None,
          **options) -> Result:
    """Solve ``problem`` with the registered ``solver``.

    Parameters
    ----------
    problem : QAPProblem
        The problem.
    solver : str
        A registry name (see :func:`list_solvers`); ignored when ``preset`` names one. The
        default, ``auto``, picks one from the problem's form, constraint set, size and time
        limit (:mod:`qapcorr.solvers.auto`); ``Result.solver`` is then ``"auto->NAME"`` and
        ``Result.extra["auto"]`` says why.
    time_limit : float, optional
        Seconds (> 0). A hit limit is a status (``time_limit``) with the incumbent and the bound
        found so far (either may be None when the limit came first). ``inf`` (or anything from
        ``1e20`` s up) means no limit. The limit is the backend's clock: model building
        comes on top of it (and is counted in ``Result.time_s``).
    seed : int, optional
        Seed for randomised solvers and for the solvers' own randomisation.
    preset : str, optional
        Name or path of a TOML preset in ``solvers/``; its options are defaults that explicit
        keyword arguments override.
    max_memory : float, optional
        Memory budget in bytes for the solvers that build the dense Q (those with a
        ``max_memory`` option, e.g. ``cvxpy``): they refuse, with ``ValueError``, before
        allocating it. Ignored by solvers that never build it; None keeps each solver's default.
    **options
        Solver-specific options (see each solver's docstring); an unknown name is a
        ``ValueError`` that lists the valid ones.

    Returns
    -------
    Result
        ``objective``, ``dis_l`` and ``dis_q`` are recomputed from the assignment by the
        problem; ``status == "optimal"`` only when the bound closes the gap.

    Raises
    ------
    TypeError
        ``problem`` is not a QAPProblem, or ``time_limit``, ``seed`` or ``max_memory`` is not
        a number.
    ValueError
        Unknown solver, preset or option; a time limit or memory budget <= 0 or NaN; a
        constraint set or pairwise form the solver does not support; a problem too large for
        the solver (e.g. a dense Q above ``max_memory``).
    """
    if not isinstance(problem, QAPProblem):
        raise TypeError(f"problem must be a QAPProblem, got {type(problem).__name__}")
    if preset is not None:
        from ..io.presets import load_preset

        p = load_preset(preset)
        solver = p.solver
        time_limit = p.time_limit if time_limit is None else time_limit
        options = {**p.options, **options}
    info = get_solver(solver)
    time_limit = check_time_limit(time_limit)
    if time_limit is not None and time_limit >= 1e20:
        time_limit = None  # no limit (SCIP refuses limits above 1e20 s)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)):
        raise TypeError(f"seed must be an integer, got {seed!r}")
    if max_memory is not None:
        if isinstance(max_memory, bool) or not isinstance(max_memory, int | float | np.number):
            raise TypeError(f"max_memory must be a number of bytes, got {max_memory!r}")
        if not max_memory > 0:
            raise ValueError(f"max_memory must be > 0 bytes, got {max_memory!r}")
    cons, form = problem.constraints.name, problem.pairwise.form
    if cons not in info.constraints:
        raise ValueError(
            f"solver {info.name!r} does not support {cons} constraints "
            f"(it supports: {', '.join(sorted(info.constraints))})"
        )
    if form not in info.forms:
        raise ValueError(
            f"solver {info.name!r} does not support the {form} pairwise form "
            f"(it supports: {', '.join(sorted(info.forms))})"
        )
    import inspect

    func = info.load()
    # Check the options against the solver function's signature, so that a typo is a precise
    # ValueError rather than a TypeError from inside the call.
    params = list(inspect.signature(func).parameters.values())
    takes_any = any(q.kind is inspect.Parameter.VAR_KEYWORD for q in params)
    reserved = ("problem", "time_limit", "seed", "preset", "solver")
    valid = [q.name for q in params[1:]
             if q.kind in (inspect.Parameter.KEYWORD_ONLY,
                           inspect.Parameter.POSITIONAL_OR_KEYWORD)
             and q.name not in reserved]
    clash = sorted(set(options) & set(reserved))
    if clash:
        raise ValueError(
            f"{', '.join(map(repr, clash))} cannot be a solver option: give it to solve() "
            "itself (in a preset: at the top level, not under [options])"
        )
    opts = {**info.defaults, **options}
    if max_memory is not None and (takes_any or "max_memory" in valid):
        opts["max_memory"] = max_memory
    unknown = [] if takes_any else [k for k in opts if k not in valid]
    if unknown:
        raise ValueError(
            f"solver {info.name!r} has no option {unknown[0]!r}"
            f"{did_you_mean(unknown[0], valid)} (valid options: "
            f"{', '.join(valid) or 'none'})"
        )
    start = time.perf_counter()
    out = func(problem, time_limit=time_limit, seed=seed, **opts)
    elapsed = time.perf_counter() - start
    name = info.name if out.delegate is None else f"{info.name}->{out.delegate}"
    return finalize(problem, out, name, elapsed,
                    {**opts, "time_limit": time_limit, "seed": seed})


def finalize(problem: QAPProblem, out: SolverOutput, solver: str, time_s: float,
             options: dict) -> Result:
    """Turn a :class:`SolverOutput` into a checked :class:`Result`.

    The objective is recomputed from the assignment, the bound is clipped to it when it exceeds
    it by no more than round-off, and ``optimal`` is kept only when the gap is closed.
    """
    if out.status not in STATUSES:
        raise RuntimeError(f"solver {solver!r} returned an unknown status {out.status!r}")
    status, bound, extra = out.status, out.bound, dict(out.extra)
    if out.assignment is None:
        dl = dq = obj = None
        a = None
        if status == "optimal":
            status = "infeasible"
    else:
        a = problem.check_assignment(np.asarray(out.assignment).round().astype(np.int64))
        dl, dq, obj = problem.evaluate(a)
    if bound is not None and obj is not None:
        if not np.isfinite(bound):
            bound = None
        elif bound > obj:
            slack = bound - obj
            if slack > 1e-6 * max(1.0, abs(obj)):
                # A bound above a feasible value is a solver or model error: never hide it.
                raise RuntimeError(
                    f"solver {solver!r} reported bound {bound} above objective {obj}"
                )
            bound = obj  # round-off of the solver's tolerances
    gap = relative_gap(obj, bound)
    # The absolute tolerance follows the problem's scale: an optimum of 0 proven with a bound
    # of -2e-9 (solver round-off) is closed, whatever the units of b and C.
    scale = max(1.0, abs(obj) if obj is not None else 0.0,
                float(np.abs(problem.b).max(initial=0.0)) * problem.n_x
                + problem.lam * problem.pairwise.max_abs() * problem.n_x**2)
    closed = gap is not None and (gap <= GAP_TOL or obj - bound <= 1e-9 * scale)
    if status == "optimal" and not closed:
        extra["claimed_optimal"] = True
        status = "feasible"
    elif closed and status in ("feasible", "time_limit", "node_limit", "interrupted"):
        status = "optimal"
    return Result(
        assignment=a, objective=obj, dis_l=dl, dis_q=dq, bound=bound, gap=gap,
        status=status, time_s=time_s, nodes=out.nodes, solver=solver,
        options={k: v for k, v in options.items() if _plain(v)}, extra=extra,
        n_x=problem.n_x, n_y=problem.n_y,
    )


def _plain(v) -> bool:
    return v is None or isinstance(v, str | int | float | bool | list | tuple | dict)


def time_left(time_limit: float | None, start: float) -> float | None:
    """Seconds left of ``time_limit`` counted from ``start`` (``perf_counter``), at least
    0.01 so that a backend given it still stops at once; None for no limit."""
    if time_limit is None:
        return None
    return max(0.01, time_limit - (time.perf_counter() - start))


def find_incumbent(problem: QAPProblem, *, solver: str = "frank-wolfe", seed=None,
                   time_limit: float | None = None, options: dict | None = None) -> np.ndarray:
    """A good feasible assignment from a registered heuristic (for pruning and warm starts)."""
    if solver not in REGISTRY:
        raise ValueError(f"incumbent solver {solver!r} is not registered")
    r = solve(problem, solver, seed=seed, time_limit=time_limit, **(options or {}))
    if r.assignment is None:
        raise RuntimeError(f"incumbent solver {solver!r} found no feasible assignment")
    return r.assignment
