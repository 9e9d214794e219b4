"""``auto``: pick a registered solver from the problem's form, constraint set and size, run it.

The whole policy is the table :data:`RULES`: rules are tried in order, the first one that
applies *and* has a usable candidate wins, and within a rule the candidates are tried in order
(a candidate is usable when it is registered, its backend is installed and it declares the
problem's form and constraint set). A rule whose candidates are all unusable falls through to
the next rule, so a missing backend (highspy) or a solver not registered yet (``tabu``) still
gives an answer. The result says what ran: ``Result.solver`` is ``"auto->NAME"`` and
``Result.extra["auto"]`` holds the pick, the rule, its reason and the candidates passed over.

``auto`` is the default wherever a solver is not named: :func:`qapcorr.solve`, ``qapcorr solve``
and :class:`~qapcorr.correspondence.config.MatchConfig` (so :func:`qapcorr.match_shapes`, the
ablation's pipeline runs and the robustness study). Its first rule, ``shape``, takes the
metric-distortion problems the shape pipeline builds and runs ``pruned-milp`` on them, what the
pipeline ran by name before ``auto`` was its default.

The measurements behind each threshold are in ``docs/solvers.md`` (the rule table) and
``benchmarks/README.md`` (``exact.py``, ``qaplib.py``, ``relaxations.py``).

:attr:`SolverInfo.exact` of ``auto`` is False: on a large Koopmans--Beckmann problem it runs
a heuristic, which proves nothing however long it runs. What a given run proved is in its
result (``status``, ``bound``) and in ``extra["auto"]["exact"]`` (whether the pick is exact).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from ..core.problem import QAPProblem
from ..core.result import SolverOutput
from .base import REGISTRY, solve

__all__ = ["RULES", "Rule", "Pick", "Facts", "select_solver", "solve_auto", "BRUTE_MAX",
           "BNB_PROVES_N", "BNB_MAX_N", "PRUNED_MAX", "FW_BEST", "installed"]

#: Largest number of feasible assignments enumerated (9! = 362,880 fits): < 1 s here.
BRUTE_MAX = 400_000
#: Largest n for which ``bnb`` is the pick on bijective Koopmans--Beckmann problems with no
#: time limit (every shared n <= 15 proven within a minute; two n = 16 ones are not).
BNB_PROVES_N = 15
#: Largest n for which ``bnb`` is the pick when a time limit bounds its run.
BNB_MAX_N = 16
#: Largest ``n_x * n_y`` given to ``pruned-milp`` (50 x 100: proven in 22 s; the diffusion's
#: pair tensor takes n_x² n_y² / 2 floats, 100 MB there and 16x that at 100 x 200).
PRUNED_MAX = 5_000
#: The best frank-wolfe setting on QAPLIB (``benchmarks/relaxations.py``: FW×300+LS).
FW_BEST = {"restarts": 299, "maxiter": 10}
#: Frank-Wolfe on shape-like problems: 10 starts + local search.
FW_SHAPES = {"restarts": 9}


@dataclass(frozen=True)
class Facts:
    """What the rules look at."""

    form: str
    constraints: str
    n_x: int
    n_y: int
    count: int  # feasible assignments
    time_limit: float | None

    @classmethod
    def of(cls, problem: QAPProblem, time_limit: float | None = None) -> Facts:
        n_x, n_y = problem.shape
        return cls(problem.pairwise.form, problem.constraints.name, n_x, n_y,
                   int(problem.constraints.count(n_x, n_y)), time_limit)

    @property
    def qaplib_like(self) -> bool:
        return self.form == "koopmans-beckmann" and self.constraints == "bijective"


@dataclass(frozen=True)
class Rule:
    """One row of the policy: when it applies, what to run (first usable wins), and why."""

    name: str
    applies: Callable[[Facts], bool]
    candidates: tuple[tuple[str, dict], ...]
    reason: str


#: The policy, in order (see the module docstring for the measurements).
RULES: tuple[Rule, ...] = (
    Rule("shape", lambda f: f.form == "metric" and f.n_x * f.n_y <= PRUNED_MAX,
         (("pruned-milp", {}), ("milp", {}), ("scip", {})),
         f"metric distortion with n_x * n_y <= {PRUNED_MAX} (the shape pipeline's IQPs, at any "
         "constraint set): the RLT-1 MILP after proven label pruning proves the TOSCA shape "
         "problems up to 50 x 100; first, so that a small pair gets the same solver as a "
         "large one"),
    Rule("tiny", lambda f: f.count <= BRUTE_MAX, (("brute", {}),),
         f"at most {BRUTE_MAX:,} feasible assignments: enumeration proves the optimum in < 1 s, "
         "as fast as any exact solver at this size"),
    Rule("qaplib-exact", lambda f: f.qaplib_like and f.n_x <= BNB_PROVES_N, (("bnb", {}),),
         f"bijective Koopmans-Beckmann with n <= {BNB_PROVES_N}: branch-and-bound with "
         "Hahn-Grant dual-ascent bounds and a tabu incumbent proves every shared QAPLIB "
         "instance of this size within a minute, where the RLT-1 LP does not finish its root"),
    Rule("qaplib-bounded",
         lambda f: f.qaplib_like and f.n_x <= BNB_MAX_N and f.time_limit is not None,
         (("bnb", {}),),
         f"bijective Koopmans-Beckmann with n <= {BNB_MAX_N} and a time limit: branch-and-bound "
         "returns its (tabu) incumbent with a proven bound at the limit (at 60 s: 17 of the 19 "
         "shared n <= 16 instances proven, the optimum as incumbent on the other 2)"),
    Rule("qaplib-large", lambda f: f.qaplib_like,
         (("tabu", {}), ("frank-wolfe", FW_BEST)),
         f"bijective Koopmans-Beckmann beyond exact reach (n > {BNB_MAX_N}, or n > "
         f"{BNB_PROVES_N} with no time limit): robust tabu search, else Frank-Wolfe x 300 "
         "starts (10 iterations) + local search (median gap 0 % on QAPLIB)"),
    Rule("small", lambda f: f.n_x * f.n_y <= PRUNED_MAX,
         (("pruned-milp", {}), ("milp", {}), ("scip", {})),
         f"n_x * n_y <= {PRUNED_MAX} (any form and constraint set other than the above): the "
         "RLT-1 MILP after proven label pruning, the fastest exact solver at these sizes"),
    Rule("large", lambda f: True, (("frank-wolfe", FW_SHAPES), ("local-search", {})),
         f"n_x * n_y > {PRUNED_MAX}: no exact solver fits; Frank-Wolfe x 10 starts + local "
         "search (optimal on 6/6 shape-like instances, 200 x 400 in ~1 s)"),
)


@dataclass(frozen=True)
class Pick:
    """The selected solver, the options ``auto`` gives it, and why."""

    solver: str
    options: dict
    rule: str
    reason: str
    exact: bool
    passed_over: tuple[str, ...] = field(default=())

    def as_dict(self) -> dict:
        return {"picked": self.solver, "options": dict(self.options), "rule": self.rule,
                "reason": self.reason, "exact": self.exact,
                "passed_over": list(self.passed_over)}


def installed(name: str) -> bool:
    """The default availability test: registered, and its backend is installed."""
    return name in REGISTRY and REGISTRY.is_available(name)


def _unusable(name: str, facts: Facts, available: Callable[[str], bool]) -> str | None:
    """Why candidate ``name`` cannot run here, or None when it can."""
    if not available(name):
        if name not in REGISTRY:
            return f"{name} (not registered)"
        missing = ", ".join(REGISTRY[name].requires) or "backend"
        return f"{name} (not available: needs {missing})"
    info = REGISTRY[name]
    if facts.constraints not in info.constraints or facts.form not in info.forms:
        return f"{name} (does not take {facts.form}/{facts.constraints})"
    return None


def select_solver(problem: QAPProblem, *, time_limit: float | None = None,
                  available: Callable[[str], bool] | None = None,
                  rules: tuple[Rule, ...] = RULES) -> Pick:
    """The solver ``auto`` runs on ``problem`` (nothing is solved).

    Parameters
    ----------
    problem : QAPProblem
    time_limit : float, optional
        The run's limit: ``bnb`` on n = 15-16 is picked only with one.
    available : callable, optional
        ``available(name) -> bool``: whether a solver may be used (default: registered with its
        backend installed, :func:`installed`). A test passes its own to simulate a missing
        backend.
    rules : tuple of Rule
        The policy (default :data:`RULES`).

    Raises
    ------
    RuntimeError
        No rule has a usable candidate.
    """
    facts = Facts.of(problem, time_limit)
    test = installed if available is None else available
    passed: list[str] = []
    for rule in rules:
        if not rule.applies(facts):
            continue
        for name, options in rule.candidates:
            why_not = _unusable(name, facts, test)
            if why_not is not None:
                if why_not not in passed:  # a candidate of two rules is reported once
                    passed.append(why_not)
                continue
            reason = rule.reason
            if passed:
                reason += "; passed over: " + ", ".join(passed)
            return Pick(name, dict(options), rule.name, reason, bool(REGISTRY[name].exact),
                        tuple(passed))
    raise RuntimeError("auto: no usable solver for this problem (passed over: "
                       f"{', '.join(passed) or 'none'})")


def solve_auto(problem: QAPProblem, *, time_limit=None, seed=None,
               max_memory: float | None = None) -> SolverOutput:
    """Run the solver :func:`select_solver` picks, with the time limit and seed given.

    ``max_memory`` reaches the pick when it takes one. The output carries the pick's
    assignment, bound, status and nodes; ``extra`` is the pick's own plus ``extra["auto"]``
    (:meth:`Pick.as_dict`).
    """
    pick = select_solver(problem, time_limit=time_limit)
    r = solve(problem, pick.solver, time_limit=time_limit, seed=seed, max_memory=max_memory,
              **pick.options)
    extra = {**r.extra, "auto": pick.as_dict()}
    return SolverOutput(r.assignment, r.bound, r.status, r.nodes, extra, delegate=pick.solver)
