"""Exact solvers side by side: time to proof, status, bound, gap, nodes, peak memory.

Every (solver, instance) pair runs in a fresh process, one after the other, under the same
time limit, so the figures in one table are comparable. Usage::

    python benchmarks/exact.py                   # the README table (60 s limit)
    python benchmarks/exact.py --time-limit 120 --quick
    python benchmarks/exact.py --json out.json

Instances (see ``_instances.py``): QAPLIB chr12a, had12, nug12 for every solver and the other
n <= 12 instances for the MILPs (from ../shared; chr12a is also bundled); the paper's problem on
TOSCA wolf0 -> wolf1 at 10x20 ... 50x100, and the hard cases at 20x40 (b = 0: "Dis_q only";
|φ| descriptors). Without ../shared, synthetic shape-like instances replace the meshes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import SHARED, header, markdown_table, run_isolated  # noqa: E402

QAPLIB_NAMES = ["chr12a", "had12", "nug12"]
#: every other shared QAPLIB instance with n <= 12 (the MILP solvers' target), run by them
QAPLIB_SMALL_EXTRA = ["chr12b", "chr12c", "rou12", "scr12", "tai12a"]
TOSCA_SIZES = [(10, 20), (15, 30), (20, 40), (30, 60), (50, 100)]
HARD = ["tosca:wolf0-wolf1:20x40:quadratic", "tosca:wolf0-wolf1:20x40:abs"]
SYNTHETIC_SIZES = [(8, 16), (10, 20), (15, 30), (20, 40)]
SOLVERS = [
    ("pruned-milp", {}),
    ("bnb", {}),
    ("milp", {"backend": "highs"}),
    ("scip", {}),
    ("cvxpy", {}),  # its default convexification, miqcr-gangster, on the pruned labels
    ("cvxpy-unpruned", {"prune": False}),  # the SDP and MIQP of every label
    ("cvxpy-mineig", {"convexify": "mineig"}),
    ("cvxpy-qcr", {"convexify": "qcr"}),
    ("cvxpy-miqcr", {"convexify": "miqcr"}),
    ("sdp", {}),  # the bound-only SDP relaxation behind the cvxpy perturbations (pruned)
    ("sdp-unpruned", {"prune": False}),
]
#: largest n_x * n_y each solver is run on; beyond it the model alone outlasts the time limit
#: on this 2-core machine (the row says "not run")
MAX_SIZE = {"pruned-milp": 10**9, "bnb": 10**9, "milp": 30 * 60, "scip": 20 * 40,
            "cvxpy": 20 * 40, "cvxpy-unpruned": 20 * 40, "cvxpy-mineig": 20 * 40,
            "cvxpy-qcr": 20 * 40, "cvxpy-miqcr": 20 * 40, "sdp": 20 * 40,
            "sdp-unpruned": 20 * 40}


def one_run(spec: str, solver: str, options: dict, time_limit: float) -> dict:
    """Build the instance and solve it (runs in a child process).

    ``solver`` is a column name: a registry name, or ``cvxpy-VARIANT`` / ``sdp-VARIANT`` (that
    solver with the options of its row in :data:`SOLVERS`).
    """
    from _instances import build

    import qapcorr

    problem = build(spec)
    name = solver.split("-")[0] if solver.startswith(("cvxpy-", "sdp-")) else solver
    r = qapcorr.solve(problem, name, time_limit=time_limit, seed=0, **options)
    return {"status": r.status, "objective": r.objective, "bound": r.bound, "gap": r.gap,
            "nodes": r.nodes, "solve_s": r.time_s, "columns": r.extra.get("columns"),
            "sdp_bound": r.extra.get("sdp_bound"), "sdp_s": r.extra.get("sdp_seconds"),
            "labels_kept": r.extra.get("labels_kept"), "prune_s": r.extra.get("prune_s"),
            "sdp_order": r.extra.get("sdp_order")}


def instances(quick: bool) -> list[str]:
    have_q = (SHARED / "qaplib").exists()
    names = QAPLIB_NAMES if have_q else ["chr12a"]
    if have_q and not quick:
        names = names + QAPLIB_SMALL_EXTRA
    specs = [f"qaplib:{n}" for n in names]
    if (SHARED / "meshes" / "tosca").exists():
        sizes = TOSCA_SIZES[:3] if quick else TOSCA_SIZES
        specs += [f"tosca:wolf0-wolf1:{a}x{b}" for a, b in sizes] + ([] if quick else HARD)
    else:
        sizes = SYNTHETIC_SIZES[:2] if quick else SYNTHETIC_SIZES
        specs += [f"synthetic:{a}x{b}" for a, b in sizes]
    return specs


def size_of(spec: str) -> int:
    """``n_x * n_y`` of a spec (QAPLIB instances here have n <= 12)."""
    for part in spec.split(":"):
        a, sep, b = part.partition("x")
        if sep and a.isdigit() and b.isdigit():
            return int(a) * int(b)
    return 144


def skipped(spec: str, solver: str) -> bool:
    """Pairs left out of the table: too big for the solver, or outside its capabilities."""
    qap = spec.startswith("qaplib:")
    extra_q = qap and spec.split(":")[1] in QAPLIB_SMALL_EXTRA
    return (size_of(spec) > MAX_SIZE[solver]
            or (extra_q and (solver == "scip" or solver.startswith(("cvxpy", "sdp"))))
            or (solver == "bnb" and not qap))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--quick", action="store_true", help="fewer, smaller instances")
    ap.add_argument("--solvers", default=",".join(s for s, _ in SOLVERS))
    ap.add_argument("--instances", default=None, help="comma-separated specs")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    args = ap.parse_args(argv)
    chosen = [(s, o) for s, o in SOLVERS if s in args.solvers.split(",")]
    specs = args.instances.split(",") if args.instances else instances(args.quick)
    print(header(f"Exact solvers, time limit {args.time_limit:g} s"))
    rows = []
    for spec in specs:
        for solver, opts in chosen:
            if skipped(spec, solver):
                rows.append({"instance": spec, "solver": solver, "status": "not run"})
                continue
            try:
                out, wall, peak = run_isolated(one_run, spec, solver, opts, args.time_limit,
                                               timeout=args.time_limit * 10 + 600)
            except Exception as exc:  # a crash or refusal is a row, not the end of the table
                out, wall, peak = {"status": f"error: {type(exc).__name__}: {exc}"[:80]}, None, None
            row = {"instance": spec, "solver": solver, **out, "wall_s": wall,
                   "peak_MiB": peak}
            rows.append(row)
            print(f"  {spec:<36} {solver:<12} {row['status']:<11} wall {wall or 0:7.2f}s",
                  file=sys.stderr, flush=True)
    cols = ["instance", "solver", "status", "objective", "bound", "gap", "nodes", "solve_s",
            "sdp_bound", "sdp_s", "sdp_order", "labels_kept", "prune_s", "wall_s", "peak_MiB"]
    print(markdown_table(rows, cols))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
