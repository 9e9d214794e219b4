"""QAPLIB against the peers: scipy, pylibmgm, tabu, the best Frank-Wolfe, bnb and auto.

Per shared QAPLIB instance (../shared/data/qaplib, ``optima.csv``): % gap to the optimum and
wall time of every method, status and bound for the exact ones; then a summary row per method
(median / mean / max gap, optima found, optima proven). Every (method, instance) pair runs in a
fresh process, one after the other; a method that fails or outlives its limit on an instance is
recorded as an error and the run goes on. Usage::

    python benchmarks/qaplib.py                                # all 35, 10 s / 60 s limits
    python benchmarks/qaplib.py --time-limit 1 --exact-time-limit 5 \\
        --instances chr12a,nug12,had12,esc16a,tai20a
    python benchmarks/qaplib.py --methods fw-best,auto --json out.json
    python benchmarks/qaplib.py --merge heuristics.json bnb.json  # one table from two runs

Methods (``--methods``):

* ``scipy-faq``, ``scipy-2opt`` -- ``scipy.optimize.quadratic_assignment`` (FAQ from the
  barycenter; 2-opt from a random permutation, rng 0). No time limit: they stop on their own.
* ``pylibmgm`` -- pylibmgm's ``QAPSolver`` (fusion moves), default stopping criteria, one
  OpenMP thread, one run (libmpopt seed 1); the unary costs shifted to force a full matching
  and its labelling re-scored by qapcorr (``_peers.py``). No time limit either. The time
  includes building its model in Python.
* ``pylibmgm-restarts`` -- the same, with new seeds until ``--time-limit`` is spent, best kept
  (the run under way at the limit is finished).
* ``tabu`` -- qapcorr's robust tabu search, when registered (else the column is skipped).
* ``fw-best`` -- ``frank-wolfe`` x 300 starts of 10 iterations + local search, the best
  setting of ``relaxations.py``.
* ``bnb`` -- exact (``--exact-time-limit``): status, proven bound, root bound and nodes, with
  its default kernel (numba when installed); ``bnb-numpy`` -- the same with ``kernel="numpy"``;
  ``bnb-w2`` -- with ``workers=2`` (the subtrees below the root in two processes; its
  ``cpu_s`` counts the parent process only).
* ``auto`` -- whatever ``qapcorr.solve(p, "auto")`` runs under ``--auto-time-limit`` (default:
  ``--time-limit``); what it ran (``auto pick``) and which solver proved the bound.

Timing: BLAS pinned to one thread (as in ``relaxations.py``); ``s`` is the wall time of the
method's call inside its process (imports and reading the instance excluded), ``cpu_s`` in the
JSON its CPU time (which other jobs on the machine do not stretch).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import SHARED, header, markdown_table, run_isolated  # noqa: E402

QAPLIB = SHARED / "qaplib"
METHODS = ["scipy-faq", "scipy-2opt", "pylibmgm", "pylibmgm-restarts", "tabu", "fw-best",
           "bnb-numpy", "bnb", "bnb-w2", "auto"]
#: methods that may prove optimality (status and bound columns)
EXACT = ("bnb-numpy", "bnb", "bnb-w2", "auto")
FW_BEST = {"restarts": 299, "maxiter": 10}
#: relative gap under which an objective counts as the optimum
FOUND_TOL = 1e-9


# --------------------------------------------------------------------------- one run (child)
def run_method(method: str, name: str, limits: dict, seed: int = 0) -> dict:
    """Solve QAPLIB ``name`` with ``method`` (runs in a child process)."""
    import qapcorr

    problem = qapcorr.read_qaplib(QAPLIB / f"{name}.dat")
    out: dict = {}
    t, cpu = time.perf_counter(), time.process_time()
    if method in ("scipy-faq", "scipy-2opt"):
        from _peers import scipy_qap

        r = scipy_qap(problem, method.split("-")[1], seed=seed)
        out.update(objective=r.objective, **r.extra)
    elif method in ("pylibmgm", "pylibmgm-restarts"):
        from _peers import pylibmgm_qap

        limit = limits["heuristic"] if method == "pylibmgm-restarts" else None
        r = pylibmgm_qap(problem, seed=seed, time_limit=limit)
        out.update(objective=r.objective, solver_s=r.time_s, **r.extra)
    else:
        solver, opts, limit = {
            "tabu": ("tabu", {}, limits["heuristic"]),
            "fw-best": ("frank-wolfe", FW_BEST, limits["heuristic"]),
            "bnb": ("bnb", {}, limits["exact"]),
            "bnb-numpy": ("bnb", {"kernel": "numpy"}, limits["exact"]),
            # the search below the root in 2 processes (cpu_s counts this one's only)
            "bnb-w2": ("bnb", {"workers": 2}, limits["exact"]),
            "auto": ("auto", {}, limits["auto"]),
        }[method]
        r = qapcorr.solve(problem, solver, time_limit=limit, seed=seed, **opts)
        out.update(objective=r.objective, status=r.status, bound=r.bound, nodes=r.nodes,
                   solver=r.solver)
        root = r.extra.get("root_bound", r.extra.get("auto", {}).get("root_bound"))
        out["root_bound"] = None if root is None else float(root)
        if method == "auto":
            out["picked"] = r.extra["auto"]["picked"]
            out["plan"] = r.extra["auto"].get("plan")
            out["incumbent_by"] = r.extra["auto"].get("incumbent_by")
            out["progress"] = r.extra["auto"].get("progress")  # bnb's share of the tree done
    out["time_s"] = time.perf_counter() - t
    out["cpu_s"] = time.process_time() - cpu
    return out


# --------------------------------------------------------------------------- the run
def optima(names: list[str] | None) -> list[dict]:
    with open(QAPLIB / "optima.csv", newline="") as fh:
        rows = [dict(r, n=int(r["n"]), optimum=float(r["optimum"])) for r in csv.DictReader(fh)]
    if names is None:
        return rows
    by_name = {r["name"]: r for r in rows}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise SystemExit(f"unknown instance(s) {', '.join(unknown)} (known: "
                         f"{', '.join(sorted(by_name))})")
    return [by_name[n] for n in names]


def unavailable(method: str) -> str | None:
    """Why a method cannot run here (its column is then skipped with this note), or None."""
    if method == "tabu":
        import qapcorr

        if "tabu" not in qapcorr.solvers.REGISTRY:
            return "tabu: not registered in this checkout, column skipped"
    if method.startswith("pylibmgm"):
        from _peers import pylibmgm_status

        missing = pylibmgm_status()
        if missing:
            return f"{method}: {missing}, column skipped (pip install 'qapcorr[peers]')"
    return None


def _gap(value: float | None, ref: float) -> float | None:
    return None if value is None else 100.0 * (value - ref) / abs(ref)


def run(instances: list[dict], methods: list[str], limits: dict) -> list[dict]:
    """One record per (instance, method), in run order."""
    records = []
    for inst in instances:
        for method in methods:
            limit = limits["exact" if method.startswith("bnb") else "auto" if method == "auto"
                           else "heuristic"]
            rec = {"instance": inst["name"], "n": inst["n"], "optimum": inst["optimum"],
                   "method": method}
            try:
                out, wall, peak = run_isolated(run_method, method, inst["name"], limits,
                                               timeout=3 * limit + 300)
                rec.update(out, process_s=wall, peak_MiB=peak)
                rec["gap_pct"] = _gap(out["objective"], inst["optimum"])
                if out.get("bound") is not None:
                    rec["bound_gap_pct"] = _gap(inst["optimum"], out["bound"])
            except Exception as exc:  # noqa: BLE001 - a failure is a record, not the end
                rec["error"] = f"{type(exc).__name__}: {exc}"[:200]
            records.append(rec)
            state = rec.get("error") or f"gap {rec['gap_pct']:.3f} %  {rec['time_s']:.2f} s"
            print(f"  {inst['name']:<8} {method:<11} {state}", file=sys.stderr, flush=True)
    return records


# --------------------------------------------------------------------------- tables
def _cell(rec: dict | None) -> str:
    if rec is None:
        return "—"
    if "error" in rec:
        return "error"
    return f"{rec['gap_pct']:.2f} ({rec['time_s']:.2f})"


def instance_table(records: list[dict], methods: list[str]) -> tuple[list[dict], list[str]]:
    """One row per instance: ``gap % (s)`` per method, status and bound for the exact ones."""
    rows: dict[str, dict] = {}
    for rec in records:
        row = rows.setdefault(rec["instance"], {"instance": rec["instance"], "n": rec["n"],
                                                "optimum": f"{rec['optimum']:g}"})
        m = rec["method"]
        row[m] = _cell(rec)
        if m in EXACT and "error" not in rec:
            row[f"{m} status"] = rec["status"]
            row[f"{m} bound"] = "—" if rec.get("bound") is None else f"{rec['bound']:g}"
            root = rec.get("root_bound")
            row[f"{m} root"] = "—" if root is None else f"{root:.6g}"
            row[f"{m} nodes"] = rec.get("nodes")
        if m == "auto" and "error" not in rec:
            row["auto pick"] = rec["picked"]
            row["auto plan"] = rec.get("plan") or "—"
            row["auto incumbent by"] = rec.get("incumbent_by") or "—"
    cols = ["instance", "n", "optimum"]
    for m in methods:
        cols.append(m)
        if m in EXACT:
            cols += [f"{m} status", f"{m} bound", f"{m} root", f"{m} nodes"]
            cols += ["auto pick", "auto plan", "auto incumbent by"] if m == "auto" else []
    return list(rows.values()), cols


def summary(records: list[dict], methods: list[str]) -> list[dict]:
    out = []
    for m in methods:
        mine = [r for r in records if r["method"] == m]
        ok = [r for r in mine if "error" not in r]
        g = np.array([r["gap_pct"] for r in ok])
        t = np.array([r["time_s"] for r in ok])
        row = {"method": m, "instances": len(mine), "errors": len(mine) - len(ok)}
        if ok:
            row.update({"median gap %": float(np.median(g)), "mean gap %": float(g.mean()),
                        "max gap %": float(g.max()),
                        "optimum found": int((g <= 100 * FOUND_TOL).sum()),
                        "proven": (sum(r.get("status") == "optimal" for r in ok)
                                   if m in EXACT else "—"),
                        "median s": float(np.median(t)), "max s": float(t.max())})
        out.append(row)
    return out


# --------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=10.0,
                    help="seconds for the heuristics that take a limit (tabu, fw-best, "
                    "pylibmgm-restarts)")
    ap.add_argument("--exact-time-limit", type=float, default=60.0,
                    help="seconds for bnb and bnb-numpy")
    ap.add_argument("--auto-time-limit", type=float, default=None,
                    help="seconds for auto (default: --time-limit)")
    ap.add_argument("--instances", default=None, help="comma-separated names (default: all)")
    ap.add_argument("--methods", default=",".join(METHODS),
                    help=f"comma-separated, of {', '.join(METHODS)}")
    ap.add_argument("--json", default=None, help="also write every record to this file")
    ap.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                    help="run nothing: print the tables of the records saved by earlier --json "
                         "runs (e.g. the heuristics and bnb run one after the other)")
    args = ap.parse_args(argv)
    if args.merge:
        return merge(args.merge)
    if not QAPLIB.exists():
        raise SystemExit(f"no QAPLIB data at {QAPLIB}")
    methods = [m for m in args.methods.split(",") if m]
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise SystemExit(f"unknown method(s) {', '.join(bad)} (known: {', '.join(METHODS)})")
    for t in (args.time_limit, args.exact_time_limit, args.auto_time_limit):
        if t is not None and not t > 0:
            raise SystemExit("time limits must be > 0 seconds")
    limits = {"heuristic": args.time_limit, "exact": args.exact_time_limit,
              "auto": args.auto_time_limit or args.time_limit}
    instances = optima(args.instances.split(",") if args.instances else None)
    notes = [note for m in methods if (note := unavailable(m))]
    methods = [m for m in methods if unavailable(m) is None]

    print(header(f"QAPLIB against the peers (limits: heuristics {limits['heuristic']:g} s, "
                 f"bnb {limits['exact']:g} s, auto {limits['auto']:g} s)"))
    print("BLAS threads: " + os.environ.get("OPENBLAS_NUM_THREADS", "?") + "\n")
    for note in notes:
        print(f"Note: {note}.\n")
    records = run(instances, methods, limits)
    summ = report(records, methods)
    if args.json:
        Path(args.json).write_text(json.dumps({"command": " ".join(sys.argv), "limits": limits,
                                               "notes": notes, "records": records,
                                               "summary": summ}, indent=1))
    return 0


def merge(paths: list[str]) -> int:
    """The tables of several saved runs, as if one (the first record of an instance x method
    is kept)."""
    records, seen = [], set()
    for path in paths:
        saved = json.loads(Path(path).read_text())
        print(f"from `{saved['command']}` (limits {saved['limits']})  ")
        for note in saved.get("notes", []):
            print(f"Note: {note}.  ")
        for rec in saved["records"]:
            key = (rec["instance"], rec["method"])
            if key not in seen:
                seen.add(key)
                records.append(rec)
    print()
    present = {r["method"] for r in records}
    report(records, [m for m in METHODS if m in present])
    return 0


def report(records: list[dict], methods: list[str]) -> list[dict]:
    """Print the per-instance table, the summary and the errors; return the summary rows."""
    rows, cols = instance_table(records, methods)
    print("## % gap to optima.csv (wall s)\n")
    print(markdown_table(rows, cols) + "\n")
    print("## Summary\n")
    summ = summary(records, methods)
    print(markdown_table(summ, ["method", "instances", "errors", "median gap %", "mean gap %",
                                "max gap %", "optimum found", "proven", "median s", "max s"]))
    errors = [r for r in records if "error" in r]
    if errors:
        print("\nErrors:\n")
        for r in errors:
            print(f"* {r['instance']} {r['method']}: {r['error']}")
    return summ


if __name__ == "__main__":
    sys.exit(main())
