"""Thin helpers around the two MIP backends, HiGHS (highspy) and SCIP (pyscipopt).

Both ``milp`` and ``lp`` (and any later solver) hand an :class:`~._rlt.RLTModel` to one of
these, and read back status, incumbent, bound and node count the same way.
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass

import numpy as np

from ._rlt import RLTModel


@contextlib.contextmanager
def _silence_stdout_fd():
    """Silence C-level writes to fd 1 (HiGHS prints its banner there when constructed)."""
    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # pytest capture, notebooks
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def new_highs(verbose: bool = False):
    """A ``highspy.Highs`` instance that prints nothing unless ``verbose``."""
    import highspy

    with _silence_stdout_fd():
        h = highspy.Highs()
    h.setOptionValue("output_flag", bool(verbose))
    return h


#: Seconds HiGHS gets to stop after Ctrl-C before its last reported incumbent is used instead.
INTERRUPT_GRACE = 2.0


@dataclass
class HighsRun:
    """How a HiGHS solve ended, and what its callbacks reported while it ran.

    Attributes
    ----------
    finished : bool
        False when HiGHS had not stopped ``INTERRUPT_GRACE`` seconds after Ctrl-C (it checks
        for interrupts between LP solves, and one LP can take minutes); it then finishes its
        current LP in the background, sees the interrupt and stops, and the fields below are
        all that is known. Do not touch the ``Highs`` object while it is still running.
    interrupted : bool
        True when Ctrl-C was pressed during the solve.
    timed_out : bool
        True when the wall-clock watchdog of :func:`run_interruptible` cancelled the solve.
    solution : ndarray or None
        The last improving MIP solution (all columns), from ``cbMipImprovingSolution``.
    objective, bound : float or None
        Its objective value and the last MIP dual bound reported.
    nodes : int or None
        The last node count reported.
    """

    finished: bool = True
    interrupted: bool = False
    timed_out: bool = False
    solution: np.ndarray | None = None
    objective: float | None = None
    bound: float | None = None
    nodes: int | None = None


#: Seconds (plus 10 %) a HiGHS solve may run past its ``time_limit`` before the watchdog of
#: :func:`run_interruptible` cancels it. HiGHS checks its own limit only at some points of a
#: solve (it has been seen to take 400 s against 120 s on a multi-million-column RLT model);
#: the cancel is a user interrupt, which its MIP callbacks check more often.
WATCHDOG_SLACK = 2.0


def run_interruptible(h, grace: float | None = None,
                      wall_limit: float | None = None) -> HighsRun:
    """Run a ``highspy.Highs`` solve so that Ctrl-C stops it with its incumbent.

    ``Highs.run`` is one long C++ call: Python would only see a SIGINT after it returns.
    The solve runs instead in a worker thread (``run`` releases the GIL) with highspy's
    user-interrupt callbacks on, while this thread waits on an event; a ``KeyboardInterrupt``
    here asks HiGHS to stop, and its model status becomes ``kInterrupt`` (mapped to
    ``"interrupted"``) with the best solution and bound so far. HiGHS only looks at the
    request between LP solves; if it has not stopped within ``grace`` seconds, the result is
    the last incumbent and bound its callbacks reported (see :class:`HighsRun`).

    ``wall_limit`` (seconds) is a watchdog for HiGHS's own ``time_limit``: past it the solve is
    cancelled the same way and ``timed_out`` is set, and the wait goes on until HiGHS stops
    (no grace: an abandoned solve would keep a core busy while the caller goes on).

    The wait is on a :class:`threading.Event`, not ``Thread.join``: in Python 3.11 a
    ``join`` interrupted by Ctrl-C marks a still-running thread as finished.
    """
    import threading

    import highspy

    grace = INTERRUPT_GRACE if grace is None else grace
    run = HighsRun()

    def on_progress(e):
        d = e.data_out
        run.bound, run.nodes = float(d.mip_dual_bound), int(d.mip_node_count)

    def on_incumbent(e):
        d = e.data_out
        run.solution = np.array(d.mip_solution, dtype=float)
        run.objective = float(d.objective_function_value)
        run.bound, run.nodes = float(d.mip_dual_bound), int(d.mip_node_count)

    h.HandleUserInterrupt = True
    h.cbMipInterrupt += on_progress
    h.cbMipImprovingSolution += on_incumbent
    done = threading.Event()
    failure: list[BaseException] = []

    def work():  # keeps ``h`` alive for as long as the solve runs
        try:
            h.run()
            # As highspy's own threaded solve does: HiGHS's scheduler is per thread, and this
            # worker thread ends here (the static method of the public class).
            highspy.Highs.resetThreadScheduler(False)
        except BaseException as exc:  # pragma: no cover - re-raised in the caller
            failure.append(exc)
        finally:
            done.set()

    worker = threading.Thread(target=work, name="qapcorr-highs-solve", daemon=True)
    worker.start()
    deadline = None
    watchdog = None if wall_limit is None else _now() + float(wall_limit)
    while not done.is_set():
        try:
            done.wait(0.1)
        except KeyboardInterrupt:
            h.cancelSolve()
            run.interrupted = True
            deadline = deadline or _now() + grace
        if watchdog is not None and not run.timed_out and _now() > watchdog \
                and not done.is_set():
            # Unlike Ctrl-C, the caller goes on working: wait for HiGHS to see the cancel
            # rather than leave a solve burning a core in the background.
            h.cancelSolve()
            run.timed_out = True
        if deadline is not None and _now() > deadline and not done.is_set():
            run.finished = False
            return run
    worker.join()
    if failure:
        raise failure[0]
    return run


def _now() -> float:
    import time

    return time.monotonic()


@dataclass
class MIPOutcome:
    """What a backend run gives: solution vector, status, bound, nodes, objective."""

    z: np.ndarray | None
    status: str
    bound: float | None
    nodes: int | None
    objective: float | None
    raw_status: str


def run_highs(model: RLTModel, *, integral: bool, time_limit: float | None, gap: float,
              seed: int | None, verbose: bool = False, threads: int | None = None,
              options: dict | None = None, start: np.ndarray | None = None) -> MIPOutcome:
    """Solve the model with HiGHS (as a MILP when ``integral``, else as an LP).

    ``start`` is a feasible column vector handed to HiGHS as the first incumbent.
    """
    import highspy

    h = new_highs(verbose)
    lp = highspy.HighsLp()
    lp.num_col_ = model.num_col
    lp.num_row_ = model.num_row
    lp.col_cost_ = model.c
    lp.col_lower_ = np.zeros(model.num_col)
    lp.col_upper_ = model.col_upper
    inf = highspy.kHighsInf
    lp.row_lower_ = np.where(np.isfinite(model.row_lower), model.row_lower, -inf)
    lp.row_upper_ = np.where(np.isfinite(model.row_upper), model.row_upper, inf)
    A = model.A
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.num_col_ = model.num_col
    lp.a_matrix_.num_row_ = model.num_row
    lp.a_matrix_.start_ = A.indptr.astype(np.int32)
    lp.a_matrix_.index_ = A.indices.astype(np.int32)
    lp.a_matrix_.value_ = A.data
    if integral:
        kinds = [highspy.HighsVarType.kInteger] * model.n_assign
        kinds += [highspy.HighsVarType.kContinuous] * (model.num_col - model.n_assign)
        lp.integrality_ = kinds
    h.passModel(lp)
    if time_limit is not None:
        h.setOptionValue("time_limit", float(time_limit))
    h.setOptionValue("mip_rel_gap", float(gap))
    h.setOptionValue("mip_abs_gap", 1e-9)
    if seed is not None:
        h.setOptionValue("random_seed", int(seed) % 2**31)
    if threads is not None:
        h.setOptionValue("threads", int(threads))
    for k, v in (options or {}).items():
        if h.setOptionValue(k, v) != highspy.HighsStatus.kOk:
            raise ValueError(f"HiGHS rejects the option {k}={v!r}")
    if start is not None and integral:
        sol = highspy.HighsSolution()
        sol.col_value = np.asarray(start, dtype=float)
        sol.value_valid = True
        h.setSolution(sol)
    wall = None if time_limit is None else 1.1 * float(time_limit) + WATCHDOG_SLACK
    run = run_interruptible(h, wall_limit=wall)
    if not run.finished:
        # Still inside one LP solve after Ctrl-C: report what the callbacks saw. The solve
        # goes on in its daemon thread until HiGHS next checks for interrupts.
        has = run.solution is not None
        bound = run.bound if run.bound is not None and np.isfinite(run.bound) else None
        return MIPOutcome(run.solution, "interrupted", bound if integral else None, run.nodes,
                          run.objective if has else None,
                          "Interrupted by user (HiGHS still finishing an LP solve)")
    ms = h.getModelStatus()
    raw = h.modelStatusToString(ms)
    info = h.getInfo()
    S = highspy.HighsModelStatus
    has_sol = info.primal_solution_status == 2  # kSolutionStatusFeasible
    z = np.asarray(h.getSolution().col_value) if has_sol else None
    if integral:
        bound = float(info.mip_dual_bound)
        nodes = int(info.mip_node_count)
    else:
        bound = float(info.objective_function_value) if ms == S.kOptimal else None
        nodes = None
    if ms == S.kOptimal:
        status = "optimal"
    elif ms == S.kTimeLimit:
        status = "time_limit"
    elif ms in (S.kSolutionLimit, S.kIterationLimit):
        status = "node_limit"
    elif ms == S.kInfeasible:
        status, z = "infeasible", None
    elif ms == S.kInterrupt:
        status = "time_limit" if run.timed_out and not run.interrupted else "interrupted"
    else:
        status = "feasible"
    if bound is not None and not np.isfinite(bound):
        bound = None
    obj = float(info.objective_function_value) if z is not None else None
    return MIPOutcome(z, status, bound, nodes, obj, raw)


SCIP_STATUS = {
    "optimal": "optimal",
    "timelimit": "time_limit",
    "nodelimit": "node_limit",
    "totalnodelimit": "node_limit",
    "stallnodelimit": "node_limit",
    "gaplimit": "feasible",
    "sollimit": "feasible",
    "bestsollimit": "feasible",
    "infeasible": "infeasible",
    "userinterrupt": "interrupted",
}


def scip_params(model, *, time_limit: float | None, gap: float, seed: int | None,
                verbose: bool, options: dict | None = None) -> None:
    """Common SCIP settings: limits, gap, seed, output."""
    model.hideOutput(not verbose)
    if time_limit is not None:
        model.setParam("limits/time", float(time_limit))
    model.setParam("limits/gap", float(gap))
    if seed is not None:
        model.setParam("randomization/randomseedshift", int(seed) % 2**31)
    for k, v in (options or {}).items():
        try:
            model.setParam(k, v)
        except (KeyError, LookupError):
            raise ValueError(f"unknown SCIP parameter {k!r}") from None


def scip_outcome(model, variables) -> MIPOutcome:
    """Read status, incumbent values of ``variables``, dual bound and nodes from a SCIP model."""
    raw = model.getStatus()
    status = SCIP_STATUS.get(raw, "feasible")
    z = None
    if model.getNSols() > 0 and status != "infeasible":
        sol = model.getBestSol()
        z = np.array([model.getSolVal(sol, v) for v in variables])
    bound = model.getDualbound()
    bound = float(bound) if np.isfinite(bound) and abs(bound) < 1e19 else None
    obj = float(model.getSolObjVal(model.getBestSol())) if z is not None else None
    return MIPOutcome(z, status, bound, int(model.getNNodes()), obj, raw)


def run_scip_linear(model: RLTModel, *, integral: bool, time_limit: float | None, gap: float,
                    seed: int | None, verbose: bool = False,
                    options: dict | None = None) -> MIPOutcome:
    """Solve the linear model with SCIP (used by ``milp`` with ``backend="scip"``)."""
    from pyscipopt import Model, quicksum

    m = Model()
    scip_params(m, time_limit=time_limit, gap=gap, seed=seed, verbose=verbose, options=options)
    vt = ["B" if integral and k < model.n_assign else "C" for k in range(model.num_col)]
    z = [m.addVar(lb=0.0, ub=float(model.col_upper[k]), obj=float(model.c[k]), vtype=vt[k])
         for k in range(model.num_col)]
    A = model.A.tocsr()
    for r in range(model.num_row):
        lo, hi = A.indptr[r], A.indptr[r + 1]
        pairs = zip(A.indices[lo:hi], A.data[lo:hi], strict=True)
        expr = quicksum(float(v) * z[c] for c, v in pairs)
        lb, ub = model.row_lower[r], model.row_upper[r]
        if np.isfinite(lb) and lb == ub:
            m.addCons(expr == float(ub))
        else:
            m.addCons(expr <= float(ub))
    m.optimize()
    return scip_outcome(m, z)
