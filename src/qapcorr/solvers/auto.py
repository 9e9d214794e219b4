"""``auto``: pick a registered solver from the problem's form, constraint set and size, run it.

The whole policy is the table :data:`RULES`: rules are tried in order, the first one that
applies *and* has a usable candidate wins, and within a rule the candidates are tried in order
(a candidate is usable when it is registered, its backend is installed and it declares the
problem's form and constraint set). A rule whose candidates are all unusable falls through to
the next rule, so a missing backend (highspy) still gives an answer. The result says what ran:
``Result.solver`` is ``"auto->NAME"`` and ``Result.extra["auto"]`` holds the pick, the rule,
its reason and the candidates passed over.

A candidate may be a *portfolio*, two registered solvers run in turn (:data:`PORTFOLIOS`):
``tabu+bnb`` on bijective Koopmans--Beckmann problems (QAPLIB) runs robust tabu search for an
incumbent, then ``bnb`` from it on the time left; once ``bnb`` has searched a probe
(:data:`PROBE_SHARE` of the time left) it gives up as soon as its progress projects the proof
beyond the time left, and ``tabu`` gets the rest (from the incumbent), ``bnb``'s bound kept.
``extra["auto"]`` then also says which solver found the incumbent (``incumbent_by``), which
proved the bound (``bound_by``), the plan and each stage.

``auto`` is the default wherever a solver is not named: :func:`qapcorr.solve`, ``qapcorr solve``
and :class:`~qapcorr.correspondence.config.MatchConfig` (so :func:`qapcorr.match_shapes`, the
ablation's pipeline runs and the robustness study). Its first rule, ``shape``, takes the
metric-distortion problems the shape pipeline builds and runs ``pruned-milp`` on them, what the
pipeline ran by name before ``auto`` was its default.

The measurements behind each threshold are in ``docs/solvers.md`` (the rule table) and
``benchmarks/README.md`` (``exact.py``, ``qaplib.py``, ``relaxations.py``).

:attr:`SolverInfo.exact` of ``auto`` is False: on a large Koopmans--Beckmann problem it runs
a heuristic once the proof looks out of reach, which proves nothing however long it runs. What
a given run proved is in its result (``status``, ``bound``) and in ``extra["auto"]``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from ..core.problem import QAPProblem
from ..core.result import SolverOutput
from .base import REGISTRY, solve, time_left

__all__ = ["RULES", "Rule", "Pick", "Facts", "select_solver", "solve_auto", "BRUTE_MAX",
           "PRUNED_MAX", "FW_BEST", "PORTFOLIOS", "INCUMBENT_SHARE", "PROBE_SHARE",
           "PROBE_MAX_S", "installed"]

#: Largest number of feasible assignments enumerated (9! = 362,880 fits): < 1 s here.
BRUTE_MAX = 400_000
#: Largest ``n_x * n_y`` given to ``pruned-milp`` (50 x 100: proven in 22 s; the diffusion's
#: pair tensor takes n_x² n_y² / 2 floats, 100 MB there and 16x that at 100 x 200).
PRUNED_MAX = 5_000
#: The best frank-wolfe setting on QAPLIB (``benchmarks/relaxations.py``: FW×300+LS).
FW_BEST = {"restarts": 299, "maxiter": 10}
#: Frank-Wolfe on shape-like problems: 10 starts + local search.
FW_SHAPES = {"restarts": 9}
#: ``tabu+bnb``: the share of the time limit for the first tabu run (as ``bnb``'s own
#: incumbent), which also stops after ``bnb.INCUMBENT_TABU_ITERATIONS`` moves per point.
INCUMBENT_SHARE = 0.2
#: ``tabu+bnb``: ``bnb`` searches at least this share of the time left (at most
#: :data:`PROBE_MAX_S`) before its progress may make it give up (``bnb``'s ``give_up``).
PROBE_SHARE = 0.25
#: The longest probe, in seconds (with no time limit: the probe).
PROBE_MAX_S = 60.0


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
    Rule("qaplib", lambda f: f.qaplib_like,
         (("tabu+bnb", {}), ("bnb", {}), ("tabu", {}), ("frank-wolfe", FW_BEST)),
         "bijective Koopmans-Beckmann: robust tabu search for an incumbent, then branch-and-"
         "bound with Hahn-Grant bounds on the time left, handing the rest back to tabu (its "
         "bound kept) once its progress projects the proof beyond the limit; without tabu, "
         "bnb alone, else Frank-Wolfe x 300 starts (10 iterations) + local search"),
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
    """Why candidate ``name`` (a solver, or a portfolio ``A+B``) cannot run here, or None."""
    if name in PORTFOLIOS:
        parts = [why for part in name.split("+") if (why := _unusable(part, facts, available))]
        return f"{name} ({'; '.join(parts)})" if parts else None
    if not available(name):
        if name not in REGISTRY:
            return f"{name} (not registered)"
        missing = ", ".join(REGISTRY[name].requires) or "backend"
        return f"{name} (not available: needs {missing})"
    info = REGISTRY[name]
    if facts.constraints not in info.constraints or facts.form not in info.forms:
        return f"{name} (does not take {facts.form}/{facts.constraints})"
    return None


def _exact(name: str) -> bool:
    """Whether a candidate proves optimality given time (a portfolio: when one part does)."""
    return any(bool(REGISTRY[part].exact) for part in name.split("+"))


def select_solver(problem: QAPProblem, *, time_limit: float | None = None,
                  available: Callable[[str], bool] | None = None,
                  rules: tuple[Rule, ...] = RULES) -> Pick:
    """The solver ``auto`` runs on ``problem`` (nothing is solved).

    Parameters
    ----------
    problem : QAPProblem
    time_limit : float, optional
        The run's limit (the rules may look at it; the ``tabu+bnb`` portfolio plans with it).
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
            return Pick(name, dict(options), rule.name, reason, _exact(name), tuple(passed))
    raise RuntimeError("auto: no usable solver for this problem (passed over: "
                       f"{', '.join(passed) or 'none'})")


def _stage(r, role: str) -> dict:
    """One stage of a portfolio, as recorded in ``extra["auto"]["stages"]``."""
    return {"solver": r.solver, "role": role, "status": r.status, "objective": r.objective,
            "bound": r.bound, "time_s": r.time_s, "nodes": r.nodes}


def _tabu_then_bnb(problem: QAPProblem, time_limit: float | None, seed: int | None
                   ) -> tuple[SolverOutput, dict]:
    """The ``tabu+bnb`` portfolio (module docstring): the output and what ``extra["auto"]``
    adds (``stages``, ``plan``, ``root_bound``, ``progress``, ``incumbent_by``,
    ``bound_by``)."""
    from .bnb import INCUMBENT_TABU_ITERATIONS

    start = time.perf_counter()
    n = problem.n_x
    first = solve(problem, "tabu", seed=seed, iterations=INCUMBENT_TABU_ITERATIONS * n,
                  time_limit=None if time_limit is None else INCUMBENT_SHARE * time_limit)
    stages, best, by = [_stage(first, "incumbent")], first, "tabu"
    info: dict = {"stages": stages, "plan": "stopped", "root_bound": None, "progress": None}
    if first.status == "interrupted":
        return _portfolio_output(best, by, None, info, "interrupted")
    left = time_left(time_limit, start)
    probe = min(PROBE_MAX_S, PROBE_SHARE * left) if left is not None else PROBE_MAX_S
    proof = solve(problem, "bnb", incumbent=first.assignment, time_limit=left, give_up=probe)
    stages.append(_stage(proof, "proof"))
    info.update(root_bound=proof.extra.get("root_bound"), progress=proof.extra.get("progress"),
                plan="prove")
    if proof.objective < best.objective:
        best, by = proof, "bnb"
    if not proof.extra.get("gave_up"):
        return _portfolio_output(best, by, proof, info, proof.status)
    # The search's progress projects the proof well beyond the time left: the rest of it
    # goes to the incumbent (tabu from the best so far, stopping if it meets the bound).
    info["plan"] = "bound"
    again = solve(problem, "tabu", seed=seed, assignment=best.assignment,
                  time_limit=time_left(time_limit, start), target=proof.bound)
    stages.append(_stage(again, "incumbent"))
    if again.objective < best.objective:
        best, by = again, "tabu"
    return _portfolio_output(best, by, proof, info, again.status)


def _portfolio_output(best, incumbent_by: str, bounded, info: dict,
                      status: str) -> tuple[SolverOutput, dict]:
    """The portfolio's answer: ``best``'s assignment, ``bounded``'s bound (from ``bnb``),
    who did what."""
    bound = None if bounded is None else bounded.bound
    info.update(incumbent_by=incumbent_by, bound_by="bnb" if bound is not None else None)
    nodes = sum(st["nodes"] or 0 for st in info["stages"] if st["solver"] == "bnb") or None
    return SolverOutput(best.assignment, bound, status, nodes), info


#: The portfolios a rule may name (``"A+B"``, each part a registered solver).
PORTFOLIOS: dict[str, Callable[..., tuple[SolverOutput, dict]]] = {"tabu+bnb": _tabu_then_bnb}


def solve_auto(problem: QAPProblem, *, time_limit=None, seed=None,
               max_memory: float | None = None) -> SolverOutput:
    """Run the solver :func:`select_solver` picks, with the time limit and seed given.

    ``max_memory`` reaches the pick when it takes one. The output carries the pick's
    assignment, bound, status and nodes; ``extra`` is the pick's own plus ``extra["auto"]``
    (:meth:`Pick.as_dict`, and for a portfolio what each stage did).
    """
    pick = select_solver(problem, time_limit=time_limit)
    if pick.solver in PORTFOLIOS:
        out, info = PORTFOLIOS[pick.solver](problem, time_limit, seed)
        extra = {"auto": {**pick.as_dict(), **info}}
        return SolverOutput(out.assignment, out.bound, out.status, out.nodes, extra,
                            delegate=pick.solver)
    r = solve(problem, pick.solver, time_limit=time_limit, seed=seed, max_memory=max_memory,
              **pick.options)
    extra = {**r.extra, "auto": pick.as_dict()}
    return SolverOutput(r.assignment, r.bound, r.status, r.nodes, extra, delegate=pick.solver)
