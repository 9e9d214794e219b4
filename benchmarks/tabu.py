"""``tabu`` (robust tabu search) on the shared QAPLIB instances: % gap to ``optima.csv``.

One process, instances one after the other (no parallel runs: the machine is shared), a
Markdown table on stdout and a summary row::

    python benchmarks/tabu.py                          # all instances, 10 s each, seed 0
    python benchmarks/tabu.py --time-limit 2 --instances nug12,tai20a
    python benchmarks/tabu.py --no-target              # use the whole limit on every instance

By default each run gets the instance's optimum (or best-known value) from ``optima.csv`` as
its ``target``, so it stops as soon as it reaches it: ``time s`` and ``iterations`` are then
the time and moves *to the optimum*, and a run that misses it uses the whole limit.
``it/s`` is iterations per second of the search (the figure that decides how far a limit
goes in pure numpy); ``CPU s`` is the process's CPU time, so ``CPU / wall`` below 1 means
the run shared its core with other jobs. Timing: BLAS pinned to one thread (set before numpy
loads), as in ``relaxations.py``: the products are small and a thread pool only adds overhead
on 2 cores.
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
from _harness import SHARED, header, markdown_table  # noqa: E402

import qapcorr  # noqa: E402

QAPLIB = SHARED / "qaplib"
#: The target: every gap at most this (%), the median 0.
GOAL_GAP = 0.1


def instances(names: str | None) -> list[dict]:
    """Rows of ``optima.csv`` (all, or the comma-separated ``names`` in that order)."""
    with open(QAPLIB / "optima.csv", newline="") as fh:
        rows = {r["name"]: dict(r, n=int(r["n"]), optimum=float(r["optimum"]))
                for r in csv.DictReader(fh)}
    if names is None:
        return list(rows.values())
    wanted = [s.strip() for s in names.split(",") if s.strip()]
    unknown = [s for s in wanted if s not in rows]
    if unknown:
        raise SystemExit(f"unknown instance(s): {', '.join(unknown)} (see optima.csv)")
    return [rows[s] for s in wanted]


def _plain(v: float) -> int | float:
    """An integral value as int (the table prints it whole, not as 5.427e+06)."""
    return int(v) if float(v).is_integer() else v


def run_one(inst: dict, time_limit: float, seed: int, use_target: bool,
            options: dict) -> dict:
    p = qapcorr.read_qaplib(QAPLIB / f"{inst['name']}.dat")
    opt = inst["optimum"]
    target = opt if use_target else None
    cpu = time.process_time()
    r = qapcorr.solve(p, "tabu", seed=seed, time_limit=time_limit, target=target, **options)
    cpu = time.process_time() - cpu
    e = r.extra
    gap = 100.0 * (r.objective - opt) / abs(opt)
    return {"instance": inst["name"], "n": inst["n"], "optimum": _plain(opt),
            "objective": _plain(r.objective), "gap %": gap, "time s": r.time_s, "CPU s": cpu,
            "iterations": e["iterations"], "it/s": round(e["iterations_per_s"] or 0),
            "best at it": e["best_iteration"], "best at s": e["best_time_s"],
            "restarts": e["restarts"], "stop": e["stop"],
            "goal": "yes" if gap <= GOAL_GAP else "NO"}


def summary(rows: list[dict]) -> dict:
    g = np.array([r["gap %"] for r in rows])
    n30 = [r["it/s"] for r in rows if r["n"] == 30]
    return {"instances": len(rows), "median gap %": float(np.median(g)),
            "mean gap %": float(g.mean()), "max gap %": float(g.max()),
            "optimum found": f"{int((g <= 1e-9).sum())}/{len(g)}",
            f"gap <= {GOAL_GAP} %": f"{int((g <= GOAL_GAP).sum())}/{len(g)}",
            "total time s": float(sum(r["time s"] for r in rows)),
            "median it/s (n = 30)": round(float(np.median(n30))) if n30 else None,
            "CPU / wall": float(sum(r["CPU s"] for r in rows) / sum(r["time s"] for r in rows))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=10.0, help="seconds per instance")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--instances", default=None,
                    help="comma-separated names from optima.csv (default: all)")
    ap.add_argument("--no-target", action="store_true",
                    help="do not stop at the known optimum: use the whole limit")
    ap.add_argument("--option", "-o", action="append", default=[], metavar="KEY=VALUE",
                    help="tabu option (value parsed as JSON), repeatable")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    args = ap.parse_args(argv)
    if not QAPLIB.exists():
        print(f"no QAPLIB data at {QAPLIB}", file=sys.stderr)
        return 1
    options = {}
    for item in args.option:
        key, _, value = item.partition("=")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    print(header("Robust tabu search (tabu) on QAPLIB"))
    print(f"time limit {args.time_limit:g} s, seed {args.seed}, target "
          f"{'none' if args.no_target else 'the optimum of optima.csv'}, options {options}, "
          f"BLAS threads {os.environ.get('OPENBLAS_NUM_THREADS', '?')}\n")
    rows = []
    for inst in instances(args.instances):
        rows.append(run_one(inst, args.time_limit, args.seed, not args.no_target, options))
        r = rows[-1]
        print(f"  {r['instance']:<8} gap {r['gap %']:.3f} %  {r['time s']:.1f} s  "
              f"{r['iterations']} it", file=sys.stderr, flush=True)
    cols = ["instance", "n", "optimum", "objective", "gap %", "time s", "CPU s", "iterations",
            "it/s",
            "best at it", "best at s", "restarts", "stop", "goal"]
    print(markdown_table(rows, cols) + "\n")
    s = summary(rows)
    print(markdown_table([s], list(s)) + "\n")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "summary": s}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
